"""The parameter studies of the paper's Section IV (Figs. 7-12): their data, CSVs and figures.

Each ``study_*`` function computes one study with the sweep API (`miura_fmu.studies.sweep.sweep`, local
processes on all cores), writes its tidy CSVs (SI units: m, s, rad, J; `miura_fmu.tables`, 7
significant digits) and its PNG (`miura_fmu.studies.paper_figures`), and returns a `StudyResult`::

    fig7  study_lambda     lambda = 2 .. 2e8 (log), P1..P6 histories     (rodas4 for lambda >= 1e6)
    fig8  study_k_mu       k = 5 .. 50 mN/rad x mu = 1 .. 50 maps, Q1/Q2, stability map
    fig9  study_c0         c0 = 0.001 .. 0.1 N s/rad (1 .. 100 kg mm/s), R1..R5 histories
    fig10 study_geometry   a_A/b = 0.5 .. 2 x gamma_A = 45 .. 74.5 deg maps, S1/S2, stability map (mu = 10)
    fig11 study_cells      N = 1 .. 8
    fig12 study_configurations  nested-in (paper-nominal) against bulged-out (paper-bulged-out)

The paper's points and ranges are those of `miura_fmu.reference`. ``quick=True`` uses tiny grids
and t_end = 2 s (for tests); the full grids are the defaults of `benchmarks/reproduce_paper.py`.
Named points (P, Q, R, S, the two configurations) are simulated directly and collected in
`POINT_COLUMNS` rows (see `named_points_csv`).
"""
from __future__ import annotations

import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from miura_fmu.reference import (C0_RANGE_PAPER, C0_VALLEY_PAPER, GAMMA_A_RANGE_PAPER, K_RANGE_PAPER,
                                    LAMBDA_RANGE_PAPER, MU_RANGE_PAPER, N_RANGE_PAPER, P_POINTS_PAPER,
                                    Q_POINTS_PAPER, R_POINTS_PAPER, RATIO_RANGE_PAPER, S_POINTS_PAPER)

from ..indexes import INDEX_NAMES
from ..runtime import SolverOptions, TubeParameters
from ..scenes import Scene, load_scene
from ..simulate import simulate
from ..tables import column, read_csv, write_csv
from . import paper_figures as figures
from .sweep import sweep

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results"
FIGURES = ROOT / "docs" / "figures"

DEG = math.pi / 180
#: the stiff solver of the large-lambda points (adaptive explicit DOPRI5 needs ~1e5+ steps there)
STIFF = SolverOptions("rodas4", rtol=1e-6, atol=1e-9)
STIFF_LAMBDA = 1e6
QUICK_T_END = 2.0
#: significant digits of the studies' CSVs (they stay small)
STUDY_DIGITS = 7
#: tip histories of the named points are stored every HISTORY_STEP s
HISTORY_STEP = 0.01

#: the columns of a study CSV after its parameter columns
STUDY_COLUMNS = (*INDEX_NAMES, "settled", "x_tip_final", "y_tip_final", "max_theta", "status", "message", "wall_time")
#: the columns of the named-points CSV
POINT_COLUMNS = ("study", "point", "method", *INDEX_NAMES, "x_tip_final", "y_tip_final", "max_theta_1",
                 "time_max_theta_1", "final_theta_1", "fold_through", "status", "wall_time", "parameters")


@dataclass
class StudyResult:
    name: str
    csv: Path
    png: Path
    rows: list[dict]
    wall_time: float = 0.0
    points: list[dict] = field(default_factory=list)   # named points (see POINT_COLUMNS)
    extra: dict = field(default_factory=dict)           # further files and numbers of the study


# -- helpers ------------------------------------------------------------------------------------

def _write(path: Path, rows: Sequence[Mapping], columns: Sequence[str]) -> Path:
    return write_csv(path, rows, columns, digits=STUDY_DIGITS)


def _run_sweep(scene: Scene, grid=None, points=None, *, workers=None, progress=False) -> list[dict]:
    return list(sweep(scene, grid=grid, points=points, workers=workers, progress=progress).rows)


def _scene(name: str = "paper-nominal", quick: bool = False) -> Scene:
    sc = load_scene(name)
    return sc.with_overrides({"t_end": QUICK_T_END}) if quick else sc


def _sorted(rows: list[dict], *keys: str) -> list[dict]:
    return sorted(rows, key=lambda r: tuple(float(r[k]) for k in keys))


def simulate_point(scene: Scene, overrides: Mapping, *, study: str, point: str, solver: SolverOptions | None = None):
    """Simulate one named point; (SimulationResult, row of POINT_COLUMNS)."""
    sc = scene.with_overrides(dict(overrides))
    if solver is not None:
        sc = replace(sc, solver=solver)
    r = simulate(sc)
    th1 = r.theta[:, 0]
    k = int(np.nanargmax(np.abs(th1)))
    row = {"study": study, "point": point, "method": r.method, **{c: r.indexes[c] for c in INDEX_NAMES},
           "x_tip_final": float(r.tip_x[-1]), "y_tip_final": float(r.tip_y[-1]),
           "max_theta_1": float(th1[k]), "time_max_theta_1": float(r.t[k]), "final_theta_1": float(th1[-1]),
           "fold_through": any(e["kind"] == "fold_through" for e in r.events),
           "status": "success" if r.success else "failure", "wall_time": r.wall_time,
           "parameters": " ".join(f"{n}={v:.6g}" for n, v in overrides.items())}
    return r, row


def _named(scene: Scene, study: str, cases: Mapping[str, tuple[Mapping, SolverOptions | None]]):
    """Simulate named points {name: (overrides, solver)}: (histories [(name, result)], point rows)."""
    hist, pts = [], []
    for p, (over, solver) in cases.items():
        r, row = simulate_point(scene, over, study=study, point=p, solver=solver)
        hist.append((p, r)); pts.append(row)
    return hist, pts


def _write_histories(path: Path, results: Sequence[tuple[str, Any]], step: float = HISTORY_STEP) -> Path:
    """Tip histories of named points, resampled every `step` s, one column pair per point."""
    t = results[0][1].t
    stride = max(1, int(round(step / (t[1] - t[0]))))
    cols = ["time"] + [f"{p}_{c}" for p, _ in results for c in ("x_tip", "y_tip")]
    rows = []
    for j in range(0, t.size, stride):
        row = {"time": float(t[j])}
        for p, r in results:
            row[f"{p}_x_tip"], row[f"{p}_y_tip"] = float(r.tip_x[j]), float(r.tip_y[j])
        rows.append(row)
    return _write(path, rows, cols)


# -- Fig. 7: lambda -------------------------------------------------------------------------------

#: --quick: the lambda values of the sweep (the ends and the nominal 2e4) and the named points
QUICK_LAMBDAS = (LAMBDA_RANGE_PAPER[0], 2e4, P_POINTS_PAPER["P5"])
QUICK_P = ("P1", "P4", "P5")


def study_lambda(n: int = 50, *, quick: bool = False, workers: int | None = None, progress: bool = False,
                 results_dir: Path = RESULTS, figures_dir: Path = FIGURES) -> StudyResult:
    """Fig. 7: lambda = 2 .. 2e8 (geomspace with n points, plus P1..P6); rodas4 for lambda >= 1e6."""
    t0 = time.perf_counter()
    scene = _scene(quick=quick)
    lams = list(QUICK_LAMBDAS) if quick else sorted(set(np.geomspace(*LAMBDA_RANGE_PAPER, n).tolist())
                                                    | set(P_POINTS_PAPER.values()))
    rows = []
    for solver, part in ((None, [v for v in lams if v < STIFF_LAMBDA]), (STIFF, [v for v in lams if v >= STIFF_LAMBDA])):
        if part:
            sc = scene if solver is None else replace(scene, solver=solver)
            rows += _run_sweep(sc, points=[{"lambda": v} for v in part], workers=workers, progress=progress)
    rows = _sorted(rows, "lambda")
    csv_path = _write(results_dir / "paper_fig7_lambda.csv", rows, ("lambda", "method") + STUDY_COLUMNS)
    named = {p: P_POINTS_PAPER[p] for p in QUICK_P} if quick else P_POINTS_PAPER
    hist, pts = _named(scene, "fig7", {p: ({"lambda": v}, STIFF if v >= STIFF_LAMBDA else None) for p, v in named.items()})
    hist_csv = _write_histories(results_dir / "paper_fig7_histories.csv", hist)
    png = figures.figure_lambda(rows, hist, named, figures_dir / "fig7_lambda.png", stiff_lambda=STIFF_LAMBDA,
                                stiff_label=f"{STIFF.method} (rtol {STIFF.rtol:g})")
    return StudyResult("fig7", csv_path, png, rows, time.perf_counter() - t0, pts, {"histories": hist_csv})


# -- Fig. 8: k x mu, stability ------------------------------------------------------------------

FIG8_REUSE = RESULTS / "fig8_46x50.csv"
#: V is proportional to k: the barrier is computed at this k (N/rad) and scaled
BARRIER_K_REF = 0.02
#: (k, mu) where the scaled barrier is checked against a direct computation: the two ends of k
STABILITY_CHECKS = ((K_RANGE_PAPER[0], 20.0), (K_RANGE_PAPER[1], 40.0))
#: --quick: the stability map at one mu either side of the paper's mu_crit = 11.14, one check
QUICK_STABILITY_MU = (5.0, 20.0)
QUICK_STABILITY_CHECKS = ((K_RANGE_PAPER[1], 20.0),)


def _barrier_task(args):
    from casadi_model.stability import critical_mu, energy_barrier  # casadi only for the stability map

    values, want_mu_crit = args
    P = TubeParameters.from_mapping(values)
    out = {"energy_barrier": energy_barrier(P)}
    if want_mu_crit:
        out["mu_crit"], out["theta_crit"] = critical_mu(P)
    return {**values, **out}


def _map_tasks(tasks: list, workers: int | None) -> list[dict]:
    n = min(workers or os.cpu_count() or 1, max(len(tasks), 1))
    if n == 1:
        return [_barrier_task(t) for t in tasks]
    with ProcessPoolExecutor(max_workers=n) as ex:
        return list(ex.map(_barrier_task, tasks))


def stability_k_mu(k_values: Sequence[float], mu_values: Sequence[float], *, k_ref: float = BARRIER_K_REF,
                   check: Iterable[tuple[float, float]] = (), workers: int | None = None) -> dict:
    """Energy barrier (J) over k x mu. V is proportional to k (every crease term has the factor k),
    so the barrier is computed along mu at k_ref and scaled by k / k_ref; `check` (k, mu) pairs are
    also computed directly and returned as (k, mu, direct, scaled)."""
    from casadi_model.stability import critical_mu  # casadi only for the stability map

    check = list(check)
    line = _map_tasks([({"k": k_ref, "mu": float(m)}, False) for m in mu_values], workers)
    b_ref = np.array([r["energy_barrier"] for r in line])
    B = np.outer(np.asarray(k_values) / k_ref, b_ref)  # (n_k, n_mu)
    mu_c, th_c = critical_mu(TubeParameters())
    direct = _map_tasks([({"k": float(k), "mu": float(m)}, False) for k, m in check], workers)
    ref = _map_tasks([({"k": k_ref, "mu": float(m)}, False) for _, m in check], workers)
    checks = [(k, m, d["energy_barrier"], r["energy_barrier"] * k / k_ref) for (k, m), d, r in zip(check, direct, ref)]
    return {"k": np.asarray(k_values), "mu": np.asarray(mu_values), "barrier": B, "barrier_ref": b_ref,
            "k_ref": k_ref, "mu_crit": mu_c, "theta_crit": th_c, "checks": checks}


def study_k_mu(n_k: int = 19, n_mu: int = 25, *, quick: bool = False, reuse: Path | None = FIG8_REUSE,
               n_stab_k: int = 10, n_stab_mu: int = 50, workers: int | None = None, progress: bool = False,
               results_dir: Path = RESULTS, figures_dir: Path = FIGURES) -> StudyResult:
    """Fig. 8: index maps over k (N/rad) x mu, Q1/Q2 histories, stability map.

    If `reuse` (a `miura sweep` CSV over k, mu of the paper-nominal scene, e.g. the 46 x 50 one of
    benchmarks/sweep_fig8.py) exists and not `quick`, its rows are used instead of a new sweep."""
    t0 = time.perf_counter()
    scene = _scene(quick=quick)
    source = "sweep"
    if quick:
        n_k, n_mu, n_stab_k = 3, 3, 3
    if not quick and reuse is not None and Path(reuse).exists():
        rows = read_csv(reuse)
        source = str(Path(reuse).relative_to(ROOT)) if Path(reuse).is_relative_to(ROOT) else str(reuse)
    else:
        grid = {"k": np.linspace(*K_RANGE_PAPER, n_k).tolist(), "mu": np.linspace(*MU_RANGE_PAPER, n_mu).tolist()}
        rows = _run_sweep(scene, grid=grid, workers=workers, progress=progress)
    rows = _sorted(rows, "k", "mu")
    csv_path = _write(results_dir / "paper_fig8_k_mu.csv", rows, ("k", "mu") + STUDY_COLUMNS)

    # stability: uniform-state energy landscape (casadi_model.stability)
    stab_k = np.linspace(*K_RANGE_PAPER, n_stab_k)
    stab_mu = np.array(QUICK_STABILITY_MU) if quick else np.linspace(*MU_RANGE_PAPER, n_stab_mu)
    st = stability_k_mu(stab_k, stab_mu, check=QUICK_STABILITY_CHECKS if quick else STABILITY_CHECKS, workers=workers)
    srows = [{"k": float(k), "mu": float(m), "energy_barrier": float(st["barrier"][i, j]),
              "bistable": bool(np.isfinite(st["barrier"][i, j]))}
             for i, k in enumerate(stab_k) for j, m in enumerate(stab_mu)]
    stab_csv = _write(results_dir / "paper_fig8_stability.csv", srows, ("k", "mu", "energy_barrier", "bistable"))

    hist, pts = _named(scene, "fig8", {p: (ov, None) for p, ov in Q_POINTS_PAPER.items()})
    hist_csv = _write_histories(results_dir / "paper_fig8_histories.csv", hist)
    png = figures.figure_k_mu(rows, hist, st, Q_POINTS_PAPER, figures_dir / "fig8_k_mu.png", source=source)
    return StudyResult("fig8", csv_path, png, rows, time.perf_counter() - t0, pts,
                       {"histories": hist_csv, "stability": stab_csv, "mu_crit": st["mu_crit"],
                        "theta_crit": st["theta_crit"], "checks": st["checks"], "source": source,
                        "grid": (len(np.unique(column(rows, "k"))), len(np.unique(column(rows, "mu"))))})


# -- Fig. 9: c0 ----------------------------------------------------------------------------------

#: a fine stretch of c0 (N s/rad: 18 .. 26 kg mm/s in steps of 0.5) over the valley of Ts,x and the
#: first c0 without overshoot, the paper's (23.02, 24.92) and this model's (about 9 % lower)
C0_FINE = (0.018, 0.026, 17)
#: --quick: the c0 values of the sweep and the named points
QUICK_C0 = (R_POINTS_PAPER["R1"], R_POINTS_PAPER["R2"], 0.02)
QUICK_R = ("R1", "R3")


def study_c0(n: int = 40, *, quick: bool = False, workers: int | None = None, progress: bool = False,
             results_dir: Path = RESULTS, figures_dir: Path = FIGURES) -> StudyResult:
    """Fig. 9: c0 = 0.001 .. 0.1 N s/rad (geomspace, plus R1..R5, the paper's valley 0.02302 and C0_FINE)."""
    t0 = time.perf_counter()
    scene = _scene(quick=quick)
    fine = np.linspace(*C0_FINE).tolist() if n >= 10 else []
    cs = list(QUICK_C0) if quick else sorted(set(np.geomspace(*C0_RANGE_PAPER, n).tolist()) | set(R_POINTS_PAPER.values())
                                             | {C0_VALLEY_PAPER} | set(fine))
    rows = _sorted(_run_sweep(scene, points=[{"c0": c} for c in cs], workers=workers, progress=progress), "c0")
    csv_path = _write(results_dir / "paper_fig9_c0.csv", rows, ("c0",) + STUDY_COLUMNS)
    named = {p: R_POINTS_PAPER[p] for p in QUICK_R} if quick else R_POINTS_PAPER
    hist, pts = _named(scene, "fig9", {p: ({"c0": c}, None) for p, c in named.items()})
    hist_csv = _write_histories(results_dir / "paper_fig9_histories.csv", hist)
    png = figures.figure_c0(rows, hist, named, figures_dir / "fig9_c0.png")
    return StudyResult("fig9", csv_path, png, rows, time.perf_counter() - t0, pts, {"histories": hist_csv})


# -- Fig. 10: a_A/b x gamma_A ---------------------------------------------------------------------

#: gamma_A must stay below gamma_B = 75 deg, the paper's upper end (a degenerate tube there):
#: the map ends this much below it (S2 = 1.3 rad = 74.48 deg is inside)
GAMMA_A_MARGIN = 0.5 * DEG
GAMMA_A_MAX = GAMMA_A_RANGE_PAPER[1] - GAMMA_A_MARGIN


def study_geometry(n_ratio: int = 25, n_gamma: int = 25, *, n_stab: int = 12, quick: bool = False,
                   workers: int | None = None, progress: bool = False,
                   results_dir: Path = RESULTS, figures_dir: Path = FIGURES) -> StudyResult:
    """Fig. 10: a_A/b = 0.5 .. 2 x gamma_A = 45 .. 74.5 deg (b, gamma_B of Table 1), S1/S2, stability at mu = 10."""
    t0 = time.perf_counter()
    scene = _scene(quick=quick)
    b, mu = scene.params.b, scene.params.mu
    if quick:
        n_ratio, n_gamma, n_stab = 2, 2, 2
    ratios = np.linspace(*RATIO_RANGE_PAPER, n_ratio)
    gammas = np.linspace(GAMMA_A_RANGE_PAPER[0], GAMMA_A_MAX, n_gamma)
    rows = _run_sweep(scene, grid={"a_A": (ratios * b).tolist(), "gamma_A": gammas.tolist()}, workers=workers,
                      progress=progress)
    for r in rows:
        r["a_A_over_b"] = float(r["a_A"]) / b
    rows = _sorted(rows, "a_A_over_b", "gamma_A")
    csv_path = _write(results_dir / "paper_fig10_geometry.csv", rows, ("a_A_over_b", "a_A", "gamma_A") + STUDY_COLUMNS)

    sr = np.linspace(*RATIO_RANGE_PAPER, n_stab)
    sg = np.linspace(GAMMA_A_RANGE_PAPER[0], GAMMA_A_MAX, n_stab)
    srows = _map_tasks([({"a_A": float(x * b), "gamma_A": float(g), "mu": mu}, True) for x in sr for g in sg], workers)
    for r in srows:
        r["a_A_over_b"] = r["a_A"] / b
        r["bistable"] = bool(np.isfinite(r["energy_barrier"]))
    stab_csv = _write(results_dir / "paper_fig10_stability.csv", srows,
                      ("a_A_over_b", "a_A", "gamma_A", "mu", "mu_crit", "theta_crit", "energy_barrier", "bistable"))
    by_ratio = {key: np.array([r[key] for r in srows]).reshape(n_stab, n_stab) for key in ("energy_barrier", "mu_crit")}
    stab = {"ratios": sr, "gammas": sg, "barrier": by_ratio["energy_barrier"], "mu_crit": by_ratio["mu_crit"]}

    hist, pts = _named(scene, "fig10", {p: ({"a_A": s["ratio"] * b, "gamma_A": s["gamma_A"]}, None)
                                        for p, s in S_POINTS_PAPER.items()})
    hist_csv = _write_histories(results_dir / "paper_fig10_histories.csv", hist)
    png = figures.figure_geometry(rows, hist, stab, S_POINTS_PAPER, figures_dir / "fig10_geometry.png", mu=mu,
                                  gamma_B=scene.params.gamma_B)
    return StudyResult("fig10", csv_path, png, rows, time.perf_counter() - t0, pts,
                       {"histories": hist_csv, "stability": stab_csv, "grid": (n_ratio, n_gamma), "n_stab": n_stab})


# -- Fig. 11: N ----------------------------------------------------------------------------------

QUICK_N = (1, 2)


def study_cells(N_values: Sequence[int] = tuple(range(N_RANGE_PAPER[0], N_RANGE_PAPER[1] + 1)), *, quick: bool = False,
                workers: int | None = None, progress: bool = False, results_dir: Path = RESULTS,
                figures_dir: Path = FIGURES) -> StudyResult:
    """Fig. 11: N = 1 .. 8 cells (2N DOF); the tip is vertex (2N,1)."""
    t0 = time.perf_counter()
    scene = _scene(quick=quick)
    if quick:
        N_values = QUICK_N
    rows = _sorted(_run_sweep(scene, points=[{"N": int(n)} for n in N_values], workers=workers, progress=progress), "N")
    csv_path = _write(results_dir / "paper_fig11_cells.csv", rows, ("N",) + STUDY_COLUMNS)
    png = figures.figure_cells(rows, figures_dir / "fig11_cells.png")
    return StudyResult("fig11", csv_path, png, rows, time.perf_counter() - t0)


# -- Fig. 12: nested-in / bulged-out ------------------------------------------------------------

#: the two configurations of Fig. 12 and their scenes
CONFIGURATIONS = {"nested-in": "paper-nominal", "bulged-out": "paper-bulged-out"}


def study_configurations(*, quick: bool = False, workers: int | None = None, progress: bool = False,
                         results_dir: Path = RESULTS, figures_dir: Path = FIGURES) -> StudyResult:
    """Fig. 12: paper-nominal (nested-in) against paper-bulged-out, tip x and y overlaid. Two runs in
    this process: `workers` and `progress` are accepted for the common signature of STUDIES."""
    t0 = time.perf_counter()
    hist, pts, titles = [], [], []
    for p, name in CONFIGURATIONS.items():
        scene = _scene(name, quick)
        r, row = simulate_point(scene, {}, study="fig12", point=p)
        row["parameters"] = f"scene={name}"
        hist.append((p, r)); pts.append(row)
        titles.append(f"{p} (theta0 = {scene.params.theta0 / DEG:.3g} deg, from "
                      f"{float(np.mean(scene.params.theta_init)) / DEG:.3g} deg)")
    rows = [{"configuration": p["point"], "scene": CONFIGURATIONS[p["point"]], **p} for p in pts]
    csv_path = _write(results_dir / "paper_fig12_configurations.csv", rows, ("configuration", "scene") + POINT_COLUMNS[3:-1])
    hist_csv = _write_histories(results_dir / "paper_fig12_histories.csv", hist)
    png = figures.figure_configurations(hist, figures_dir / "fig12_configurations.png",
                                        title="Fig. 12: " + " vs ".join(titles))
    return StudyResult("fig12", csv_path, png, rows, time.perf_counter() - t0, pts, {"histories": hist_csv})


STUDIES = {"fig7": study_lambda, "fig8": study_k_mu, "fig9": study_c0, "fig10": study_geometry,
           "fig11": study_cells, "fig12": study_configurations}


def named_points_csv(results: Iterable[StudyResult], path: Path = RESULTS / "paper_points.csv") -> Path:
    """The named points of `results` in one CSV (POINT_COLUMNS)."""
    return _write(path, [p for r in results for p in r.points], POINT_COLUMNS)


__all__ = ["STUDIES", "StudyResult", "study_lambda", "study_k_mu", "study_c0", "study_geometry", "study_cells",
           "study_configurations", "stability_k_mu", "simulate_point", "named_points_csv",
           "STUDY_COLUMNS", "POINT_COLUMNS", "STUDY_DIGITS"]
