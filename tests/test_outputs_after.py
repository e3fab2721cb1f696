"""Outputs computed after the integration, from the stored states (`Instance.post`, the generated ``mz_post``, four
states at a time where the machine has the lanes code: casadi_model/lanes.py): the integrators store states only
(``outputs=False``), the states are bit for bit those of a run that computes its outputs inside, and the outputs
and derived outputs of those states are the values the outputs inside the integration gave, to 1e-12 of each
output's scale (libmvec's transcendentals against libm's; bit for bit without the lanes code), for every method; a
state whose outputs are not finite is reported with its row."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from miura_fmu.runtime import CompiledModel, SolverOptions
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import instance_for, initial_state, model_library, simulate


def assert_same_outputs(a: np.ndarray, b: np.ndarray) -> None:
    """Equal to 1e-12 of the outputs' largest value (the lanes code's libmvec against libm; the energy residual is a
    difference of energies, so its error is one of theirs)."""
    scale = np.max(np.abs(b))
    assert np.max(np.abs(a - b)) <= 1e-12 * scale, np.max(np.abs(a - b)) / scale


@pytest.fixture(scope="module")
def nominal():
    sc = load_scene("paper-nominal").with_overrides({"t_end": 0.3})
    model = CompiledModel.load(model_library(sc.params.N, sc.effects))
    return sc, model, np.array(sc.params.values_for(model.param_names)), initial_state(sc, model)


@pytest.mark.parametrize("method, dense", [("dopri5", True), ("dopri5", False), ("rodas4", True), ("rk4", True),
                                           ("cvode", True)])
def test_outputs_after_the_integration_equal_those_inside_it(nominal, method, dense):
    sc, model, p, x0 = nominal
    opts = dataclasses.replace(sc.solver, method=method, dense=dense, h=1e-4)
    t = np.linspace(0.0, 0.3, 301)
    u = np.zeros(max(model.n_input, 1))
    runs = []
    for outputs in (True, False):
        inst = instance_for(opts.method_info, model)
        try:
            runs.append(inst.simulate(t, x0, p, u, opts, outputs=outputs))
        finally:
            inst.close()
    (X1, Y1, st1, r1), (X2, Y2, st2, r2) = runs
    assert st1 == st2 == 0 and r1 == r2 == t.size - 1 and Y2 is None
    np.testing.assert_array_equal(X1, X2)  # the outputs do not change the integration
    ev = model.instance()
    try:
        ref = ev.reference(x0, p)
        Y, D, st, bad = ev.post(X2, p, u, ref)
        assert st == 0 and bad == -1
        assert_same_outputs(Y, Y1)
        assert_same_outputs(D, ev.derived(X2, p, ref))
    finally:
        ev.close()


def test_simulate_results_are_the_outputs_of_the_states(nominal):
    sc, model, p, x0 = nominal
    r = simulate(sc)
    inst = instance_for(SolverOptions("cvode").method_info, model)
    try:
        X, Y, st, _ = inst.simulate(r.t, x0, p, np.zeros(1), dataclasses.replace(sc.solver, method="cvode"))
    finally:
        inst.close()
    col = {nm: k for k, nm in enumerate(model.output_names)}
    assert st == 0 and r.method == "cvode"
    np.testing.assert_array_equal(r.theta, Y[:, [col[f"theta[{i}]"] for i in range(1, 13)]])  # copies of states
    assert_same_outputs(r.x[:, 1:], Y[:, [col[f"x[{i}]"] for i in range(1, 13)]])
    assert_same_outputs(r.T[:, None], Y[:, [col["T"]]])
    assert_same_outputs(r.V[:, None], Y[:, [col["V"]]])
    assert_same_outputs(r.derived["tip_x"][:, None], r.tip_x[:, None])


def test_a_state_without_finite_outputs_is_reported_with_its_row(nominal):
    sc, model, p, x0 = nominal
    X = np.tile(x0, (6, 1))
    X[3, 0] = np.nan
    ev = model.instance()
    try:
        Y, D, st, bad = ev.post(X, p, (), ev.reference(x0, p))
    finally:
        ev.close()
    assert model.layout.statuses[st] == "non_finite" and bad == 3
    assert np.all(np.isfinite(Y[:3]))
