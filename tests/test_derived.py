"""The generated start state and derived outputs (casadi_model/derived.py) and the layout codegen
writes for them (casadi_model/layout.py): x0 is the start values, the derived outputs equal their
definitions (computed here independently from the states and outputs), and the dependencies in
meta.json are what the generated code does (a parameter an output does not list leaves it unchanged;
one it lists moves it).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from miura_fmu.runtime import CompiledModel
from miura_fmu.simulate import model_library, simulate


@pytest.fixture(scope="module")
def nominal(nominal_scene):
    sc = dataclasses.replace(nominal_scene, t_end=0.4)
    return sc, CompiledModel.load(model_library(sc.params.N, sc.effects)), simulate(sc)


def test_the_start_state_is_the_start_values(nominal):
    sc, model, _ = nominal
    P = sc.params.replace(theta_init=[1.0 + 0.01 * i for i in range(12)], theta_dot_init=0.5)
    inst = model.instance()
    x0 = inst.start_state(P.start_values(model.n_dof), P.values_for(model.param_names))
    inst.close()
    assert model.meta["start_names"][:2] == ["theta_init[1]", "theta_init[2]"]
    assert np.array_equal(x0, list(P.theta_init) + [0.5] * 12 + [0.0] * model.n_quad)


def test_the_rigid_model_takes_one_start_value():
    from miura_fmu.scenes import load_scene

    sc = load_scene("stiff-creases-rigid")
    model = CompiledModel.load(model_library(sc.params.N, sc.effects))
    assert model.n_dof == 1 and model.n_start == 4 * sc.params.N
    inst = model.instance()
    x0 = inst.start_state(sc.params.start_values(1), sc.params.values_for(model.param_names))
    inst.close()
    assert np.array_equal(x0[:2], [sc.params.theta_init[0], sc.params.theta_dot_init[0]])
    with pytest.raises(ValueError, match="must be uniform"):
        sc.params.replace(theta_init=[1.0] + [1.1] * (2 * sc.params.N - 1)).start_values(1)


def test_the_derived_outputs_equal_their_definitions(nominal):
    _, model, r = nominal
    n2 = 2 * model.N
    D = r.derived
    assert list(D) == list(model.derived_names)
    for i in range(1, n2 + 1):
        assert np.max(np.abs(D[f"dx[{i}]"] - (r.x[:, i] - r.x[0, i]))) < 1e-15
        assert np.max(np.abs(D[f"dy[{i}]"] - (r.y[:, i] - r.y[0, i]))) < 1e-15
    assert np.array_equal(D["tip_x"], r.x[:, -1]) and np.array_equal(D["length"], r.x[:, -1])
    assert np.array_equal(D["tip_y"], r.y[:, -1])
    E = r.T + r.V + r.E_dissipated
    assert np.max(np.abs(D["energy_residual"] - (E - E[0]))) < 1e-14 * np.max(np.abs(E))
    assert D["energy_residual"][0] == 0.0 and np.max(np.abs(D["energy_residual"])) > 0  # solver error, not nothing


def test_the_layout_lists_what_the_generated_code_does(nominal):
    sc, model, r = nominal
    meta, n2 = model.meta, 2 * model.N
    derived = {o["name"]: o for o in meta["derived"]}
    assert [o["name"] for o in meta["derived"]] == list(model.derived_names)
    # at the start dx = x - x(0) and the balance are structurally 0: their start values depend on nothing
    for name in ["dx[1]", f"dy[{n2}]", "energy_residual", "E_dissipated"]:
        assert derived[name]["initial"] == [], name
    assert derived["tip_x"]["same_as"] == f"x[{n2}]" and derived["tip_y"]["same_as"] == f"y[{n2}]"
    assert {"theta_init[1]", f"theta_init[{n2}]", "b"} <= set(derived["tip_x"]["initial"])
    assert not {"k", "c0", "rho"} & (set(derived["tip_x"]["initial"]) | set(derived["tip_x"]["parameters"]))
    assert derived["energy_residual"]["state"] == ["q", "qd", "E"] and derived["E_dissipated"]["state"] == ["E"]
    assert all(o["inputs"] == [] for o in meta["derived"])
    # numerically: at a fixed state, a parameter not listed leaves an output unchanged, a listed one moves it
    inst = model.instance()
    x = np.concatenate([r.theta[-1], r.theta_dot[-1], [r.E_dissipated[-1]]])
    p = np.array(sc.params.values_for(model.param_names))
    ref = inst.reference(np.concatenate([r.theta[0], r.theta_dot[0], [0.0]]), p)
    base = inst.derived(x, p, ref)[0]
    for j, pname in enumerate(model.param_names):
        q = p.copy()
        q[j] *= 1.01
        moved = inst.derived(x, q, ref)[0] != base
        for k, o in enumerate(meta["derived"]):
            assert moved[k] == (pname in o["parameters"]), (o["name"], pname)
    inst.close()
