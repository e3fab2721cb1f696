"""The scaling study of the work-precision run: cost per simulated second against N.

Not run by itself: the full run of `benchmarks/work_precision.py` (without `--no-scaling`) imports
it and writes its rows to work_precision_scaling.csv and the fitted exponents to the summary. Each N
runs paper-nominal over its first 1 s with the default solver options (dopri5, rtol 1e-8, dense),
the wall time the minimum of `repeats`; the model is built (or loaded from the cache) first.
"""
from __future__ import annotations

import math
import time

import numpy as np

from miura_fmu.runtime import SolverOptions
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import model_library, simulate

#: the tube lengths of the study
SCALING_NS = (1, 2, 4, 8, 12, 16, 24, 32)


def scaling(Ns, repeats, bar) -> list[dict]:
    """One row per N (dof, wall per simulated second, steps, RHS evaluations, us per RHS, status, build
    or load seconds); `bar` (a tqdm bar) is advanced once per N."""
    base = load_scene("paper-nominal")
    rows = []
    for N in Ns:
        sc = base.with_overrides({"N": N, "t_end": 1.0})
        t0 = time.perf_counter()
        model_library(N, sc.effects)
        tb = time.perf_counter() - t0
        opt = SolverOptions()  # the default: dopri5, rtol 1e-8, dense
        best, r = math.inf, None
        for _ in range(repeats):
            r = simulate(sc, options=opt)
            best = min(best, r.wall_time)
        rows.append({"N": N, "dof": 2 * N, "wall_per_simulated_s": best / sc.t_end, "steps": r.stats["steps"],
                     "rhs_evaluations": r.stats["rhs_evaluations"],
                     "us_per_rhs": best / max(r.stats["rhs_evaluations"], 1) * 1e6,
                     "status": "success" if r.success else "failure", "build_or_load_s": tb})
        bar.update(1)
    return rows


def fit_exponent(rows, nmin=1) -> float:
    """The slope of log(wall per simulated second) against log N over the successful rows with N >= nmin."""
    pts = [(r["N"], r["wall_per_simulated_s"]) for r in rows if r["status"] == "success" and r["N"] >= nmin]
    if len(pts) < 2:
        return float("nan")
    N, w = np.array(pts, float).T
    return float(np.polyfit(np.log(N), np.log(w), 1)[0])
