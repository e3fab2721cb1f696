"""Figures: the one matplotlib set-up of the package (`pyplot`), the tip histories with error bands,
settling times and overshoots (as the paper's Fig. 6(c)-(d)), and the 3-D tube drawn from its vertices
(`draw_tube`, shared by the FMU's model.png and `miura animate`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .indexes import BAND_X, BAND_Y


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend: every figure of the package is written to
    a file, with no display needed (matplotlib is imported on first use only)."""
    import matplotlib  # matplotlib only when a figure is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after the backend is chosen

    return plt


def plot_tip(result, path: str | Path) -> Path:
    """The tip's x and y histories with their bands, settling times and overshoots, as a PNG."""
    plt = pyplot()
    t = result.t
    idx = result.indexes
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True)
    for ax, sig, band, name, ts_key in (
        (axes[0], result.tip_x, BAND_X, "x", "settling_time_x"),
        (axes[1], result.tip_y, BAND_Y, "y", "settling_time_y"),
    ):
        mm = sig * 1e3
        final = mm[-1]
        ax.fill_between(t, final - band * 1e3, final + band * 1e3, color="tab:orange", alpha=0.25,
                        label=f"error band ±{band * 1e3:g} mm")
        ax.plot(t, mm, color="tab:blue", lw=1.2, label=f"{name}-tip (vertex (2N,1))")
        ts = idx[ts_key]
        ax.axvline(ts, color="k", ls="--", lw=1)
        ax.annotate(f"$T_{{s,{name}}}$ = {ts:.3f} s", (ts, final), xytext=(8, 12), textcoords="offset points")
        if name == "x":
            k = int(np.argmax(mm))
            ax.plot(t[k], mm[k], "v", color="tab:red")
            ax.annotate(f"$\\hat{{x}}$ = {idx['overshoot_x'] * 1e3:.2f} mm", (t[k], mm[k]), xytext=(8, -4),
                        textcoords="offset points", color="tab:red")
            ax.set_ylabel("x of the tip (mm)")
        else:
            kp, km = int(np.argmax(mm)), int(np.argmin(mm))
            ax.plot(t[kp], mm[kp], "v", color="tab:red")
            ax.plot(t[km], mm[km], "^", color="tab:green")
            ax.annotate(f"$\\hat{{y}}_+$ = {idx['overshoot_y_plus'] * 1e3:.2f} mm", (t[kp], mm[kp]),
                        xytext=(8, 0), textcoords="offset points", color="tab:red")
            ax.annotate(f"$\\hat{{y}}_-$ = {idx['overshoot_y_minus'] * 1e3:.2f} mm", (t[km], mm[km]),
                        xytext=(10, 2), textcoords="offset points", color="tab:green")
            ax.set_ylabel("y of the tip (mm)")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right" if name == "x" else "upper right", fontsize=8)
    axes[1].set_xlabel("time (s)")
    sc = result.scene
    fig.suptitle(f"{sc.name}: N = {sc.params.N}, effects = {', '.join(sc.effects) or 'none'}", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


#: facet colours (RGBA): sheet A (the inner sheet, through vertex (i,2)) opaque blue, sheet B (vertex (i,4))
#: see-through orange, so that A, which nests inside B, stays visible
SHEET_A_COLOR = (0.30, 0.45, 0.69, 0.95)
SHEET_B_COLOR = (0.87, 0.52, 0.32, 0.35)


def tube_facets(V: np.ndarray) -> tuple[list, list]:
    """The facets of the tube from its vertices V (4, 2N+1, 3) (as Instance.vertices returns them):
    ([quad (4, 3) per facet], [RGBA per facet]); per half-cell i two facets of sheet A (vertex (i,2) with
    (i,1) and (i,3)) and two of sheet B (vertex (i,4) with (i,1) and (i,3))."""
    polys, colors = [], []
    for i in range(V.shape[1] - 1):
        for j, jn, c in ((1, 0, SHEET_A_COLOR), (1, 2, SHEET_A_COLOR), (3, 0, SHEET_B_COLOR), (3, 2, SHEET_B_COLOR)):
            polys.append([V[jn, i], V[j, i], V[j, i + 1], V[jn, i + 1]])
            colors.append(c)
    return polys, colors


def set_tube_limits(ax, lo, hi, *, cube: bool = True, zoom: float = 1.0) -> None:
    """Fixed 3-D axis limits around the box [lo, hi] at equal scale: a cube around it (cube=True) or
    the box itself with a matching box aspect (cube=False, no wasted space along a short axis)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    mid = (lo + hi) / 2
    if cube:
        half = np.full(3, float((hi - lo).max()) / 2 or 1.0)
    else:
        half = np.maximum((hi - lo) / 2, 1e-9 + 0.02 * float((hi - lo).max()))
    ax.set_xlim(mid[0] - half[0], mid[0] + half[0])
    ax.set_ylim(mid[1] - half[1], mid[1] + half[1])
    ax.set_zlim(mid[2] - half[2], mid[2] + half[2])
    ax.set_box_aspect(tuple(half / half.max()), zoom=zoom)


def draw_tube(ax, V: np.ndarray, *, limits: tuple | None = None, cube: bool = True, elev: float = 22,
              azim: float = -60, labels: bool = True, linewidth: float = 0.4, zoom: float = 1.0):
    """Draw the tube with vertices V (4, 2N+1, 3), in the units of V, on a 3-D axes `ax`; return the
    Poly3DCollection (update it with ``set_verts(tube_facets(V_new)[0])``). `limits` = (lo, hi) fixes the
    axes (default: the box around V); see `set_tube_limits` for `cube` and `zoom`."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # matplotlib only when a figure is drawn

    polys, colors = tube_facets(V)
    coll = Poly3DCollection(polys, facecolors=colors, edgecolors="k", linewidths=linewidth)
    ax.add_collection3d(coll)
    if limits is None:
        pts = V.reshape(-1, 3)
        limits = (pts.min(axis=0), pts.max(axis=0))
    set_tube_limits(ax, *limits, cube=cube, zoom=zoom)
    if labels:
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
    ax.view_init(elev=elev, azim=azim)
    return coll
