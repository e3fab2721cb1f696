"""Build timing of the work-precision run: code generation and compilation, and work_precision_build.csv.

Not run by itself: `benchmarks/work_precision.py` (the main run and `--fmu-only`) imports it.
`build_times` rebuilds the paper model (``force``) in a temporary model cache and records the stages
of its meta.json (symbolic model, code generation, compilation, lines of generated C); `cached_build_rows`
reads the same stages of the cached models of the scaling study. The FMU's build, instantiation and
round-trip rows come from `wp_runners.fmu_rows`.

work_precision_build.csv is shared: `benchmarks/cold_build.py` writes its rows ("cold ...", "warm
..."), this run writes the others. `write_build` replaces this run's rows and keeps cold_build's
(through `miura_fmu.tables.replace_rows`).
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from miura_fmu.simulate import model_library
from miura_fmu.tables import replace_rows

#: the columns of work_precision_build.csv
BUILD_COLUMNS = ["item", "N", "seconds"]
#: the items benchmarks/cold_build.py writes into work_precision_build.csv (the main run keeps them)
COLD_BUILD_ITEMS = ("cold ", "warm ")
#: the effects of the models built and timed
EFFECTS = ("transverse", "damping")


def build_times(Ns, build_rows) -> None:
    """Append to `build_rows` the stages of a forced build of the model of each N in a temporary cache."""
    from casadi_model.codegen import build_library

    old = os.environ.get("MIURA_CACHE_DIR")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["MIURA_CACHE_DIR"] = tmp
        try:
            for N in Ns:
                entry = build_library(N, EFFECTS, force=True)
                meta = json.loads((entry / "meta.json").read_text())
                for k in ("time_symbolic", "time_codegen", "time_compile"):
                    build_rows.append({"item": k, "N": N, "seconds": meta[k]})
                build_rows.append({"item": "model.c lines", "N": N, "seconds": meta["model_c_lines"]})
        finally:
            if old is None:
                os.environ.pop("MIURA_CACHE_DIR", None)
            else:
                os.environ["MIURA_CACHE_DIR"] = old


def cached_build_rows(Ns) -> list[dict]:
    """One row per N: symbolic + codegen + compile seconds of the cached model (as it was first built)."""
    rows = []
    for N in sorted(Ns):
        meta = json.loads((model_library(N, EFFECTS) / "meta.json").read_text())
        rows.append({"item": "cached build: symbolic + codegen + compile", "N": N,
                     "seconds": meta["time_symbolic"] + meta["time_codegen"] + meta["time_compile"]})
    return rows


def write_build(path: Path, build_rows) -> Path:
    """work_precision_build.csv: this run's rows first, then cold_build's rows the file had."""
    return replace_rows(path, build_rows, BUILD_COLUMNS, first=True,
                        replaces=lambda r: not r["item"].startswith(COLD_BUILD_ITEMS))
