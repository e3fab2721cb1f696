"""What each method costs at equal tip error as lambda grows, and what the scenes' default method ("auto") picks:
the nominal release (N = 6, 6 s) at each lambda, every in-process adaptive method over a range of tolerances,
against RODAS4 at rtol 1e-10 (atol 1e-12).

    python3 benchmarks/stiff_default.py [--quick] [--repeats 3]

Per lambda and method: the wall time (best of ``--repeats``), steps, right-hand sides and the largest tip error
on the 1 ms grid, per tolerance; then the method "auto" resolves to (`miura_fmu.stiffness`: the stiffest modes of
dF/dx at the start against the stability wedge of BDF of order 5) at the scenes' rtol 1e-8, its tip error e and
time, and the time the fastest method needs for the same error (interpolated log-log between its tolerances),
with their ratio. ``--quick`` (CI's smoke test): 1 s, lambda 2e4 and 2e8, two tolerances. Results:
benchmarks/results/stiff_default[_quick].json and .md.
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
from miura_fmu.runtime import SolverOptions  # noqa: E402
from miura_fmu.scenes import load_scene  # noqa: E402
from miura_fmu.simulate import simulate  # noqa: E402

LAMBDAS = (2e4, 2e5, 2e6, 5e6, 2e7, 2e8)
RTOLS = {"cvode": (1e-5, 1e-6, 1e-7, 1e-8, 1e-9), "rodas4": (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9),
         "dopri5": (1e-5, 1e-6, 1e-7, 1e-8, 1e-9)}
#: the scenes' tolerance (paper-nominal's [solver]), at which "auto" is judged
SCENE_RTOL = 1e-8
MAX_STEPS = 2_000_000


def timed(sc, opts, repeats: int):
    simulate(dataclasses.replace(sc, t_end=0.01), options=opts)  # builds apart from the timing
    best, r = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = simulate(sc, options=opts)
        best = min(best, time.perf_counter() - t0)
        if best > 2.0:
            break
    return best, r


def time_at(points: list[tuple[float, float]], e: float) -> float | None:
    """The time for tip error e from (error, time) points, log-log between the two around it (None outside)."""
    pts = sorted(p for p in points if p[0] > 0)
    for (e0, t0), (e1, t1) in zip(pts, pts[1:]):
        if e0 <= e <= e1:
            w = 0.0 if e1 == e0 else (np.log(e) - np.log(e0)) / (np.log(e1) - np.log(e0))
            return float(np.exp(np.log(t0) + w * (np.log(t1) - np.log(t0))))
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="1 s, lambda 2e4 and 2e8, two tolerances (CI)")
    ap.add_argument("--repeats", type=int, default=3, help="timings per run (the best counts; 1 above 2 s)")
    args = ap.parse_args(argv)
    base = load_scene("paper-nominal")
    lambdas, rtols = LAMBDAS, RTOLS
    if args.quick:
        base = dataclasses.replace(base, t_end=1.0)
        lambdas, rtols = (2e4, 2e8), {m: (1e-6, 1e-8) for m in ("cvode", "rodas4")}
    out = []
    report = Report()
    say = report.say

    say(f"{base.t_end:g} s of the nominal release; tip error against RODAS4 at rtol 1e-10, atol 1e-12; "
        f"atol = rtol / 100; best of {args.repeats}\n")
    say("| lambda | method | rtol | wall (s) | steps | RHS | max tip error (m) |")
    say("|---:|---|---:|---:|---:|---:|---:|")
    summary = []
    for lam in lambdas:
        sc = base.with_overrides({"lambda": lam})
        ref = simulate(sc, options=SolverOptions("rodas4", rtol=1e-10, atol=1e-12, max_steps=20_000_000))
        runs = {}
        for method, tols in rtols.items():
            if method == "dopri5" and lam > 2e6:
                continue  # explicit: held to the stiff mode's stability limit (millions of steps)
            for rtol in tols:
                t, r = timed(sc, SolverOptions(method, rtol=rtol, atol=rtol / 100, max_steps=MAX_STEPS), args.repeats)
                err = float(np.max(np.abs(r.tip_x - ref.tip_x))) if r.success else None
                runs.setdefault(method, []).append((rtol, t, err, r))
                out.append({"lambda": lam, "method": method, "rtol": rtol, "wall_s": t, "steps": int(r.stats["steps"]),
                            "rhs_evaluations": int(r.stats["rhs_evaluations"]), "tip_error": err,
                            "status": "success" if r.success else r.message})
                say(f"| {lam:g} | {method} | {rtol:g} | {t:.3f} | {int(r.stats['steps'])} | "
                    f"{int(r.stats['rhs_evaluations'])} | {'-' if err is None else format(err, '.2e')} |")
        t_auto, r_auto = timed(sc, SolverOptions("auto", rtol=SCENE_RTOL, atol=SCENE_RTOL / 100, max_steps=MAX_STEPS),
                               args.repeats)
        e_auto = float(np.max(np.abs(r_auto.tip_x - ref.tip_x)))
        best = {m: time_at([(e, t) for _, t, e, _ in rs if e is not None], e_auto) for m, rs in runs.items()}
        known = {m: t for m, t in best.items() if t is not None}
        fastest = min(known, key=known.get) if known else None
        summary.append({"lambda": lam, "auto": r_auto.method, "auto_error": e_auto, "auto_wall_s": t_auto,
                        "at_equal_error_s": best, "fastest": fastest,
                        "ratio": t_auto / known[fastest] if fastest else None})
    say("\n| lambda | auto runs | its tip error (m) | its wall (s) | the others at that error (s) | ratio to the fastest |")
    say("|---:|---|---:|---:|---|---:|")
    for s in summary:
        others = ", ".join(f"{m} {t:.3f}" if t is not None else f"{m} -" for m, t in s["at_equal_error_s"].items())
        say(f"| {s['lambda']:g} | {s['auto']} | {s['auto_error']:.2e} | {s['auto_wall_s']:.3f} | {others} | "
            f"{'-' if s['ratio'] is None else format(s['ratio'], '.2f')} |")
    path = ROOT / "benchmarks" / "results" / f"stiff_default{'_quick' if args.quick else ''}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"runs": out, "summary": summary}, indent=1))
    report.write(path.with_suffix(".md"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
