"""Continuous stepping of the FMU across communication points (docs/fmu.md, "Stepping").

With nothing changed since the last fmi2DoStep, the FMU continues its integrator from the lead point
(which may lie past the communication point) and interpolates; at a change (a new value of an input,
a tunable parameter or a solver option) it restarts from the state at the communication point. The
rules tested here:

- no change: the values at every communication point equal the in-process run of the same method
  with dense output (`simulate`, `SolverOptions(dense=True)`) to 1e-9 m, whatever the communication
  step; with stopTime given, the same steps and bits (and the same work counts);
- the FMU state holds the lead point, the step size, the dense coefficients and the monitors: a state
  saved between two communication points inside one integrator step continues bit for bit;
- a rollback followed by a different input restarts at the change, bit for bit as a run that made the
  change there without a rollback, and within the solver's tolerance of simulate() switching the
  input there; setting the value a variable already has is not a change;
- a look-ahead step that fails past the communication point falls back to stepping to the point;
- fold-through events keep their true times, also when found past the communication point, and a
  restart before an event drops it until it happens again;
- RK4 stops at every communication point.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fmpy import read_model_description  # noqa: E402
from fmu_helpers import carry_layout, close, open_slave  # noqa: E402

from miura_fmu.fmu.builder import build_fmu, state_contents  # noqa: E402
from miura_fmu.runtime import SolverOptions  # noqa: E402
from miura_fmu.runtime.library import monitor_columns  # noqa: E402
from miura_fmu.scenes import load_scene  # noqa: E402
from miura_fmu.simulate import simulate  # noqa: E402

T_END = 1.0  # s: the transient, with the fold-through of half-cell 1 at 0.017 s
PUSH = -10.0  # N on the tip without contact: a half-cell folds over itself at about 0.106 s
BOOM_INPUTS = ("tip_force_x", "tip_force_y", "base_acc_x", "base_acc_y")


def push_scene():
    return dataclasses.replace(load_scene("paper-nominal"), t_end=0.2,
                               effects=("transverse", "damping", "tip_load"), inputs={"tip_force_x": ((0.0, 0.0),)})


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("stepping")
    return {
        "nominal": build_fmu("paper-nominal", {"t_end": T_END}, d / "nominal.fmu"),
        "boom": build_fmu("boom-on-spacecraft", {"t_end": T_END}, d / "boom.fmu"),
        "push": build_fmu(push_scene(), output=d / "push.fmu"),
    }


def solver_state(s) -> dict:
    """The FMU state as serialized: the integrator's carry (work counts, lead point, monitors)."""
    st = s.getFMUstate()
    data = state_contents(s.serializeFMUstate(st))
    s.freeFMUstate(st)
    c = np.array(data["carry"])
    layout = carry_layout()  # the compiled solver's names of the carry fields and monitors
    out = {k: c[i] for i, k in enumerate(layout.carry)}
    # carry: the fields, the monitors and those before the lead step (6 per DOF each), then 7 state vectors
    n_mon = len(layout.monitors)
    n_dof = (c.size - len(layout.carry) - 7 * len(data["x"])) // (2 * n_mon)
    out["monitors"] = monitor_columns(layout.monitors_of(c, n_dof), layout.monitors)  # by name
    out["t"] = data["t"]
    return out


def run(s, vr, h, n, names, k0=0, before=None):
    """n steps of h from the communication point k0 h, reading `names` after each."""
    out = []
    for k in range(k0, k0 + n):
        if before:
            before(k)
        s.doStep(k * h, h)
        out.append(s.getReal([vr[nm] for nm in names]))
    return np.array(out)


# -- no change: the in-process dense run ---------------------------------------------------------
@pytest.mark.parametrize("method, rtol", [("dopri5", 1e-8), ("rodas4", 1e-6)])
def test_without_changes_the_fmu_is_the_in_process_dense_run(fmus, method, rtol):
    sc = dataclasses.replace(load_scene("paper-nominal"), t_end=T_END)
    opts = dataclasses.replace(sc.solver, method=method, rtol=rtol)
    assert opts.dense
    ref = simulate(sc, options=opts)  # dt_out 1 ms
    stopping = simulate(sc, options=dataclasses.replace(opts, dense=False))
    assert ref.success and stopping.success
    setting = {"integer": {"solver_method": {"rk4": 0, "dopri5": 1, "rodas4": 2}[method]},
               "real": {"tolerance": rtol, "abs_tolerance": opts.atol}}
    for h, stop in ((1e-3, T_END), (1e-2, T_END), (1e-3, None), (0.05, None)):
        s, vr = open_slave(fmus["nominal"], f"dense{h}", stop=stop, **setting)
        n = round(T_END / h)
        Y = run(s, vr, h, n, ["tip_x", "tip_y"])
        st = solver_state(s)
        close(s)
        k = np.round(np.arange(1, n + 1) * h / 1e-3).astype(int)
        err = float(np.max(np.abs(Y - np.column_stack([ref.tip_x[k], ref.tip_y[k]]))))
        print(f"{method} h = {h} stop = {stop}: max error {err:.3g} m, {st['steps']:.0f} steps "
              f"(in process dense {ref.stats['steps']}, stopping {stopping.stats['steps']})")
        assert err <= 1e-9, (h, stop, err)  # m
        if stop is not None:
            # the same steps as in process: the same work, and the same values up to the rounding of
            # the times (the FMU's point is k h + h, the in-process grid's (k + 1) h)
            assert (st["steps"], st["rhs_evaluations"]) == (ref.stats["steps"], ref.stats["rhs_evaluations"]), (h, st)
            assert err < 1e-14, (h, err)
        # the point of it: fewer steps than stopping at every communication point
        assert st["steps"] < 0.8 * stopping.stats["steps"] or h > 1e-3


def test_steps_end_at_stop_time(fmus):
    s, vr = open_slave(fmus["nominal"], "stop", stop=0.5)
    run(s, vr, 1e-3, 500, ["tip_x"])
    assert solver_state(s)["t_lead"] == 0.5
    close(s)
    s, vr = open_slave(fmus["nominal"], "free")
    run(s, vr, 1e-3, 500, ["tip_x"])
    assert solver_state(s)["t_lead"] > 0.5  # without stopTime the last step runs past the point
    close(s)


# -- the FMU state holds the integrator ----------------------------------------------------------
def test_state_saved_inside_one_integrator_step_continues_bit_for_bit(fmus, tmp_path):
    path = fmus["nominal"]
    md = read_model_description(str(path))
    outs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    h = 1e-4  # far below the integrator's step (about 3 ms here): many points inside one step
    plain, vr = open_slave(path, "plain")
    D = run(plain, vr, h, 700, outs)
    close(plain)
    s, vr = open_slave(path, "saved")
    run(s, vr, h, 300, outs)
    st = solver_state(s)
    assert st["lead"] == 2 and st["t_lead"] > st["t"] + h  # the state is taken inside an integrator step
    state = s.getFMUstate()
    blob = s.serializeFMUstate(state)
    A = run(s, vr, h, 400, outs, k0=300)
    s.setFMUstate(state)
    B = run(s, vr, h, 400, outs, k0=300)
    restored = s.deSerializeFMUstate(blob)
    s.setFMUstate(restored)
    C = run(s, vr, h, 400, outs, k0=300)
    for x in (state, restored):
        s.freeFMUstate(x)
    close(s)
    assert np.array_equal(A, B) and np.array_equal(A, C)
    assert np.array_equal(A, D[300:])  # and saving the state changed nothing


# -- changes -----------------------------------------------------------------------------------------
def test_setting_the_value_a_variable_has_is_not_a_change(fmus):
    names = ["tip_x", "tip_y", "base_force_x", "W_external"]
    h, n = 1e-3, 200
    a, vr = open_slave(fmus["boom"], "a")
    A = run(a, vr, h, n, names)
    close(a)
    b, _ = open_slave(fmus["boom"], "b")
    same = [vr[k] for k in BOOM_INPUTS + ("k", "c0", "tolerance", "max_step")]
    B = run(b, vr, h, n, names, before=lambda k: b.setReal(same, b.getReal(same)))
    close(b)
    assert np.array_equal(A, B)


def test_a_restart_keeps_the_error_within_the_tolerance(fmus):
    """A new tolerance, set back before the step, is a change: the FMU restarts from the interpolated
    state with the same equations. The run moves by the interpolant's error, within the tolerance."""
    names = ["tip_x", "tip_y"]
    h, n, k_change = 1e-3, 300, 50
    a, vr = open_slave(fmus["nominal"], "a")
    A = run(a, vr, h, n, names)
    close(a)
    b, _ = open_slave(fmus["nominal"], "b")
    tol = [vr["tolerance"]]

    def restart_at(k):
        if k % k_change == k_change - 1:
            b.setReal(tol, [1e-6])
            b.setReal(tol, [1e-8])

    B = run(b, vr, h, n, names, before=restart_at)
    close(b)
    diff = float(np.max(np.abs(A - B)))
    print(f"6 restarts: max |tip(restarted) - tip(continuous)| = {diff:.3g} m")
    assert 0 < diff < 1e-9, diff  # m; observed 2e-12 m after 6 restarts at rtol 1e-8


def test_rollback_with_a_different_input_restarts_at_the_change(fmus):
    names = ["tip_x", "tip_y", "base_force_x", "momentum_x", "W_external"]
    h, n1, n2 = 1e-3, 50, 100
    acc = 2.0  # m/s2 along x from t = 0.05 s
    s, vr = open_slave(fmus["boom"], "rollback")
    run(s, vr, h, n1, names)
    state = s.getFMUstate()
    A = run(s, vr, h, n2, names, k0=n1)
    s.setFMUstate(state)
    s.setReal([vr["base_acc_x"]], [acc])
    B = run(s, vr, h, n2, names, k0=n1)
    s.freeFMUstate(state)
    close(s)
    c, _ = open_slave(fmus["boom"], "straight")
    run(c, vr, h, n1, names)
    c.setReal([vr["base_acc_x"]], [acc])
    C = run(c, vr, h, n2, names, k0=n1)
    close(c)
    assert np.array_equal(B, C)  # the restart happened at the change, as without the rollback
    assert np.max(np.abs(A[:, 0] - B[:, 0])) > 1e-5  # and the input acts
    # simulate() with the input switched at 0.05 s (it stops and restarts there exactly)
    sc = load_scene("boom-on-spacecraft")
    inputs = {nm: ((0.0, 0.0),) for nm in BOOM_INPUTS} | {"base_acc_x": ((0.0, 0.0), (n1 * h, acc))}
    ref = simulate(dataclasses.replace(sc, inputs=inputs, t_end=(n1 + n2) * h))
    assert ref.success
    err = float(np.max(np.abs(B[:, 0] - ref.tip_x[n1 + 1:])))
    print(f"rollback + input switch against simulate(): {err:.3g} m")
    assert err < 1e-9, err  # m; the restart from the interpolated state: observed 4.7e-13 m at rtol 1e-8


def test_failed_look_ahead_falls_back_to_stepping_to_the_point(fmus):
    """A 10 N push folds a half-cell over itself at t* = 0.1056 s. A doStep to a point just before t*
    succeeds although the integrator's own next step would cross t*: that step fails, and the FMU
    steps to the point instead (its lead is then exactly there). The next doStep fails clearly."""
    s, vr = open_slave(fmus["push"], "push")
    s.setReal([vr["tip_force_x"]], [PUSH])
    h = 1e-3
    run(s, vr, h, 105, ["tip_x"])
    t0 = 105 * h
    saved = s.getFMUstate()
    lo, hi = 0.0, h  # the largest step from t0 that succeeds
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        try:
            s.doStep(t0, mid)
            lo = mid
        except Exception:  # noqa: BLE001 - fmi2Error: the half-cell left the model's domain
            hi = mid
        s.setFMUstate(saved)
    assert 0.0 < lo < h
    target = t0 + lo * (1 - 1e-5)
    s.doStep(t0, target - t0)
    st = solver_state(s)
    assert st["lead"] == 1 and st["t_lead"] == st["t"]  # stopped at the point: the look-ahead had failed
    th = s.getReal([vr[f"theta[{i}]"] for i in range(1, 13)])
    assert all(math.isfinite(x) and abs(x) < math.pi for x in th)
    with pytest.raises(Exception, match="status 3"):
        s.doStep(target, h)
    s.freeFMUstate(saved)
    close(s)


# -- events ----------------------------------------------------------------------------------------
def test_fold_through_keeps_its_true_time(fmus):
    sc = dataclasses.replace(load_scene("paper-nominal"), t_end=T_END)
    ref = simulate(sc, options=sc.fmu_solver)
    t_fold = next(e["time"] for e in ref.events if e["kind"] == "fold_through" and e["half_cell"] == 1)
    for h in (1e-3, 1e-2, 0.05):
        s, vr = open_slave(fmus["nominal"], "fold", stop=T_END)
        run(s, vr, h, round(T_END / h), ["tip_x"])
        assert solver_state(s)["monitors"]["fold_first_time"][0] == t_fold, h  # the same steps: the same time
        close(s)
    # a communication point before the fold, inside the step that finds it
    s, vr = open_slave(fmus["nominal"], "fold")
    h = 1e-4
    k = 0
    while True:
        s.doStep(k * h, h)
        k += 1
        st = solver_state(s)
        if st["monitors"]["fold_first_time"][0] >= 0:
            break
    assert st["t"] < t_fold <= st["t_lead"] and st["monitors"]["fold_first_time"][0] == t_fold  # found past the point
    assert s.getInteger([vr["fold_through"]]) == [0]  # not yet at the point
    # a restart here: the event has not happened yet, and is found again when it does
    tol = vr["tolerance"]
    s.setReal([tol], [1e-9])
    s.setReal([tol], [1e-8])
    s.doStep(k * h, h)
    k += 1
    st = solver_state(s)
    assert st["t_lead"] == st["t"] and st["monitors"]["fold_first_time"][0] == -1.0
    while s.getInteger([vr["fold_through"]]) == [0]:
        s.doStep(k * h, h)
        k += 1
    t_again = solver_state(s)["monitors"]["fold_first_time"][0]
    print(f"fold-through: true {t_fold!r} s, after a restart before it {t_again!r} s")
    close(s)
    # s: observed 7.0e-14 s, both the root of the dense output (1.5e-8 s with the former linear interpolation)
    assert abs(t_again - t_fold) < 1e-9, (t_again, t_fold)


# -- RK4 ---------------------------------------------------------------------------------------------
def test_rk4_stops_at_every_communication_point(fmus):
    sc = dataclasses.replace(load_scene("paper-nominal"), t_end=0.1)
    ref = simulate(sc, options=SolverOptions(method="rk4", h=1e-4))
    s, vr = open_slave(fmus["nominal"], "rk4", integer={"solver_method": 0}, real={"rk4_step": 1e-4})
    Y = run(s, vr, 1e-3, 100, ["tip_x", "tip_y"])
    assert solver_state(s)["lead"] == 0  # no lead point: every step ends at a communication point
    close(s)
    # the same RK4 steps (their sizes differ in the last bit: (t + h) - t against the grid's spacing)
    assert np.max(np.abs(Y - np.column_stack([ref.tip_x[1:], ref.tip_y[1:]]))) < 1e-12  # m
