"""Run the hard-case matrix of tests/test_hard_cases.py and print a markdown table of the results.

    python3 benchmarks/hard_cases.py > benchmarks/results/hard_cases.md
"""
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
import test_hard_cases as H  # noqa: E402

from miura_fmu.simulate import simulate  # noqa: E402


def main():
    print("| case | method | status | energy residual / rtol | steps | RHS | wall (ms) | max abs(theta) (deg) | events |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows = [(n, sc) for n, sc in H.CASES.items()] + [(n + " (expected failure)", sc) for n, sc in H.FOLDS_OVER.items()]
    for name, sc in rows:
        for m, opts in H.METHODS.items():
            simulate(sc, options=opts)  # warm (model build)
            t0 = time.perf_counter()
            r = simulate(sc, options=opts)
            dt = time.perf_counter() - t0
            kinds = sorted({e["kind"] for e in r.events})
            ev = ", ".join(f"{k} {sorted({e['half_cell'] for e in r.events if e['kind'] == k})}" for k in kinds)
            status = "success" if r.success else f"failure {r.status}"
            th = np.nanmax(np.abs(r.theta))
            print(f"| {name} | {m} | {status} | {r.energy_residual_relative / opts.rtol:.2g} | {r.stats['steps']} | "
                  f"{r.stats['rhs_evaluations']} | {dt * 1e3:.0f} | {math.degrees(th):.1f} | {ev or '-'} |", flush=True)


if __name__ == "__main__":
    main()
