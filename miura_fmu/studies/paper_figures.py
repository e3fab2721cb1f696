"""The figures of the paper studies (Figs. 7-12), drawn from what `miura_fmu.studies.paper` computed.

Each ``figure_*`` function takes the study's rows (SI units), its named-point histories
``[(name, SimulationResult), ...]`` and what else it shows, and writes one PNG in the units people
read (mm, deg, mN/rad and the paper's kg mm/s for c0). The paper's points (P, Q, R, S) and its
x-hat peak of Fig. 10 are marked from `miura_fmu.reference`.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from miura_fmu.reference import P_POINTS_PAPER, R_POINTS_PAPER, XHAT_PEAK_PAPER
from ..indexes import INDEX_NAMES
from ..plots import pyplot
from ..tables import column

MM = 1e3        # m -> mm
MN = 1e3        # N/rad -> mN/rad (k), N s/rad -> kg mm/s (c0): the paper's units
DEG = math.pi / 180
#: the label of each index on the figures
INDEX_LABELS = dict(zip(INDEX_NAMES, (r"$T_{s,x}$ (s)", r"$T_{s,y}$ (s)", r"$\hat{x}$ (mm)", r"$\hat{y}_+$ (mm)",
                                      r"$\hat{y}_-$ (mm)")))
#: significant digits of the keys that place a row on a map's grid
MAP_KEY_DIGITS = 9
#: where the name of a marked value stands above the axes (axes fraction)
LABEL_ABOVE = 1.0
#: resolution of the map figures (Figs. 8, 10) and of the others (dpi)
MAP_DPI, DPI = 100, 110

History = Sequence[tuple[str, Any]]


def _save(fig, path: Path, dpi: int) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def _ts_label(p: str, r) -> str:
    return f"{p}: Ts,x={r.indexes['settling_time_x']:.2f} s, Ts,y={r.indexes['settling_time_y']:.2f} s"


def plot_histories(ax_x, ax_y, results: History, *, label_fmt: Callable | None = None) -> None:
    """Tip x and y (mm) of named points, with Ts (dashed verticals)."""
    colors = pyplot().rcParams["axes.prop_cycle"].by_key()["color"]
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


def _index_curves(a, b, x: np.ndarray, rows: Sequence[Mapping], *, log: bool, ms: float | None) -> None:
    """Settling times on `a`, overshoots (mm) on `b`, over x."""
    kw = {} if ms is None else {"ms": ms}
    for ax, keys in ((a, INDEX_NAMES[:2]), (b, INDEX_NAMES[2:])):
        plot = ax.semilogx if log else ax.plot
        for key, marker in zip(keys, ("o-", "s-", "^-")):
            plot(x, column(rows, key, MM if key.startswith("overshoot") else 1.0), marker, **kw,
                 label=INDEX_LABELS[key].split(" (")[0])
    a.set_ylabel("settling time (s)")
    b.set_ylabel("overshoot (mm)")


def _mark_values(axes, values: Mapping[str, float], scale: float = 1.0) -> None:
    """Dotted verticals at the paper's named values, with their names above the axes."""
    for ax in axes:
        for p, v in values.items():
            ax.axvline(v * scale, color="0.5", lw=0.6, ls=":")
            ax.text(v * scale, LABEL_ABOVE, p, transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=8)
        ax.grid(alpha=0.3); ax.legend(fontsize=8)


def _mark_points(ax, points: Mapping[str, tuple[float, float]]) -> None:
    for p, (x, y) in points.items():
        ax.plot(x, y, "r*", ms=10)
        ax.annotate(p, (x, y), color="r", xytext=(4, 4), textcoords="offset points")


def _index_maps(fig, axes, rows: Sequence[Mapping], x: tuple[str, np.ndarray, float], y: tuple[str, np.ndarray, float],
                points: Mapping[str, tuple[float, float]]) -> None:
    """One filled contour map per index over the grid x values x y values; (column, values, plot scale) each."""
    (xk, xs, xsc), (yk, ys, ysc) = x, y

    def key(a, b):
        return float(f"{float(a):.{MAP_KEY_DIGITS}g}"), float(f"{float(b):.{MAP_KEY_DIGITS}g}")

    lut = {key(r[xk], r[yk]): r for r in rows}
    for a, name in zip(axes, INDEX_NAMES):
        Z = np.array([[float(lut.get(key(u, v), {}).get(name, np.nan)) for u in xs] for v in ys])
        Z = Z * (MM if name.startswith("overshoot") else 1.0)
        if len(xs) >= 2 and len(ys) >= 2:
            cs = a.contourf(np.asarray(xs) * xsc, np.asarray(ys) * ysc, Z, levels=20, cmap="viridis")
            fig.colorbar(cs, ax=a)
        _mark_points(a, points)
        a.set_title(INDEX_LABELS[name])


# -- the figures -----------------------------------------------------------------------------------

def figure_lambda(rows: Sequence[Mapping], hist: History, named: Mapping[str, float], path: Path, *,
                  stiff_lambda: float, stiff_label: str) -> Path:
    """Fig. 7: indexes over lambda (log), the points P1..P6, the tip histories of `named`."""
    plt = pyplot()
    fig, ax = plt.subplots(2, 2, figsize=(12, 8.5))
    a, b = ax[0]
    _index_curves(a, b, column(rows, "lambda"), rows, log=True, ms=3)
    a.set_xlabel(r"$\lambda = k^*/(k \cdot 1\,\mathrm{mm})$"); b.set_xlabel(r"$\lambda$")
    _mark_values((a, b), P_POINTS_PAPER)
    for axx in (a, b):  # shade from stiff_lambda to the right edge
        hi = axx.get_xlim()[1]
        axx.axvspan(stiff_lambda, hi, color="0.9", zorder=0)
        axx.set_xlim(right=hi)
    a.text(0.99, 0.02, f"shaded: {stiff_label}", transform=a.transAxes, ha="right", fontsize=7)
    plot_histories(ax[1, 0], ax[1, 1], hist, label_fmt=lambda p, r: f"{p} (lambda={named[p]:.3g})")
    fig.suptitle("Fig. 7: effect of the additional stiffness k* = lambda k (1 mm); N = 6, Tables 1-2")
    return _save(fig, path, DPI)


def figure_k_mu(rows: Sequence[Mapping], hist: History, stability: Mapping, points: Mapping[str, Mapping],
                path: Path, *, source: str) -> Path:
    """Fig. 8: index maps over mu x k, the Q points, their histories, the stability map (`stability_k_mu`)."""
    plt = pyplot()
    ks, mus = np.unique(column(rows, "k")), np.unique(column(rows, "mu"))
    fig, axs = plt.subplots(2, 4, figsize=(19, 9))
    marks = {p: (v["mu"], v["k"] * MN) for p, v in points.items()}
    _index_maps(fig, axs.flat[:5], rows, ("mu", mus, 1.0), ("k", ks, MN), marks)
    for a in axs.flat[:5]:
        a.set_xlabel(r"$\mu$"); a.set_ylabel("k (mN/rad)")
    plot_histories(axs[1, 1], axs[1, 2], hist, label_fmt=_ts_label)
    a = axs[1, 3]
    st = stability
    B, stab_k, stab_mu = st["barrier"], st["k"], st["mu"]
    SK, SM = np.meshgrid(stab_k, stab_mu, indexing="ij")
    if np.isfinite(B).sum() >= 4 and len(stab_k) >= 2:
        cs = a.contour(SM, SK * MN, np.where(np.isfinite(B), B * 1e3, np.nan), levels=10, cmap="plasma")
        a.clabel(cs, fontsize=7, fmt="%.0f")
    a.axvspan(stab_mu.min(), st["mu_crit"], color="0.85")
    a.axvline(st["mu_crit"], color="k", lw=0.8)
    a.text(st["mu_crit"] / 2 + 0.5, stab_k.mean() * MN, f"monostable\n(mu < {st['mu_crit']:.2f})", ha="center",
           fontsize=8)
    a.set_xlim(stab_mu.min(), stab_mu.max())
    a.set_xlabel(r"$\mu$"); a.set_ylabel("k (mN/rad)")
    a.set_title("stability: energy barrier (mJ), N = 6")
    fig.suptitle(f"Fig. 8: crease stiffness k and ratio mu (grid {len(ks)} x {len(mus)}; source: {source})")
    return _save(fig, path, MAP_DPI)


def figure_c0(rows: Sequence[Mapping], hist: History, named: Mapping[str, float], path: Path) -> Path:
    """Fig. 9: indexes over c0 (log, kg mm/s), the points R1..R5, the tip histories of `named`."""
    plt = pyplot()
    fig, ax = plt.subplots(2, 2, figsize=(12, 8.5))
    a, b = ax[0]
    _index_curves(a, b, column(rows, "c0", MN), rows, log=True, ms=3)
    for axx in (a, b):
        axx.set_xlabel(r"$c_0$ (kg mm/s = mN s/rad)")
    _mark_values((a, b), R_POINTS_PAPER, MN)
    plot_histories(ax[1, 0], ax[1, 1], hist, label_fmt=lambda p, r: f"{p} (c0={named[p] * MN:.4g} kg mm/s)")
    fig.suptitle("Fig. 9: effect of the damping coefficient c0; N = 6, Tables 1-2")
    return _save(fig, path, DPI)


def figure_geometry(rows: Sequence[Mapping], hist: History, stab: Mapping, points: Mapping[str, Mapping],
                    path: Path, *, mu: float, gamma_B: float) -> Path:
    """Fig. 10: index maps over gamma_A x a_A/b, the S points and the paper's x-hat peak, their
    histories, the stability map at `mu` (`stab`: ratios, gammas, barrier, mu_crit as 2-D arrays)."""
    plt = pyplot()
    ratios, gammas = np.unique(column(rows, "a_A_over_b")), np.unique(column(rows, "gamma_A"))
    fig, axs = plt.subplots(2, 4, figsize=(19, 9))
    marks = {p: (s["gamma_A"], s["ratio"]) for p, s in points.items()}
    _index_maps(fig, axs.flat[:5], rows, ("gamma_A", gammas, 1.0), ("a_A_over_b", ratios, 1.0), marks)
    peak = (XHAT_PEAK_PAPER["gamma_A"], XHAT_PEAK_PAPER["ratio"])
    for a in axs.flat[:5]:
        a.plot(*peak, "wx", ms=8)
        a.set_xlabel(r"$\gamma_A$ (rad)"); a.set_ylabel(r"$a_A/b$")
    axs[0, 2].annotate("paper: peak", peak, color="w", xytext=(4, -12), textcoords="offset points", fontsize=7)
    plot_histories(axs[1, 1], axs[1, 2], hist, label_fmt=_ts_label)
    a = axs[1, 3]
    sr, sg, Bm, MC = stab["ratios"], stab["gammas"], stab["barrier"], stab["mu_crit"]
    if len(sr) >= 2:
        a.contourf(sg, sr, (~np.isfinite(Bm)).astype(float), levels=[0.5, 1.5], colors=["0.85"])
        if np.isfinite(Bm).sum() >= 4:
            cs = a.contour(sg, sr, np.where(np.isfinite(Bm), Bm * 1e3, np.nan), levels=8, cmap="plasma")
            a.clabel(cs, fontsize=7, fmt="%.1f")
        if np.isfinite(MC).sum() >= 4:
            a.contour(sg, sr, MC, levels=[mu], colors="k", linewidths=0.8)
    _mark_points(a, marks)
    a.set_xlabel(r"$\gamma_A$ (rad)"); a.set_ylabel(r"$a_A/b$")
    a.set_title(f"stability, mu = {mu:g}: grey monostable,\nblack mu_crit = {mu:g}, barrier (mJ)", fontsize=10)
    fig.suptitle(f"Fig. 10: geometry a_A/b x gamma_A (grid {len(ratios)} x {len(gammas)}; gamma_A = "
                 f"{gammas.min() / DEG:.3g} .. {gammas.max() / DEG:.3g} deg < gamma_B = {gamma_B / DEG:.3g} deg; "
                 "x: the paper's x-hat peak)")
    return _save(fig, path, MAP_DPI)


def figure_cells(rows: Sequence[Mapping], path: Path) -> Path:
    """Fig. 11: indexes over the number of cells N."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    _index_curves(ax[0], ax[1], column(rows, "N"), rows, log=False, ms=None)
    for a in ax:
        a.set_xlabel("number of cells N"); a.grid(alpha=0.3); a.legend(fontsize=8)
    fig.suptitle("Fig. 11: effect of the number of cells N (Tables 1-2)")
    return _save(fig, path, DPI)


def figure_configurations(hist: History, path: Path, *, title: str) -> Path:
    """Fig. 12: the tip histories of the configurations overlaid."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    plot_histories(ax[0], ax[1], hist, label_fmt=lambda p, r: (
        f"{p}: Ts,x={r.indexes['settling_time_x']:.3f} s, x^={r.indexes['overshoot_x'] * MM:.1f} mm, "
        f"Ts,y={r.indexes['settling_time_y']:.3f} s"))
    fig.suptitle(title)
    return _save(fig, path, DPI)


__all__ = ["figure_lambda", "figure_k_mu", "figure_c0", "figure_geometry", "figure_cells", "figure_configurations",
           "plot_histories", "INDEX_LABELS"]
