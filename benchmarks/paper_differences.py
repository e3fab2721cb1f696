"""The remaining differences from the paper, measured: a weaker damping, the fold-through plateau, x-hat at c0 = 1.

    python3 benchmarks/paper_differences.py            # prints the tables; writes benchmarks/results/paper_differences.md
    python3 benchmarks/paper_differences.py --factor 0.9 --workers 2
    python3 benchmarks/paper_differences.py --only xhat   # section 4 alone (a few seconds); prints it, writes nothing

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
4. x-hat at c0 = 1 kg mm/s (R1) and the final value. With c0 as printed and x FACTOR: the first peak
   of the tip x (time, height), x-hat against the static equilibrium (the final value of a long,
   t_end = LONG_T_END run at R1, checked against a heavily damped run at c0 = 100 kg mm/s), x-hat with
   x(6 s) as the final value (miura_fmu/indexes.py), and the time windows in which a "final" value
   read there would give the paper's x-hat of 80 mm or more.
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
#: section 4: the long run that gives the static equilibrium (s), and the heavily damped check of it
LONG_T_END = 24.0
HEAVY_C0, HEAVY_T_END = 100.0, 12.0   # kg mm/s (R5), s
#: the paper's x-hat at R1 (m), the target of the windows of section 4
XHAT_R1_PAPER = REPORTED_PAPER["R1"]["overshoot_x"]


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


# -- 4. x-hat at c0 = 1 kg mm/s (R1) ---------------------------------------------------------------

def _windows(t: np.ndarray, d: np.ndarray) -> list[tuple[float, float, float]]:
    """(start, end, largest d) of each stretch with d >= 0, the edges interpolated linearly between samples."""
    on = d >= 0
    out = []
    for k in np.nonzero(on & ~np.concatenate([[False], on[:-1]]))[0]:
        e = k
        while e + 1 < on.size and on[e + 1]:
            e += 1
        t0 = t[k] if k == 0 else t[k - 1] + (t[k] - t[k - 1]) * (-d[k - 1]) / (d[k] - d[k - 1])
        t1 = t[e] if e == on.size - 1 else t[e] + (t[e + 1] - t[e]) * d[e] / (d[e] - d[e + 1])
        out.append((float(t0), float(t1), float(d[k:e + 1].max())))
    return out


def equilibrium(scene: Scene) -> dict:
    """The static equilibrium of the tip x (m): the final value of a long run at R1, and of a heavily damped run."""
    long = simulate(scene.with_overrides({"c0": R_POINTS_PAPER["R1"], "t_end": LONG_T_END}))
    heavy = simulate(scene.with_overrides({"c0": HEAVY_C0 * KG_MM_S, "t_end": HEAVY_T_END}))
    if not (long.success and heavy.success):
        raise RuntimeError("a run of the static equilibrium failed")
    last = long.t >= long.t[-1] - 1.0
    return {"x_eq": float(long.tip_x[-1]), "ptp_last_s": float(np.ptp(long.tip_x[last])), "x_heavy": float(heavy.tip_x[-1]),
            "xhat_long": long.indexes["overshoot_x"]}


def xhat_r1(scene: Scene, factor: float, x_eq: float) -> dict:
    """R1 at factor x c0: the first peak, x-hat against x_eq and against x(6 s), and the 80 mm windows."""
    r = simulate(scene.with_overrides({"c0": factor * R_POINTS_PAPER["R1"]}))
    long = simulate(scene.with_overrides({"c0": factor * R_POINTS_PAPER["R1"], "t_end": LONG_T_END}))
    if not (r.success and long.success):
        raise RuntimeError(f"an R1 run at factor {factor} failed: {r.message}; {long.message}")
    t, x = r.t, r.tip_x
    k = int(np.argmax(x))
    # a "final" value x(t_f) read at t_f > t_peak gives x-hat = x_peak - x(t_f): the windows where that is >= 80 mm
    after = t > t[k]
    wins = [(a, b, XHAT_R1_PAPER + m) for a, b, m in _windows(t[after], x[k] - x[after] - XHAT_R1_PAPER)]
    return {"factor": factor, "t_peak": float(t[k]), "x_peak": float(x[k]), "x_end": float(x[-1]), "t_end": float(t[-1]),
            "xhat_end": float(x[k] - x[-1]), "xhat_index": r.indexes["overshoot_x"], "xhat_eq": float(x[k] - x_eq),
            "ts_x_end": r.indexes["settling_time_x"], "ts_x_long": long.indexes["settling_time_x"], "windows": wins}


def xhat_section(scene: Scene, factor: float) -> list[str]:
    eq = equilibrium(scene)
    runs = [xhat_r1(scene, f, eq["x_eq"]) for f in (1.0, factor)]
    L = ["", "## 4. x-hat at c0 = 1 kg mm/s (R1): the final value", "",
         f"Static equilibrium of the tip x: {eq['x_eq'] * 1e3:.4f} mm, the final value of R1 run to t_end = {LONG_T_END:g} s "
         f"(peak to peak over its last second {eq['ptp_last_s'] * 1e6:.2f} um); a heavily damped run (c0 = {HEAVY_C0:g} kg mm/s, "
         f"t_end = {HEAVY_T_END:g} s) ends at {eq['x_heavy'] * 1e3:.4f} mm. The paper's x-hat at R1: {XHAT_R1_PAPER * 1e3:.0f} mm.", "",
         "| c0 | first peak: t | first peak: x | x(6 s) | x-hat, final x(6 s) | x-hat, final the equilibrium | Ts,x, final x(6 s) | "
         f"Ts,x, final x({LONG_T_END:g} s) | "
         f"windows of the 'final' value giving x-hat >= {XHAT_R1_PAPER * 1e3:.0f} mm (largest x-hat in each) |",
         "|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in runs:
        if abs(r["xhat_end"] - r["xhat_index"]) > 1e-12:
            raise RuntimeError(f"x-hat from x(t_end) {r['xhat_end']} differs from the project's index {r['xhat_index']}")
        name = "1 (as printed)" if r["factor"] == 1.0 else f"1 x {r['factor']:g}"
        wins = ", ".join(f"{a:.3f}-{b:.3f} s ({m * 1e3:.1f} mm)" for a, b, m in r["windows"]) or "none"
        L.append(f"| {name} | {r['t_peak']:.3f} s | {r['x_peak'] * 1e3:.2f} mm | {r['x_end'] * 1e3:.2f} mm | "
                 f"{r['xhat_end'] * 1e3:.2f} mm | {r['xhat_eq'] * 1e3:.2f} mm | {r['ts_x_end']:.3f} s | {r['ts_x_long']:.3f} s | {wins} |")
    L += ["", "The peak and x(6 s) are read on the 1 ms output grid; a window's edges are interpolated linearly between "
          "samples. x-hat and Ts,x with x(6 s) as the final value are the project's indexes (`miura_fmu/indexes.py`); "
          f"Ts,x with x({LONG_T_END:g} s) is that of the same c0 run to t_end = {LONG_T_END:g} s, whose final value is the "
          f"equilibrium (at c0 as printed its x-hat is {eq['xhat_long'] * 1e3:.2f} mm)."]
    return L


# -- report ----------------------------------------------------------------------------------------

def _fmt(key: str, v: float) -> str:
    return f"{v * 1e3:.1f} mm" if key.startswith("overshoot") else f"{v:.3f} s"


def damping_section(scene: Scene, factor: float, workers: int | None) -> list[str]:
    L = ["", "## 1. Damping: c0 as printed and c0 x factor", "",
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
    return L


def plateau_sections(scene: Scene) -> list[str]:
    pl = plateau(scene)
    L = ["", "## 2. Fig. 7: half-cell 1 over lambda", "",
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
    return L


#: the parts of the report (--only): damping (section 1), plateau (sections 2-3), xhat (section 4)
SECTIONS = ("damping", "plateau", "xhat")


def report(factor: float, workers: int | None, only=SECTIONS) -> str:
    scene = load_scene("paper-nominal")
    cmd = "python3 benchmarks/paper_differences.py" + ("" if set(only) == set(SECTIONS) else " --only " + " ".join(only))
    L = [f"# The remaining differences from the paper (`{cmd}`, factor {factor:g})"]
    if "damping" in only:
        L += damping_section(scene, factor, workers)
    if "plateau" in only:
        L += plateau_sections(scene)
    if "xhat" in only:
        L += xhat_section(scene, factor)
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--factor", type=float, default=FACTOR, help=f"damping factor on c0 (default {FACTOR})")
    ap.add_argument("--workers", type=int, default=os.cpu_count(), help="processes of the c0 scans (default: all cores)")
    ap.add_argument("--only", nargs="+", choices=SECTIONS, metavar="PART",
                    help=f"run only these parts ({', '.join(SECTIONS)}); prints them and writes nothing unless --out is given")
    ap.add_argument("--out", type=Path, default=None,
                    help="the Markdown report (default: benchmarks/results/paper_differences.md for the full report)")
    a = ap.parse_args(argv)
    if not (math.isfinite(a.factor) and a.factor > 0):
        ap.error(f"--factor {a.factor!r} is invalid: it must be a finite number > 0")
    only = tuple(s for s in SECTIONS if s in a.only) if a.only else SECTIONS
    text = report(a.factor, a.workers, only)
    out = a.out if a.out is not None or a.only else RESULTS / "paper_differences.md"
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
