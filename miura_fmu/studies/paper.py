"""The parameter studies of the paper's Section IV (Figs. 7-12): data and figures.

Each ``study_*`` function computes one study with the sweep API (`miura_fmu.studies.sweep.sweep`, local
processes on all cores), writes its tidy CSV (SI units: m, s, rad, J) and its PNG (mm, deg, mN/rad
and the paper's units for people), and returns a `StudyResult`::

    fig7  study_lambda     lambda = 2 .. 2e8 (log), P1..P6 histories     (rodas4 for lambda >= 1e6)
    fig8  study_k_mu       k = 5 .. 50 mN/rad x mu = 1 .. 50 maps, Q1/Q2, stability map
    fig9  study_c0         c0 = 0.001 .. 0.1 N s/rad (1 .. 100 kg mm/s), R1..R5 histories
    fig10 study_geometry   a_A/b = 0.5 .. 2 x gamma_A = 45 .. 74 deg maps, S1/S2, stability map (mu = 10)
    fig11 study_cells      N = 1 .. 8
    fig12 study_configurations  nested-in (paper-nominal) against bulged-out (paper-bulged-out)

``quick=True`` uses tiny grids and t_end = 2 s (for tests); the full grids are the defaults of
`benchmarks/reproduce_paper.py`. Named points (P, Q, R, S, the two configurations) are simulated
directly and collected in `NAMED_POINTS` rows (see `named_points_csv`).
"""
from __future__ import annotations

import csv
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from casadi_model.reference import R_POINTS_PAPER

from ..runtime import SolverOptions
from ..scenes import Scene, load_scene
from .sweep import sweep

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results"
FIGURES = ROOT / "docs" / "figures"

DEG = math.pi / 180
MM = 1e3  # m -> mm
#: the stiff solver of the large-lambda points (adaptive explicit DOPRI5 needs ~1e5+ steps there)
STIFF = SolverOptions("rodas4", rtol=1e-6, atol=1e-9)
STIFF_LAMBDA = 1e6
QUICK_T_END = 2.0

#: the columns of a study CSV after its parameter columns
STUDY_COLUMNS = ("settling_time_x", "settling_time_y", "overshoot_x", "overshoot_y_plus", "overshoot_y_minus",
                 "settled", "x_tip_final", "y_tip_final", "max_theta", "status", "message", "wall_time")
#: the columns of the named-points CSV
POINT_COLUMNS = ("study", "point", "method", "settling_time_x", "settling_time_y", "overshoot_x",
                 "overshoot_y_plus", "overshoot_y_minus", "x_tip_final", "y_tip_final", "max_theta_1",
                 "time_max_theta_1", "final_theta_1", "fold_through", "status", "wall_time", "parameters")

INDEX_LABELS = {
    "settling_time_x": r"$T_{s,x}$ (s)", "settling_time_y": r"$T_{s,y}$ (s)",
    "overshoot_x": r"$\hat{x}$ (mm)", "overshoot_y_plus": r"$\hat{y}_+$ (mm)",
    "overshoot_y_minus": r"$\hat{y}_-$ (mm)",
}
INDEXES = tuple(INDEX_LABELS)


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

def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (float, np.floating)):
        return "nan" if not math.isfinite(float(v)) else f"{float(v):.7g}"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return "" if v is None else str(v)


def write_csv(path: Path, rows: Sequence[Mapping], columns: Sequence[str]) -> Path:
    """A tidy CSV; floats with 7 significant digits (the studies' CSVs stay small)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([_fmt(r.get(c)) for c in columns])
    return path


def read_csv(path: Path) -> list[dict]:
    """Rows of a study CSV with numbers parsed (floats; `settled` as bool; text columns as text)."""
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            d: dict[str, Any] = {}
            for k, v in r.items():
                if k in ("settled", "fold_through", "bistable"):
                    d[k] = v == "True"
                else:
                    try:
                        d[k] = float(v)
                    except ValueError:
                        d[k] = v
            out.append(d)
    return out


def _run_sweep(scene: Scene, grid=None, points=None, *, workers=None, progress=False) -> list[dict]:
    res = sweep(scene, grid=grid, points=points, workers=workers, progress=progress)
    return list(res.rows)


def _scene(name: str = "paper-nominal", quick: bool = False) -> Scene:
    sc = load_scene(name)
    return sc.with_overrides({"t_end": QUICK_T_END}) if quick else sc


def simulate_point(scene: Scene, overrides: Mapping, *, study: str, point: str, solver: SolverOptions | None = None):
    """Simulate one named point; (SimulationResult, row of POINT_COLUMNS)."""
    from ..simulate import simulate

    sc = scene.with_overrides(dict(overrides))
    if solver is not None:
        sc = replace(sc, solver=solver)
    r = simulate(sc)
    th1 = r.theta[:, 0]
    k = int(np.nanargmax(np.abs(th1)))
    row = {"study": study, "point": point, "method": sc.solver.method, **{c: r.indexes[c] for c in INDEXES},
           "x_tip_final": float(r.tip_x[-1]), "y_tip_final": float(r.tip_y[-1]),
           "max_theta_1": float(th1[k]), "time_max_theta_1": float(r.t[k]), "final_theta_1": float(th1[-1]),
           "fold_through": any(e["kind"] == "fold_through" for e in r.events),
           "status": "success" if r.success else "failure", "wall_time": r.wall_time,
           "parameters": " ".join(f"{n}={v:.6g}" for n, v in overrides.items())}
    return r, row


def _history_rows(results: Sequence[tuple[str, Any]], step: float = 0.01) -> tuple[list[dict], list[str]]:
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
    return rows, cols


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plot_histories(ax_x, ax_y, results: Sequence[tuple[str, Any]], *, label_fmt=None):
    """Tip x and y (mm) of named points, with Ts (dashed verticals)."""
    import matplotlib.pyplot as plt

    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, (name, r) in enumerate(results):
        c = colors[j % len(colors)]
        lab = label_fmt(name, r) if label_fmt else name
        ax_x.plot(r.t, r.tip_x * MM, color=c, lw=1.0, label=lab)
        ax_y.plot(r.t, r.tip_y * MM, color=c, lw=1.0, label=lab)
        for ax, key in ((ax_x, "settling_time_x"), (ax_y, "settling_time_y")):
            ts = r.indexes[key]
            if math.isfinite(ts) and ts > 0:
                ax.axvline(ts, color=c, ls="--", lw=0.7)
    ax_x.set_xlabel("t (s)"); ax_x.set_ylabel("x of vertex (2N,1) (mm)")
    ax_y.set_xlabel("t (s)"); ax_y.set_ylabel("y of vertex (2N,1) (mm)")
    for ax in (ax_x, ax_y):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")


def _sorted(rows: list[dict], *keys: str) -> list[dict]:
    return sorted(rows, key=lambda r: tuple(float(r[k]) for k in keys))


def _col(rows, key, scale=1.0) -> np.ndarray:
    return np.array([float(r[key]) if r.get(key) not in (None, "") else np.nan for r in rows]) * scale


# -- Fig. 7: lambda -------------------------------------------------------------------------------

P_POINTS = {"P1": 2.0, "P2": 89.3, "P3": 890.0, "P4": 1.2e4, "P5": 2e7, "P6": 2e8}


def study_lambda(n: int = 50, *, quick: bool = False, workers: int | None = None, progress: bool = False,
                 results_dir: Path = RESULTS, figures_dir: Path = FIGURES) -> StudyResult:
    """Fig. 7: lambda = 2 .. 2e8 (geomspace with n points, plus P1..P6); rodas4 for lambda >= 1e6."""
    t0 = time.perf_counter()
    scene = _scene(quick=quick)
    lams = sorted(set(np.geomspace(2.0, 2e8, n).tolist()) | set(P_POINTS.values()))
    if quick:
        lams = [2.0, 2e4, 2e7]
    soft = [{"lambda": v} for v in lams if v < STIFF_LAMBDA]
    stiff = [{"lambda": v} for v in lams if v >= STIFF_LAMBDA]
    rows = []
    if soft:
        rows += [{**r, "method": scene.solver.method} for r in _run_sweep(scene, points=soft, workers=workers, progress=progress)]
    if stiff:
        rows += [{**r, "method": STIFF.method} for r in
                 _run_sweep(replace(scene, solver=STIFF), points=stiff, workers=workers, progress=progress)]
    rows = _sorted(rows, "lambda")
    csv_path = write_csv(results_dir / "paper_fig7_lambda.csv", rows, ("lambda", "method") + STUDY_COLUMNS)

    named = {"P1": 2.0, "P4": 1.2e4, "P5": 2e7} if quick else P_POINTS
    hist, pts = [], []
    for p, lam in named.items():
        r, row = simulate_point(scene, {"lambda": lam}, study="fig7", point=p,
                                solver=STIFF if lam >= STIFF_LAMBDA else None)
        hist.append((p, r)); pts.append(row)
    hrows, hcols = _history_rows(hist)
    hist_csv = write_csv(results_dir / "paper_fig7_histories.csv", hrows, hcols)

    plt = _plt()
    fig, ax = plt.subplots(2, 2, figsize=(12, 8.5))
    lam = _col(rows, "lambda")
    a = ax[0, 0]
    a.semilogx(lam, _col(rows, "settling_time_x"), "o-", ms=3, label=r"$T_{s,x}$")
    a.semilogx(lam, _col(rows, "settling_time_y"), "s-", ms=3, label=r"$T_{s,y}$")
    a.set_xlabel(r"$\lambda = k^*/(k \cdot 1\,\mathrm{mm})$"); a.set_ylabel("settling time (s)")
    b = ax[0, 1]
    b.semilogx(lam, _col(rows, "overshoot_x", MM), "o-", ms=3, label=r"$\hat{x}$")
    b.semilogx(lam, _col(rows, "overshoot_y_plus", MM), "s-", ms=3, label=r"$\hat{y}_+$")
    b.semilogx(lam, _col(rows, "overshoot_y_minus", MM), "^-", ms=3, label=r"$\hat{y}_-$")
    b.set_xlabel(r"$\lambda$"); b.set_ylabel("overshoot (mm)")
    for axx in (a, b):
        axx.axvspan(STIFF_LAMBDA, 3e8, color="0.9", zorder=0)
        for p, v in P_POINTS.items():
            axx.axvline(v, color="0.5", lw=0.6, ls=":")
            axx.text(v, 1.0, p, transform=axx.get_xaxis_transform(), ha="center", va="bottom", fontsize=8)
        axx.grid(alpha=0.3); axx.legend(fontsize=8)
    a.text(0.99, 0.02, "shaded: rodas4 (rtol 1e-6)", transform=a.transAxes, ha="right", fontsize=7)
    _plot_histories(ax[1, 0], ax[1, 1], hist, label_fmt=lambda p, r: f"{p} (lambda={named[p]:.3g})")
    fig.suptitle("Fig. 7: effect of the additional stiffness k* = lambda k (1 mm); N = 6, Tables 1-2")
    fig.tight_layout()
    png = figures_dir / "fig7_lambda.png"
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110); plt.close(fig)
    return StudyResult("fig7", csv_path, png, rows, time.perf_counter() - t0, pts, {"histories": hist_csv})


# -- Fig. 8: k x mu, stability ------------------------------------------------------------------

Q_POINTS = {"Q1": {"k": 0.006, "mu": 6.0}, "Q2": {"k": 0.04, "mu": 40.0}}
FIG8_REUSE = RESULTS / "fig8_46x50.csv"


def _barrier_task(args):
    from casadi_model.params import TubeParameters
    from casadi_model.stability import critical_mu, energy_barrier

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


def stability_k_mu(k_values: Sequence[float], mu_values: Sequence[float], *, k_ref: float = 0.02,
                   check: Iterable[tuple[float, float]] = (), workers: int | None = None) -> dict:
    """Energy barrier (J) over k x mu. V is proportional to k (every crease term has the factor k),
    so the barrier is computed along mu at k_ref and scaled by k / k_ref; `check` (k, mu) pairs are
    also computed directly and returned as (k, mu, direct, scaled)."""
    from casadi_model.params import TubeParameters
    from casadi_model.stability import critical_mu

    line = _map_tasks([({"k": k_ref, "mu": float(m)}, False) for m in mu_values], workers)
    b_ref = np.array([r["energy_barrier"] for r in line])
    B = np.outer(np.asarray(k_values) / k_ref, b_ref)  # (n_k, n_mu)
    mu_c, th_c = critical_mu(TubeParameters())
    checks = []
    direct = _map_tasks([({"k": float(k), "mu": float(m)}, False) for k, m in check], workers)
    for (k, m), d in zip(check, direct):
        ref = _map_tasks([({"k": k_ref, "mu": float(m)}, False)], 1)[0]["energy_barrier"]
        checks.append((k, m, d["energy_barrier"], ref * k / k_ref))
    return {"k": np.asarray(k_values), "mu": np.asarray(mu_values), "barrier": B, "barrier_ref": b_ref,
            "k_ref": k_ref, "mu_crit": mu_c, "theta_crit": th_c, "checks": checks}


def study_k_mu(n_k: int = 19, n_mu: int = 25, *, quick: bool = False, reuse: Path | None = FIG8_REUSE,
               n_stab_mu: int = 50, workers: int | None = None, progress: bool = False,
               results_dir: Path = RESULTS, figures_dir: Path = FIGURES) -> StudyResult:
    """Fig. 8: index maps over k (N/rad) x mu, Q1/Q2 histories, stability map.

    If `reuse` (a `miura sweep` CSV over k, mu of the paper-nominal scene, e.g. the 46 x 50 one of
    benchmarks/sweep_fig8.py) exists and not `quick`, its rows are used instead of a new sweep."""
    t0 = time.perf_counter()
    scene = _scene(quick=quick)
    source = "sweep"
    if quick:
        n_k, n_mu, n_stab_mu = 3, 3, 4
    if not quick and reuse is not None and Path(reuse).exists():
        from .sweep import parse_row, read_results

        rows = [parse_row(r) for r in read_results(reuse)]
        source = str(Path(reuse).relative_to(ROOT)) if Path(reuse).is_relative_to(ROOT) else str(reuse)
    else:
        grid = {"k": np.linspace(0.005, 0.05, n_k).tolist(), "mu": np.linspace(1.0, 50.0, n_mu).tolist()}
        rows = _run_sweep(scene, grid=grid, workers=workers, progress=progress)
    rows = _sorted(rows, "k", "mu")
    csv_path = write_csv(results_dir / "paper_fig8_k_mu.csv", rows, ("k", "mu") + STUDY_COLUMNS)
    ks = np.unique(_col(rows, "k")); mus = np.unique(_col(rows, "mu"))

    # stability: uniform-state energy landscape (casadi_model.stability)
    stab_k = np.linspace(0.005, 0.05, 10 if not quick else 3)
    stab_mu = np.linspace(1.0, 50.0, n_stab_mu) if not quick else np.array([5.0, 20.0])
    check = [(0.005, 20.0), (0.05, 40.0)] if not quick else [(0.05, 20.0)]
    st = stability_k_mu(stab_k, stab_mu, check=check, workers=workers)
    srows = [{"k": float(k), "mu": float(m), "energy_barrier": float(st["barrier"][i, j]),
              "bistable": bool(np.isfinite(st["barrier"][i, j]))}
             for i, k in enumerate(stab_k) for j, m in enumerate(stab_mu)]
    stab_csv = write_csv(results_dir / "paper_fig8_stability.csv", srows, ("k", "mu", "energy_barrier", "bistable"))

    hist, pts = [], []
    for p, ov in Q_POINTS.items():
        r, row = simulate_point(scene, ov, study="fig8", point=p)
        hist.append((p, r)); pts.append(row)
    hrows, hcols = _history_rows(hist)
    hist_csv = write_csv(results_dir / "paper_fig8_histories.csv", hrows, hcols)

    plt = _plt()
    fig, axs = plt.subplots(2, 4, figsize=(19, 9))
    K, MU = np.meshgrid(ks, mus, indexing="ij")
    lut = {(round(float(r["k"]), 12), round(float(r["mu"]), 12)): r for r in rows}
    for a, key in zip(axs.flat[:5], INDEXES):
        Z = np.array([[float(lut.get((round(float(k), 12), round(float(m), 12)), {}).get(key, np.nan)) for m in mus]
                      for k in ks])
        Z = Z * (MM if key.startswith("overshoot") else 1.0)
        if len(ks) >= 2 and len(mus) >= 2:
            cs = a.contourf(MU, K * 1e3, Z, levels=20, cmap="viridis")
            fig.colorbar(cs, ax=a)
        for p, ov in Q_POINTS.items():
            a.plot(ov["mu"], ov["k"] * 1e3, "r*", ms=10); a.annotate(p, (ov["mu"], ov["k"] * 1e3), color="r",
                                                                       xytext=(4, 4), textcoords="offset points")
        a.set_xlabel(r"$\mu$"); a.set_ylabel("k (mN/rad)"); a.set_title(INDEX_LABELS[key])
    _plot_histories(axs[1, 1], axs[1, 2], hist,
                    label_fmt=lambda p, r: f"{p}: Ts,x={r.indexes['settling_time_x']:.2f} s, "
                                           f"Ts,y={r.indexes['settling_time_y']:.2f} s")
    a = axs[1, 3]
    B = st["barrier"]
    SK, SM = np.meshgrid(stab_k, stab_mu, indexing="ij")
    if np.isfinite(B).sum() >= 4 and len(stab_k) >= 2:
        cs = a.contour(SM, SK * 1e3, np.where(np.isfinite(B), B * 1e3, np.nan), levels=10, cmap="plasma")
        a.clabel(cs, fontsize=7, fmt="%.0f")
    a.axvspan(stab_mu.min(), st["mu_crit"], color="0.85")
    a.axvline(st["mu_crit"], color="k", lw=0.8)
    a.text(st["mu_crit"] / 2 + 0.5, stab_k.mean() * 1e3, f"monostable\n(mu < {st['mu_crit']:.2f})", ha="center",
           fontsize=8)
    a.set_xlim(stab_mu.min(), stab_mu.max())
    a.set_xlabel(r"$\mu$"); a.set_ylabel("k (mN/rad)")
    a.set_title("stability: energy barrier (mJ), N = 6")
    fig.suptitle(f"Fig. 8: crease stiffness k and ratio mu (grid {len(ks)} x {len(mus)}; source: {source})")
    fig.tight_layout()
    png = figures_dir / "fig8_k_mu.png"
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=100); plt.close(fig)
    return StudyResult("fig8", csv_path, png, rows, time.perf_counter() - t0, pts,
                       {"histories": hist_csv, "stability": stab_csv, "mu_crit": st["mu_crit"],
                        "theta_crit": st["theta_crit"], "checks": st["checks"], "source": source,
                        "grid": (len(ks), len(mus))})


# -- Fig. 9: c0 ----------------------------------------------------------------------------------

R_POINTS = R_POINTS_PAPER   # N s/rad (1, 5, 24.92, 50, 100 kg mm/s)


def study_c0(n: int = 40, *, quick: bool = False, workers: int | None = None, progress: bool = False,
             results_dir: Path = RESULTS, figures_dir: Path = FIGURES) -> StudyResult:
    """Fig. 9: c0 = 0.001 .. 0.1 N s/rad (geomspace, plus R1..R5 and the paper's valley 0.02302)."""
    t0 = time.perf_counter()
    scene = _scene(quick=quick)
    # plus a fine stretch around the valley of Ts,x and the onset of zero overshoot (critical damping)
    fine = np.linspace(0.018, 0.026, 17).tolist() if n >= 10 else []
    cs = sorted(set(np.geomspace(0.001, 0.1, n).tolist()) | set(R_POINTS.values()) | {0.02302} | set(fine))
    if quick:
        cs = [0.001, 0.005, 0.02]
    rows = _sorted(_run_sweep(scene, points=[{"c0": c} for c in cs], workers=workers, progress=progress), "c0")
    csv_path = write_csv(results_dir / "paper_fig9_c0.csv", rows, ("c0",) + STUDY_COLUMNS)
    named = {"R1": 0.001, "R3": 0.02492} if quick else R_POINTS
    hist, pts = [], []
    for p, c in named.items():
        r, row = simulate_point(scene, {"c0": c}, study="fig9", point=p)
        hist.append((p, r)); pts.append(row)
    hrows, hcols = _history_rows(hist)
    hist_csv = write_csv(results_dir / "paper_fig9_histories.csv", hrows, hcols)

    plt = _plt()
    fig, ax = plt.subplots(2, 2, figsize=(12, 8.5))
    c = _col(rows, "c0") * 1e3  # kg mm/s (paper units)
    a = ax[0, 0]
    a.semilogx(c, _col(rows, "settling_time_x"), "o-", ms=3, label=r"$T_{s,x}$")
    a.semilogx(c, _col(rows, "settling_time_y"), "s-", ms=3, label=r"$T_{s,y}$")
    a.set_ylabel("settling time (s)")
    b = ax[0, 1]
    b.semilogx(c, _col(rows, "overshoot_x", MM), "o-", ms=3, label=r"$\hat{x}$")
    b.semilogx(c, _col(rows, "overshoot_y_plus", MM), "s-", ms=3, label=r"$\hat{y}_+$")
    b.semilogx(c, _col(rows, "overshoot_y_minus", MM), "^-", ms=3, label=r"$\hat{y}_-$")
    b.set_ylabel("overshoot (mm)")
    for axx in (a, b):
        axx.set_xlabel(r"$c_0$ (kg mm/s = mN s/rad)")
        for p, v in R_POINTS.items():
            axx.axvline(v * 1e3, color="0.5", lw=0.6, ls=":")
            axx.text(v * 1e3, 1.0, p, transform=axx.get_xaxis_transform(), ha="center", va="bottom", fontsize=8)
        axx.grid(alpha=0.3); axx.legend(fontsize=8)
    _plot_histories(ax[1, 0], ax[1, 1], hist, label_fmt=lambda p, r: f"{p} (c0={named[p] * 1e3:.4g} kg mm/s)")
    fig.suptitle("Fig. 9: effect of the damping coefficient c0; N = 6, Tables 1-2")
    fig.tight_layout()
    png = figures_dir / "fig9_c0.png"
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110); plt.close(fig)
    return StudyResult("fig9", csv_path, png, rows, time.perf_counter() - t0, pts, {"histories": hist_csv})


# -- Fig. 10: a_A/b x gamma_A ---------------------------------------------------------------------

S_POINTS = {"S1": {"gamma_A": 0.92, "ratio": 1.5}, "S2": {"gamma_A": 1.3, "ratio": 0.8}}
GAMMA_A_MAX = 74.5 * DEG   # gamma_A must stay below gamma_B = 75 deg (S2 = 1.3 rad = 74.48 deg is inside)


def study_geometry(n_ratio: int = 25, n_gamma: int = 25, *, n_stab: int = 12, quick: bool = False,
                   workers: int | None = None, progress: bool = False,
                   results_dir: Path = RESULTS, figures_dir: Path = FIGURES) -> StudyResult:
    """Fig. 10: a_A/b = 0.5 .. 2 x gamma_A = 45 .. 74 deg (b, gamma_B of Table 1), S1/S2, stability at mu = 10."""
    t0 = time.perf_counter()
    scene = _scene(quick=quick)
    b = scene.params.b
    if quick:
        n_ratio, n_gamma, n_stab = 2, 2, 2
    ratios = np.linspace(0.5, 2.0, n_ratio)
    gammas = np.linspace(45 * DEG, GAMMA_A_MAX, n_gamma)
    grid = {"a_A": (ratios * b).tolist(), "gamma_A": gammas.tolist()}
    rows = _run_sweep(scene, grid=grid, workers=workers, progress=progress)
    for r in rows:
        r["a_A_over_b"] = float(r["a_A"]) / b
    rows = _sorted(rows, "a_A_over_b", "gamma_A")
    csv_path = write_csv(results_dir / "paper_fig10_geometry.csv", rows, ("a_A_over_b", "a_A", "gamma_A") + STUDY_COLUMNS)

    sr = np.linspace(0.5, 2.0, n_stab); sg = np.linspace(45 * DEG, GAMMA_A_MAX, n_stab)
    tasks = [({"a_A": float(x * b), "gamma_A": float(g), "mu": scene.params.mu}, True) for x in sr for g in sg]
    srows = _map_tasks(tasks, workers)
    for r in srows:
        r["a_A_over_b"] = r["a_A"] / b
        r["bistable"] = bool(np.isfinite(r["energy_barrier"]))
    stab_csv = write_csv(results_dir / "paper_fig10_stability.csv", srows,
                         ("a_A_over_b", "a_A", "gamma_A", "mu", "mu_crit", "theta_crit", "energy_barrier", "bistable"))

    hist, pts = [], []
    for p, s in S_POINTS.items():
        r, row = simulate_point(scene, {"a_A": s["ratio"] * b, "gamma_A": s["gamma_A"]}, study="fig10", point=p)
        hist.append((p, r)); pts.append(row)
    hrows, hcols = _history_rows(hist)
    hist_csv = write_csv(results_dir / "paper_fig10_histories.csv", hrows, hcols)

    plt = _plt()
    fig, axs = plt.subplots(2, 4, figsize=(19, 9))
    G, R = np.meshgrid(gammas, ratios, indexing="xy")
    lut = {(round(float(r["a_A_over_b"]), 9), round(float(r["gamma_A"]), 9)): r for r in rows}
    for a, key in zip(axs.flat[:5], INDEXES):
        Z = np.array([[float(lut.get((round(float(x), 9), round(float(g), 9)), {}).get(key, np.nan)) for g in gammas]
                      for x in ratios])
        Z = Z * (MM if key.startswith("overshoot") else 1.0)
        if n_ratio >= 2 and n_gamma >= 2:
            cs = a.contourf(gammas, ratios, Z, levels=20, cmap="viridis")
            fig.colorbar(cs, ax=a)
        for p, s in S_POINTS.items():
            a.plot(s["gamma_A"], s["ratio"], "r*", ms=10)
            a.annotate(p, (s["gamma_A"], s["ratio"]), color="r", xytext=(4, 4), textcoords="offset points")
        a.plot(0.925, 1.36, "wx", ms=8)
        a.set_xlabel(r"$\gamma_A$ (rad)"); a.set_ylabel(r"$a_A/b$"); a.set_title(INDEX_LABELS[key])
    axs[0, 2].annotate("paper: peak", (0.925, 1.36), color="w", xytext=(4, -12), textcoords="offset points", fontsize=7)
    _plot_histories(axs[1, 1], axs[1, 2], hist,
                    label_fmt=lambda p, r: f"{p}: Ts,x={r.indexes['settling_time_x']:.2f} s, "
                                           f"Ts,y={r.indexes['settling_time_y']:.2f} s")
    a = axs[1, 3]
    Bm = np.array([[r["energy_barrier"] for r in srows[i * n_stab:(i + 1) * n_stab]] for i in range(n_stab)])
    MC = np.array([[r["mu_crit"] for r in srows[i * n_stab:(i + 1) * n_stab]] for i in range(n_stab)])
    if n_stab >= 2:
        mono = ~np.isfinite(Bm)
        a.contourf(sg, sr, mono.astype(float), levels=[0.5, 1.5], colors=["0.85"])
        if np.isfinite(Bm).sum() >= 4:
            cs = a.contour(sg, sr, np.where(np.isfinite(Bm), Bm * 1e3, np.nan), levels=8, cmap="plasma")
            a.clabel(cs, fontsize=7, fmt="%.1f")
        if np.isfinite(MC).sum() >= 4:
            a.contour(sg, sr, MC, levels=[scene.params.mu], colors="k", linewidths=0.8)
    for p, s in S_POINTS.items():
        a.plot(s["gamma_A"], s["ratio"], "r*", ms=10)
        a.annotate(p, (s["gamma_A"], s["ratio"]), color="r", xytext=(4, 4), textcoords="offset points")
    a.set_xlabel(r"$\gamma_A$ (rad)"); a.set_ylabel(r"$a_A/b$")
    a.set_title(f"stability, mu = {scene.params.mu:g}: grey monostable,\nblack mu_crit = {scene.params.mu:g}, barrier (mJ)", fontsize=10)
    fig.suptitle(f"Fig. 10: geometry a_A/b x gamma_A (grid {n_ratio} x {n_gamma}; gamma_A = 45 .. 74.5 deg < gamma_B = 75 deg; "
                 "x: the paper's x-hat peak)")
    fig.tight_layout()
    png = figures_dir / "fig10_geometry.png"
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=100); plt.close(fig)
    return StudyResult("fig10", csv_path, png, rows, time.perf_counter() - t0, pts,
                       {"histories": hist_csv, "stability": stab_csv, "grid": (n_ratio, n_gamma), "n_stab": n_stab})


# -- Fig. 11: N ----------------------------------------------------------------------------------

def study_cells(N_values: Sequence[int] = tuple(range(1, 9)), *, quick: bool = False, workers: int | None = None,
                progress: bool = False, results_dir: Path = RESULTS, figures_dir: Path = FIGURES) -> StudyResult:
    """Fig. 11: N = 1 .. 8 cells (2N DOF); the tip is vertex (2N,1)."""
    t0 = time.perf_counter()
    scene = _scene(quick=quick)
    if quick:
        N_values = (1, 2)
    rows = _sorted(_run_sweep(scene, points=[{"N": int(n)} for n in N_values], workers=workers, progress=progress), "N")
    csv_path = write_csv(results_dir / "paper_fig11_cells.csv", rows, ("N",) + STUDY_COLUMNS)
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    N = _col(rows, "N")
    ax[0].plot(N, _col(rows, "settling_time_x"), "o-", label=r"$T_{s,x}$")
    ax[0].plot(N, _col(rows, "settling_time_y"), "s-", label=r"$T_{s,y}$")
    ax[0].set_ylabel("settling time (s)")
    ax[1].plot(N, _col(rows, "overshoot_x", MM), "o-", label=r"$\hat{x}$")
    ax[1].plot(N, _col(rows, "overshoot_y_plus", MM), "s-", label=r"$\hat{y}_+$")
    ax[1].plot(N, _col(rows, "overshoot_y_minus", MM), "^-", label=r"$\hat{y}_-$")
    ax[1].set_ylabel("overshoot (mm)")
    for a in ax:
        a.set_xlabel("number of cells N"); a.grid(alpha=0.3); a.legend(fontsize=8)
    fig.suptitle("Fig. 11: effect of the number of cells N (Tables 1-2)")
    fig.tight_layout()
    png = figures_dir / "fig11_cells.png"
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110); plt.close(fig)
    return StudyResult("fig11", csv_path, png, rows, time.perf_counter() - t0)


# -- Fig. 12: nested-in / bulged-out ------------------------------------------------------------

def study_configurations(*, quick: bool = False, results_dir: Path = RESULTS, figures_dir: Path = FIGURES,
                         **_ignored) -> StudyResult:
    """Fig. 12: paper-nominal (nested-in) against paper-bulged-out, tip x and y overlaid."""
    t0 = time.perf_counter()
    hist, pts = [], []
    for p, name in (("nested-in", "paper-nominal"), ("bulged-out", "paper-bulged-out")):
        r, row = simulate_point(_scene(name, quick), {}, study="fig12", point=p)
        row["parameters"] = f"scene={name}"
        hist.append((p, r)); pts.append(row)
    rows = [{"configuration": p["point"], "scene": p["parameters"].split("=")[1], **p} for p in pts]
    csv_path = write_csv(results_dir / "paper_fig12_configurations.csv", rows,
                         ("configuration", "scene") + POINT_COLUMNS[3:-1])
    hrows, hcols = _history_rows(hist)
    hist_csv = write_csv(results_dir / "paper_fig12_histories.csv", hrows, hcols)
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    _plot_histories(ax[0], ax[1], hist, label_fmt=lambda p, r: (
        f"{p}: Ts,x={r.indexes['settling_time_x']:.3f} s, x^={r.indexes['overshoot_x'] * MM:.1f} mm, "
        f"Ts,y={r.indexes['settling_time_y']:.3f} s"))
    fig.suptitle("Fig. 12: nested-in (theta0 = 60 deg, from 86.4 deg) vs bulged-out (-60 deg, from -86.4 deg)")
    fig.tight_layout()
    png = figures_dir / "fig12_configurations.png"
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110); plt.close(fig)
    return StudyResult("fig12", csv_path, png, rows, time.perf_counter() - t0, pts, {"histories": hist_csv})


STUDIES = {"fig7": study_lambda, "fig8": study_k_mu, "fig9": study_c0, "fig10": study_geometry,
           "fig11": study_cells, "fig12": study_configurations}


def named_points_csv(results: Iterable[StudyResult], path: Path = RESULTS / "paper_points.csv") -> Path:
    return write_csv(path, [p for r in results for p in r.points], POINT_COLUMNS)


__all__ = ["STUDIES", "StudyResult", "study_lambda", "study_k_mu", "study_c0", "study_geometry", "study_cells",
           "study_configurations", "stability_k_mu", "simulate_point", "named_points_csv", "read_csv", "write_csv",
           "STUDY_COLUMNS", "POINT_COLUMNS", "P_POINTS", "Q_POINTS", "R_POINTS", "S_POINTS"]
