"""The native FMU's binary per platform: the FMI 2.0 layer (``engine/fmi2_layer.c``) over the tube model
(``engine/tube_model.c``) and the compiled model.

`engine_binary(model, library, table, cfg, guid, platform, out)` writes the tube model's configuration
``model_config.h`` from the variable table (`miura_fmu.fmu.variable_table`: value references, levels,
start values, ranges and their rules, the statuses' messages, the continuous states and their nominals,
the event indicators), compiles the layer and the model with the standard's FMI headers (FMPy's
``fmpy/c-code``) and links them with the model's objects into one shared library that needs only the C
library and libm and exports the fmi2 functions and nothing else:

- ``linux64``: the system compiler (``CC``, default ``cc``), ``MiuraTube.so``;
- ``win64``: mingw-w64 (``x86_64-w64-mingw32-gcc``, Debian's ``gcc-mingw-w64-x86-64``), linked
  statically, ``MiuraTube.dll``;
- ``aarch64-linux``: Debian's cross-compiler (``aarch64-linux-gnu-gcc``, ``gcc-aarch64-linux-gnu``),
  ``MiuraTube.so``, with -ffp-contract=off for the model's objects as for the layer (gcc contracts a*b + c
  into one fused multiply-add on aarch64 by default; x86-64 has no FMA without -march), so that every
  platform does the same floating-point operations.

`fmu_sources` gives the same build as C files for ``sources/`` of a source FMU: the layer, the core, the
model, its ``model_config.h``, the generated units and the integrators, and the standard's headers, with
the list of the files to compile (`compiled_sources`); nothing outside them is included and no -D is needed.

The same library is the native FMU's binary and the pythonfmu FMU's ``resources/model/libmiura_fmu.so``
(its slave calls the fmi2 functions through ctypes). `link_fmu` serves the bus too (`bus_native`).
`sanitize` builds the layer, the integrators and the generated code with AddressSanitizer and
UndefinedBehaviorSanitizer (for a C host built with them too: tests/test_native_fmu.py). Everything
compiles with -Wall -Wextra -Werror (CasADi's units with -Wno-unused-parameter besides). The model's
objects are compiled once per model and platform and cached (`casadi_model.codegen.cached_build`); the
layer and the model are compiled per FMU (the header holds the scene's start values and the build's
GUID), in about a second.
"""
from __future__ import annotations

import hashlib
import json
import math
import shutil
import tempfile
import uuid
from pathlib import Path

from ..runtime import C_WARNINGS
from ..runtime.library import STATUS_INFO
from ..runtime.methods import METHODS
from ..runtime.solver_options import OPTION_RULES
from .fmi3_description import fmi3_config
from .model_description import LOG_CATEGORIES, FmuBuildError
from .variable_table import event_indicators, state_nominals

ENGINE_DIR = Path(__file__).resolve().parent / "engine"
#: the FMI layers (one per version) over their shared core, its rules and the model interface; the two models
LAYER_SOURCES = ("fmi2_layer.c", "fmi3_layer.c", "fmu_core.c", "fmu_core.h", "fmi2_common.h", "model.h")
ENGINE_SOURCES = (*LAYER_SOURCES, "tube_model.c", "bus_model.c")


def layer_sources(fmi: int = 2) -> list[Path]:
    """The C files of the FMI `fmi` layer (2 or 3): the layer and the core it shares with the other."""
    return [ENGINE_DIR / f"fmi{fmi}_layer.c", ENGINE_DIR / "fmu_core.c"]
PLATFORMS = ("linux64", "win64", "aarch64-linux")
#: the compiler of each platform and how it is installed where it is missing
CROSS = {"win64": ("x86_64-w64-mingw32-gcc", "gcc-mingw-w64-x86-64"),
         "aarch64-linux": ("aarch64-linux-gnu-gcc", "gcc-aarch64-linux-gnu")}
SUFFIX = {"linux64": ".so", "win64": ".dll", "aarch64-linux": ".so"}
#: the platforms whose binary is an ELF shared object (position-independent, a version script, libm)
ELF = ("linux64", "aarch64-linux")
#: the platforms whose compiler fuses a*b + c into one multiply-add unless told not to (x86-64 without -march
#: has no FMA instruction to fuse into, so linux64 and win64 keep their flags)
FMA = ("aarch64-linux",)
#: the FMI 3.0 platform tuple of each platform (the binaries' folder in an FMI 3.0 FMU); FMI 2.0 names the
#: folder by the platform (aarch64-linux is the FMI 3.0 tuple, which FMI 2.0.4 allows where its names stop)
FMI3_PLATFORM = {"linux64": "x86_64-linux", "win64": "x86_64-windows", "aarch64-linux": "aarch64-linux"}
KINDS = {"output": "K_OUT", "param": "K_PARAM", "input": "K_INPUT", "solver": "K_SOLVER", "fold": "K_FOLD",
         "method": "K_METHOD", "max_steps": "K_MAXSTEPS", "rate": "K_RATE"}


class NativeBuildError(FmuBuildError):
    """The engine could not be compiled (the message says why and what to install)."""


def fmi_headers() -> Path:
    """The folder of the FMI standard's C headers (fmi2Functions.h, ...), as FMPy ships them."""
    import fmpy  # fmpy only for its C headers

    folder = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (folder / "fmi2Functions.h").is_file():
        raise NativeBuildError(f"the FMI 2.0 headers are not in {folder}: reinstall fmpy (pip install fmpy)")
    return folder


def platform_compiler(platform: str) -> str:
    """The C compiler for `platform`; NativeBuildError naming the Debian package if it is missing."""
    from casadi_model.codegen import compiler  # it imports casadi: only when a binary is built

    if platform not in PLATFORMS:
        raise NativeBuildError(f"platform {platform!r} is not one of {', '.join(PLATFORMS)}")
    cc = compiler() if platform == "linux64" else CROSS[platform][0]
    if shutil.which(cc) is None:
        hint = f"install Debian's {CROSS[platform][1]}" if platform in CROSS else "install gcc, or set CC"
        raise NativeBuildError(f"the {platform} binary needs the C compiler `{cc}`, which is not installed ({hint})")
    return cc


def _c(s: str) -> str:
    if "\n" in s:
        raise NativeBuildError(f"a name or text for the engine has a line break: {s!r}")
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _d(v: float) -> str:
    v = float(v)
    return repr(v) if math.isfinite(v) else ("INFINITY" if v > 0 else "-INFINITY") if not math.isnan(v) else "NAN"


def _array(ctype: str, name: str, values, fmt=_d) -> str:
    values = list(values) or [0]
    return f"static const {ctype} {name}[{len(values)}] = {{{', '.join(fmt(v) for v in values)}}};"


def engine_header(model, table, cfg: dict, guid: str, fmi: int = 2) -> str:
    """``model_config.h``: what the FMI `fmi` layer and the tube model know of this FMU."""
    lay = model.layout
    reals = [v for v in table if v.type == "Real" and v.kind != "rate"]
    rates = [v for v in table if v.kind == "rate"]
    params = [v for v in table if v.kind == "param"]
    inputs = [v for v in table if v.kind == "input"]
    pindex = {v.name: k for k, v in enumerate(params)}
    options = list(lay.options)
    solver = cfg["solver"]
    opts = {"rtol": solver["rtol"], "atol": solver["atol"], "h": solver["h"], "h_max": solver["h_max"],
            "max_steps": min(int(solver.get("max_steps", 10_000_000)), 2**31 - 1), "h_init": 0.0, "dense": 0.0}
    start_names = list(model.meta["start_names"])
    thd = list(cfg.get("theta_dot_init", [0.0] * 2 * model.N))
    start_values = [0.0 if nm.startswith("theta_init[") else float(thd[i - sum(n.startswith("theta_init[") for n in start_names)])
                    for i, nm in enumerate(start_names)]
    decls = model.meta.get("declarations", [])
    below = next(((d["start_below"], d.get("start_reason", "")) for d in decls if d.get("start_below")), (None, ""))
    theta_slots = [v.slot for v in table if v.kind == "output" and v.name.startswith("theta[")]
    stiff = " or ".join(f"{code} ({name})" for code, name in enumerate(lay.methods) if METHODS[name].stiff)
    p_vec = [float(v.start) for v in params if v.index < model.n_param]

    lines = [
        "/* generated by miura_fmu.fmu.native from the FMU's variable table: do not edit */",
        "#ifndef MODEL_CONFIG_H", "#define MODEL_CONFIG_H", "#include <math.h>",
        f"#define MODEL_GUID {_c(guid)}",
        f"#define MODEL_LOG_CATEGORIES {_c(','.join(LOG_CATEGORIES))}",
        f"#define MODEL_N_CATEGORIES {len(LOG_CATEGORIES)}",
        f"static const char *const MODEL_CATEGORY_NAMES[] = {{{', '.join(_c(c) for c in LOG_CATEGORIES)}}};",
        '#define MODEL_STATE_MAGIC "MIURAFS2"', "#define MODEL_MODEL_EXCHANGE 1", "#define MODEL_DIRECTIONAL 1",
        f"#define MODEL_NX {model.n_state}", f"#define MODEL_NZ {event_indicators(table)}",
        f"#define MFE_CONTACT_ANGLE {pindex.get('contact_angle', -1)}",
        f"#define MFE_NX {model.n_state}", f"#define MFE_NP {model.n_param}", f"#define MFE_NU {model.n_input}",
        f"#define MFE_NY {model.n_out}", f"#define MFE_ND {model.n_derived}", f"#define MFE_NS {model.n_start}",
        f"#define MFE_NR {model.n_ref}", f"#define MFE_NOPT {len(options)}", f"#define MFE_NCARRY {model.n_carry}",
        f"#define MFE_NDOF {model.n_dof}", f"#define MFE_NMON {len(lay.monitors)}", f"#define MFE_CARRY_HEAD {len(lay.carry)}",
        f"#define MFE_MON_FOLD_N {lay.monitors.index('fold_count')}", f"#define MFE_MON_ZERO_N {lay.monitors.index('zero_count')}",
        f"#define MFE_N_SLOTS {len(reals) + len(rates)}", f"#define MFE_RATE_SLOT0 {len(reals)}",
        f"#define MFE_N_VARS {len(table)}",
        f"#define MFE_INPUT_VR0 {inputs[0].vr if inputs else len(reals)}",
        f"#define MFE_N_STATUS {len(lay.statuses)}",
        f"static const char *const MFE_STATUS_MESSAGES[] = {{{', '.join(_c(STATUS_INFO[s]) for s in lay.statuses)}}};",
        f"#define MFE_ST_MAXSTEPS {lay.statuses.index('max_steps')}", f"#define MFE_ST_NONFINITE {lay.statuses.index('non_finite')}",
        f"#define MFE_N_METHODS {len(lay.methods)}",
        f"#define MFE_METHOD_CHOICES {_c(', '.join(f'{i} ({n})' for i, n in enumerate(lay.methods)))}",
        f"#define MFE_STIFF_CHOICES {_c(stiff)}",
        f"#define MFE_METHOD_START {lay.methods.index(solver['method'])}",
        f"#define MFE_O_RTOL {options.index('rtol')}", f"#define MFE_O_HMAX {options.index('h_max')}",
        f"#define MFE_O_MAXSTEPS {options.index('max_steps')}",
        f"static const char *const MFE_OPTION_RULES[] = {{{', '.join(_c(OPTION_RULES[o]) for o in options)}}};",
        _array("double", "MFE_OPTS_START", [opts[o] for o in options]),
        _array("double", "MFE_P_START", p_vec),
        _array("double", "MFE_U_START", [v.start for v in inputs] + [0.0]),  # MFE_NU + 1 values
        f"#define MFE_THETA_INIT_START {_d(next(v.start for v in params if v.name == 'theta_init'))}",
        _array("double", "MFE_START_VALUES", start_values),
        _array("unsigned char", "MFE_START_IS_THETA", [int(n.startswith("theta_init[")) for n in start_names], str),
        "enum { K_OUT, K_PARAM, K_INPUT, K_SOLVER, K_FOLD, K_METHOD, K_MAXSTEPS, K_RATE };",
        _array("int", "MFE_STATE_VRS", [v.state for v in rates], str),
        _array("double", "MFE_NOMINALS", state_nominals(table)),
        "typedef struct { const char *name; char type; int kind, index, level, slot, tunable; const char *unit; } mfe_var_t;",
        "static const mfe_var_t MFE_VARS[MFE_N_VARS] = {",
        *(f"  {{{_c(v.name)}, '{v.type[0]}', {KINDS[v.kind]}, {v.index}, {v.level}, {v.slot}, "
          f"{int(v.variability == 'tunable')}, {_c(v.unit or '1')}}}," for v in table),
        "};",
        "typedef struct { int vr, p_index, has_lo, has_hi, lo_open, hi_open; double lo, hi; const char *rule; } mfe_param_t;",
        f"#define MFE_N_PARAMS {len(params)}",
        "static const mfe_param_t MFE_PARAMS[MFE_N_PARAMS] = {",
    ]
    for v in params:
        r = v.range
        lo = r.lower if r is not None else None
        hi = r.upper if r is not None else None
        lines.append(f"  {{{v.vr}, {v.index if v.index < model.n_param else -1}, {int(lo is not None)}, {int(hi is not None)}, "
                     f"{int(bool(r and r.lower_open))}, {int(bool(r and r.upper_open))}, {_d(lo or 0.0)}, {_d(hi or 0.0)}, "
                     f"{_c(r.rule_text() if r is not None else 'a finite number')}}},")
    lines += [
        "};",
        f"#define MFE_GAMMA_A {pindex.get('gamma_A', -1)}", f"#define MFE_GAMMA_B {pindex.get('gamma_B', -1)}",
        f"#define MFE_THETA_INIT {pindex['theta_init']}",
        f"#define MFE_START_BELOW {pindex.get(below[0], -1) if below[0] else -1}",
        f"#define MFE_START_REASON {_c(below[1])}",
        f"#define MFE_N_THETA {len(theta_slots)}",
        _array("int", "MFE_THETA_SLOTS", theta_slots, str),
        *(fmi3_config(table) if fmi == 3 else []),
        "#endif", ""]
    return "\n".join(lines)


def _compile(cmds: list[list[str]], cwd: Path, jobs: int = 2) -> None:
    """Run compile (and link) commands, `jobs` at a time; a generated unit's object may come from the
    content cache (`casadi_model.compile`)."""
    from casadi_model.compile import run_compiles  # casadi-free, but with the build tools: only when a binary is built

    run_compiles(cmds, cwd, jobs, NativeBuildError)


SANITIZERS = ["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-g"]


def model_objects(library: Path, platform: str, sanitize: bool = False) -> Path:
    """The model's objects (generated units and the integrators) for `platform`, compiled once per model
    and platform (cached beside the model); the folder that holds them."""
    from casadi_model.codegen import CFLAGS, UNIT_OPTIMIZATION, UNIT_WARNINGS, cached_build  # it imports casadi: only when a binary is built

    meta = json.loads((library / "meta.json").read_text())
    cc = platform_compiler(platform)
    flags = [f for f in CFLAGS if f not in ("-shared",) and not f.startswith("-O")]
    if platform not in ELF:
        flags = [f for f in flags if f not in ("-fPIC", "-fvisibility=hidden")]
    if platform in FMA:
        flags += ["-ffp-contract=off"]
    if sanitize:
        flags += SANITIZERS
    key = "objects-" + hashlib.sha256(json.dumps([meta["key"], platform, cc, flags, UNIT_OPTIMIZATION, WARNINGS]).encode()
                                      ).hexdigest()[:20]
    units = sorted(library.glob("unit_*.c")) + [library / "glue.c"]

    def build(tmp: Path) -> None:
        # warnings are errors: the integrators (glue.c includes them) as the layer; CasADi's units with
        # the flags of the in-process library (codegen.UNIT_WARNINGS), whose objects they share on linux64
        cmds = [[cc, *flags, UNIT_OPTIMIZATION.get(u.name, "-O2"), *(WARNINGS if u.name == "glue.c" else UNIT_WARNINGS),
                 f"-I{library}", "-c", "-o", str(tmp / (u.stem + ".o")), str(u)] for u in units]
        _compile(cmds, tmp)
        (tmp / "meta.json").write_text(json.dumps({"key": key, "model": meta["key"], "platform": platform, "cc": cc,
                                                   "objects": [u.stem + ".o" for u in units]}, indent=1))
        (tmp / "objects.list").write_text("\n".join(u.stem + ".o" for u in units) + "\n")

    return cached_build(key, "objects.list", False, build)


def engine_binary(model, library: Path, table, cfg: dict, guid: str, platform: str, out: Path,
                  sanitize: bool = False, fmi: int = 2) -> Path:
    """Compile the FMI `fmi` layer (2 or 3) and the tube model for this FMU and link them with the model's objects
    into `out`, a shared library that exports that version's functions (fmi2... or fmi3...) and nothing else."""
    cc = platform_compiler(platform)
    objects = model_objects(library, platform, sanitize)
    names = (objects / "objects.list").read_text().split()
    with tempfile.TemporaryDirectory(prefix="miura_engine_") as tmp:
        tmp = Path(tmp)
        (tmp / "model_config.h").write_text(engine_header(model, table, cfg, guid, fmi))
        link_fmu(cc, platform, [*layer_sources(fmi), ENGINE_DIR / "tube_model.c"], tmp, out,
                 [str(objects / n) for n in names], sanitize, fmi)
    return out


#: the FMU's own C (the layer and the models) compiles clean at these (the project's hand-written C's)
WARNINGS = list(C_WARNINGS)
#: no contraction into FMA: the same floating-point operations on every platform and as the Python bus
FLOAT = ["-fno-fast-math", "-ffp-contract=off"]


def link_fmu(cc: str, platform: str, sources: list[Path], config_dir: Path, out: Path, objects: list[str] = (),
             sanitize: bool = False, fmi: int = 2) -> Path:
    """Compile `sources` (the layer and a model, whose model_config.h is in `config_dir`) and link them with
    `objects` into the FMU binary `out`: the fmi2 functions exported, nothing else."""
    pic = ["-fPIC", "-fvisibility=hidden"] if platform in ELF else []
    san = SANITIZERS if sanitize else []
    _compile([[cc, "-O2", *FLOAT, *pic, *WARNINGS, *san, f"-I{config_dir}", f"-I{ENGINE_DIR}", f"-I{fmi_headers()}", "-c",
               "-o", str(config_dir / (s.stem + ".o")), str(s)] for s in sources], config_dir)
    link = [cc, "-shared", "-o", str(out), *(str(config_dir / (s.stem + ".o")) for s in sources), *objects, *san]
    if platform in ELF:
        (config_dir / "exports.map").write_text(f"{{ global: fmi{fmi}*; local: *; }};\n")
        link += ["-Wl,--version-script=" + str(config_dir / "exports.map"), "-Wl,-Bsymbolic", "-lm"]
    else:
        link += ["-static", "-static-libgcc", "-lm"]
    _compile([link], config_dir, 1)
    return out


def deterministic_guid(*parts) -> str:
    """A GUID from what the build is made of (the same inputs give the same GUID and the same binary)."""
    h = hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode())
    for name in ENGINE_SOURCES:
        h.update((ENGINE_DIR / name).read_bytes())
    return str(uuid.UUID(bytes=h.digest()[:16], version=4))


__all__ = ["ENGINE_DIR", "FLOAT", "NativeBuildError", "PLATFORMS", "WARNINGS", "deterministic_guid", "engine_binary",
           "engine_header", "fmi_headers", "link_fmu", "model_objects", "platform_compiler"]
