"""The generated products the compiled adjoint evaluates (miura_fmu.studies.design.derivative_library):
``mz_design_bwd``, which computes the acceleration and the solves with the mass matrix itself, gives the
product ``mz_design_vjp1`` gives with them supplied, and its Cholesky (`chol_solve_sx`) solves as numpy
does and says a matrix that is not positive definite with non-finite values. The compiled runs report the model
library's statuses."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from miura_fmu.scenes import load_scene
from miura_fmu.studies.design.derivative_library import DERIVATIVE_LIBRARY, chol_solve_sx
from miura_fmu.studies.design.optimize import DesignSettings, design_model, problem_for_scene
from test_design import need


def test_fused_backward_product_equals_the_product_given_the_acceleration():
    prob = problem_for_scene(load_scene("paper-nominal").with_overrides({"N": 1}),
                             DesignSettings(horizon=1.0, intervals=100, xhat_max=1e-4))
    lib = str(prob.model.folder / DERIVATIVE_LIBRARY)
    f = {name: ca.external(name, lib) for name in ("mz_mass", "mz_force", "mz_design_vjp1", "mz_design_bwd")}
    n = prob.model.n_dof
    rng = np.random.default_rng(3)
    for _ in range(5):  # states about the start, with speeds, and random adjoint seeds
        q = prob.x0[:n] + 0.05 * rng.standard_normal(n)
        qd = rng.standard_normal(n)
        lam = rng.standard_normal(2 * n)
        M = np.array(f["mz_mass"](q, prob.p))
        a = np.linalg.solve(M, np.array(f["mz_force"](q, qd, prob.p, np.zeros(0))).ravel())
        W = np.linalg.solve(M, lam[n:])
        expected = np.array(f["mz_design_vjp1"](q, qd, prob.p, a, W)).ravel()
        fused = np.array(f["mz_design_bwd"](q, qd, prob.p, lam[n:])).ravel()
        assert fused.shape == expected.shape == (2 * n + prob.p.size,)
        np.testing.assert_allclose(fused, expected, rtol=1e-10, atol=1e-12 * np.abs(expected).max())


def test_symbolic_cholesky_solves_and_flags_a_matrix_that_is_not_positive_definite():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((5, 5))
    M = A @ A.T + 5 * np.eye(5)
    B = rng.standard_normal((5, 2))
    Ms, Bs = ca.SX.sym("M", 5, 5), ca.SX.sym("B", 5, 2)
    solve = ca.Function("solve", [Ms, Bs], [chol_solve_sx(Ms, Bs)])
    np.testing.assert_allclose(np.array(solve(M, B)), np.linalg.solve(M, B), rtol=1e-12)
    indefinite = M - 20 * np.eye(5)
    assert np.linalg.eigvalsh(indefinite).min() < 0
    assert not np.isfinite(np.array(solve(indefinite, B))).all()


def test_a_limit_seed_starts_at_its_first_cotangent():
    """KS's backward problem is made where its first grid cotangent is: with the overshoot far below a
    loose limit it never starts (its gradient exactly 0) and J's gradient is the same to the last digit;
    with the limit active it starts and restarts at the grid entries near the maximum."""
    scene = load_scene("paper-nominal").with_overrides({"N": 1})
    runs = {}
    for xhat_max in (1e-4, 1.0):
        prob = problem_for_scene(scene, DesignSettings(horizon=1.0, intervals=100, xhat_max=xhat_max,
                                                       per_half_cell=True))
        need("cvodes", prob.model)
        before = dict(prob.integrator.work)
        g = prob.gradient(prob.w_of(np.full(2, 0.002)))
        runs[xhat_max] = g, {k: v - before.get(k, 0) for k, v in prob.integrator.work.items()}
    (active, w_active), (loose, w_loose) = runs[1e-4], runs[1.0]
    assert np.all(active["dks"] != 0) and np.all(loose["dks"] == 0)
    assert np.array_equal(active["dJ"], loose["dJ"])
    assert w_active["backward_restarts"] >= 1 and w_loose["backward_restarts"] == 0
    assert w_active["backward_steps"] > w_loose["backward_steps"] > 0


@pytest.mark.parametrize("solver", ["cvodes", "dopri5"])
def test_compiled_runs_report_the_model_librarys_statuses(solver):
    """The design's compiled runs return the model library's statuses (csrc/miura_shared.h), named in its order;
    a run that fails says which status with the design's own words."""
    import ctypes

    from miura_fmu.runtime import CompiledModel
    from miura_fmu.simulate import model_library
    from miura_fmu.studies.design.trajectory import STATUS, build_adjoint_library

    scene = load_scene("paper-nominal").with_overrides({"N": 1})
    model = design_model(1, scene.effects)
    need(solver, model)
    lib = ctypes.CDLL(str(build_adjoint_library(model.folder, model.n_dof, len(model.param_names), solver)))
    lib.mda_statuses.restype = ctypes.c_char_p
    names = lib.mda_statuses().decode().rstrip(",").split(",")
    assert tuple(names) == CompiledModel.load(model_library(1, scene.effects)).layout.statuses
    assert names[0] == "ok" and set(names[1:]) <= set(STATUS)
