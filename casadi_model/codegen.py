"""C code generation, compilation and the content-hash cache.

`build_library(N, effects)` turns the symbolic model into one shared library: CasADi generates C
for the functions of `lagrangian` (prefixed ``mz_``); a small generated glue file defines the model
dimensions and includes the hand-written integrators (`csrc/miura_solvers.c`), so the model and the
solver loop compile into one translation unit. The result lives in a cache folder named by a hash
of everything it depends on (N, effects, casadi version, the sources of this package, the compiler
and its flags): an unchanged model is never generated twice, and nothing generated is committed.

Cache folder: $MIURA_CACHE_DIR, else ~/.cache/miura-fmu. Each entry holds ``model.c``, ``glue.c``,
``libmiura.so`` and ``meta.json`` (names, sizes, timings) that `miura_fmu.runtime` reads.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca

from .effects import normalize_effects
from .lagrangian import SymbolicModel, build_model

PACKAGE_DIR = Path(__file__).resolve().parent
SOLVER_SOURCE = PACKAGE_DIR / "csrc" / "miura_solvers.c"
CFLAGS = ["-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-fno-fast-math"]
LIBRARY_NAME = "libmiura.so" if sys.platform != "win32" else "miura.dll"

GENERATED = ("mass", "force", "power", "jacobian", "outputs", "kinematics", "vertices")


def cache_root() -> Path:
    root = os.environ.get("MIURA_CACHE_DIR")
    return Path(root) if root else Path.home() / ".cache" / "miura-fmu"


def compiler() -> str:
    return os.environ.get("CC", "cc")


def _sources_digest() -> str:
    h = hashlib.sha256()
    for path in sorted(PACKAGE_DIR.rglob("*")):
        if path.suffix in (".py", ".c", ".h") and "__pycache__" not in path.parts:
            h.update(path.relative_to(PACKAGE_DIR).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def model_key(N: int, effects) -> str:
    """The hash that names a cache entry."""
    effects = normalize_effects(effects)
    blob = json.dumps({
        "N": N, "effects": effects, "casadi": ca.__version__, "sources": _sources_digest(),
        "cc": compiler(), "cflags": CFLAGS, "machine": platform.machine(), "system": platform.system(),
    }, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def generate_c(model: SymbolicModel, folder: Path) -> dict:
    """Write model.c (CasADi) and glue.c into ``folder``; return sizes."""
    cg = ca.CodeGenerator("model.c", {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"})
    sizes = {}
    for key in GENERATED:
        f = model.functions[key]
        cg.add(f)
        if f.is_a("SXFunction"):
            sizes[key] = int(f.n_instructions())
    if not model.functions["jacobian"].is_a("SXFunction"):
        # the Jacobian is a loop over 2n forward-AD columns: its code is one column, its cost 2n of them
        col = model.functions["jac_column"]
        sizes["jacobian"] = int(col.n_instructions()) * 2 * model.n_dof
    sizes["jacobian_code"] = sizes["jacobian"] if model.functions["jacobian"].is_a("SXFunction") else int(
        model.functions["jac_column"].n_instructions())
    cg.generate(str(folder) + os.sep)
    n_out = model.functions["outputs"].size1_out(0)
    n_vert = model.functions["vertices"].size1_out(0)
    glue = "\n".join([
        "/* generated: model dimensions and the integrators over the generated model */",
        "#define CASADI_SYMBOL_EXPORT",
        '#include "model.c"',
        f"#define MIURA_N {model.n_dof}",
        f"#define MIURA_NQ {len(model.quad_names)}",
        f"#define MIURA_NP {len(model.param_names)}",
        f"#define MIURA_NU {len(model.input_names)}",
        f"#define MIURA_NY {n_out}",
        f"#define MIURA_NK {model.functions['kinematics'].size1_out(0)}",
        f"#define MIURA_NV {n_vert}",
        f'#include "{SOLVER_SOURCE.as_posix()}"',
        "",
    ])
    (folder / "glue.c").write_text(glue)
    code = (folder / "model.c").read_text()
    return {"instructions": sizes, "instructions_total": sum(sizes.values()),
            "model_c_bytes": len(code.encode()), "model_c_lines": code.count("\n"),
            "n_outputs": n_out, "n_vertices": n_vert}


def compile_library(folder: Path) -> None:
    cmd = [compiler(), *CFLAGS, "-o", str(folder / LIBRARY_NAME), str(folder / "glue.c"), "-lm"]
    try:
        proc = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
    except FileNotFoundError:
        raise RuntimeError(
            f"no C compiler `{compiler()}` found: building a model needs one (install gcc, or set CC)"
        ) from None
    if proc.returncode != 0:
        raise RuntimeError(f"compiling the generated model failed ({' '.join(cmd)}):\n{proc.stderr[-4000:]}")


def build_library(N: int, effects=("transverse", "damping"), *, force: bool = False, quiet: bool = True) -> Path:
    """Generate and compile the model for (N, effects) unless cached; return the entry folder."""
    effects = normalize_effects(effects)
    key = model_key(N, effects)
    root = cache_root()
    entry = root / key
    if not force and (entry / "meta.json").exists() and (entry / LIBRARY_NAME).exists():
        return entry
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=root))
    try:
        t0 = time.perf_counter()
        model = build_model(N, effects)
        t1 = time.perf_counter()
        sizes = generate_c(model, tmp)
        t2 = time.perf_counter()
        compile_library(tmp)
        t3 = time.perf_counter()
        meta = {
            "key": key, "N": N, "effects": list(effects), "n_dof": model.n_dof,
            "n_state": model.n_state, "param_names": list(model.param_names),
            "input_names": list(model.input_names), "quad_names": list(model.quad_names),
            "output_names": list(model.output_names), "state_names": model.state_names(),
            "casadi_version": ca.__version__, "compiler": compiler(), "cflags": CFLAGS,
            "time_symbolic": t1 - t0, "time_codegen": t2 - t1, "time_compile": t3 - t2,
            "library": LIBRARY_NAME, **sizes,
        }
        (tmp / "meta.json").write_text(json.dumps(meta, indent=1))
        complete = (entry / "meta.json").exists() and (entry / LIBRARY_NAME).exists()
        if entry.exists() and (force or not complete):
            shutil.rmtree(entry, ignore_errors=True)  # rebuilt on request, or a broken entry
        try:
            os.rename(tmp, entry)  # atomic; fails if another process finished the same entry first
        except OSError:
            if not (entry / "meta.json").exists():
                raise
            shutil.rmtree(tmp, ignore_errors=True)  # the other build of the same content wins
        if not quiet:
            print(f"built model {key} (N={N}, effects={list(effects)}) in {t3 - t0:.1f} s", file=sys.stderr)
        return entry
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
