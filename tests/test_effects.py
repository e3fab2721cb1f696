"""Each effect on its own, the shipped scenes, and that a turned-off effect costs nothing."""
import math
from dataclasses import replace

import numpy as np
import pytest

from casadi_model.codegen import generate_c, model_key
from casadi_model.lagrangian import build_model
from miura_fmu.runtime.params import TubeParameters
from casadi_model.stability import stationary_points
from miura_fmu.runtime import CompiledModel, SolverOptions
from miura_fmu.scenes import SceneError, list_scenes, load_scene, scene_from_dict
from miura_fmu.simulate import model_library, simulate

DEG = math.pi / 180
TIGHT = SolverOptions("dopri5", rtol=1e-10, atol=1e-12)


def tube_mass(P: TubeParameters) -> float:
    mA = P.rho * P.a_A * P.b * math.sin(P.gamma_A)
    mB = P.rho * P.a_B * P.b * math.sin(P.gamma_B)
    return 2 * (mA + mB) * 2 * P.N


# -- a turned-off effect costs nothing -----------------------------------------------------------
def test_disabled_effect_generates_the_same_code(tmp_path):
    data = {"name": "s", "effects": {"transverse": True, "damping": True, "contact": {"enabled": False, "angle": 1.5},
                                     "tip_load": {"enabled": False, "force_x": 3.0}}}
    sc = scene_from_dict(data)
    assert sc.effects == ("transverse", "damping") and sc.inputs == {}
    assert model_key(6, sc.effects) == model_key(6, load_scene("paper-nominal").effects)
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    generate_c(build_model(6, sc.effects), a)
    generate_c(build_model(6, ("damping", "transverse")), b)
    units = sorted(u.name for u in a.glob("unit_*.c"))
    assert units and units == sorted(u.name for u in b.glob("unit_*.c"))
    for name in [*units, "model_all.h", "glue.c"]:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    # and the model has none of the effect's parameters, inputs or outputs
    m = build_model(6, sc.effects)
    assert not any(n.startswith("contact") for n in m.param_names + m.output_names)
    assert m.input_names == () and m.quad_names == ("E_dissipated",)


def test_each_effect_brings_only_its_variables():
    full = build_model(1, ("transverse", "damping", "contact", "gravity", "tip_load", "base_motion"))
    assert full.input_names == ("tip_force_x", "tip_force_y", "base_acc_x", "base_acc_y")
    assert full.quad_names == ("E_dissipated", "E_contact", "W_external")
    bare = build_model(1, ())
    assert bare.quad_names == () and bare.input_names == ()
    assert "lambda" not in bare.param_names and "c0" not in bare.param_names
    sizes = {e: build_model(2, (e,)).functions["force"].n_instructions() for e in ("contact", "gravity", "tip_load")}
    base = build_model(2, ()).functions["force"].n_instructions()
    assert all(s > base for s in sizes.values())


# -- contact ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def physical():
    return simulate("physical-deployment")


def test_contact_keeps_every_half_cell_below_flat(physical):
    r = physical
    assert r.success
    assert np.max(np.abs(r.theta)) < 90 * DEG
    assert not any(e["kind"] == "fold_through" for e in r.events)
    contacts = [e for e in r.events if e["kind"] == "contact"]
    assert contacts and contacts[0]["half_cell"] == 1 and 0 < contacts[0]["time"] < 0.05
    assert contacts[0]["max_penetration"] > 0
    # energy booked: residual within what the tolerance allows, contact took energy
    assert r.energy_residual_relative < 1e-6
    assert r.E_contact[-1] > 0
    # the nominal response is otherwise the paper's: x settles alike
    assert r.indexes["settling_time_x"] == pytest.approx(1.23, rel=0.03)


def test_contact_is_unilateral():
    """Below the contact angle the contact effect adds nothing to the equations of motion."""
    with_c = build_model(2, ("transverse", "damping", "contact"))
    without = build_model(2, ("transverse", "damping"))
    P = TubeParameters(N=2)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-85, 85, 4) * DEG
        qd = rng.normal(size=4)
        f1 = np.array(with_c.functions["force"](q, qd, P.values_for(with_c.param_names), [])).ravel()
        f0 = np.array(without.functions["force"](q, qd, P.values_for(without.param_names), [])).ravel()
        assert np.array_equal(f1, f0)
    q = np.array([89.0, 60, 60, -89.5]) * DEG  # in contact on both sides: pushed back towards smaller |theta|
    qd = np.zeros(4)
    f1 = np.array(with_c.functions["force"](q, qd, P.values_for(with_c.param_names), [])).ravel()
    f0 = np.array(without.functions["force"](q, qd, P.values_for(without.param_names), [])).ravel()
    assert (f1 - f0)[0] < 0 and (f1 - f0)[3] > 0 and np.allclose((f1 - f0)[1:3], 0)


# -- gravity ----------------------------------------------------------------------------------------
def test_gravity_is_conservative_and_shortens_an_upward_tube():
    sc = load_scene("paper-nominal").with_overrides({"gravity_x": -9.81, "gravity_z": 0.0, "c0": 0.0, "t_end": 0.5})
    r = simulate(replace(sc, effects=("transverse", "damping", "gravity"), solver=TIGHT))
    assert r.success and r.energy_residual_relative < 1e-8
    g = simulate(replace(load_scene("ground-test"), t_end=3.0))
    n = simulate(replace(load_scene("physical-deployment"), t_end=3.0))
    assert g.tip_x[-1] < n.tip_x[-1] - 0.05  # about 0.20 m against 0.30 m


def test_gravity_potential_is_minus_m_g_r_cm():
    m = build_model(1, ("gravity",))
    P = TubeParameters(N=1, gravity_x=2.0, gravity_y=-3.0, gravity_z=5.0)
    p = P.values_for(m.param_names)
    q = [0.9]
    _, V = m.functions["energy"](q, [0.0], p)
    m0 = build_model(1, ())
    _, V0 = m0.functions["energy"](q, [0.0], P.values_for(m0.param_names))
    y = np.array(m0.functions["outputs"](q, [0.0], P.values_for(m0.param_names), [])).ravel()
    L = y[4]  # x of vertex (1,1) for a rigid N=1 tube (outputs: theta 2, omega 2, x 2, y 2, T, V)
    th = 0.9
    D = math.sqrt(1 - math.sin(th) ** 2 * math.sin(P.gamma_A) ** 2)
    S, W = P.b * math.cos(P.gamma_A) / D, P.a_A * D
    thB = math.acos(math.cos(th) * math.tan(P.gamma_A) / math.tan(P.gamma_B))
    HA, HB = P.a_A * math.sin(th) * math.sin(P.gamma_A), P.a_B * math.sin(thB) * math.sin(P.gamma_B)
    mA = P.rho * P.a_A * P.b * math.sin(P.gamma_A)
    mB = P.rho * P.a_B * P.b * math.sin(P.gamma_B)
    # half-cell 1: base at the origin, u = +S; half-cell 2: base at (L, S), u = -S
    cx = (mA + mB) * 2 * (L / 2 + (L + L / 2))
    cy = (mA + mB) * 2 * ((S / 2 + W) + (S - S / 2 + W))
    cz = 2 * (mA * HA / 2 + mB * HB / 2) * 2
    assert float(V) - float(V0) == pytest.approx(-(2.0 * cx - 3.0 * cy + 5.0 * cz), rel=1e-12)


# -- tip load ---------------------------------------------------------------------------------------
def test_tip_load_work_closes_the_energy_balance():
    sc = load_scene("paper-nominal").with_overrides({"t_end": 1.0})
    sc = replace(sc, effects=("transverse", "damping", "tip_load"),
                 inputs={"tip_force_x": ((0.0, 0.05),), "tip_force_y": ((0.0, 0.0), (0.3, 0.02), (0.35, 0.0))},
                 solver=TIGHT)
    r = simulate(sc)
    assert r.success and r.W_external[-1] > 0
    assert r.energy_residual_relative < 1e-7


def test_tip_load_static_equilibrium():
    """A constant tip force F along x stretches the tube: at rest, dV/dq = J^T F."""
    sc = load_scene("paper-nominal").with_overrides({"t_end": 6.0, "c0": 0.05})
    plain = simulate(sc)
    pulled = simulate(replace(sc, effects=("transverse", "damping", "tip_load"), inputs={"tip_force_x": ((0.0, 0.02),)}))
    assert pulled.tip_x[-1] > plain.tip_x[-1] + 1e-4
    lib = CompiledModel.load(model_library(6, ("transverse", "damping", "tip_load")))
    inst = lib.instance()
    x = np.zeros(lib.n_state)
    x[:12] = pulled.theta[-1]
    p = pulled.scene.params.values_for(lib.param_names)
    xd = inst.rhs(x, p, [0.02, 0.0])
    assert np.max(np.abs(xd[12:24])) < 1e-3 * np.max(np.abs(inst.rhs(x, p, [0.0, 0.0])[12:24]))


# -- base motion ------------------------------------------------------------------------------------
def test_constant_base_acceleration_equals_gravity():
    """In the base frame a constant acceleration a of the base is a uniform field -a."""
    sc = load_scene("paper-nominal").with_overrides({"t_end": 0.5})
    acc = replace(sc, effects=("transverse", "damping", "base_motion"),
                  inputs={"base_acc_x": ((0.0, 3.0),), "base_acc_y": ((0.0, -1.0),)}, solver=TIGHT)
    grav = replace(sc.with_overrides({"gravity_x": -3.0, "gravity_y": 1.0, "gravity_z": 0.0}),
                   effects=("transverse", "damping", "gravity"), solver=TIGHT)
    a, g = simulate(acc), simulate(grav)
    assert np.max(np.abs(a.theta - g.theta)) < 1e-9


def test_base_reaction_and_momentum_bookkeeping():
    """P_rel(t) - P_rel(0) = -int (F_on_base + m a_b) dt: the reaction force is the momentum balance."""
    sc = load_scene("paper-nominal").with_overrides({"t_end": 1.0, "dt_out": 1e-4})
    sc = replace(sc, effects=("transverse", "damping", "base_motion"),
                 inputs={"base_acc_x": ((0.0, 0.0), (0.5, 2.0), (0.6, 0.0)), "base_acc_y": ((0.5, 1.0), (0.6, 0.0))})
    r = simulate(sc)
    m = tube_mass(sc.params)
    t = r.t
    for c, a0 in (("x", 2.0), ("y", 1.0)):
        a = np.where((t >= 0.5) & (t < 0.6), a0, 0.0)
        g = r.outputs[f"base_force_{c}"] + m * a
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(t))])
        p = r.outputs[f"momentum_{c}"]
        err = np.max(np.abs(p - p[0] + integral))
        assert err < 5e-4 * np.max(np.abs(p)), (c, err)  # trapezoid error at 0.1 ms output


# -- shipped scenes ---------------------------------------------------------------------------------
EXPECTED = {"paper-nominal", "paper-bulged-out", "stiff-creases", "stiff-creases-rigid", "physical-deployment",
            "ground-test", "boom-on-spacecraft", "bistable-snap"}


def test_shipped_scenes():
    assert EXPECTED <= set(list_scenes())
    for name in list_scenes():
        assert load_scene(name).name == name  # the scene's own name, whatever options it has


@pytest.mark.parametrize("name", sorted(EXPECTED - {"paper-nominal"}))
def test_every_scene_runs_and_balances_energy(name):
    r = simulate(load_scene(name))
    assert r.success, r.message
    assert np.all(np.isfinite(r.theta)) and np.all(np.isfinite(r.tip_x))
    # within the solver tolerance, as in the hard-case matrix (docs/hard-cases.md): 50 rtol
    assert r.energy_residual_relative < 50 * r.scene.solver.rtol, r.energy_residual_relative


def test_bulged_out_settles_faster_than_nested_in(nominal_result):
    b = simulate("paper-bulged-out")
    assert b.tip_x[-1] == pytest.approx(nominal_result.tip_x[-1], abs=1e-6)  # mirror geometry
    assert b.indexes["settling_time_x"] < nominal_result.indexes["settling_time_x"]
    assert b.indexes["settling_time_y"] < nominal_result.indexes["settling_time_y"]


def test_bistable_snap_ends_in_the_bulged_out_well():
    r = simulate("bistable-snap")
    wells = [s["theta"] for s in stationary_points(r.scene.params) if s["kind"] == "min"]
    bulged = min(wells)
    assert bulged < 0
    assert np.all(np.abs(r.theta[-1] - bulged) < 3 * DEG), np.degrees(r.theta[-1])
    snaps = [e for e in r.events if e["kind"] == "snap_through"]
    assert len(snaps) == 12 and all(e["time"] < 0.1 for e in snaps)
    # a slower start does not get over the barrier
    slow = simulate(r.scene.with_overrides({"theta_dot_init": -30.0}))
    assert np.all(slow.theta[-1] > 0)


def test_stiff_creases_rigid_twin():
    full = simulate("stiff-creases")
    rigid = simulate("stiff-creases-rigid")
    assert rigid.indexes["settling_time_x"] == pytest.approx(full.indexes["settling_time_x"], rel=0.01)


# -- scene validation of effects --------------------------------------------------------------------
@pytest.mark.parametrize("effects,words", [
    ({"contact": {"angel": 1.5}}, ["[effects.contact]", "unknown key `angel`", "did you mean `angle`"]),
    ({"gravity": {"g": [0.0, -9.81]}}, ["`effects.gravity.g`", "list of 3 numbers"]),
    ({"tip_load": {"force_x": [[0.5, 1.0], [0.2, 0.0]]}}, ["`tip_force_x`", "increasing"]),
    ({"tip_load": {"force_x": [[0.5]]}}, ["[time, value] pairs"]),
    ({"tip_load": {"force_x": "big"}}, ["`effects.tip_load.force_x`", "wrong type"]),
    ({"contact": {"angle": 1.6}}, ["`contact_angle`", "(0, 90) deg"]),
    ({"contact": {"stiffness": -1.0}}, ["`contact_stiffness`", "> 0"]),
    ({"contact": {"angle": 1.4}}, ["beyond `contact_angle`", "interpenetrated"]),
])
def test_invalid_effect_options(effects, words):
    data = {"name": "s", "effects": {"transverse": True, "damping": True, **effects}}
    with pytest.raises(SceneError) as e:
        scene_from_dict(data, "fx.toml")
    msg = str(e.value)
    for w in words:
        assert w in msg, (w, msg)


def test_input_without_its_effect_is_an_error():
    sc = load_scene("paper-nominal")
    with pytest.raises(SceneError) as e:
        replace(sc, inputs={"tip_force_x": ((0.0, 1.0),)})
    assert "effect `tip_load` is not on" in str(e.value)


def test_declaring_the_effects_again_adds_no_display_unit():
    """Every FMU instance and every build declares its model's effects again: the tables stay as they were."""
    from casadi_model.effects import declarations
    from miura_fmu.runtime import variables
    from miura_fmu.fmu.units import unit_definitions

    variables.declare(declarations())
    before = {u: list(d) for u, d in variables.DISPLAY_UNITS.items()}
    variables.declare(declarations())
    variables.declare(declarations())
    assert variables.DISPLAY_UNITS == before
    assert unit_definitions(["kg/m3"], {"kg/m3": [("g/m3", 1e3, 0.0)] * 2})["kg/m3"][1] == [("g/m3", 1e3, 0.0)]
