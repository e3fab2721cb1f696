"""Kinematic identities (Eq. 1-5) at sample angles, and a small case (N = 1) checked by hand."""
import math

import casadi as ca
import numpy as np
import pytest

from casadi_model.kinematics import Geometry, half_cell, vertex_positions
from casadi_model.lagrangian import build_model
from miura_fmu.runtime.params import TubeParameters

DEG = math.pi / 180
GEOMS = [(0.0381, 0.0381, 60 * DEG, 75 * DEG), (0.02, 0.04, 45 * DEG, 70 * DEG), (0.07, 0.035, 75 * DEG, 80 * DEG)]
ANGLES = [-89.0, -60.0, -20.0, -1e-3, 1e-3, 10.0, 45.0, 60.0, 86.4, 89.9]


def numeric_cell(theta, geom):
    g = Geometry(*geom)
    c = half_cell(theta, g)
    return {k: float(getattr(c, k)) for k in c.__dataclass_fields__}, g


@pytest.mark.parametrize("geom", GEOMS)
@pytest.mark.parametrize("deg", ANGLES)
def test_eq2_compatibility_and_branch(deg, geom):
    th = deg * DEG
    c, g = numeric_cell(th, geom)
    gA, gB = geom[2], geom[3]
    # Eq. (2): cos(theta_A) tan(gamma_A) = cos(theta_B) tan(gamma_B), theta_B >= 0
    assert math.cos(th) * math.tan(gA) == pytest.approx(math.cos(c["theta_B"]) * math.tan(gB), abs=1e-14)
    assert c["theta_B"] >= 0
    # Eq. (1): a_A cos(gamma_A) = a_B cos(gamma_B)
    assert geom[0] * math.cos(gA) == pytest.approx(float(g.a_B) * math.cos(gB), rel=1e-14)


@pytest.mark.parametrize("geom", GEOMS)
@pytest.mark.parametrize("deg", ANGLES)
def test_eq3_dihedral_angles(deg, geom):
    th = deg * DEG
    c, _ = numeric_cell(th, geom)
    for k, thk, gk in (("A", th, geom[2]), ("B", c["theta_B"], geom[3])):
        phi2 = c[f"phi_{k}2"]
        # Eq. (3): sin(phi_k2 / 2) = cos(theta_k) / sqrt(1 - sin^2 theta_k sin^2 gamma_k)
        rhs = math.cos(thk) / math.sqrt(1 - math.sin(thk) ** 2 * math.sin(gk) ** 2)
        assert math.sin(phi2 / 2) == pytest.approx(rhs, abs=1e-13)
        # phi_k4 = 2 pi - phi_k2 and phi_k1 = pi - 2 theta_k
        phi4 = float(half_cell(th, Geometry(*geom)).phi4(k))
        assert phi4 == pytest.approx(2 * math.pi - phi2, abs=1e-14)
        assert c[f"phi_{k}1"] == pytest.approx(math.pi - 2 * thk, abs=1e-14)
    # the branch rule: phi_A2 in (0, pi) nested-in, (pi, 2 pi) bulged-out
    if th > 0:
        assert 0 < c["phi_A2"] < math.pi
    else:
        assert math.pi < c["phi_A2"] < 2 * math.pi
    # Eq. (4)
    assert c["phi_C"] == pytest.approx(c["theta_B"] - th, abs=1e-15)


@pytest.mark.parametrize("geom", GEOMS)
@pytest.mark.parametrize("deg", ANGLES)
def test_eq5_external_dimensions(deg, geom):
    th = deg * DEG
    aA, b, gA, gB = geom
    c, g = numeric_cell(th, geom)
    D = math.sqrt(1 - math.sin(th) ** 2 * math.sin(gA) ** 2)
    assert c["L"] == pytest.approx(b * math.sin(gA) * math.cos(th) / D, rel=1e-13, abs=1e-16)
    assert c["W"] == pytest.approx(aA * D, rel=1e-14)
    assert c["S"] == pytest.approx(b * math.cos(gA) / D, rel=1e-14)
    assert c["H_A"] == pytest.approx(aA * math.sin(th) * math.sin(gA), rel=1e-13, abs=1e-16)
    aB = aA * math.cos(gA) / math.cos(gB)
    assert c["H_B"] == pytest.approx(aB * math.sin(c["theta_B"]) * math.sin(gB), rel=1e-13)
    # sheet B has the same width: a_B sqrt(1 - sin^2 theta_B sin^2 gamma_B) = W
    assert aB * math.sqrt(1 - math.sin(c["theta_B"]) ** 2 * math.sin(gB) ** 2) == pytest.approx(c["W"], rel=1e-12)
    # Eq. (17): cos xi_A = D, cos xi_B = cos(gamma_B)/cos(gamma_A) D; xi_A odd in theta
    assert math.cos(c["xi_A"]) == pytest.approx(D, rel=1e-13)
    assert math.copysign(1, c["xi_A"]) == math.copysign(1, th)
    assert math.cos(c["xi_B"]) == pytest.approx(math.cos(gB) / math.cos(gA) * D, rel=1e-13)


def test_smooth_through_zero():
    """The smooth forms have finite derivatives through theta = 0 (nested-in <-> bulged-out)."""
    t = ca.SX.sym("t")
    c = half_cell(t, Geometry(0.0381, 0.0381, 60 * DEG, 75 * DEG))
    f = ca.Function("f", [t], [ca.jacobian(ca.vertcat(c.phi_A2, c.phi_B2, c.theta_B, c.xi_A, c.xi_B, c.L), t)])
    for v in (-1e-9, 0.0, 1e-9):
        d = np.array(f(v)).ravel()
        assert np.all(np.isfinite(d))
    d0, d1 = np.array(f(-1e-7)).ravel(), np.array(f(1e-7)).ravel()
    assert np.allclose(d0, d1, atol=1e-5)


def test_n1_by_hand():
    """N = 1 (two half-cells): positions, T and V against hand evaluation of Eq. (5), (12), (14)-(16)."""
    P = TubeParameters(N=1)
    m = build_model(1, ("transverse", "damping"))
    p = P.values_for(m.param_names)
    th = np.array([80 * DEG, 70 * DEG])
    thd = np.array([0.7, -1.3])
    aA, b, gA, gB, rho, k, mu = P.a_A, P.b, P.gamma_A, P.gamma_B, P.rho, P.k, P.mu
    aB = P.a_B

    def dims(t):
        D = math.sqrt(1 - math.sin(t) ** 2 * math.sin(gA) ** 2)
        c = math.cos(t) * math.tan(gA) / math.tan(gB)
        tB = math.acos(c)
        return dict(L=b * math.sin(gA) * math.cos(t) / D, S=b * math.cos(gA) / D, W=aA * D,
                    HA=aA * math.sin(t) * math.sin(gA), HB=aB * math.sin(tB) * math.sin(gB), tB=tB)

    d1, d2 = dims(th[0]), dims(th[1])
    y = np.array(m.functions["outputs"](th, thd, p, [])).ravel()
    # x[1], x[2], y[1], y[2] (outputs: theta(2), omega(2), x(2), y(2), T, V)
    assert y[4] == pytest.approx(d1["L"], rel=1e-14)
    assert y[5] == pytest.approx(d1["L"] + d2["L"], rel=1e-14)
    assert y[6] == pytest.approx(d1["S"], rel=1e-14)
    assert y[7] == pytest.approx(d1["S"] - d2["S"], abs=1e-16)
    # rates by central differences of the hand formulas
    h = 1e-6

    def rate(key, i):
        t = th[i]
        return (dims(t + h)[key] - dims(t - h)[key]) / (2 * h) * thd[i]

    mA, mB = rho * aA * b * math.sin(gA), rho * aB * b * math.sin(gB)
    m_ = mA + mB
    L1, L2 = rate("L", 0), rate("L", 1)
    u1, u2 = rate("S", 0), -rate("S", 1)
    W1, W2 = rate("W", 0), rate("W", 1)
    T = 0
    # half-cell 1 (base at rest)
    T += m_ * (L1 ** 2 / 3) + m_ * (u1 ** 2 / 3 + 4 / 3 * W1 ** 2 + W1 * u1)
    T += mA * rate("HA", 0) ** 2 / 3 + mB * rate("HB", 0) ** 2 / 3
    # half-cell 2 (base moves with vertex (1,1): xdot = L1', ydot = u1')
    X, Y = L1, u1
    T += m_ * (L2 ** 2 / 3 + X ** 2 + L2 * X) + m_ * (u2 ** 2 / 3 + 4 / 3 * W2 ** 2 + Y ** 2 + 2 * W2 * Y + u2 * Y + W2 * u2)
    T += mA * rate("HA", 1) ** 2 / 3 + mB * rate("HB", 1) ** 2 / 3
    assert y[8] == pytest.approx(T, rel=1e-8)

    def phi2(t, g):
        return 2 * math.atan2(math.cos(t), math.sin(t) * math.cos(g))

    t0 = P.theta0
    d0 = dims(t0)
    Vb = 0
    for t, d in ((th[0], d1), (th[1], d2)):
        Vb += 0.5 * k * b * ((2 * t0 - 2 * t) ** 2 + (2 * d0["tB"] - 2 * d["tB"]) ** 2
                             + 2 * ((d["tB"] - t) - (d0["tB"] - t0)) ** 2)
    VS = k * aA * ((phi2(th[0], gA) + phi2(th[1], gA)) / 2 - phi2(t0, gA)) ** 2
    VS += mu * k * aB * ((phi2(d1["tB"], gB) + phi2(d2["tB"], gB)) / 2 - phi2(d0["tB"], gB)) ** 2
    kstar = P.lambda_ * k * 1e-3
    xiA = [math.asin(math.sin(gA) * math.sin(t)) for t in th]
    xiB = [math.acos(math.cos(gB) / math.cos(gA) * math.sqrt(1 - math.sin(gA) ** 2 * math.sin(t) ** 2)) for t in th]
    Vt = kstar * ((xiA[0] - xiA[1]) ** 2 + (xiB[0] - xiB[1]) ** 2)
    assert y[9] == pytest.approx(Vb + VS + Vt, rel=1e-12)


def test_mass_matrix_spd_and_hessian_of_T():
    m = build_model(3)
    P = TubeParameters(N=3)
    p = P.values_for(m.param_names)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-80, 85, 6) * DEG
        qd = rng.normal(size=6)
        M = np.array(m.functions["mass"](q, p))
        assert np.allclose(M, M.T, rtol=0, atol=1e-18)
        assert np.linalg.eigvalsh(M).min() > 0
        T, _ = m.functions["energy"](q, qd, p)
        assert float(T) == pytest.approx(0.5 * qd @ M @ qd, rel=1e-12)


def test_vertex_positions_uniform():
    g = Geometry(0.0381, 0.0381, 60 * DEG, 75 * DEG)
    cells = [half_cell(1.0, g) for _ in range(4)]
    xs, ys = vertex_positions(cells)
    L = float(cells[0].L)
    assert [float(x) for x in xs] == pytest.approx([0, L, 2 * L, 3 * L, 4 * L])
    assert float(ys[-1]) == pytest.approx(0, abs=1e-17) and float(ys[1]) == pytest.approx(float(cells[0].S))


@pytest.mark.parametrize("through", [-90.0, 90.0])
def test_phi2_continuous_through_both_flat_states(through):
    """Folding through the flat state (|theta| = 90 deg) on either side keeps every angle continuous."""
    geom = (0.0381, 0.0381, 60 * DEG, 75 * DEG)
    eps = 1e-7
    a, _ = numeric_cell((through - eps) * DEG, geom)
    b, _ = numeric_cell((through + eps) * DEG, geom)
    for key in ("phi_A2", "phi_B2", "theta_B", "xi_A", "xi_B", "L", "W", "H_A"):
        assert abs(a[key] - b[key]) < 1e-6, (key, a[key], b[key])
