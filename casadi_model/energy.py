"""Kinetic and potential energy of the tube (Eq. 8-17 with signed offsets, docs/model.md).

Kinetic energy, per half-cell i and sheet k, with m_k = rho a_k b sin(gamma_k), m = m_A + m_B,
u_i = (-1)^(i-1) S_i and X = xdot_{i-1}, Y = ydot_{i-1} the velocity of vertex (i-1,1)::

    T_{i,kx} = m_k (L'^2/3 + X^2 + L' X)
    T_{i,ky} = m_k (u'^2/3 + 4/3 W'^2 + Y^2 + 2 W' Y + u' Y + W' u')
    T_{i,kz} = m_k H_k'^2 / 3                                               (10-12)

Potential energy (stress-free angles phi^0 at theta_A^0 for every half-cell)::

    V_b = sum_i 1/2 k b [(phi_A1 - phi_A1^0)^2 + (phi_B1 - phi_B1^0)^2 + 2 (phi_C - phi_C^0)^2]   (14)
    V_S = sum_{i<2N} k a_A  ((phi_iA2 + phi_(i+1)A2)/2 - phi_A2^0)^2
        + sum_{i<2N} mu k a_B ((phi_iB2 + phi_(i+1)B2)/2 - phi_B2^0)^2                            (15)
    V_theta = sum_{i<2N} k* [(xi_iA - xi_(i+1)A)^2 + (xi_iB - xi_(i+1)B)^2],
        k* = lambda k (1 mm)                                                                     (16)

V_theta belongs to the `transverse` effect (it is identically zero in the rigid-folding limit).

The mass matrix is semiseparable of rank 2. With the rates of the dimensions r_i = d_i theta_i' (d_i = dd_i/dtheta_i
when each half-cell has its own fold angle), half-cell i sees the half-cells before it only through
(X_i, Y_i) = sum_{j<i} (L_j', u_j'), so for j < k::

    M_jk = u_j . v_k,   u_j = (dL_j, du_j),   v_k = H_Xr d_k + (sum_{i>k} H_XX) u_k

with the constant H_XX = d2T_i/d(X, Y)^2 and H_Xr = d2T_i/d(X, Y) dr_i (`mass_generators`): M is its diagonal and
two n-by-2 generators, and M a = f is solved in O(n) (miura_fmu/runtime/csrc/miura_chol.h).
"""
from __future__ import annotations

import casadi as ca

from .kinematics import Geometry, HalfCell, half_cell, signed_offset
from miura_fmu.runtime.params import LAMBDA_REFERENCE_LENGTH


def kinetic_energy(cells: list[HalfCell], rates: list[dict], g: Geometry, rho):
    """T from the cells and the time derivatives of their dimensions.

    ``rates[i]`` holds the time derivatives 'L', 'u', 'W', 'H_A', 'H_B' of half-cell i+1.
    """
    T = 0
    X = 0  # xdot of vertex (i-1,1)
    Y = 0  # ydot of vertex (i-1,1)
    for r in rates:
        T += half_cell_kinetic_energy(r, X, Y, g, rho)
        X = X + r["L"]
        Y = Y + r["u"]
    return T


def half_cell_kinetic_energy(r: dict, X, Y, g: Geometry, rho):
    """T_i of one half-cell (Eq. 10-12) from its dimensions' rates ``r`` and the velocity (X, Y) of vertex (i-1,1):
    the half-cells couple only through (X, Y), the sums of the rates L' and u' of the half-cells before."""
    m = {k: rho * g.a(k) * g.b * ca.sin(g.gamma(k)) for k in ("A", "B")}
    mm = m["A"] + m["B"]
    Ld, ud, Wd = r["L"], r["u"], r["W"]
    T = mm * (Ld * Ld / 3 + X * X + Ld * X)
    T += mm * (ud * ud / 3 + 4.0 / 3.0 * Wd * Wd + Y * Y + 2 * Wd * Y + ud * Y + Wd * ud)
    return T + m["A"] * r["H_A"] ** 2 / 3 + m["B"] * r["H_B"] ** 2 / 3


def mass_generators(J, g: Geometry, rho, diagonal):
    """M's semiseparable form (module docstring) as an n x 5 matrix [diag(M), u_j, v_j] from J = dd/dq (5 rows per
    half-cell, half-cell j moved by q_j alone) and M's diagonal."""
    n = J.shape[1]
    keys = ("L", "u", "W", "H_A", "H_B")
    r, XY = ca.SX.sym("r", 5), ca.SX.sym("XY", 2)
    Ti = half_cell_kinetic_energy({k: r[j] for j, k in enumerate(keys)}, XY[0], XY[1], g, rho)
    H_XX = ca.hessian(Ti, XY)[0]
    H_Xr = ca.jacobian(ca.gradient(Ti, XY), r)
    rows = [None] * n
    after = ca.SX.zeros(2, 2)  # sum over the half-cells after k of H_XX
    for k in reversed(range(n)):
        d = J[5 * k:5 * k + 5, k]
        u = ca.vertcat(d[0], d[1])
        v = ca.mtimes(H_Xr, d) + ca.mtimes(after, u)
        rows[k] = ca.horzcat(diagonal[k], u.T, v.T)
        after = after + H_XX
    return ca.densify(ca.vertcat(*rows))


def dimension_vector(cells: list[HalfCell]):
    """The dimensions whose rates enter T, stacked per half-cell: (L, u, W, H_A, H_B)."""
    out = []
    for i, c in enumerate(cells, start=1):
        out += [c.L, signed_offset(c, i), c.W, c.H_A, c.H_B]
    return ca.vertcat(*out)


def crease_energy(cells: list[HalfCell], g: Geometry, k, mu, theta0):
    """V_b + V_S (Eq. 14-15)."""
    c0 = half_cell(theta0, g)
    Vb = 0
    for c in cells:
        Vb += 0.5 * k * g.b * ((c.phi_A1 - c0.phi_A1) ** 2 + (c.phi_B1 - c0.phi_B1) ** 2
                               + 2 * (c.phi_C - c0.phi_C) ** 2)
    VS = 0
    for c1, c2 in zip(cells[:-1], cells[1:]):
        VS += k * g.a_A * ((c1.phi_A2 + c2.phi_A2) / 2 - c0.phi_A2) ** 2
        VS += mu * k * g.a_B * ((c1.phi_B2 + c2.phi_B2) / 2 - c0.phi_B2) ** 2
    return Vb + VS


def deviation_energy(cells: list[HalfCell], k, lam):
    """V_theta (Eq. 16) with k* = lambda k (1 mm)."""
    kstar = lam * k * LAMBDA_REFERENCE_LENGTH
    V = 0
    for c1, c2 in zip(cells[:-1], cells[1:]):
        V += kstar * ((c1.xi_A - c2.xi_A) ** 2 + (c1.xi_B - c2.xi_B) ** 2)
    return V


def mass_points(cells: list[HalfCell], g: Geometry, rho):
    """Mass and centroid of every sheet of every half-cell, consistent with the velocity field of T.

    Sheet k of half-cell i has mass 2 m_k (two facets) spread uniformly over x in the half-cell,
    over the two facet widths in y and over 0..H_k in z, so its centroid is
    (x_{i-1} + L_i/2, y_{i-1} + u_i/2 + W_i, H_{i,k}/2). Returns [(mass, (cx, cy, cz)), ...].
    """
    m = {k: rho * g.a(k) * g.b * ca.sin(g.gamma(k)) for k in ("A", "B")}
    out = []
    x0, y0 = 0, 0
    for i, c in enumerate(cells, start=1):
        u = signed_offset(c, i)
        for k in ("A", "B"):
            out.append((2 * m[k], (x0 + c.L / 2, y0 + u / 2 + c.W, c.H(k) / 2)))
        x0, y0 = x0 + c.L, y0 + u
    return out
