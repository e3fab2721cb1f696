"""Viscous crease damping (S1-S5, S22).

Each of the 12 creases r of half-cell i damps with c0 l_r dpsi_r/dt; by virtual work with the other
half-cells held (S3) the generalized force is Q_i = -C_ii theta_i', with C diagonal::

    C_ii = c0 [ sum_{k=A,B} ( a_k (dphi_k2/dtheta_A)^2 + 4 b (dtheta_k/dtheta_A)^2 )
                + 2 b (dtheta_B/dtheta_A - 1)^2 ]                               (S5, S22)

It enters the Lagrangian through the Rayleigh function R = 1/2 sum_i C_ii theta_i'^2,
Q = -dR/dq', and the dissipated power is 2 R.
"""
from __future__ import annotations

import casadi as ca

from .kinematics import Geometry, half_cell


def damping_coefficient(theta_A, g: Geometry, c0):
    """C_ii of one half-cell at fold angle ``theta_A`` (SX), in N m s / rad^2."""
    t = ca.SX.sym("theta_A")
    cell = half_cell(t, g)
    dthB = ca.jacobian(cell.theta_B, t)
    dphiA2 = ca.jacobian(cell.phi_A2, t)
    dphiB2 = ca.jacobian(cell.phi_B2, t)
    C = c0 * (g.a_A * dphiA2 ** 2 + 4 * g.b            # sheet A: phi_A2 creases, dtheta_A/dtheta_A = 1
              + g.a_B * dphiB2 ** 2 + 4 * g.b * dthB ** 2  # sheet B
              + 2 * g.b * (dthB - 1) ** 2)              # the two connecting creases phi_C
    return ca.substitute(C, t, theta_A)
