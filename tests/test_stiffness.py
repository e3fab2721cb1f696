"""The shipped scenes' method ``auto`` (miura_fmu/stiffness.py): cvode, or rodas4 where the tube has stiff, lightly
damped modes, chosen from dF/dx at the start; every shipped scene that runs it resolves to what it ran before it
existed, and its results are those of that method."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from miura_fmu.runtime import SolverOptions
from miura_fmu.runtime.library import CompiledModel
from miura_fmu.scenes import list_scenes, load_scene
from miura_fmu.simulate import initial_state, model_library, simulate
from miura_fmu.stiffness import ALPHA_BDF5, STIFF_RATE, auto_method, jacobian_dq, stiff_modes


def test_bdf5_wedge_and_the_rule_on_known_spectra():
    assert math.degrees(ALPHA_BDF5) == pytest.approx(51.84)
    slow_wedge = np.diag([-10.0, -1e4])  # real, however fast: inside every BDF wedge
    assert stiff_modes(slow_wedge).size == 0
    def osc(rate, zeta):  # a damped oscillator with eigenvalues rate * (-zeta +- i sqrt(1 - zeta^2))
        w = rate
        return np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]])
    assert stiff_modes(osc(5 * STIFF_RATE, 0.05)).size == 2      # fast and lightly damped: 87 deg
    assert stiff_modes(osc(5 * STIFF_RATE, 0.9)).size == 0       # fast, well damped: 26 deg
    assert stiff_modes(osc(0.5 * STIFF_RATE, 0.05)).size == 0    # lightly damped but slow
    growing = np.array([[3e3, 0.0], [0.0, -1.0]])                 # the motion itself (Re > 0)
    assert stiff_modes(growing).size == 0


def test_the_difference_quotient_jacobian_is_the_generated_one():
    sc = load_scene("paper-nominal").with_overrides({"lambda": 2e8})
    model = CompiledModel.load(model_library(sc.params.N, sc.effects))
    model.ensure_jacobian()
    p = np.array(sc.params.values_for(model.param_names))
    x0 = initial_state(sc, model)
    inst = model.instance()
    try:
        n = 2 * model.n_dof
        J = inst.jacobian(x0, p)[:n, :n]
        Jdq = jacobian_dq(lambda x: inst.rhs(x, p), x0, n)
        assert auto_method(lambda x: inst.rhs(x, p), x0, model.n_dof) == "rodas4"
    finally:
        inst.close()
    np.testing.assert_allclose(Jdq, J, rtol=1e-5, atol=1e-6 * np.abs(J).max())


@pytest.mark.parametrize("lam, expected", [(2e4, "cvode"), (2e6, "cvode"), (5e6, "rodas4"), (2e8, "rodas4"),
                                           (1e15, "rodas4")], ids=lambda v: f"{v:g}" if isinstance(v, float) else v)
def test_auto_over_lambda(lam, expected):
    sc = replace(load_scene("paper-nominal"), t_end=0.02).with_overrides({"lambda": lam})
    r = simulate(sc)
    assert (sc.solver.method, r.method, r.summary()["method"]) == ("auto", expected, expected)


@pytest.mark.parametrize("name", [n for n in list_scenes() if load_scene(n).solver.method == "auto"])
def test_every_shipped_auto_scene_runs_cvode_and_its_results(name):
    sc = replace(load_scene(name), t_end=0.05)
    r = simulate(sc)
    assert r.method == "cvode"
    direct = simulate(sc, options=replace(sc.solver, method="cvode"))
    assert np.array_equal(r.theta, direct.theta) and np.array_equal(r.x, direct.x) and r.stats == direct.stats


def test_auto_is_in_process_only():
    with pytest.raises(ValueError, match="the FMU runs"):
        replace(load_scene("paper-nominal"), fmu_method="auto")
    assert SolverOptions("auto").method_info.runs_in == "auto"


@pytest.mark.parametrize("lam", [2e4, 2e8])
def test_the_generated_jacobian_gives_the_difference_quotients_choice(lam):
    """Where the model library links the generated Jacobian, ``auto`` reads dF/dx from it: the same matrix as the
    difference quotients to their error, and the same method, at both ends of the paper's lambda."""
    sc = load_scene("paper-nominal").with_overrides({"lambda": lam})
    model = CompiledModel.load(model_library(sc.params.N, sc.effects))
    assert model.meta["jacobian"] == "linked"
    inst = model.instance()
    try:
        p, x0, u = np.array(sc.params.values_for(model.param_names)), initial_state(sc, model), ()
        n = 2 * model.n_dof
        J_dq = jacobian_dq(lambda x: inst.rhs(x, p, u), x0, n)
        J = inst.jacobian(x0, p, u)[:n, :n]
        assert np.max(np.abs(J - J_dq)) <= 1e-5 * np.max(np.abs(J))
        rhs = lambda x: inst.rhs(x, p, u)  # noqa: E731
        assert auto_method(rhs, x0, model.n_dof, lambda x: inst.jacobian(x, p, u)) == auto_method(rhs, x0, model.n_dof)
    finally:
        inst.close()
