"""The method a scene's ``auto`` runs: CVODE's variable-order BDF, or RODAS4 where the tube has stiff oscillatory
modes that BDF's higher orders cannot take at the steps the motion needs.

BDF of order k is A(alpha_k)-stable: its stability region holds the wedge |arg(-z)| < alpha_k of the left
half-plane, alpha = 90, 90, 86.03, 73.35, 51.84 deg for k = 1..5 (Hairer & Wanner, Solving ODEs II, Table V.2.3).
An eigenvalue z of dF/dx outside the order-5 wedge is an oscillatory mode with damping ratio below
cos(51.84 deg) = 0.618; where it is also stiff, |z| above `STIFF_RATE`, CVODE's order-5 steps are unstable on it,
and it keeps lowering its order and its steps: at lambda = 2e8 (a kHz transverse mode with damping ratio 0.075)
463,405 steps for 6 s at rtol 1e-8, against RODAS4's 12,344 (L-stable: no wedge) at a 5.6x smaller tip error
(benchmarks/stiff_default.py; docs/solvers.md). So ``auto`` looks at dF/dx at the start state (the generated
Jacobian where the model library links it, else difference quotients of the compiled right-hand side: 2 n
evaluations, no Jacobian library needed) and runs

    rodas4  if some eigenvalue z has |z| > STIFF_RATE and |arg(-z)| > ALPHA_BDF5,
    cvode   otherwise.

The start is where the shipped scenes' stiffest modes are (the transverse modes' rate grows like sqrt(lambda),
their damping ratio falls like 1/sqrt(lambda); contact engages later and is stiff but overdamped).
"""
from __future__ import annotations

import math

import numpy as np

#: BDF-5's A(alpha) angle (rad)
ALPHA_BDF5 = math.radians(51.84)
#: the rate (1/s) above which a mode outside BDF-5's wedge is stiff for CVODE (benchmarks/stiff_default.py: the
#: crossover of CVODE and RODAS4 at equal tip error)
STIFF_RATE = 1000.0


def jacobian_dq(rhs, x: np.ndarray, n: int) -> np.ndarray:
    """dF/dx of the first n states by central difference quotients of `rhs` (x -> F(x))."""
    J = np.empty((n, n))
    for j in range(n):
        h = 1e-7 * max(1.0, abs(x[j]))
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        J[:, j] = (rhs(xp)[:n] - rhs(xm)[:n]) / (2 * h)
    return J


def stiff_modes(J: np.ndarray) -> np.ndarray:
    """The eigenvalues of J that are stiff (|z| > STIFF_RATE) and in the left half-plane outside BDF-5's stability
    wedge (a growing mode, Re z > 0, is the motion itself, which every method must follow)."""
    z = np.linalg.eigvals(J)
    angle = np.arctan2(np.abs(z.imag), -z.real)  # from the negative real axis: up to 90 deg in the left half-plane
    return z[(np.abs(z) > STIFF_RATE) & (angle > ALPHA_BDF5) & (z.real <= 0)]


def auto_method(rhs, x0: np.ndarray, n_dof: int, jacobian=None) -> str:
    """"rodas4" or "cvode" for the model whose right-hand side is `rhs` (x -> F(x)), from dF/dx at x0 over the
    mechanical states (q, q'): see the module's docstring. ``jacobian`` (x -> dF/dx), where given, is the
    generated one (one compiled call instead of 2 n right-hand sides)."""
    x0 = np.asarray(x0, dtype=float)
    n = 2 * n_dof
    J = jacobian_dq(rhs, x0, n) if jacobian is None else np.asarray(jacobian(x0))[:n, :n]
    return "rodas4" if stiff_modes(J).size else "cvode"


__all__ = ["ALPHA_BDF5", "STIFF_RATE", "auto_method", "jacobian_dq", "stiff_modes"]
