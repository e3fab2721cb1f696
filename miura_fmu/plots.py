"""Figures: the tip histories with error bands, settling times and overshoots (as the paper's Fig. 6(c)-(d))."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .indexes import BAND_X, BAND_Y


def plot_tip(result, path: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
