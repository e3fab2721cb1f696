"""Properties over the valid parameter space (hypothesis): kinematic identities, a symmetric positive
definite mass matrix, energy conservation without damping, and the rigid-folding limit."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from casadi_model.kinematics import Geometry, half_cell
from casadi_model.lagrangian import build_model
from miura_fmu.runtime.params import TubeParameters
from miura_fmu.runtime import SolverOptions
from miura_fmu.scenes import Scene
from miura_fmu.simulate import simulate

DEG = math.pi / 180


@st.composite
def tubes(draw, N=None, gamma_B_max=89 * DEG):
    b = draw(st.floats(0.01, 0.08))
    gA = draw(st.floats(30 * DEG, min(80 * DEG, gamma_B_max - 0.5 * DEG)))
    gB = draw(st.floats(gA + 0.5 * DEG, gamma_B_max))
    return TubeParameters(
        N=N or draw(st.integers(1, 4)), a_A=b * draw(st.floats(0.5, 2.0)), b=b, gamma_A=gA, gamma_B=gB,
        k=draw(st.floats(0.005, 0.05)), mu=draw(st.floats(1.0, 50.0)), lambda_=draw(st.floats(2.0, 2e6)),
        c0=draw(st.floats(0.0, 0.05)), rho=draw(st.floats(0.5, 5.0)),
        theta0=draw(st.floats(-80 * DEG, 80 * DEG)), theta_init=draw(st.floats(-89 * DEG, 89 * DEG)))


angles = st.floats(-89.5 * DEG, 89.5 * DEG)
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])


@settings(max_examples=200, **SETTINGS)
@given(P=tubes(N=1), th=angles)
def test_kinematic_identities(P, th):
    c = half_cell(th, Geometry(P.a_A, P.b, P.gamma_A, P.gamma_B))
    v = {k: float(getattr(c, k)) for k in c.__dataclass_fields__}
    assert math.cos(th) * math.tan(P.gamma_A) == pytest.approx(math.cos(v["theta_B"]) * math.tan(P.gamma_B), abs=1e-12)
    for k, thk, g in (("A", th, P.gamma_A), ("B", v["theta_B"], P.gamma_B)):
        rhs = math.cos(thk) / math.sqrt(1 - math.sin(thk) ** 2 * math.sin(g) ** 2)
        assert math.sin(v[f"phi_{k}2"] / 2) == pytest.approx(rhs, abs=1e-12)
    # the two sheets stay connected: equal widths (Eq. 1 + 2)
    WB = P.a_B * math.sqrt(1 - math.sin(v["theta_B"]) ** 2 * math.sin(P.gamma_B) ** 2)
    assert WB == pytest.approx(v["W"], rel=1e-10)
    assert v["L"] > 0 and v["S"] > 0 and v["W"] > 0


_models = {}


def model(N):
    if N not in _models:
        _models[N] = build_model(N)
    return _models[N]


@settings(max_examples=60, **SETTINGS)
@given(P=tubes(), data=st.data())
def test_mass_matrix_symmetric_positive_definite(P, data):
    m = model(P.N)
    n = 2 * P.N
    q = np.array(data.draw(st.lists(angles, min_size=n, max_size=n)))
    M = np.array(m.functions["mass"](q, P.values_for(m.param_names)))
    assert np.allclose(M, M.T, rtol=0, atol=1e-14 * np.abs(M).max())
    assert np.linalg.eigvalsh(M).min() > 0


@settings(max_examples=15, **SETTINGS)
@given(P=tubes(N=2))
def test_energy_conserved_without_damping(P):
    sc = Scene(name="prop", params=P.replace(c0=0.0), t_end=0.05, dt_out=1e-3,
               solver=SolverOptions("dopri5", rtol=1e-11, atol=1e-13))
    r = simulate(sc)
    # success, or the clear failure of a half-cell folding over itself (then: up to that point)
    assert r.success or r.status == 6, r.message
    ok = np.isfinite(r.T)
    E = (r.T + r.V)[ok]
    scale = max(abs(E[0]), np.max(r.T[ok]), 1e-12)
    assert np.max(np.abs(E - E[0])) / scale < 1e-7


#: up to this gamma_B the full model reaches the rigid-folding limit by lambda = 2e9 (beyond, a_B grows
#: like 1/cos(gamma_B): at 86 deg, started flat, the gap is 0.074, 0.077, 0.077 m at 2e7, 2e8, 2e9)
RIGID_LIMIT_GAMMA_B_MAX = 80 * DEG


@settings(max_examples=8, **SETTINGS)
@given(P=tubes(N=2, gamma_B_max=RIGID_LIMIT_GAMMA_B_MAX))
# found by the search: sector angles 0.5 deg apart (the gap is 5e-13 m at 2e7, while lambda = 2e9 would
# take rodas4 over 10 M steps), and gamma_B = 86 deg started at 88.6 deg (half-cell 1 folds through at
# 2e7 and 2e8, not in the rigid model; from 2e9 on the gap falls 10x per decade)
@example(P=TubeParameters(N=2, a_A=0.01481018902072882, b=0.01, gamma_A=0.5235987755982988,
                          gamma_B=0.5323254218582705, k=0.005, mu=4.51946226344226, lambda_=25.653052501263062,
                          c0=0.0, rho=0.5235987755982988, theta0=0.0432485193013305, theta_init=0.02729499350645824))
@example(P=TubeParameters(N=2, a_A=0.0625, b=0.0625, gamma_A=1.0, gamma_B=1.5, k=0.046875, mu=8.0, lambda_=2.0,
                          c0=0.0, rho=1.0, theta0=0.0, theta_init=1.546875))
# found by the search: started flat at theta = 0 with theta0 = 78.8 deg, every half-cell of the full model
# folds through at 2e7..2e9 and none of the rigid one; with theta0 = 78.8 deg, gamma_B = 71.6 deg both fold
# through, but not the same half-cells (the full model's sit on either side of 90 deg, the rigid one's past it)
@example(P=TubeParameters(N=2, a_A=0.0625, b=0.0625, gamma_A=1.0, gamma_B=1.375, k=0.046875, mu=8.0, lambda_=2.0,
                          c0=0.0, rho=1.0, theta0=1.375, theta_init=0.0))
@example(P=TubeParameters(N=2, a_A=0.0625, b=0.0625, gamma_A=1.0, gamma_B=1.25, k=0.046875, mu=3.0, lambda_=2.0,
                          c0=0.0, rho=3.0, theta0=1.375, theta_init=0.0))
def test_rigid_folding_is_the_stiff_limit(P):
    """Started uniform, the full model converges to the rigid-folding model in x as lambda grows.

    How large lambda must be depends on the geometry: on the paper's tube the gap falls like 1/lambda
    beyond 2e7 (measured: 8.8e-4, 1.1e-4, 1.1e-5 m at 2e7, 2e8, 2e9), but with gamma_B near 90 deg
    (a_B many times a_A) it is still pre-asymptotic there (3.3e-3, 1.7e-3, 6.2e-4 m), and beyond
    RIGID_LIMIT_GAMMA_B_MAX not yet shrinking by 2e9, so the search stays below it; and a half-cell
    may fold through in the full model where the rigid one does not, or the other way round (another
    branch of the motion, not comparable: near the flat-folded state each half-cell of the full model
    picks its side of 90 deg). So the property is the limit: over lambda = 2e7, 2e8, 2e9 the gap
    shrinks by at least 1.5x per decade, unless it is already below 1e-3 of the motion (then larger
    lambda is not run) or the smaller lambda's run folds through other half-cells than the rigid one;
    and the last gap is at least 1.5x below the largest, unless the last run is on another branch."""
    P = P.replace(c0=max(P.c0, 0.005))
    rigid = simulate(Scene(name="rigid", params=P, effects=("damping",), t_end=0.3,
                           solver=SolverOptions("dopri5", rtol=1e-10, atol=1e-12)))
    floor = 1e-3 * (np.ptp(rigid.tip_x) + 1e-6)
    # the half-cells that fold through (the rigid model's one DOF folds all of them)
    folds = lambda r: {e["half_cell"] for e in r.events if e["kind"] == "fold_through"}  # noqa: E731
    gaps, other_branch = [], []
    for lam in (2e7, 2e8, 2e9):
        full = simulate(Scene(name="full", params=P.replace(lambda_=lam), t_end=0.3,
                              solver=SolverOptions("rodas4", rtol=1e-9, atol=1e-12)))
        if full.status == 6 or rigid.status == 6:  # a start that folds over itself: both must say so
            assert full.status == rigid.status == 6
            return
        assert full.success and rigid.success
        gaps.append(np.max(np.abs(full.tip_x - rigid.tip_x)))
        other_branch.append(folds(full) != folds(rigid))
        if gaps[-1] < floor:
            break
    for a, b, branch in zip(gaps[:-1], gaps[1:], other_branch[:-1]):
        assert b < a / 1.5 or b < floor or branch, (gaps, floor, other_branch)
    assert gaps[-1] < floor or gaps[-1] < max(gaps) / 1.5 or other_branch[-1], (gaps, floor, other_branch)
