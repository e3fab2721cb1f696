"""FMUs of scenes with effects: only the variables of the built effects, true ModelStructure
(feedthrough of the inputs to base_force_*), inputs held over a step agree with simulate(), the
boom on a spacecraft bus coupled in libcosim (momentum closure, the same as a hand-written FMPy
master), invalid inputs, and tuning gravity mid-run.

Each FMU is built once for this module; tolerances and bounds are stated where they are used.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402
from fmu_helpers import LogCapture, close, open_slave  # noqa: E402

import build_fmu as build_fmu_cli  # noqa: E402
from coupling import (BUS_SIGNALS, M_BUS, T_COUPLED, THRUST, TUBE_SIGNALS, closure_bound,  # noqa: E402
                      momentum_error, run_libcosim, tube_mass)
from miura_fmu.fmu.builder import build_fmu  # noqa: E402
from miura_fmu.fmu.ssp import build_bus_fmu  # noqa: E402
from miura_fmu.scenes import load_scene  # noqa: E402
from miura_fmu.simulate import simulate  # noqa: E402

INPUTS = ("tip_force_x", "tip_force_y", "base_acc_x", "base_acc_y")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fmu_effects")
    out = {}
    for scene in ("boom-on-spacecraft", "ground-test"):  # through the command line
        out[scene] = d / f"{scene}.fmu"
        assert build_fmu_cli.main(["--scene", scene, "-o", str(out[scene])]) == 0
    out["physical-deployment"] = build_fmu("physical-deployment", {"t_end": 1.0}, d / "physical.fmu")
    out["paper-nominal"] = build_fmu("paper-nominal", {"t_end": 1.0}, d / "nominal.fmu")
    return out


@pytest.fixture(scope="module")
def mds(fmus):
    return {k: read_model_description(str(p)) for k, p in fmus.items()}


def names(md) -> dict:
    return {v.name: v for v in md.modelVariables}


# -- (1) the model descriptions ---------------------------------------------------------------
@pytest.mark.parametrize("scene", ["boom-on-spacecraft", "physical-deployment", "ground-test"])
def test_validates_without_problems(fmus, scene):
    assert validate_fmu(str(fmus[scene])) == []


def test_variables_follow_the_effects(mds):
    nom, boom, phys, ground = (names(mds[k]) for k in ("paper-nominal", "boom-on-spacecraft",
                                                        "physical-deployment", "ground-test"))
    # paper-nominal (transverse, damping): no inputs, no contact, no gravity, no extra accounts
    for n in INPUTS + ("contact_angle", "contact_stiffness", "contact_damping", "contact_penetration[1]",
                       "gravity_x", "base_force_x", "momentum_x", "E_contact", "W_external"):
        assert n not in nom, n
    assert not [v for v in nom.values() if v.causality == "input"]
    # boom: contact, tip load, base motion (no gravity)
    for n in INPUTS:
        v = boom[n]
        assert (v.causality, v.variability) == ("input", "continuous"), n
        assert float(v.start) == 0.0  # the scene's schedules are 0 at t = 0
    assert boom["tip_force_x"].unit == "N" and boom["base_acc_y"].unit == "m/s2"
    for n, unit in (("base_force_x", "N"), ("base_force_y", "N"), ("base_force_z", "N"), ("momentum_x", "N.s"),
                    ("momentum_y", "N.s"), ("contact_penetration[12]", "rad"), ("E_contact", "J"),
                    ("W_external", "J"), ("energy_residual", "J")):
        assert (boom[n].causality, boom[n].unit) == ("output", unit), n
    assert "contact_penetration[13]" not in boom and "gravity_x" not in boom
    assert (boom["contact_angle"].variability, boom["contact_angle"].unit) == ("fixed", "rad")
    assert (boom["contact_stiffness"].variability, boom["contact_stiffness"].unit) == ("tunable", "N.m/rad3")
    assert (boom["contact_damping"].variability, boom["contact_damping"].unit) == ("tunable", "N.m.s/rad3")
    # physical deployment: contact only
    assert "contact_stiffness" in phys and "E_contact" in phys
    assert not [v for v in phys.values() if v.causality == "input"] and "W_external" not in phys
    assert "base_force_x" not in phys and "gravity_z" not in phys
    # ground test: gravity, tunable, m/s2, start values from the scene
    for c, g in zip("xyz", (-9.81, 0.0, 0.0)):
        v = ground[f"gravity_{c}"]
        assert (v.causality, v.variability, v.unit, float(v.start)) == ("parameter", "tunable", "m/s2", g)
    assert "base_force_x" not in ground and "tip_force_x" not in ground
    for d in (nom, boom, phys, ground):
        assert all(v.description for v in d.values())


def test_model_structure_lists_the_feedthrough(mds):
    md = mds["boom-on-spacecraft"]
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert list(deps) == outs
    for c in "xyz":  # F = F_tip + m g - m (a_b + r_cm''), r_cm'' through the accelerations
        assert deps[f"base_force_{c}"] == set(INPUTS)
    assert all(not d for n, d in deps.items() if not n.startswith("base_force_")), \
        {n: d for n, d in deps.items() if d and not n.startswith("base_force_")}
    init = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    assert set(INPUTS) <= init["base_force_x"] and not init["momentum_x"] & set(INPUTS)
    for key in ("physical-deployment", "ground-test", "paper-nominal"):
        assert all(u.dependencies == [] for u in mds[key].outputs)


def test_initial_unknowns_come_from_the_generated_start(mds):
    """The start values' dependencies are the generated functions' sparsity composed with the
    generated start state: displacements, accounts and the balance start at 0 (depend on nothing),
    the tip on theta_init and the geometry, not on stiffness or damping."""
    for key in ("boom-on-spacecraft", "paper-nominal"):
        init = {u.variable.name: {d.name for d in u.dependencies} for u in mds[key].initialUnknowns}
        for name in ("dx[1]", "dy[12]", "energy_residual", "E_dissipated"):
            assert init[name] == set(), (key, name, init[name])
        assert {"theta_init", "b", "gamma_A"} <= init["tip_x"] and not {"k", "mu", "c0"} & init["tip_x"]
        assert init["tip_x"] == init["x[12]"] and init["fold_through"] == {"theta_init"} == init["theta[1]"]
        assert "theta_init" not in init["E_dissipated"] and {"k", "theta_init"} <= init["V"]
        assert {"theta_init", "k", "c0"} <= init["der(omega[1])"] and "tolerance" not in init["der(omega[1])"]
    init = {u.variable.name: {d.name for d in u.dependencies} for u in mds["boom-on-spacecraft"].initialUnknowns}
    assert init["W_external"] == set() and set(INPUTS) <= init["base_force_x"]


# -- (2) inputs held constant: the FMU equals simulate() ---------------------------------------
CONSTANT = {"tip_force_x": 0.002, "tip_force_y": -0.003, "base_acc_x": 0.3, "base_acc_y": -0.2}


@pytest.fixture(scope="module")
def constant_scene():
    sc = load_scene("boom-on-spacecraft")
    return dataclasses.replace(sc, inputs={n: ((0.0, v),) for n, v in CONSTANT.items()}, t_end=1.0)


@pytest.fixture(scope="module")
def constant_fmu(constant_scene, tmp_path_factory):
    return build_fmu(constant_scene, output=tmp_path_factory.mktemp("const") / "const.fmu")


def test_constant_inputs_agree_with_simulate(constant_scene, constant_fmu):
    v = names(read_model_description(str(constant_fmu)))
    assert {n: float(v[n].start) for n in INPUTS} == CONSTANT  # inputs start at the schedule's t = 0 value
    # the FMU steps across communication points with dense output, as simulate() does by default
    assert constant_scene.solver.dense
    ref = simulate(constant_scene, options=constant_scene.fmu_solver)
    assert ref.success
    out = ["tip_x", "tip_y", "base_force_x", "momentum_y", "W_external", "E_contact", "energy_residual"]
    r = simulate_fmu(str(constant_fmu), stop_time=1.0, output_interval=1e-3, output=out)  # inputs left at start
    assert r["time"].size == ref.t.size
    assert np.max(np.abs(r["tip_x"] - ref.tip_x)) < 1e-9  # m; observed 0 (the same solver steps)
    assert np.max(np.abs(r["tip_y"] - ref.tip_y)) < 1e-9
    assert np.max(np.abs(r["base_force_x"] - ref.outputs["base_force_x"])) < 1e-9  # N
    assert np.max(np.abs(r["momentum_y"] - ref.outputs["momentum_y"])) < 1e-12  # N.s
    assert np.max(np.abs(r["W_external"] - ref.W_external)) < 1e-12 and abs(r["W_external"][-1]) > 1e-4
    # the balance with all accounts: T + V + E_dissipated + E_contact - W_external
    assert np.max(np.abs(r["energy_residual"] - ref.energy_residual)) < 1e-12
    assert np.max(np.abs(r["energy_residual"])) < 1e-8 * ref.energy_scale


def test_setting_an_input_reevaluates_the_feedthrough_outputs(constant_fmu):
    s, vr = open_slave(constant_fmu, "feed")
    s.doStep(0.0, 1e-3)
    F0, p0 = s.getReal([vr["base_force_x"], vr["momentum_x"]])
    s.setReal([vr["base_acc_x"]], [CONSTANT["base_acc_x"] + 1.0])
    F1, p1 = s.getReal([vr["base_force_x"], vr["momentum_x"]])
    assert p1 == p0  # a function of the state
    assert -0.186 < F1 - F0 < 0  # -m_eff: the tube pushes back on an accelerating base
    close(s)


# -- (3) the boom on a spacecraft bus in libcosim ----------------------------------------------
@pytest.fixture(scope="module")
def bus_fmu(tmp_path_factory) -> Path:
    """The bus FMU of the SSP (miura_fmu/fmu/bus.py: M_b v' = force + thrust, inputs held over a step)."""
    path = build_bus_fmu(tmp_path_factory.mktemp("bus") / "BusBody.fmu")
    assert validate_fmu(str(path)) == []
    return path


def run_by_hand(tube: Path, bus: Path, h: float, thrust: dict | None = None) -> dict:
    """The same coupling with FMPy: both step from the outputs of the previous communication point
    (Jacobi: set inputs, step both, read outputs), as libcosim's fixed-step algorithm does."""
    n = int(round(T_COUPLED / h))
    ts, tv = open_slave(tube, "tube", init=False)
    bs, bv = open_slave(bus, "bus", init=False, before_init=thrust)
    for s in (ts, bs):
        s.enterInitializationMode()
        s.exitInitializationMode()
    F_vr = [tv["base_force_x"], tv["base_force_y"]]
    a_vr = [bv["acc_x"], bv["acc_y"]]
    t_vr, b_vr = [tv[n] for n in TUBE_SIGNALS], [bv[n] for n in BUS_SIGNALS]
    rows = [ts.getReal(t_vr) + bs.getReal(b_vr)]
    F, a = ts.getReal(F_vr), bs.getReal(a_vr)
    for k in range(n):
        ts.setReal([tv["base_acc_x"], tv["base_acc_y"]], a)
        bs.setReal([bv["force_x"], bv["force_y"]], F)
        ts.doStep(k * h, h)
        bs.doStep(k * h, h)
        F, a = ts.getReal(F_vr), bs.getReal(a_vr)
        rows.append(ts.getReal(t_vr) + bs.getReal(b_vr))
    close(ts, bs)
    R = np.array(rows)
    out = {nm: R[:, j] for j, nm in enumerate(TUBE_SIGNALS + BUS_SIGNALS)}
    out["t"] = np.arange(n + 1) * h
    return out


@pytest.fixture(scope="module")
def coupled(fmus, bus_fmu):
    import libcosimpy  # noqa: F401 (a test dependency: its absence is a failure)
    tube = fmus["boom-on-spacecraft"]
    return {
        (1e-3, False): run_libcosim(tube, bus_fmu, 1e-3),
        (1e-4, False): run_libcosim(tube, bus_fmu, 1e-4),
        (1e-3, True): run_libcosim(tube, bus_fmu, 1e-3, THRUST),
        "hand": run_by_hand(tube, bus_fmu, 1e-3, THRUST),
    }


def test_momentum_closes_to_the_delay_bound_and_shrinks_with_h(coupled):
    m = tube_mass(load_scene("boom-on-spacecraft").params)
    assert abs(m - 0.1856) < 1e-3
    end, peak = {}, {}
    for h in (1e-3, 1e-4):
        r = coupled[(h, False)]
        assert r["t"].size == int(round(T_COUPLED / h)) + 1
        assert np.max(np.abs(r["momentum_x"])) > 0.1  # the deployment moves the tube against the bus
        assert np.max(np.abs(r["v_x"])) > 0.1 * 0.1 / (M_BUS + m)  # and the bus recoils
        ex, ey = momentum_error(r, m)
        for c, e in (("x", ex), ("y", ey)):
            assert np.max(np.abs(e)) < closure_bound(r, h, m, c), (h, c, np.max(np.abs(e)), closure_bound(r, h, m, c))
        end[h] = math.hypot(ex[-1], ey[-1])
        peak[h] = float(np.max(np.hypot(ex, ey)))
    # O(h): observed |err| at t = 1 s 8.2e-4 -> 8.2e-5 N.s (ratio 10.0), peak 2.1e-3 -> 1.2e-4 N.s (17.6),
    # against a tube momentum of up to 0.24 N.s
    assert 5 < end[1e-3] / end[1e-4] < 20, end
    assert 4 < peak[1e-3] / peak[1e-4] < 40, peak


def test_thrust_pulse_adds_its_impulse(coupled):
    m = tube_mass(load_scene("boom-on-spacecraft").params)
    r = coupled[(1e-3, True)]
    assert abs(r["impulse_x"][-1] - 0.05 * 0.2) < 1e-12 and abs(r["impulse_y"][-1] + 0.02 * 0.2) < 1e-12
    ex, ey = momentum_error(r, m)  # P(t) - P(0) - integral of thrust
    assert np.max(np.abs(ex)) < closure_bound(r, 1e-3, m, "x")
    assert np.max(np.abs(ey)) < closure_bound(r, 1e-3, m, "y")
    # the pulse is there: the total momentum rises by the impulse (0.01 N.s), far above the error
    P = (M_BUS + m) * r["v_x"] + r["momentum_x"]
    assert abs(P[-1] - P[0] - 0.01) < 2e-3 and np.max(np.abs(ex)) < 2e-3


def test_libcosim_equals_the_hand_written_fmpy_master(coupled):
    a, b = coupled[(1e-3, True)], coupled["hand"]
    assert a["t"].size == b["t"].size and np.max(np.abs(a["t"] - b["t"])) < 1e-12
    for nm in TUBE_SIGNALS + BUS_SIGNALS:
        scale = max(1.0, float(np.max(np.abs(b[nm]))))  # observed: 7e-12 m/s2 in acc_x, 2e-14 m/s in v_x
        assert np.max(np.abs(a[nm] - b[nm])) < 1e-10 * scale, (nm, np.max(np.abs(a[nm] - b[nm])))


# -- (4) an invalid input ----------------------------------------------------------------------
def test_nan_input_is_an_error_with_a_visible_message(fmus):
    log = LogCapture()
    s, vr = open_slave(fmus["boom-on-spacecraft"], "bad", log)
    s.setReal([vr["base_acc_x"]], [0.25])
    with pytest.raises(Exception, match=r"fmi2SetReal failed with status 3 \(error\)"):
        s.setReal([vr["base_acc_x"]], [float("nan")])
    errors = [m for st, m in log.messages if st == 3]
    assert errors and "input `base_acc_x`" in errors[-1] and "nan" in errors[-1] and "finite" in errors[-1], log.messages
    assert s.getReal([vr["base_acc_x"]]) == [0.25]  # unchanged, and the instance goes on
    s.doStep(0.0, 1e-3)
    assert math.isfinite(s.getReal([vr["tip_x"]])[0])
    close(s)


# -- (5) tuning gravity mid-run -------------------------------------------------------------------
def test_tuning_gravity_mid_run_takes_effect(fmus):
    """From t = 0.1 s gravity_x = 0 (from -9.81): the next step differs, and the run equals the
    compiled model advanced the same way (continuous stepping, a restart at 0.1 s with the parameter
    switched, the step after the change stopping at its communication point) bit for bit, and the
    model integrated step by step (stopping at every 1 ms) with the switch at 0.1 s to 1e-9 m."""
    from casadi_model.codegen import build_library
    from miura_fmu.runtime import CompiledModel
    from miura_fmu.simulate import initial_state

    path = fmus["ground-test"]
    a, vr = open_slave(path, "a")
    b, _ = open_slave(path, "b")
    h, n1, n2 = 1e-3, 100, 200
    for k in range(n1):
        a.doStep(k * h, h)
        b.doStep(k * h, h)
    b.setReal([vr["gravity_x"]], [0.0])
    assert b.getReal([vr["gravity_x"]]) == [0.0]
    a.doStep(n1 * h, h)
    b.doStep(n1 * h, h)
    assert a.getReal([vr["tip_x"]]) != b.getReal([vr["tip_x"]])
    for k in range(n1 + 1, n2):
        b.doStep(k * h, h)
    tip = b.getReal([vr["tip_x"]])[0]
    close(a, b)

    sc = load_scene("ground-test")
    model = CompiledModel.load(build_library(sc.params.N, sc.effects))
    inst = model.instance()
    u = np.zeros(1)
    params = [np.array(P.values_for(model.param_names)) for P in (sc.params, sc.params.replace(gravity_x=0.0))]
    # as the FMU: no stopTime was given, so the steps run freely except the one after the change
    x = initial_state(sc, model)
    opts = dataclasses.replace(sc.fmu_solver, dense=False).vector()
    for k in range(n2):
        p = params[k >= n1]
        cap = (k + 1) * h if k == n1 else math.inf
        assert inst.advance(k * h, (k + 1) * h, x, p, u, opts, model.methods[sc.fmu_solver.method], t_stop=cap,
                            restart=(k == n1)) == 0
    continuous = inst.outputs(x, p)[3 * model.N * 2 - 1]  # x[2N]
    # stopping at every communication point
    inst.reset()
    x = initial_state(sc, model)
    for k in range(n2):
        p = params[k >= n1]
        assert inst.integrate(k * h, (k + 1) * h, x, p, u, opts, model.methods[sc.fmu_solver.method]) == 0
    stopping = inst.outputs(x, p)[3 * model.N * 2 - 1]
    inst.close()
    assert tip == continuous
    assert abs(tip - stopping) < 1e-9  # m; observed 7.7e-12 m (the solver's error at rtol 1e-8)
