"""The remaining differences from the paper, measured: a weaker damping, and the fold-through plateau.

    python3 benchmarks/paper_differences.py            # prints the tables; writes benchmarks/results/paper_differences.md
    python3 benchmarks/paper_differences.py --factor 0.9 --workers 2

1. Damping. The paper-nominal scene and the paper's named points with every c0 as the paper prints
   it (factor 1) and scaled by FACTOR (default 0.913, about 9 % weaker), beside the paper's numbers:
   the nominal case, lambda = 2 (P1), Q1, Q2, c0 = 1 and 100 kg mm/s (R1, R5), and from a fine scan of
   c0 the valley of Ts,x and the first c0 without overshoot. c0 is given in the paper's terms (what
   the paper writes, in kg mm/s); the model runs FACTOR times it.
2. Fig. 7's fold-through plateau. Over lambda: the largest and the final angle of half-cell 1 (the
   integrators of the Fig. 7 study: DOPRI5 below lambda = 1e6, RODAS4 from there), the edges of the
   range in which half-cell 1 stays folded through 90 deg (bisected), and P5 with three integrators.
3. Eq. 16-17: xi_A and xi_B at theta and at 180 deg - theta (Tables 1-2 geometry), and the cost in
   V_theta of taking half-cell 1 back across 90 deg from P5's final state.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from miura_fmu.runtime.params import LAMBDA_REFERENCE_LENGTH  # noqa: E402
from miura_fmu.reference import (P_POINTS_PAPER, Q_POINTS_PAPER, R_POINTS_PAPER, REPORTED_PAPER,  # noqa: E402
                                    C0_VALLEY_PAPER, CRITICAL_DAMPING_PAPER)
from miura_fmu.runtime import SolverOptions  # noqa: E402
from miura_fmu.scenes import Scene, load_scene  # noqa: E402
from miura_fmu.simulate import simulate  # noqa: E402
from miura_fmu.studies.paper import STIFF, STIFF_LAMBDA  # noqa: E402
from miura_fmu.studies.sweep import sweep  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
#: the damping factor under test: c0 x 0.913 is about 9 % weaker than the paper prints
FACTOR = 0.913
#: x-hat below this (m) counts as no overshoot (an overdamped run gives ~1e-15 m: rounding)
NO_OVERSHOOT = 1e-9
#: the scan of c0 (kg mm/s, the paper's units) for the valley and the first c0 without overshoot
C0_SCAN = (18.0, 28.0, 201)
#: the lambda scan of the plateau (geomspace) and the relative width of a bisected edge
LAMBDA_SCAN = (1e5, 1e8, 31)
EDGE_RTOL = 2e-3
#: theta of the flat state (rad): folded through beyond it
FLAT = math.pi / 2
KG_MM_S = 1e-3   # N s/rad per kg mm/s
DEG = math.pi / 180


def _indexes(scene: Scene, overrides: dict, factor: float, solver: SolverOptions | None = None):
    sc = scene.with_overrides({**overrides, "c0": factor * overrides.get("c0", scene.params.c0)})
    if solver is not None:
        sc = replace(sc, solver=solver)
    return simulate(sc)


# -- 1. damping ------------------------------------------------------------------------------------

def named_points(scene: Scene, factor: float) -> list[tuple[str, str, float, float, float]]:
    """(point, index, paper, ours at c0 as printed, ours at factor x c0) for the stated numbers."""
    cases = {"nominal": {}, **{p: {"lambda": P_POINTS_PAPER[p]} for p in ("P1", "P4", "P5", "P6")},
             **{q: dict(v) for q, v in Q_POINTS_PAPER.items()},
             "R1": {"c0": R_POINTS_PAPER["R1"]}, "R5": {"c0": R_POINTS_PAPER["R5"]}}
    rows = []
    for name, over in cases.items():
        solver = STIFF if over.get("lambda", 0.0) >= STIFF_LAMBDA else None
        ours = [_indexes(scene, over, f, solver).indexes for f in (1.0, factor)]
        paper = REPORTED_PAPER.get(name, {})
        for key in ("settling_time_x", "settling_time_y", "overshoot_x"):
            if key in paper:
                rows.append((name, key, paper[key], ours[0][key], ours[1][key]))
    return rows


def c0_scan(scene: Scene, factor: float, workers: int | None) -> dict:
    """The valley of Ts,x and the first c0 without overshoot, in the paper's c0 (kg mm/s)."""
    c_paper = np.linspace(*C0_SCAN[:2], C0_SCAN[2])
    res = sweep(scene, points=[{"c0": float(c * KG_MM_S * factor)} for c in c_paper], workers=workers, progress=False)
    rows = sorted(res.rows, key=lambda r: r["c0"])
    if any(r["status"] != "success" for r in rows):
        raise RuntimeError(f"the c0 scan at factor {factor} had failed points")
    ts = np.array([r["settling_time_x"] for r in rows])
    xhat = np.array([r["overshoot_x"] for r in rows])
    k = int(np.argmin(ts))
    calm = np.nonzero(xhat <= NO_OVERSHOOT)[0]
    return {"valley_c0": c_paper[k], "valley_ts_x": ts[k],
            "first_without_overshoot": c_paper[calm[0]] if calm.size else math.nan,
            "last_with_overshoot": c_paper[calm[0] - 1] if calm.size and calm[0] > 0 else math.nan,
            "step": c_paper[1] - c_paper[0]}


# -- 2. the plateau --------------------------------------------------------------------------------

def lambda_run(scene: Scene, lam: float, solver: SolverOptions | None = None) -> dict:
    sc = scene.with_overrides({"lambda": lam})
    sc = replace(sc, solver=solver or (STIFF if lam >= STIFF_LAMBDA else sc.solver))
    r = simulate(sc)
    th1 = r.theta[:, 0]
    return {"lambda": lam, "method": sc.solver.method, "success": r.success, "max_theta_1": float(np.max(np.abs(th1))),
            "final_theta_1": float(th1[-1]), "final_theta": r.theta[-1].copy(), "V0": float(r.V[0]),
            "settling_time_x": r.indexes["settling_time_x"], "x_tip_final": float(r.tip_x[-1])}


def _stays(run: dict) -> bool:
    return run["final_theta_1"] > FLAT


def _bisect(scene: Scene, lo: dict, hi: dict) -> tuple[dict, dict]:
    """Narrow [lo, hi] (runs on either side of a change of _stays) to EDGE_RTOL in lambda."""
    while hi["lambda"] / lo["lambda"] - 1 > EDGE_RTOL:
        mid = lambda_run(scene, math.sqrt(lo["lambda"] * hi["lambda"]))
        if _stays(mid) == _stays(lo):
            lo = mid
        else:
            hi = mid
    return lo, hi


def plateau(scene: Scene) -> dict:
    runs = [lambda_run(scene, float(v)) for v in np.geomspace(*LAMBDA_SCAN[:2], LAMBDA_SCAN[2])]
    if not all(r["success"] for r in runs):
        raise RuntimeError("a run of the lambda scan failed")
    flags = [_stays(r) for r in runs]
    inside = [i for i, f in enumerate(flags) if f]
    if not inside:
        return {"runs": runs, "edges": None}
    first, last = inside[0], inside[-1]
    if flags[first:last + 1] != [True] * (last - first + 1):
        raise RuntimeError(f"half-cell 1 stays folded through on more than one stretch of lambda: {flags}")
    edges = []
    if first > 0:
        edges.append(_bisect(scene, runs[first - 1], runs[first]))
    if last < len(runs) - 1:
        edges.append(_bisect(scene, runs[last], runs[last + 1]))
    return {"runs": runs, "edges": edges}


def integrators(scene: Scene) -> list[dict]:
    """P5 with RODAS4 (the study's), DOPRI5 at a looser tolerance, and fixed-step RK4."""
    lam = P_POINTS_PAPER["P5"]
    return [lambda_run(scene, lam, s) for s in (STIFF, SolverOptions("dopri5", rtol=1e-6, atol=1e-9),
                                                SolverOptions("rk4", h=1e-4))]


# -- 3. Eq. 16-17 ----------------------------------------------------------------------------------

def xi_symmetry(scene: Scene, thetas_deg=(30.0, 60.0, 75.0, 86.4)) -> list[tuple]:
    from casadi_model.kinematics import Geometry, half_cell

    p = scene.params
    g = Geometry(p.a_A, p.b, p.gamma_A, p.gamma_B)
    out = []
    for d in thetas_deg:
        c, m = half_cell(d * DEG, g), half_cell(math.pi - d * DEG, g)
        out.append((d, float(c.xi_A), float(m.xi_A), float(c.xi_B), float(m.xi_B)))
    return out


def return_cost(scene: Scene, run: dict) -> dict:
    """V_theta of the pair (half-cell 1, half-cell 2) at the final state and with half-cell 1 at 90 deg."""
    from casadi_model.kinematics import Geometry, half_cell

    p = scene.params
    g = Geometry(p.a_A, p.b, p.gamma_A, p.gamma_B)
    kstar = run["lambda"] * p.k * LAMBDA_REFERENCE_LENGTH
    c2 = half_cell(float(run["final_theta"][1]), g)

    def pair(theta1):
        c1 = half_cell(theta1, g)
        return kstar * (float(c1.xi_A - c2.xi_A) ** 2 + float(c1.xi_B - c2.xi_B) ** 2)

    return {"lambda": run["lambda"], "theta_1": run["final_theta_1"], "theta_2": float(run["final_theta"][1]),
            "final": pair(run["final_theta_1"]), "mirror": pair(math.pi - run["final_theta_1"]), "flat": pair(FLAT)}


# -- report ----------------------------------------------------------------------------------------

def _fmt(key: str, v: float) -> str:
    return f"{v * 1e3:.1f} mm" if key.startswith("overshoot") else f"{v:.3f} s"


def report(factor: float, workers: int | None) -> str:
    scene = load_scene("paper-nominal")
    L = [f"# The remaining differences from the paper (`python3 benchmarks/paper_differences.py`, factor {factor:g})", "",
         "## 1. Damping: c0 as printed and c0 x factor", "",
         f"| point | index | paper | c0 as printed | c0 x {factor:g} |", "|---|---|---:|---:|---:|"]
    for name, key, paper, one, scaled in named_points(scene, factor):
        L.append(f"| {name} | {key} | {_fmt(key, paper)} | {_fmt(key, one)} | {_fmt(key, scaled)} |")
    scans = {f: c0_scan(scene, f, workers) for f in (1.0, factor)}
    step = scans[1.0]["step"]
    L += ["", f"c0 in the paper's terms (kg mm/s; the model runs factor x c0), scan {C0_SCAN[0]:g}..{C0_SCAN[1]:g} "
          f"in steps of {step:.2g}; no overshoot: x-hat <= {NO_OVERSHOOT:g} m", "",
          f"| quantity | paper | c0 as printed | c0 x {factor:g} |", "|---|---:|---:|---:|",
          f"| valley of Ts,x: c0 | {C0_VALLEY_PAPER / KG_MM_S:.2f} | "
          + " | ".join(f"{scans[f]['valley_c0']:.2f}" for f in (1.0, factor)) + " |",
          f"| valley of Ts,x: Ts,x | {REPORTED_PAPER['valley']['settling_time_x']:.2f} s | "
          + " | ".join(f"{scans[f]['valley_ts_x']:.3f} s" for f in (1.0, factor)) + " |",
          f"| first c0 without overshoot | {CRITICAL_DAMPING_PAPER / KG_MM_S:.2f} | "
          + " | ".join(f"{scans[f]['first_without_overshoot']:.2f}" for f in (1.0, factor)) + " |"]

    pl = plateau(scene)
    L += ["", "## 2. Fig. 7: half-cell 1 over lambda", "",
          "| lambda | method | max theta_1 (deg) | final theta_1 (deg) | Ts,x (s) | x_tip final (m) |",
          "|---:|---|---:|---:|---:|---:|"]
    for r in pl["runs"]:
        L.append(f"| {r['lambda']:.3g} | {r['method']} | {math.degrees(r['max_theta_1']):.1f} | "
                 f"{math.degrees(r['final_theta_1']):.1f} | {r['settling_time_x']:.3f} | {r['x_tip_final']:.4f} |")
    if pl["edges"]:
        L += ["", "Edges of the range where half-cell 1 ends folded through (final theta_1 > 90 deg), bisected:"]
        for lo, hi in pl["edges"]:
            L.append(f"- between lambda = {lo['lambda']:.4g} (final theta_1 {math.degrees(lo['final_theta_1']):.1f} deg, "
                     f"max {math.degrees(lo['max_theta_1']):.1f} deg) and {hi['lambda']:.4g} "
                     f"(final {math.degrees(hi['final_theta_1']):.1f} deg, max {math.degrees(hi['max_theta_1']):.1f} deg)")
    L += ["", "P5 (lambda = 2e7) with three integrators:", "",
          "| method | max theta_1 (deg) | final theta_1 (deg) | Ts,x (s) | x_tip final (m) |", "|---|---:|---:|---:|---:|"]
    p5 = integrators(scene)
    for r in p5:
        L.append(f"| {r['method']} | {math.degrees(r['max_theta_1']):.3f} | {math.degrees(r['final_theta_1']):.3f} | "
                 f"{r['settling_time_x']:.4f} | {r['x_tip_final']:.6f} |")

    L += ["", "## 3. Eq. 16-17: xi at theta and at 180 deg - theta", "",
          "| theta (deg) | xi_A(theta) | xi_A(180 - theta) | xi_B(theta) | xi_B(180 - theta) |", "|---:|---:|---:|---:|---:|"]
    for d, a, am, b, bm in xi_symmetry(scene):
        L.append(f"| {d:g} | {a:.15f} | {am:.15f} | {b:.15f} | {bm:.15f} |")
    L += ["", "V_theta of the pair (half-cell 1, half-cell 2) at a final folded-through state, with half-cell 1 "
          "mirrored to 180 deg - theta_1, and with half-cell 1 back at 90 deg (half-cell 2 at its final angle); "
          "V(0): the tube's potential energy at release", "",
          "| run | lambda | theta_1, theta_2 (deg) | V_theta final (J) | mirrored (J) | at 90 deg (J) | V(0) (J) |",
          "|---|---:|---:|---:|---:|---:|---:|"]
    ends = [("P5", p5[0])] + ([("lower edge", pl["edges"][0][1])] if pl["edges"] else [])
    for name, run in ends:
        c = return_cost(scene, run)
        L.append(f"| {name} | {c['lambda']:.4g} | {math.degrees(c['theta_1']):.1f}, {math.degrees(c['theta_2']):.1f} | "
                 f"{c['final']:.3g} | {c['mirror']:.3g} | {c['flat']:.3g} | {run['V0']:.3g} |")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--factor", type=float, default=FACTOR, help=f"damping factor on c0 (default {FACTOR})")
    ap.add_argument("--workers", type=int, default=os.cpu_count(), help="processes of the c0 scans (default: all cores)")
    ap.add_argument("--out", type=Path, default=RESULTS / "paper_differences.md", help="the Markdown report")
    a = ap.parse_args(argv)
    if not (math.isfinite(a.factor) and a.factor > 0):
        ap.error(f"--factor {a.factor!r} is invalid: it must be a finite number > 0")
    text = report(a.factor, a.workers)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
