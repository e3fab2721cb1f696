"""The `drag` effect: air drag on the facets, booked in the energy balance, in process and in the FMU."""
import math
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

from casadi_model.lagrangian import build_model
from miura_fmu.runtime import SolverOptions
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import simulate

TIGHT = SolverOptions("dopri5", rtol=1e-10, atol=1e-12)


@pytest.fixture(scope="module")
def in_air():
    return simulate(load_scene("ground-test-in-air").with_overrides({"t_end": 1.5}), options=TIGHT)


@pytest.fixture(scope="module")
def in_vacuum():
    return simulate(load_scene("ground-test").with_overrides({"t_end": 1.5}), options=TIGHT)


def test_the_model_has_the_drag_parameters_and_account():
    m = build_model(2, ("transverse", "damping", "drag"))
    assert m.param_names[-2:] == ("drag_coefficient", "air_density")
    assert m.quad_names == ("E_dissipated", "E_drag")


def test_drag_dissipates_and_the_balance_closes(in_air, in_vacuum):
    assert in_air.success
    E = in_air.accounts["E_drag"][0]
    assert E[0] == 0 and E[-1] > 0 and np.all(np.diff(E) >= -1e-15)  # dissipated power >= 0
    assert in_air.accounts["E_drag"][1] == 1.0
    assert in_air.energy_residual_relative < 1e-7
    # without booking E_drag the balance would miss it by far more than the solver's error
    missing = np.max(np.abs(in_air.energy_residual - E)) / in_air.energy_scale
    assert missing > 100 * in_air.energy_residual_relative
    assert in_air.summary()["E_drag_final"] == pytest.approx(E[-1])
    # drag slows the deployment: up to the first peak the tip has moved less, and the peak is lower
    k = (in_air.t > 0.05) & (in_air.t <= in_vacuum.t[np.argmax(in_vacuum.tip_x)])
    assert np.all(in_air.tip_x[k] < in_vacuum.tip_x[k])
    assert in_air.tip_x.max() < in_vacuum.tip_x.max()


def test_drag_force_is_quadratic_in_speed():
    """F = -1/2 rho_air C_d A |v| v: the rigid tube's drag moment scales with the square of the rate."""
    import casadi as ca

    m = build_model(1, ("drag",))
    p = np.array(load_scene("ground-test-in-air").params.values_for(m.param_names))
    f = m.functions["force"]
    q = ca.DM([1.2])
    f0 = float(f(q, 0, p, ca.DM.zeros(0)))
    d1 = float(f(q, 0.5, p, ca.DM.zeros(0))) - f0
    d2 = float(f(q, 1.0, p, ca.DM.zeros(0))) - f0
    p0 = p.copy()
    p0[list(m.param_names).index("drag_coefficient")] = 0.0
    # subtract the velocity terms of T (also quadratic in the rate) to isolate the drag
    g1 = float(f(q, 0.5, p0, ca.DM.zeros(0))) - f0
    g2 = float(f(q, 1.0, p0, ca.DM.zeros(0))) - f0
    drag1, drag2 = d1 - g1, d2 - g2
    assert drag1 < 0 and drag2 / drag1 == pytest.approx(4.0, rel=1e-9)


def test_zero_coefficient_is_no_drag(in_vacuum):
    r = simulate(load_scene("ground-test-in-air").with_overrides({"t_end": 1.5, "drag_coefficient": 0.0}), options=TIGHT)
    assert np.max(np.abs(r.tip_x - in_vacuum.tip_x)) < 1e-10
    assert np.max(np.abs(r.accounts["E_drag"][0])) < 1e-15


def test_bad_drag_values_name_the_parameter():
    with pytest.raises(ValueError, match=r"drag_coefficient.*-1.*>= 0"):
        load_scene("ground-test-in-air").with_overrides({"drag_coefficient": -1.0})
    with pytest.raises(ValueError, match=r"air_density.*nan|air_density.*finite"):
        load_scene("ground-test-in-air").with_overrides({"air_density": math.nan})


def test_the_fmu_shows_the_drag_parameters_and_account(tmp_path):
    from fmpy import read_model_description, simulate_fmu
    from fmpy.validation import validate_fmu

    from miura_fmu.fmu.builder import build_fmu

    path = build_fmu("ground-test-in-air", {"t_end": 0.3}, tmp_path / "air.fmu")
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    v = {x.name: x for x in md.modelVariables}
    assert v["drag_coefficient"].variability == "tunable" and v["drag_coefficient"].causality == "parameter"
    assert v["air_density"].variability == "fixed" and v["air_density"].unit == "kg/m3"
    assert v["E_drag"].causality == "output" and v["E_drag"].unit == "J"
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    unit = root.find("UnitDefinitions/Unit[@name='kg/m3']/BaseUnit")
    assert unit is not None and unit.attrib == {"kg": "1", "m": "-3"}
    index = {x.name: i for i, x in enumerate(md.modelVariables, start=1)}
    initial = {int(u.get("index")): u.get("dependencies") for u in root.find("ModelStructure/InitialUnknowns")}
    assert initial[index["E_drag"]] == ""  # an account starts at 0
    assert str(index["drag_coefficient"]) not in initial[index["tip_x"]].split()  # drag acts on rates, not the shape
    # the FMU books the same drag energy as in-process simulate
    res = simulate_fmu(str(path), stop_time=0.3, output_interval=1e-3, output=["E_drag", "tip_x"])
    sc = load_scene("ground-test-in-air").with_overrides({"t_end": 0.3})
    ref = simulate(sc, options=sc.fmu_solver)  # the FMU's method
    assert res["E_drag"][-1] > 0
    assert np.max(np.abs(res["tip_x"] - ref.tip_x)) < 1e-9
    assert abs(res["E_drag"][-1] - ref.accounts["E_drag"][0][-1]) < 1e-9 * max(1.0, ref.accounts["E_drag"][0][-1])
    tuned = simulate_fmu(str(path), stop_time=0.3, output_interval=1e-3, output=["E_drag"],
                         start_values={"drag_coefficient": 0.0})
    assert np.max(np.abs(tuned["E_drag"])) < 1e-15
