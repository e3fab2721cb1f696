"""Stability of uniform configurations: the energy landscape V(theta) with theta_i = theta for all i.

Over uniform configurations V_theta vanishes and V is linear in mu::

    V(theta; mu) = V_1(theta) + mu V_2(theta)        (V_2: the shared creases of sheet B, Eq. 15)

Stationary points satisfy V' = 0, i.e. mu = g(theta) = -V_1'(theta) / V_2'(theta). A second (bulged-out)
well appears by a saddle-node where g has a local minimum on theta < 0: mu_crit = min g. Above it the
tube is bistable; the energy barrier is V(unstable stationary point) - V(stress-free state), as in the
paper's Fig. 8(h) and 10(h). With Tables 1-2 and N = 6: mu_crit = 11.1365 (the paper: 11.14).

Every evaluation over many angles is one call of the function with the angles side by side (CasADi maps it over
them), not one call per angle: the same values, bit for bit, in a quarter of the time of the calls alone.
"""
from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np

from .energy import crease_energy
from .kinematics import Geometry, half_cell
from miura_fmu.runtime.params import TubeParameters


def _uniform_energy_function(N: int) -> ca.Function:
    th = ca.SX.sym("theta")
    p = ca.SX.sym("p", 8)  # k, mu, theta0, a_A, b, gamma_A, gamma_B, unused
    k, mu, theta0, a_A, b, gA, gB = (p[i] for i in range(7))
    g = Geometry(a_A, b, gA, gB)
    cells = [half_cell(th, g) for _ in range(2 * N)]
    V = crease_energy(cells, g, k, mu, theta0)
    dV = ca.gradient(V, th)
    return ca.Function("V_uniform", [th, p], [V, dV, ca.gradient(dV, th)], ["theta", "p"], ["V", "dV", "d2V"])


_CACHE: dict[int, ca.Function] = {}


def _fun(N: int) -> ca.Function:
    if N not in _CACHE:
        _CACHE[N] = _uniform_energy_function(N)
    return _CACHE[N]


def _pvec(P: TubeParameters, mu: float | None = None) -> list[float]:
    return [P.k, P.mu if mu is None else mu, P.theta0, P.a_A, P.b, P.gamma_A, P.gamma_B, 0.0]


def _eval(P: TubeParameters, theta, mu: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """V, V', V'' at the uniform configurations theta (a 1-D array), in one call."""
    th = np.asarray(theta, dtype=float).reshape(1, -1)
    return tuple(np.array(v).reshape(-1) for v in _fun(P.N)(th, ca.DM(_pvec(P, mu))))


def uniform_energy(P: TubeParameters, theta) -> np.ndarray:
    """V (J) of the uniform configuration(s) theta (rad)."""
    th = np.atleast_1d(np.asarray(theta, dtype=float))
    return _eval(P, th.reshape(-1))[0].reshape(np.shape(theta))


def _g(P: TubeParameters, theta: np.ndarray) -> np.ndarray:
    """g(theta) = -V_1'/V_2' (the mu at which theta is a stationary point)."""
    d0 = _eval(P, theta, 0.0)[1]
    d1 = _eval(P, theta, 1.0)[1] - d0
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(d1 != 0, -d0 / np.where(d1 != 0, d1, 1.0), np.nan)


def critical_mu(P: TubeParameters | None = None, *, samples: int = 2000) -> tuple[float, float]:
    """(mu_crit, theta at onset) for the bulged-out well; nan if none appears for theta in (-90, 0) deg."""
    P = P or TubeParameters()
    th = np.linspace(-np.pi / 2 + 1e-4, -1e-4, samples)
    g = _g(P, th)
    interior = np.isfinite(g) & (g > 0)
    # local minima of g in the interior of the grid
    cand = [i for i in range(1, samples - 1) if interior[i - 1:i + 2].all() and g[i] <= g[i - 1] and g[i] <= g[i + 1]]
    if not cand:
        return float("nan"), float("nan")
    i = min(cand, key=lambda j: g[j])
    a, b = th[i - 1], th[i + 1]
    phi = (np.sqrt(5) - 1) / 2
    for _ in range(80):  # golden-section refinement of the minimum of g
        c, d = b - phi * (b - a), a + phi * (b - a)
        gc, gd = _g(P, np.array([c, d]))
        if gc < gd:
            b = d
        else:
            a = c
    t = 0.5 * (a + b)
    return float(_g(P, np.array([t]))[0]), float(t)


def stationary_points(P: TubeParameters, *, samples: int = 4000) -> list[dict]:
    """Uniform stationary points of V in (-90, 90) deg with their kind (min/max) and energy."""
    th = np.linspace(-np.pi / 2 + 1e-4, np.pi / 2 - 1e-4, samples)
    dV = _eval(P, th)[1]
    brackets = [i for i in range(samples - 1) if dV[i] == 0 or dV[i] * dV[i + 1] < 0]
    if not brackets:
        return []
    a, b = th[brackets].copy(), th[np.array(brackets) + 1].copy()
    for _ in range(100):  # bisection on V', every bracket at once
        m = 0.5 * (a + b)
        d = _eval(P, np.concatenate([a, m]))[1]
        left = d[: a.size] * d[a.size:] <= 0
        b, a = np.where(left, m, b), np.where(left, a, m)
    t = 0.5 * (a + b)
    V, _, d2 = _eval(P, t)
    return [{"theta": float(t[k]), "V": float(V[k]), "kind": "min" if d2[k] > 0 else "max"} for k in range(t.size)]


def energy_barrier(P: TubeParameters) -> float:
    """V(unstable uniform state between the wells) - V(stress-free state); nan if monostable."""
    pts = stationary_points(P)
    maxima = [s for s in pts if s["kind"] == "max"]
    if not maxima:
        return float("nan")
    V0 = float(uniform_energy(P, P.theta0))
    # the barrier between the two wells: the maximum nearest to theta = 0 on the far side of theta0
    sgn = np.sign(P.theta0)
    cands = [s for s in maxima if np.sign(s["theta"]) != sgn or abs(s["theta"]) < abs(P.theta0)]
    s = min(cands or maxima, key=lambda s: abs(s["theta"] - P.theta0))
    return s["V"] - V0


__all__ = ["critical_mu", "energy_barrier", "stationary_points", "uniform_energy", "replace"]
