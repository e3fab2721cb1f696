"""Generated functions compiled into libraries of their own and bound into a model library on first use, so that a
first run compiles only what it needs: the stiff solver's Jacobian (rodas4, and cvode beyond `links_jacobian`'s
size), and the four-lane right-hand side of the sweeps' lockstep runs (``mz_dynamics4``, casadi_model/lanes.py:
0.45 s of compiling that a single simulation does not need).

Each library holds one generated unit and a glue unit that exports it under the name the model library binds
(`miura_fmu.runtime.CompiledModel.ensure_jacobian`, ``ensure_lanes``), and is cached like the model: by a hash of
the model, its sources, the compiler and the flags (`codegen.model_key` with its own kind). codegen registers both
builders with the runtime (`miura_fmu.runtime.library.set_builder`).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from .codegen import (CFLAGS, UNIT_OPTIMIZATION, build_model, cached_build, compile_units, describe, model_key,
                      normalize_effects, progress, rough_seconds, write_unit)
from .lanes import LANES_FLAGS, LANES_LINK, lanes_available, lanes_c

#: the lanes code's optimization: -O1 runs the straight-line vector code as fast as -O2 (1.77 us a call at N = 6)
#: and compiles in 0.45 s instead of 0.83 s
LANES_OPTIMIZATION = "-O1"


def jacobian_library_key(N: int, effects, per_half_cell=()) -> str:
    return model_key(N, effects, per_half_cell, kind="jacobian")


def lanes_library_key(N: int, effects, per_half_cell=()) -> str:
    return model_key(N, effects, per_half_cell, kind="dynamics4")


def _library(N: int, effects, per_half_cell, kind: str, force: bool) -> Path:
    """The library of one generated function: ``kind`` "jacobian" (its unit exports ``miura_jacobian``, CasADi's
    calling convention) or "dynamics4" (``miura_dynamics4(arg, res)``, four lanes)."""
    effects = normalize_effects(effects)
    key = model_key(N, effects, per_half_cell, kind=kind)
    stem = "miura_jacobian" if kind == "jacobian" else "miura_dynamics4"
    lib = f"lib{stem}.so" if sys.platform != "win32" else f"{stem}.dll"

    def build(tmp: Path) -> None:
        what = ("the model's Jacobian for rodas4", f"about {rough_seconds(N, effects) - rough_seconds(N, effects, False):.0f} s") \
            if kind == "jacobian" else ("the four-lane right-hand side for lockstep sweeps", "about 1 s")
        progress(f"compiling {what[0]} ({describe(N, effects, per_half_cell)}), once per model: {what[1]} ...")
        t0 = time.perf_counter()
        model = build_model(N, effects, per_half_cell)
        if kind == "jacobian":
            unit = write_unit(model.functions["jacobian"], "unit_jacobian.c", tmp)
            # the model library's flags, so both share the unit's object; mz_jacobian is hidden in it, so a second
            # unit exports it as miura_jacobian (what `CompiledModel.bind_jacobian` binds)
            glue = ["int mz_jacobian(const double** arg, double** res, long long int* iw, double* w, int mem);",
                    "__attribute__((visibility(\"default\"))) int miura_jacobian(const double** arg, double** res, "
                    "long long int* iw, double* w, int mem) {", "  return mz_jacobian(arg, res, iw, w, mem);", "}"]
            extra, link, opt = {}, (), UNIT_OPTIMIZATION
        else:
            unit = tmp / "unit_dynamics4.c"
            unit.write_text(lanes_c(model.functions["dynamics"], "mz_dynamics4"))
            glue = ["void mz_dynamics4(const double **arg, double **res);",
                    "__attribute__((visibility(\"default\"))) void miura_dynamics4(const double **arg, double **res) {",
                    "  mz_dynamics4(arg, res);", "}"]
            extra, link, opt = {unit.name: LANES_FLAGS}, LANES_LINK, {unit.name: LANES_OPTIMIZATION}
        (tmp / "glue.c").write_text("\n".join(["/* generated: the library's entry point */", *glue, ""]))
        t1 = time.perf_counter()
        flags = [f for f in CFLAGS if f != "-shared"]
        times = compile_units(tmp, [unit, tmp / "glue.c"], lib, flags, 2, opt, extra=extra, link=link)
        t2 = time.perf_counter()
        (tmp / "meta.json").write_text(json.dumps({"key": key, "N": N, "effects": list(effects), "kind": kind,
                                                   "per_half_cell": list(per_half_cell), "library": lib,
                                                   "time_codegen": t1 - t0, "time_compile": t2 - t1,
                                                   "compile_seconds": times}, indent=1))
        progress(f"compiled {'the Jacobian' if kind == 'jacobian' else 'the four-lane right-hand side'} {key} in "
                 f"{t2 - t0:.1f} s")

    return cached_build(key, lib, force, build)


def build_jacobian_library(N: int, effects=("transverse", "damping"), *, per_half_cell=(), force: bool = False) -> Path:
    """The stiff solver's Jacobian of the model alone, as a library that exports `miura_jacobian`
    (cached like the model); `miura_fmu.runtime.CompiledModel.bind_jacobian` plugs it in."""
    return _library(N, effects, per_half_cell, "jacobian", force)


def build_lanes_library(N: int, effects=("transverse", "damping"), *, per_half_cell=(), force: bool = False) -> Path:
    """The four-lane right-hand side ``mz_dynamics4`` of the model alone, as a library that exports
    `miura_dynamics4` (cached like the model; `lanes.NotVectorizable` where the model's dynamics have no lanes form,
    RuntimeError where this machine has no lanes code)."""
    if not lanes_available():
        raise RuntimeError("this machine has no lanes code (x86-64 Linux with glibc >= 2.35's libmvec)")
    return _library(N, effects, per_half_cell, "dynamics4", force)


__all__ = ["build_jacobian_library", "build_lanes_library", "jacobian_library_key", "lanes_library_key"]
