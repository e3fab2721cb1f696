"""Where the model stops resolving the soft rigid-folding mode in double precision: the nominal release (N = 6, 6 s)
at growing lambda by RODAS4 against its rigid-folding limit lambda -> infinity (the scene stiff-creases-rigid:
the effects without `transverse`, one DOF), the measurement behind `LAMBDA_MAX` (miura_fmu/runtime/
effect_declarations.py) and docs/hard-cases.md's table.

    python3 benchmarks/lambda_limit.py [--quick] [--rtol 1e-6] [--max-steps 500000]

Per lambda: the status, the steps and right-hand sides, the wall time, the largest difference of the tip from the
rigid tube's on the 1 ms grid (x and y), and the spread of the fold angles (the transverse deformation, which
should fall like 1/lambda). Up to the limit the tip difference falls like 1/lambda down to the integration error;
beyond it the difference grows again and the work explodes, and far beyond it a run "succeeds" with the tube
frozen at its start. To see beyond the limit this process lifts the declared range of lambda for itself
(TubeParameters refuses lambda > LAMBDA_MAX everywhere else). ``--quick`` (what CI runs): 0.5 s, three values.
Results: benchmarks/results/lambda_limit[_quick].json and .md.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from md_report import Report  # noqa: E402
from miura_fmu.runtime import SolverOptions, params  # noqa: E402
from miura_fmu.runtime.params import LAMBDA_MAX  # noqa: E402
from miura_fmu.scenes import load_scene  # noqa: E402
from miura_fmu.simulate import simulate  # noqa: E402

FULL = (2e8, 2e10, 2e12, 1e13, 1e14, 1e15, 3e15, 1e16, 3e16, 1e17, 1e18, 1e20, 1e50, 1e100)
QUICK = (2e8, 1e15, 1e16)


def lift_lambda_range() -> None:
    """Let this process make parameters beyond LAMBDA_MAX (to measure there): the declared ranges without upper."""
    for table in (params.CORE_RANGES, params.EFFECT_PARAMETERS):
        table["lambda"] = dataclasses.replace(table["lambda"], upper=None, rule=None)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="0.5 s and three values of lambda (CI's smoke test)")
    ap.add_argument("--rtol", type=float, default=1e-6, help="RODAS4's rtol (atol = rtol / 100)")
    ap.add_argument("--max-steps", type=int, default=500_000, help="steps at most per run")
    args = ap.parse_args(argv)
    lift_lambda_range()
    base = load_scene("paper-nominal")
    if args.quick:
        base = dataclasses.replace(base, t_end=0.5)
    opts = SolverOptions("rodas4", rtol=args.rtol, atol=args.rtol / 100, max_steps=args.max_steps)
    rigid = simulate(dataclasses.replace(base, effects=("damping",)), options=dataclasses.replace(opts, rtol=1e-10,
                                                                                                   atol=1e-12))
    rows = []
    report = Report()
    say = report.say

    say(f"RODAS4 rtol {args.rtol:g}, {base.t_end:g} s of the nominal release against the rigid-folding limit "
          f"(LAMBDA_MAX = {LAMBDA_MAX:g})\n")
    say("| lambda | status | steps | RHS | wall (s) | max abs(tip_x - rigid) (m) | max abs(tip_y - rigid) (m) | "
          "fold-angle spread (rad) | tip_x at the end (m) |")
    say("|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    for lam in QUICK if args.quick else FULL:
        sc = base.with_overrides({"lambda": lam})
        simulate(dataclasses.replace(sc, t_end=0.01), options=opts)  # the model's build, apart from the timing
        t0 = time.perf_counter()
        r = simulate(sc, options=opts)
        wall = time.perf_counter() - t0
        ok = r.success
        row = {"lambda": lam, "status": "success" if ok else r.message, "steps": int(r.stats["steps"]),
               "rhs_evaluations": int(r.stats["rhs_evaluations"]), "wall_s": wall,
               "tip_x_error": float(np.max(np.abs(r.tip_x - rigid.tip_x))) if ok else None,
               "tip_y_error": float(np.max(np.abs(r.tip_y - rigid.tip_y))) if ok else None,
               "spread": float(np.max(np.abs(r.theta - r.theta.mean(axis=1, keepdims=True)))) if ok else None,
               "tip_x_end": float(r.tip_x[-1]) if ok else None}
        rows.append(row)

        def g(v, f=".2e"):
            return "-" if v is None else format(v, f)

        say(f"| {lam:g} | {'success' if ok else 'failure: ' + r.message[:60]} | {row['steps']} | "
              f"{row['rhs_evaluations']} | {wall:.2f} | {g(row['tip_x_error'])} | {g(row['tip_y_error'])} | "
              f"{g(row['spread'])} | {g(row['tip_x_end'], '.6f')} |")
    say(f"\nrigid-folding limit: tip_x at the end {rigid.tip_x[-1]:.6f} m, {int(rigid.stats['steps'])} steps")
    out = ROOT / "benchmarks" / "results" / f"lambda_limit{'_quick' if args.quick else ''}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rtol": args.rtol, "t_end": base.t_end, "max_steps": args.max_steps,
                               "lambda_max": LAMBDA_MAX, "rows": rows}, indent=1))
    report.write(out.with_suffix(".md"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
