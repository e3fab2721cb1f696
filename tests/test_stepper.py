"""The runtime `Stepper` (miura_fmu/runtime/stepper.py) in process: stepping by communication intervals
equals the in-process dense run, save/restore continues bit for bit, options are validated by
`SolverOptions` and a bad one changes nothing, and the library's layout is what the runtime reads.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from miura_fmu.runtime import CompiledModel, SolverOptionError, SolverOptions
from miura_fmu.simulate import initial_state, model_library, simulate
from miura_fmu.runtime.stepper import Stepper


@pytest.fixture(scope="module")
def setup(nominal_scene):
    sc = dataclasses.replace(nominal_scene, t_end=0.3)
    model = CompiledModel.load(model_library(sc.params.N, sc.effects))
    return sc, model


def new_stepper(sc, model) -> Stepper:
    st = Stepper(model, sc.fmu_solver)
    st.x[:] = initial_state(sc, model)
    st.p[:] = sc.params.values_for(model.param_names)
    return st


def run(st: Stepper, k0: int, n: int, h: float, t_end: float) -> np.ndarray:
    tips = []
    for k in range(k0, k0 + n):
        assert st.advance(k * h, (k + 1) * h, t_end, False) == 0
        assert st.evaluate_kinematics() == 0
        tips.append(st.y[3 * 2 * st.model.N - 1])
    return np.array(tips)


def test_stepping_equals_the_dense_run_and_restores_bit_for_bit(setup):
    sc, model = setup
    h, n = 1e-3, round(sc.t_end / 1e-3)
    ref = simulate(sc, options=sc.fmu_solver)
    st = new_stepper(sc, model)
    first = run(st, 0, 100, h, sc.t_end)
    saved = st.save()
    A = run(st, 100, n - 100, h, sc.t_end)
    st.restore(saved)
    B = run(st, 100, n - 100, h, sc.t_end)
    assert np.array_equal(A, B)
    tips = np.concatenate([first, A])
    assert np.max(np.abs(tips - ref.tip_x[1:])) < 1e-14  # the same steps as the dense run
    assert st.stats()["steps"] == ref.stats["steps"]
    st.close()


def test_options_are_validated_and_a_new_method_starts_over(setup):
    sc, model = setup
    st = new_stepper(sc, model)
    run(st, 0, 10, 1e-3, sc.t_end)
    with pytest.raises(SolverOptionError) as e:
        st.set_options(rtol=0.0)
    assert (e.value.name, e.value.value) == ("rtol", 0.0) and "[1e-14, inf)" in e.value.rule
    assert st.options == sc.fmu_solver
    assert st.set_options(rtol=sc.fmu_solver.rtol) is False  # the value it had
    assert st.carry()[list(model.layout.carry).index("lead")] > 0
    assert st.set_options(method="rodas4", rtol=1e-6) is True and st.method_code == model.methods["rodas4"]
    assert st.carry()[list(model.layout.carry).index("lead")] == 0  # the integrator starts over
    st.close()


def test_the_layout_comes_from_the_library(setup):
    _, model = setup
    L = model.layout
    assert L.options == tuple(f.name for f in dataclasses.fields(SolverOptions) if f.name != "method")
    assert set(L.methods) == {"rk4", "dopri5", "rodas4"} and len(L.monitors) == model.n_mon
    assert L.status_message(L.statuses.index("max_steps")).startswith("the maximum number of steps")
    assert SolverOptions().vector().size == len(L.options)
