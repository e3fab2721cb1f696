"""Method `cvode`: SUNDIALS CVODE (BDF) over the compiled model, in process (miura_fmu/cvode.py).

Agreement with tight references on the nominal, a stiff and an input-driven scene, events at their
true times, the work counts, the SUNDIALS declarations against the loaded library, and bad options.
"""
from __future__ import annotations

import ctypes
import math
from dataclasses import replace

import numpy as np
import pytest

from miura_fmu import cvode
from miura_fmu.runtime import CompiledModel, SolverOptions
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import model_library, simulate

TIP = 0.3  # m, the scale of the tip position


def tip_error(a, b) -> float:
    return float(np.max(np.hypot(a.tip_x - b.tip_x, a.tip_y - b.tip_y)))


@pytest.fixture(scope="module")
def nominal_ref():
    r = simulate("paper-nominal", options=SolverOptions("dopri5", rtol=1e-12, atol=1e-14))
    assert r.success
    return r


def test_sundials_declarations_match_the_loaded_library(tmp_path, monkeypatch):
    """The glue's sunindextype is the library's: its self-test reads the serial vector's and the dense
    matrix's content through the declared layouts; built with the other width, the same test fails."""
    width = cvode.index_bytes()
    assert width in (4, 8)
    bad, size = cvode.selftest(cvode.glue())
    assert (bad, size) == (0, width)
    monkeypatch.setenv("MIURA_CACHE_DIR", str(tmp_path))
    other = ctypes.CDLL(str(cvode.glue_library(index=12 - width) / cvode.LIBRARY))
    bad, size = cvode.selftest(other)
    assert size == 12 - width and bad != 0


def test_glue_shares_the_model_library_names():
    """The glue and the model library include one header (csrc/miura_shared.h): the glue's statuses
    are the library's (or their prefix) and its monitor columns are the library's, by name."""
    model = CompiledModel.load(model_library(6, ("transverse", "damping")))
    layout = cvode.glue_layout(cvode.glue())
    assert layout["status"] == model.layout.statuses[:len(layout["status"])] and "domain" in layout["status"]
    assert layout["monitor"] == model.layout.monitors
    assert cvode.CvodeInstance(model).monitor_names == model.layout.monitors == model.instance().monitor_names
    assert set(layout["option"]) <= set(SolverOptions.__dataclass_fields__) - {"method"}


def test_nominal_agrees_with_a_tight_dopri5_reference(nominal_ref):
    for rtol, bound in ((1e-6, 1e-6), (1e-8, 2e-8)):  # measured: 7.7e-8 m and 1.6e-9 m
        r = simulate("paper-nominal", options=SolverOptions("cvode", rtol=rtol, atol=rtol / 100))
        assert r.success, r.message
        assert r.t.size == nominal_ref.t.size
        assert tip_error(r, nominal_ref) < bound
        assert abs(r.indexes["settling_time_x"] - nominal_ref.indexes["settling_time_x"]) < 1e-4
        assert abs(r.indexes["settling_time_y"] - nominal_ref.indexes["settling_time_y"]) < 1e-4
        assert r.energy_residual_relative < 100 * rtol
        assert np.all(np.isfinite(r.theta)) and np.all(np.isfinite(r.E_dissipated))


def test_work_counts_are_present_and_consistent(nominal_ref):
    opts = SolverOptions("cvode", rtol=1e-6, atol=1e-8)
    with cvode.settings(jacobian="analytic"):
        r = simulate("paper-nominal", options=opts)
    s = r.stats
    for k in ("rhs_evaluations", "jacobian_evaluations", "lu_decompositions", "steps", "accepted_steps",
              "rejected_steps", "error_test_failures", "convergence_failures", "nonlinear_iterations"):
        assert isinstance(s[k], int) and s[k] >= 0, k
    assert s["steps"] == s["accepted_steps"] + s["rejected_steps"]
    assert s["rejected_steps"] == s["error_test_failures"] + s["convergence_failures"]
    # the model counts every evaluation: CVODE's, plus one inside each analytic Jacobian (miura_jac)
    assert s["rhs_evaluations_jacobian_dq"] == 0
    assert s["rhs_evaluations"] == s["rhs_evaluations_cvode"] + s["jacobian_evaluations"]
    assert 1 <= s["jacobian_evaluations"] <= s["lu_decompositions"] <= s["accepted_steps"]
    assert s["nonlinear_iterations"] >= s["accepted_steps"]
    # BDF reuses its Jacobian over many steps and is not held to dopri5's stability bound (measured:
    # 1540 RHS evaluations against dopri5's 10730 at rtol 1e-8 and 6602 at rtol 1e-6)
    assert s["rhs_evaluations"] < 2500 and s["jacobian_evaluations"] < 60
    assert s["rhs_evaluations"] < 0.4 * simulate("paper-nominal", options=replace(opts, method="dopri5")).stats["rhs_evaluations"]
    # difference-quotient Jacobians cost one RHS evaluation per state
    with cvode.settings(jacobian="dq"):
        d = simulate(load_scene("paper-nominal").with_overrides({"t_end": 1.0}), options=opts)
    n = CompiledModel.load(model_library(6, ("transverse", "damping"))).n_state
    assert d.success and d.stats["rhs_evaluations_jacobian_dq"] == n * d.stats["jacobian_evaluations"] > 0
    assert d.stats["rhs_evaluations"] == d.stats["rhs_evaluations_cvode"] + d.stats["rhs_evaluations_jacobian_dq"]
    assert r.summary()["rhs_evaluations"] == s["rhs_evaluations"]


def test_events_at_their_true_times(nominal_ref):
    """Root finding puts the fold-through of half-cell 1 and the snap-throughs where the tight
    reference's monitors (the roots of its dense output) put them (measured: within 3.5e-12 s and
    1.5e-8 s, the latter cvode's own error at rtol 1e-8), and the state at an event time is on the
    event's surface."""
    r = simulate("paper-nominal", options=SolverOptions("cvode", rtol=1e-8, atol=1e-10))
    ev = {(e["kind"], e["half_cell"]): e for e in r.events}
    ref = {(e["kind"], e["half_cell"]): e for e in nominal_ref.events}
    assert set(ev) == set(ref) and ("fold_through", 1) in ev
    for k, e in ev.items():
        assert abs(e["time"] - ref[k]["time"]) < 1e-7 and e["count"] == ref[k]["count"]
    assert abs(ev["fold_through", 1]["max_abs_theta"] - ref["fold_through", 1]["max_abs_theta"]) < 1e-4
    snap = load_scene("bistable-snap")
    a = simulate(snap, options=SolverOptions("cvode", rtol=1e-8, atol=1e-10))
    b = simulate(snap, options=SolverOptions("dopri5", rtol=1e-12, atol=1e-14))
    sa = sorted((e["half_cell"], e["time"], e["count"]) for e in a.events if e["kind"] == "snap_through")
    sb = sorted((e["half_cell"], e["time"], e["count"]) for e in b.events if e["kind"] == "snap_through")
    assert len(sa) == len(sb) == 2 * snap.params.N
    for (ia, ta, ca), (ib, tb, cb) in zip(sa, sb):
        assert ia == ib and ca == cb and abs(ta - tb) < 1e-7
    # the same run stopped at the first snap-through time: theta = 0 there (it passes at -309 rad/s)
    t0 = sa[0][1]
    short = simulate(replace(snap, t_end=t0, dt_out=t0 / 4), options=SolverOptions("cvode", rtol=1e-8, atol=1e-10))
    assert abs(short.theta[-1, sa[0][0] - 1]) < 1e-7 < abs(short.theta_dot[-1, sa[0][0] - 1]) * 1e-6


def test_stiff_creases_with_a_stable_order(tmp_path):
    """lambda = 2e8: BDF orders 3..5 are not stable for the lightly damped kHz mode (about 4e5 steps
    over 6 s), so a stiff scene runs BDF2 (A-stable); it then agrees with a tight RODAS4 reference."""
    sc = load_scene("stiff-creases").with_overrides({"t_end": 1.5})
    ref = simulate(sc, options=SolverOptions("rodas4", rtol=1e-8, atol=1e-10))
    assert ref.success
    with cvode.settings(max_order=2):
        r = simulate(sc, options=SolverOptions("cvode", rtol=1e-6, atol=1e-8))
    assert r.success, r.message
    assert tip_error(r, ref) < 5e-6  # measured over 6 s: 2.4e-6 m
    assert abs(r.indexes["settling_time_x"] - ref.indexes["settling_time_x"]) < 1e-4
    assert r.stats["steps"] < 30_000  # measured: 25147
    five = simulate(sc, options=SolverOptions("cvode", rtol=1e-6, atol=1e-8))
    assert five.success and tip_error(five, ref) < 5e-6
    assert five.stats["steps"] > 3 * r.stats["steps"]  # the stability bound of the higher orders (127953)


def test_a_scene_with_inputs():
    """boom-on-spacecraft: piecewise-constant base accelerations and tip load, one CVODE start per
    segment; tip, external work and momentum as a tight dopri5 run gives them."""
    sc = load_scene("boom-on-spacecraft")
    ref = simulate(sc, options=SolverOptions("dopri5", rtol=1e-11, atol=1e-13))
    r = simulate(sc, options=SolverOptions("cvode", rtol=1e-7, atol=1e-9))
    assert r.success and ref.success
    assert tip_error(r, ref) < 1e-6
    assert abs(r.W_external[-1] - ref.W_external[-1]) < 1e-6 * abs(ref.W_external).max()
    assert np.max(np.abs(r.outputs["momentum_x"] - ref.outputs["momentum_x"])) < 1e-5 * np.abs(ref.outputs["momentum_x"]).max()
    assert r.energy_residual_relative < 1e-4
    t = r.t
    burn = (t > 3.0) & (t < 3.5)
    assert np.max(np.abs(r.outputs["base_force_x"][burn])) > 0


def test_stopping_at_every_output():
    sc = load_scene("paper-nominal").with_overrides({"t_end": 2.0})
    d = simulate(sc, options=SolverOptions("cvode", rtol=1e-7, atol=1e-9))
    s = simulate(sc, options=SolverOptions("cvode", rtol=1e-7, atol=1e-9, dense=False))
    assert d.success and s.success
    assert s.stats["accepted_steps"] >= sc.grid_size - 1 > d.stats["accepted_steps"]
    assert np.max(np.abs(d.tip_x - s.tip_x)) < 100 * 1e-7 * TIP
    # max_steps counts per output interval there (as for the other methods), per run with dense output
    short = replace(sc, t_end=0.5)
    assert simulate(short, options=SolverOptions("cvode", rtol=1e-7, atol=1e-9, dense=False, max_steps=50)).success
    assert simulate(short, options=SolverOptions("cvode", rtol=1e-7, atol=1e-9, max_steps=50)).status == 1


def test_failures_are_reported():
    sc = load_scene("paper-nominal").with_overrides({"t_end": 0.5})
    r = simulate(sc, options=SolverOptions("cvode", max_steps=50))
    assert r.status == 1 and "maximum number of steps" in r.message and "max_steps = 50" in r.message
    assert np.isnan(r.tip_x[-1]) and np.isfinite(r.tip_x[0])
    push = replace(sc, effects=("transverse", "damping", "tip_load"), inputs={"tip_force_x": ((0.0, -10.0),)})
    f = simulate(push, options=SolverOptions("cvode", rtol=1e-7, atol=1e-10))
    assert f.status == 6 and "folded over itself" in f.message and "reached 180 deg at t =" in f.message
    valid = np.isfinite(f.theta[:, 0])
    assert valid[0] and not valid[-1] and np.max(np.abs(f.theta[valid])) <= math.pi


def test_bad_options_give_clear_errors():
    with pytest.raises(ValueError, match="`method` = 'cvodes'.*cvode"):
        SolverOptions("cvodes")
    with pytest.raises(ValueError, match="`rtol`"):
        SolverOptions("cvode", rtol=-1.0)
    with pytest.raises(ValueError, match="`max_order` = 7"):
        with cvode.settings(max_order=7):
            pass
    with pytest.raises(TypeError, match="unknown cvode setting.*order"):
        with cvode.settings(order=2):
            pass
    with pytest.raises(ValueError, match="`jacobian` = 'exact'.*auto, analytic, dq"):
        cvode.CvodeInstance(CompiledModel.load(model_library(6, ("transverse", "damping"))), jacobian="exact")
    assert cvode.SETTINGS == {"jacobian": "auto", "max_order": 5, "stability_detection": True}
    with pytest.raises(ValueError, match="runs method 'cvode' only"):
        m = CompiledModel.load(model_library(6, ("transverse", "damping")))
        cvode.CvodeInstance(m, jacobian="dq").simulate(np.array([0.0, 1e-3]), np.zeros(m.n_state),
                                                        np.zeros(m.n_param), (), SolverOptions("dopri5"))


def test_the_fmu_refuses_an_in_process_method(tmp_path):
    from miura_fmu.fmu.builder import FmuBuildError, build_fmu

    sc = replace(load_scene("paper-nominal"), solver=SolverOptions("cvode"), fmu_method=None)
    with pytest.raises(FmuBuildError, match="'cvode'.*in process only.*rk4, dopri5, rodas4"):
        build_fmu(sc, output=tmp_path / "x.fmu")


def test_auto_jacobian_is_the_one_of_fewer_operations():
    """``jacobian="auto"`` (the default) takes the generated Jacobian where it costs fewer operations than n_state
    right-hand sides, from the model's own counts: at N = 6 (expanded Jacobian) the generated one, and a model whose
    Jacobian counts more than that gets the difference quotients."""
    m = CompiledModel.load(model_library(6, ("transverse", "damping")))
    n = m.meta["instructions"]
    assert n["dynamics"] + n["inertia"] + n["jacobian"] < 0.3 * m.n_state * n["dynamics"]
    assert cvode.cheaper_jacobian(m) == "analytic"
    inst = cvode.CvodeInstance(m)
    try:
        assert inst.jacobian == "analytic"
    finally:
        inst.close()

    class Costly:  # the counts of a looped Jacobian (N > 8): more than n_state right-hand sides
        n_state = 49
        meta = {"instructions": {"dynamics": 7876, "inertia": 700, "jacobian": 885098 - 7876 - 700}}

    assert cvode.cheaper_jacobian(Costly()) == "dq"
    r = simulate(load_scene("paper-nominal").with_overrides({"t_end": 0.5}))
    assert r.method == "cvode" and r.stats["rhs_evaluations_jacobian_dq"] == 0 < r.stats["jacobian_evaluations"]
