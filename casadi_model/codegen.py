"""C code generation, compilation and the content-hash cache.

`build_library(N, effects)` turns the symbolic model into one shared library: CasADi generates C
for the functions of `lagrangian` (prefixed ``mz_``); a small generated glue file defines the model
dimensions and includes the hand-written integrators (`miura_fmu/runtime/csrc/miura_solvers.c`), so the model and the
solver loop compile into one translation unit. The result lives in a cache folder named by a hash
of everything it depends on (N, effects, casadi version, the sources of this package, the compiler
and its flags): an unchanged model is never generated twice, and nothing generated is committed.

Cache folder: $MIURA_CACHE_DIR, else ~/.cache/miura-fmu. Each entry holds the units ``unit_*.c``, ``glue.c``,
``libmiura.so`` and ``meta.json`` (names, sizes, timings) that `miura_fmu.runtime.library` reads; ``units/``
holds the objects of generated units by content (`casadi_model.compile`), shared by every entry that compiles them.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca

from miura_fmu import runtime
from miura_fmu.runtime.library import set_builder

from .compile import cache_root, cached_build, run_compiles
from .lanes import LANES_FLAGS, LANES_LINK, NotVectorizable, lanes_available, lanes_c
from .stubs import absent_stub, bound_stub, header, jacobian_stub
from .effects import accounts, declarations, normalize_effects
from .lagrangian import EXPANDED_JACOBIAN_MAX_DOF, SymbolicModel, build_model
from .layout import output_layout

PACKAGE_DIR = Path(__file__).resolve().parent
#: the integrators every model library compiles in (with the header they share)
SOLVER_SOURCE = runtime.CSRC / "miura_solvers.c"
#: the hand-written C a cache entry carries beside its generated code: glue.c includes them by name, so
#: an entry compiles wherever it is (a checkout moved or removed after the entry was built included)
SOLVER_FILES = ("miura_solvers.c", "miura_model.h", "miura_shared.h", "miura_chol.h", "miura_dopri5.h", "miura_lu.h",
                "miura_work.h")
#: what a model library is made of beyond this package: the C compiled into it and the run-time
#: modules this package imports (the declarations and the parameter object); the cache key hashes them
#: (tests/test_layers.py checks that this package imports nothing else of the runtime)
RUNTIME_SOURCES = ("csrc", "declaration.py", "effect_declarations.py", "params.py", "variables.py")
CFLAGS = ["-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-fno-fast-math"]
#: optimisation level per translation unit where it differs from CFLAGS (measured at N = 6: the expanded Jacobian,
#: the largest unit, compiles in 0.65 s at -Og against 0.89 s at -O1 and 1.33 s at -O2, and runs as fast as at -O1,
#: 7.34 us a call with its right-hand side); the lanes code (straight-line vector code) runs at -O1 as fast as at -O2
#: and compiles in 0.34 s instead of 0.52 s
UNIT_OPTIMIZATION = {"unit_jacobian.c": "-Og", "unit_post4.c": "-O1"}
#: warnings of every generated unit: CasADi's units leave parameters unused (mem, the work arrays of
#: functions that need none), and its mapped Jacobian (N > 16 DOF) copies zero elements with an integer
#: 0 for the pointer (`casadi_copy(0, 0, 0+ i*0)`); the native FMU's objects compile with the same flags,
#: so both share their objects
UNIT_WARNINGS = [*runtime.C_WARNINGS, "-Wno-unused-parameter", "-Wno-int-conversion"]
#: warnings of the hand-written C (glue.c, which includes the integrators, and the design's runs)
HAND_WARNINGS = list(runtime.C_WARNINGS)
LIBRARY_NAME = "libmiura.so" if sys.platform != "win32" else "miura.dll"
#: the units of the outputs (and the start reference they are taken against) four states at a time
#: (`casadi_model.lanes`), where the machine has them: ``mz_post4``, in place of the scalar ``mz_post`` (the lockstep
#: runs' four-lane right-hand side is a library of its own, `casadi_model.separate`)
LANES_UNITS = {"post": "unit_post4.c"}

#: CasADi's code generator settings for every generated file
CODEGEN_OPTIONS = {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"}

GENERATED = ("dynamics", "inertia", "mass", "force", "power", "jacobian", "outputs", "kinematics", "vertices", "start", "reference",
             "derived", "post", "sensitivity", "jtimes", "vjp")
#: the separate mass, force and power: declared and counted (meta.json's instructions), not compiled: every compiled
#: run evaluates them through ``mz_dynamics`` and ``mz_inertia`` (CasADi users call the symbolic ones)
NOT_COMPILED = ("mass", "force", "power")
#: the functions only the FMU's Model Exchange and FMI 3.0 products call (`miura_sensitivity`, `miura_jtimes`,
#: `miura_vjp`): compiled into the FMU's library (``jacobian=True``) only; elsewhere glue.c defines them as stubs that
#: return 5 (a bad argument) and need no work space
FMU_ONLY = ("sensitivity", "jtimes", "vjp")


def rate_dependencies(model: SymbolicModel) -> list[list[str]]:
    """What each state derivative x' = (qd, M^-1 f, P) depends on, by name (the state's names of
    `SymbolicModel.state_names` and the inputs), from CasADi's structural sparsity: d(q_i)/dt = qd_i; the
    accelerations on everything M and f depend on (M^-1 couples them all); each power P_k on its own."""
    e = model.expr
    q, qd, u = e["q"], e["qd"], e["u"]
    known = ca.vertcat(q, qd, u)
    names = model.state_names()[:2 * model.n_dof] + list(model.input_names)

    def deps(expr) -> list[int]:
        if expr.numel() == 0:
            return []
        sp = ca.jacobian(expr, known).sparsity()
        return sorted({int(c) for c in sp.get_col()})

    acc = deps(ca.vertcat(ca.vec(e["M"]), e["f"]))
    out = [[names[model.n_dof + i]] for i in range(model.n_dof)]
    out += [[names[j] for j in acc] for _ in range(model.n_dof)]
    out += [[names[j] for j in deps(e["P"][k])] for k in range(e["P"].numel())]
    return out


def compiler() -> str:
    return os.environ.get("CC", "cc")


def sources_digest() -> str:
    """A hash of the sources a model library is made from: this package and `RUNTIME_SOURCES`."""
    h = hashlib.sha256()
    paths = [*PACKAGE_DIR.rglob("*")]
    for name in RUNTIME_SOURCES:
        src = runtime.PACKAGE_DIR / name
        paths += src.rglob("*") if src.is_dir() else [src]
    for path in sorted(paths):
        if path.suffix in (".py", ".c", ".h") and "__pycache__" not in path.parts:
            h.update(path.relative_to(PACKAGE_DIR.parent).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def model_key(N: int, effects, per_half_cell=(), kind: str = "model", cflags=None) -> str:
    """The hash that names a cache entry."""
    effects = normalize_effects(effects)
    spec = {
        "N": N, "effects": effects, "casadi": ca.__version__, "sources": sources_digest(),
        "cc": compiler(), "cflags": CFLAGS, "unit_optimization": UNIT_OPTIMIZATION,
        "machine": platform.machine(), "system": platform.system(),
    }
    if per_half_cell:
        spec["per_half_cell"] = list(per_half_cell)
    if kind != "model":
        spec["kind"] = kind
    if cflags is not None:
        spec["cflags"] = list(cflags)
    blob = json.dumps(spec, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def describe(N: int, effects, per_half_cell) -> str:
    extra = f", per-half-cell {', '.join(per_half_cell)}" if per_half_cell else ""
    return f"N = {N}, effects {', '.join(effects) or 'none'}{extra}"


def progress(msg: str) -> None:
    print(f"miura: {msg}", file=sys.stderr, flush=True)


def generate_c(model: SymbolicModel, folder: Path, jacobian: bool = True, fmu_products: bool | None = None) -> dict:
    """Write one unit per generated function (CasADi), their header and glue.c into ``folder``; return sizes.

    ``jacobian`` False leaves the stiff solver's Jacobian out of the library: glue.c then defines
    `mz_jacobian` as a call through a pointer that `miura_set_jacobian` binds to the separate
    Jacobian library (`casadi_model.separate`), built on first use by a method that needs it.
    ``fmu_products`` (default: as ``jacobian``) False leaves out the FMU's products (`FMU_ONLY`), which glue.c
    then defines as stubs.
    """
    fmu_products = jacobian if fmu_products is None else fmu_products
    sizes = {}
    for key in GENERATED:
        f = model.functions[key]
        if f.is_a("SXFunction"):
            sizes[key] = int(f.n_instructions())
    if not model.functions["jacobian"].is_a("SXFunction"):
        # the Jacobian is a loop over 2n forward-AD columns: its code is one column, its cost 2n of them
        col = model.functions["jac_column"]
        sizes["jacobian"] = int(col.n_instructions()) * 2 * model.n_dof
    sizes["jacobian_code"] = sizes["jacobian"] if model.functions["jacobian"].is_a("SXFunction") else int(
        model.functions["jac_column"].n_instructions())
    # one translation unit per function compiled into this library, compiled in parallel, and a header that
    # declares every generated function (the ones left out are stubs in glue.c, or not called)
    # the outputs after the integration and the lockstep runs' right-hand side four states at a time (in process
    # only: the FMUs stay portable), each where its function has a lanes form
    lanes = {}
    for key in LANES_UNITS if not fmu_products and lanes_available() else ():
        try:
            lanes[key] = lanes_c(model.functions[key], f"mz_{key}4")
        except NotVectorizable:
            pass
    units = []
    for key in GENERATED:
        if (key == "jacobian" and not jacobian) or (key in FMU_ONLY and not fmu_products) or key in NOT_COMPILED \
                or key in lanes:
            continue
        units.append(write_unit(model.functions[key], f"unit_{key}.c", folder))
    for key, text in lanes.items():
        (folder / LANES_UNITS[key]).write_text(text)
        units.append(folder / LANES_UNITS[key])
    (folder / "model_all.h").write_text(header([model.functions[key] for key in GENERATED]))
    n_out = model.functions["outputs"].size1_out(0)
    n_vert = model.functions["vertices"].size1_out(0)
    glue = "\n".join([
        "/* generated: model dimensions and the integrators over the generated model */",
        "#define CASADI_SYMBOL_EXPORT",
        '#include "model_all.h"',
        f"#define MIURA_N {model.n_dof}",
        f"#define MIURA_MASS_RANK {model.mass_rank}",
        f"#define MIURA_NQ {len(model.quad_names)}",
        f"#define MIURA_NP {len(model.param_names)}",
        f"#define MIURA_NU {len(model.input_names)}",
        f"#define MIURA_NY {n_out}",
        f"#define MIURA_NK {model.functions['kinematics'].size1_out(0)}",
        f"#define MIURA_NV {n_vert}",
        f"#define MIURA_NS {model.functions['start'].size1_in(0)}",
        f"#define MIURA_NR {model.functions['reference'].size1_out(0)}",
        f"#define MIURA_ND {model.functions['derived'].size1_out(0)}",
        *[f"#define MIURA_{key.upper()}4 1" for key in lanes],
        # the lockstep runs' four-lane right-hand side, bound from its own library on first use (casadi_model.separate)
        *(["#define MIURA_DYNAMICS4 1", *bound_stub("dynamics4")] if not fmu_products and lanes_available() else []),
        *([] if jacobian else jacobian_stub(model.functions["jacobian"])),
        *([] if fmu_products else [line for key in FMU_ONLY for line in absent_stub(f"mz_{key}")]),
        f'#include "{SOLVER_SOURCE.name}"',
        "",
    ])
    (folder / "glue.c").write_text(glue)
    for name in SOLVER_FILES:
        shutil.copyfile(runtime.CSRC / name, folder / name)
    code = [u.read_bytes() for u in units]  # the generated code this library compiles
    return {"instructions": sizes, "instructions_total": sum(sizes.values()),
            "model_c_bytes": sum(len(c) for c in code), "model_c_lines": sum(c.count(b"\n") for c in code),
            "n_outputs": n_out, "n_vertices": n_vert}


def compile_library(folder: Path) -> dict:
    """Compile the glue (integrators) and one unit per generated function in parallel; link; return
    the seconds each unit took."""
    units = sorted(folder.glob("unit_*.c"), key=lambda u: -u.stat().st_size) + [folder / "glue.c"]
    flags = [f for f in CFLAGS if f != "-shared"]
    lanes = any((folder / u).exists() for u in LANES_UNITS.values())
    return compile_units(folder, units, LIBRARY_NAME, flags, max(1, os.cpu_count() or 1), UNIT_OPTIMIZATION,
                         extra={u: LANES_FLAGS for u in LANES_UNITS.values()}, link=LANES_LINK if lanes else ())


def rough_seconds(N: int, effects, jacobian: bool = True) -> float:
    """A rough cold-build time on this kind of machine (measured at N = 6: 3 s without the expanded
    Jacobian, 9 s for the Jacobian alone at -O1; both grow about like N^2 up to 16 DOF)."""
    n = 2 * N if "transverse" in effects else 1
    if not jacobian:
        return 1.0 + 0.15 * n if n <= 16 else 0.6 * n
    return 1.0 + 0.7 * n if n <= 16 else 1.2 * n + 20.0


def links_jacobian(N: int, effects) -> bool:
    """Whether the in-process model library links the stiff solver's Jacobian: where it is generated expanded (up to
    EXPANDED_JACOBIAN_MAX_DOF), the cheaper Jacobian for CVODE too (`miura_fmu.cvode.cheaper_jacobian`, from the
    operation counts; measured in benchmarks/rhs_cost.py), so the first run needs no second library; beyond it the
    Jacobian is a loop of forward-AD columns that rodas4 alone runs, a second library built on its first use."""
    n = 2 * N if "transverse" in normalize_effects(effects) else 1
    return n <= EXPANDED_JACOBIAN_MAX_DOF


def build_library(N: int, effects=("transverse", "damping"), *, per_half_cell=(), jacobian: bool = False,
                  force: bool = False) -> Path:
    """Generate and compile the model for (N, effects) unless cached; return the entry folder.

    ``per_half_cell``: parameters given per half-cell (``("c0",)``), a build of its own.
    ``jacobian``: compile the stiff solver's Jacobian and the FMU's products into the library (the FMU's build);
    without it (in process) the Jacobian is linked where `links_jacobian` says, else a second library built on
    first use by rodas4. While a model is
    generated and compiled, stderr says so (a cache hit is silent).
    """
    effects = normalize_effects(effects)
    link = jacobian or links_jacobian(N, effects)
    key = model_key(N, effects, per_half_cell,
                    kind="model" if jacobian else ("model:linked-jacobian" if link else "model:lazy-jacobian"))

    def build(tmp: Path) -> None:
        progress(f"compiling the model ({describe(N, effects, per_half_cell)}), once per model: "
                  f"about {rough_seconds(N, effects, jacobian):.0f} s ...")
        t0 = time.perf_counter()
        model = build_model(N, effects, per_half_cell)
        t1 = time.perf_counter()
        sizes = generate_c(model, tmp, jacobian=link, fmu_products=jacobian)
        t2 = time.perf_counter()
        unit_seconds = compile_library(tmp)
        t3 = time.perf_counter()
        meta = {
            "key": key, "N": N, "effects": list(effects), "per_half_cell": list(model.per_half_cell),
            "jacobian": "linked" if link else "separate",
            "n_dof": model.n_dof, "mass_rank": model.mass_rank,
            "n_state": model.n_state, "param_names": list(model.param_names),
            "input_names": list(model.input_names), "quad_names": list(model.quad_names),
            "output_names": list(model.output_names), "state_names": model.state_names(),
            "derived_names": list(model.derived_names), **output_layout(model),
            "rate_dependencies": rate_dependencies(model),
            "declarations": [d.as_dict() for d in declarations(effects)],
            "accounts": [{"name": a.name, "sign": a.sign, "description": a.description, "unit": a.unit}
                         for a in accounts(effects) if a.name in model.quad_names],
            "casadi_version": ca.__version__, "compiler": compiler(), "cflags": CFLAGS,
            "time_symbolic": t1 - t0, "time_codegen": t2 - t1, "time_compile": t3 - t2,
            "compile_seconds": unit_seconds,
            "library": LIBRARY_NAME, **sizes,
        }
        (tmp / "meta.json").write_text(json.dumps(meta, indent=1))
        progress(f"compiled model {key} in {t3 - t0:.1f} s (cached in {cache_root()})")

    return cached_build(key, LIBRARY_NAME, force, build)


def write_unit(f: ca.Function, name: str, folder: Path) -> Path:
    """Generate one function (with what it calls) into its own translation unit ``folder/name``."""
    cg = ca.CodeGenerator(name, CODEGEN_OPTIONS)
    cg.add(f)
    cg.generate(str(folder) + os.sep)
    return folder / name

def compile_units(folder: Path, units: list[Path], library: str, flags: list[str], jobs: int,
                  levels: dict | None = None, *, hand_written: tuple[str, ...] = ("glue.c",),
                  link: tuple[str, ...] = (), extra: dict | None = None) -> dict:
    """Compile translation units in `folder` in parallel (``jobs`` at a time; a generated unit's object comes
    from the content cache of `casadi_model.compile` when it is there), then link them with ``link`` (libraries,
    before libm); return seconds per unit. ``levels`` overrides the optimisation flag of units by file name, ``extra``
    adds flags to units by file name.
    Generated units compile with `UNIT_WARNINGS`, as the native FMU's objects do (so both share their objects),
    the ``hand_written`` ones (by file name) with `HAND_WARNINGS`."""
    opt = next((f for f in flags if f.startswith("-O")), "-O2")
    cmds = [[compiler(), *[f for f in flags if not f.startswith("-O")], (levels or {}).get(src.name, opt),
             *(extra or {}).get(src.name, ()), *(HAND_WARNINGS if src.name in hand_written else UNIT_WARNINGS), "-c", "-o", str(src.with_suffix(".o")),
             str(src)]
            for src in units]
    try:
        times = run_compiles(cmds, folder, jobs, RuntimeError, "compiling the generated code")
    except FileNotFoundError:
        raise RuntimeError(f"no C compiler `{compiler()}` found: building a model needs one (install gcc, or set CC)") from None
    cmd = [compiler(), "-shared", "-o", str(folder / library), *[str(u.with_suffix(".o")) for u in units], *link, "-lm"]
    proc = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"linking the generated code failed ({' '.join(cmd)}):\n{proc.stderr[-4000:]}")
    for u in units:
        u.with_suffix(".o").unlink(missing_ok=True)
    return times


def build_c_library(kind: str, files: dict[str, bytes], source: str, library: str, flags: list[str], *,
                    link: tuple[str, ...] = (), depends: tuple = (), meta: dict | None = None,
                    force: bool = False) -> Path:
    """A library of hand-written C: `files` (name -> text: `source` and every header it may include) copied into
    a cache entry and compiled there with `flags` and the project's warnings as errors (`compile_units`), linked
    with `link`; cached under ``kind-<hash>`` of the files, the compiler, the flags, the link and `depends` (what
    else the library depends on, e.g. the key of a library it links). ``meta.json`` holds the key, the flags and
    `meta`. Returns the entry's folder."""
    digests = {name: hashlib.sha256(data).hexdigest() for name, data in files.items()}
    key = f"{kind}-" + hashlib.sha256(json.dumps({"src": digests, "cc": compiler(), "flags": flags, "link": list(link),
                                                  "depends": list(depends)}).encode()).hexdigest()[:20]

    def build(tmp: Path) -> None:
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        compile_units(tmp, [tmp / source], library, flags, 1, hand_written=(source,), link=link)
        (tmp / "meta.json").write_text(json.dumps({"key": key, "library": library, "cflags": flags,
                                                   "compiler": compiler(), **(meta or {})}, indent=1))

    return cached_build(key, library, force, build)


def _build_apart(kind: str):
    """The builder of the function compiled apart `kind` (`casadi_model.separate`, imported on first use: it builds
    on this module)."""
    def build(N: int, effects, *, per_half_cell=(), force: bool = False) -> Path:
        from . import separate

        fn = separate.build_jacobian_library if kind == "jacobian" else separate.build_lanes_library
        return fn(N, effects, per_half_cell=per_half_cell, force=force)
    return build


# a model library without its Jacobian, or its four-lane right-hand side, gets it from here when a run needs it
for _kind in ("jacobian", "dynamics4"):
    set_builder(_kind, _build_apart(_kind))
