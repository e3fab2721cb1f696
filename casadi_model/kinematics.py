"""Rigid-folding kinematics of one half-cell and the vertex positions of the tube (Eq. 1-5, S8).

Per half-cell i with fold angle theta = theta_{i,A} (the smooth forms of docs/model.md)::

    a_B     = a_A cos(gamma_A) / cos(gamma_B)                                   (1)
    c       = cos(theta_A) tan(gamma_A) / tan(gamma_B),
    theta_B = atan2(sqrt(1 - c^2), c)          (>= 0, even in theta_A)          (2)
    phi_k2  = pi - 2 atan2(sin(theta_k) cos(gamma_k), cos(theta_k)),  phi_k4 = 2 pi - phi_k2
              (= 2 atan2(cos, sin cos) on (-90, 90) deg, Eq. 3's branch rule; continuous through -90 deg)
    phi_k1  = phi_k3 = pi - 2 theta_k                                           (3)
    phi_C   = theta_B - theta_A                                                 (4)
    D       = sqrt(1 - sin^2(theta_A) sin^2(gamma_A))
    L = b sin(gamma_A) cos(theta_A) / D,  W = a_A D,  S = b cos(gamma_A) / D,
    H_k = a_k sin(theta_k) sin(gamma_k)                                         (5)
    xi_A = asin(sin(gamma_A) sin(theta_A))          (signed, odd in theta_A)
    xi_B = acos(cos(gamma_B)/cos(gamma_A) * D)                                  (17)

Vertex (i,1): x_i = sum_{j<=i} L_j, y_i = sum_{j<=i} u_j with the signed offset
u_j = (-1)^(j-1) S_j, z = 0; vertex (0,1) is the origin (S8-S9).
For pictures: (i,3) = (x_i, y_i + 2 W_i, 0); (i,2), (i,4) = (x_i, y_i + W_i, H_{i,A} / H_{i,B}).

The functions accept casadi SX/MX expressions or floats.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

PI = ca.pi


@dataclass
class Geometry:
    """Symbolic (or numeric) geometry a_A, b, gamma_A, gamma_B with a_B derived by Eq. (1)."""

    a_A: object
    b: object
    gamma_A: object
    gamma_B: object

    @property
    def a_B(self):
        return self.a_A * ca.cos(self.gamma_A) / ca.cos(self.gamma_B)

    def a(self, k: str):
        return self.a_A if k == "A" else self.a_B

    def gamma(self, k: str):
        return self.gamma_A if k == "A" else self.gamma_B


@dataclass
class HalfCell:
    """Angles and external dimensions of one half-cell at fold angle theta_A."""

    theta_A: object
    theta_B: object
    phi_A1: object
    phi_B1: object
    phi_A2: object
    phi_B2: object
    phi_C: object
    L: object
    W: object
    S: object
    H_A: object
    H_B: object
    xi_A: object
    xi_B: object

    def phi1(self, k: str):
        return self.phi_A1 if k == "A" else self.phi_B1

    def phi2(self, k: str):
        return self.phi_A2 if k == "A" else self.phi_B2

    def phi4(self, k: str):
        return 2 * PI - self.phi2(k)

    def H(self, k: str):
        return self.H_A if k == "A" else self.H_B

    def xi(self, k: str):
        return self.xi_A if k == "A" else self.xi_B


def theta_B_of(theta_A, g: Geometry):
    """Eq. (2) on the branch theta_B >= 0: (theta_B, sin(theta_B), cos(theta_B)), the sine and cosine as the
    atan2's own arguments (sqrt(1 - c^2) >= 0 and c), so no trigonometry of theta_B is computed again."""
    c = ca.cos(theta_A) * ca.tan(g.gamma_A) / ca.tan(g.gamma_B)
    s = ca.sqrt(1 - c * c)
    return ca.atan2(s, c), s, c


def phi2_of(theta_k, gamma_k, sin_theta=None, cos_theta=None):
    """Eq. (3) in its smooth form: phi_k2 in (0, pi) for theta_k > 0, in (pi, 2 pi) for theta_k < 0.

    pi - 2 atan2(sin(theta) cos(gamma), cos(theta)) equals 2 atan2(cos(theta),
    sin(theta) cos(gamma)) wherever the latter is continuous, in particular on
    the whole range (-pi/2, pi/2) of the paper; unlike it, it stays continuous when a half-cell folds
    through the bulged-out flat state theta = -pi/2 (the other form meets atan2's branch cut there
    and jumps by 4 pi, which breaks energy conservation at such a fold-through).
    """
    s = ca.sin(theta_k) if sin_theta is None else sin_theta
    c = ca.cos(theta_k) if cos_theta is None else cos_theta
    return PI - 2 * ca.atan2(s * ca.cos(gamma_k), c)


def half_cell(theta_A, g: Geometry) -> HalfCell:
    theta_B, sB, cB = theta_B_of(theta_A, g)
    sA = ca.sin(theta_A)
    D = ca.sqrt(1 - (sA * ca.sin(g.gamma_A)) ** 2)
    return HalfCell(
        theta_A=theta_A,
        theta_B=theta_B,
        phi_A1=PI - 2 * theta_A,
        phi_B1=PI - 2 * theta_B,
        phi_A2=phi2_of(theta_A, g.gamma_A),
        phi_B2=phi2_of(theta_B, g.gamma_B, sB, cB),
        phi_C=theta_B - theta_A,
        L=g.b * ca.sin(g.gamma_A) * ca.cos(theta_A) / D,
        W=g.a_A * D,
        S=g.b * ca.cos(g.gamma_A) / D,
        H_A=g.a_A * sA * ca.sin(g.gamma_A),
        H_B=g.a_B * sB * ca.sin(g.gamma_B),
        xi_A=ca.asin(ca.sin(g.gamma_A) * sA),
        xi_B=ca.acos(ca.cos(g.gamma_B) / ca.cos(g.gamma_A) * D),
    )


def signed_offset(cell: HalfCell, i: int):
    """u_i = (-1)^(i-1) S_i for half-cell i = 1..2N."""
    return cell.S if i % 2 == 1 else -cell.S


def vertex_positions(cells: list[HalfCell]):
    """x_i, y_i of vertex (i,1) for i = 0..2N (lists of expressions; (0,1) is the origin)."""
    xs, ys = [0], [0]
    for i, c in enumerate(cells, start=1):
        xs.append(xs[-1] + c.L)
        ys.append(ys[-1] + signed_offset(c, i))
    return xs, ys


def picture_vertices(cells: list[HalfCell]):
    """(x, y, z) of vertices (i,1..4), i = 1..2N, for drawing the tube (list of 4 lists of triples)."""
    xs, ys = vertex_positions(cells)
    v1, v2, v3, v4 = [], [], [], []
    for i, c in enumerate(cells, start=1):
        x, y = xs[i], ys[i]
        v1.append((x, y, 0))
        v2.append((x, y + c.W, c.H_A))
        v3.append((x, y + 2 * c.W, 0))
        v4.append((x, y + c.W, c.H_B))
    return v1, v2, v3, v4
