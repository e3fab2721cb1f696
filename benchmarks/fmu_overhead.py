#!/usr/bin/env python3
"""FMU overhead: the default scene driven by FMPy at 1 ms communication steps against the same
solver in process (`simulate` with dt_out = 1 ms), in one run; min over repeats.

    python benchmarks/fmu_overhead.py [--repeats 5] [--fmu MiuraTube.fmu] [--csv out.csv]

Prints a table (wall time, solver steps, rhs evaluations, ratio) and the per-step overhead:
(FMU wall - in-process wall) / communication steps, and the cost of a bare fmi2DoStep + fmi2GetReal
round trip (a zero-length step: no integration). Goal: ratio <= 2.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from miura_fmu.fmu_build import build_fmu  # noqa: E402
from miura_fmu.runtime import CARRY_FIELDS  # noqa: E402
from miura_fmu.simulate import simulate  # noqa: E402


def fmu_run(unzipped: str, md, n: int, h: float, outputs: list[int]):
    """One FMPy-driven run: n steps of h, reading `outputs` after every step; (wall, stats)."""
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="bench")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    t0 = time.perf_counter()
    Y = np.empty((n, len(outputs)))
    for k in range(n):
        s.doStep(k * h, h)
        Y[k] = s.getReal(outputs)
    wall = time.perf_counter() - t0
    state = s.getFMUstate()
    carry = json.loads(bytes(s.serializeFMUstate(state)).decode())["carry"]
    s.freeFMUstate(state)
    # bare round trip: zero-length steps (no integration) + one getReal
    m = 2000
    t1 = time.perf_counter()
    for _ in range(m):
        s.doStep(n * h, 0.0)
        s.getReal(outputs)
    bare = (time.perf_counter() - t1) / m
    s.terminate()
    s.freeInstance()
    stats = {k: carry[i] for i, k in enumerate(CARRY_FIELDS)}
    return wall, stats, bare, Y


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--fmu", default=None, help="a built FMU of paper-nominal (default: build one)")
    ap.add_argument("--csv", default=None, help="write the table as CSV")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        fmu = args.fmu or str(build_fmu("paper-nominal", output=Path(tmp) / "MiuraTube.fmu"))
        md = read_model_description(fmu)
        unzipped = extract(fmu)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        outputs = [vr["tip_x"], vr["tip_y"]]
        h, t_end = 1e-3, 6.0
        n = int(round(t_end / h))
        walls_in, walls_fmu, bares = [], [], []
        res = None
        for _ in range(args.repeats):
            res = simulate("paper-nominal")
            walls_in.append(res.wall_time)
            w, st, bare, Y = fmu_run(unzipped, md, n, h, outputs)
            walls_fmu.append(w)
            bares.append(bare)
        err = float(np.max(np.abs(Y[:, 0] - res.tip_x[1:])))
    w_in, w_fmu = min(walls_in), min(walls_fmu)
    rows = [
        {"run": "in-process simulate (dt_out 1 ms)", "wall_s": w_in, "steps": res.stats["steps"],
         "rhs_evaluations": res.stats["rhs_evaluations"], "ratio": 1.0},
        {"run": "FMU via FMPy FMU2Slave (1 ms steps)", "wall_s": w_fmu, "steps": int(st["steps"]),
         "rhs_evaluations": int(st["rhs_evaluations"]), "ratio": w_fmu / w_in},
    ]
    print(f"paper-nominal, t_end = {t_end} s, {n} communication steps, dopri5 rtol {res.scene.solver.rtol:g}; "
          f"min of {args.repeats} repeats")
    print(f"{'run':40s} {'wall (s)':>9s} {'steps':>7s} {'rhs evals':>10s} {'rhs/step':>9s} {'ratio':>6s}")
    for r in rows:
        print(f"{r['run']:40s} {r['wall_s']:9.4f} {r['steps']:7d} {r['rhs_evaluations']:10d} "
              f"{r['rhs_evaluations'] / r['steps']:9.2f} {r['ratio']:6.2f}")
    print(f"per communication step overhead: {(w_fmu - w_in) / n * 1e6:.1f} us "
          f"(bare fmi2DoStep(h=0) + fmi2GetReal round trip: {min(bares) * 1e6:.1f} us)")
    print(f"max |tip_x(FMU) - tip_x(in process)| = {err:.3g} m")
    print("goal ratio <= 2:", "met" if rows[1]["ratio"] <= 2 else "NOT met")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
