"""Transient indexes of the free end (Section III.C): settling times and overshoots.

With the final (steady-state) value x_f of an output x(t) and an error band e::

    T_s     = the time after which |x(t) - x_f| <= e for good (0 if never outside)
    x_hat   = max_t (x(t) - x_f)            (deploying direction; >= 0)
    y_hat+  = max_t (y(t) - y_f) >= 0,   y_hat- = min_t (y(t) - y_f) <= 0

Bands (paper): e_x = 2.5 mm, e_y = 0.5 mm. The leaving time is interpolated linearly between the
last sample outside the band and the next one.
"""
from __future__ import annotations

import numpy as np

from miura_fmu.reference import BAND_X, BAND_Y  # noqa: F401  (the paper's bands, m)

#: the paper's five indexes, in the order of `transient_indexes` (s, s, m, m, m)
INDEX_NAMES = ("settling_time_x", "settling_time_y", "overshoot_x", "overshoot_y_plus", "overshoot_y_minus")


def settling_time(t: np.ndarray, x: np.ndarray, band: float, final: float | None = None) -> float:
    """Time after which x stays within `band` of its final value."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if band <= 0 or not np.isfinite(band):
        raise ValueError(f"`band` = {band!r} is invalid: it must be a finite number > 0")
    if t.shape != x.shape or t.size < 2:
        raise ValueError("`t` and `x` must be 1-D arrays of the same length >= 2")
    xf = x[-1] if final is None else final
    dev = np.abs(x - xf)
    outside = np.nonzero(dev > band)[0]
    if outside.size == 0:
        return 0.0
    k = outside[-1]
    if k == t.size - 1:
        return float(t[-1])  # not settled within the horizon
    d0, d1 = dev[k] - band, dev[k + 1] - band  # d0 > 0 >= d1
    s = d0 / (d0 - d1) if d0 != d1 else 0.0
    return float(t[k] + s * (t[k + 1] - t[k]))


def overshoots(x: np.ndarray, final: float | None = None) -> tuple[float, float]:
    """(max(x - x_f) clipped at >= 0, min(x - x_f) clipped at <= 0)."""
    x = np.asarray(x, dtype=float)
    xf = x[-1] if final is None else final
    d = x - xf
    return float(max(d.max(), 0.0)), float(min(d.min(), 0.0))


def transient_indexes(t, x_tip, y_tip, band_x: float = BAND_X, band_y: float = BAND_Y) -> dict:
    """The paper's five indexes of the free end, plus whether the end of the run is settled."""
    xh, _ = overshoots(x_tip)
    yp, ym = overshoots(y_tip)
    tsx = settling_time(t, x_tip, band_x)
    tsy = settling_time(t, y_tip, band_y)
    return {
        "settling_time_x": tsx,
        "settling_time_y": tsy,
        "overshoot_x": xh,
        "overshoot_y_plus": yp,
        "overshoot_y_minus": ym,
        "settled": bool(tsx < t[-1] and tsy < t[-1]),
    }
