"""The boom on a spacecraft bus as an SSP 1.0 system (`build_fmu.py --ssp`): the archive and its
schema, the bus FMU, bad arguments, and the system run by three masters, each checked against the
momentum closure of its own coupling algorithm (P = (M_b + m) v_bus + m r_cm'; tests/coupling.py):

- libcosim (`CosimExecution.from_ssp_file`, the step size from the .ssd's OSP annotation): fixed-step
  Jacobi; the outputs after initialization feed the first step. P(t) - P(0) - impulse is the
  one-step-delay error, within `closure_bound`, and shrinks with h.
- ecos (`EcosSimulation(ssp_path=...)`): the same algorithm, the FMUs stepped in a parallel for-each
  (TBB); it equals libcosim, and a run on ecos's own thread (no step on Python's main thread) equals
  the run stepped from Python.
- FMPy (`fmpy.ssp.simulate_ssp`): Jacobi too, but its connectors start at 0: the bus's first step
  misses the tube's force F(0), so the balance is off by the constant -h F(0) on top of the delay error.
Bad arguments: tests/test_build_fmu_cli.py; ecos on the nominal FMU alone: tests/test_ecos.py.
"""
from __future__ import annotations

import math
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

import build_fmu as build_fmu_cli
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu
from coupling import (BUS_SIGNALS, M_BUS, T_COUPLED, THRUST, TUBE_SIGNALS, closure_bound,  # noqa: E402
                      momentum_error, observe_libcosim, run_libcosim, tube_mass)
from miura_fmu.fmu.ssp import (CONNECTIONS, NS, PARAMETER_SET, import_ecospy, ssp_step_size,  # noqa: E402
                               validate_ssp)
from miura_fmu.scenes import load_scene  # noqa: E402
from miura_fmu.simulate import simulate  # noqa: E402

SCENE = "boom-on-spacecraft"
H = 1e-3  # s: the scene's dt_out, the default base step size
STATES = ("momentum_x", "momentum_y", "tip_x", "v_x", "v_y", "acc_x", "acc_y", "impulse_x", "impulse_y")


@pytest.fixture(scope="module")
def ssp(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("systems")
    assert build_fmu_cli.main(["--ssp", SCENE, "-o", str(d)]) == 0
    return d / f"{SCENE}.ssp"


@pytest.fixture(scope="module")
def ssp_thrust(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("thrust")
    sets = [f"bus.{k}={v!r}" for k, v in THRUST.items()]
    assert build_fmu_cli.main(["--ssp", SCENE, "-o", str(d)] + [a for s in sets for a in ("--set", s)]) == 0
    return d / f"{SCENE}.ssp"


@pytest.fixture(scope="module")
def m() -> float:
    return tube_mass(load_scene(SCENE).params)


@pytest.fixture(scope="module")
def F0() -> tuple[float, float]:
    """The tube's force on the base at t = 0 (at rest, the base not accelerating), in process."""
    sc = load_scene(SCENE).with_overrides({"t_end": 0.01})
    r = simulate(sc, options=sc.fmu_solver)
    return float(r.outputs["base_force_x"][0]), float(r.outputs["base_force_y"][0])


def ssd_root(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("SystemStructure.ssd"))


def ssv_values(path: Path, member: str) -> dict[str, str]:
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read(member))
    return {p.get("name"): next(iter(p)).get("value") for p in root.iterfind("ssv:Parameters/ssv:Parameter", NS)}


# -- the archive ---------------------------------------------------------------------------------
def test_archive_holds_the_system_the_fmus_and_the_parameter_values(ssp, tmp_path):
    with zipfile.ZipFile(ssp) as z:
        assert sorted(z.namelist()) == ["SystemStructure.ssd", "resources/BusBody.fmu", "resources/MiuraTube.fmu",
                                        "resources/bus.ssv", "resources/tube.ssv"]
        z.extractall(tmp_path)
    for fmu in ("BusBody", "MiuraTube"):
        assert validate_fmu(str(tmp_path / "resources" / f"{fmu}.fmu")) == []
    root = ssd_root(ssp)
    assert (root.get("version"), root.get("name")) == ("1.0", SCENE)
    comps = {c.get("name"): c for c in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)}
    assert {n: c.get("source") for n, c in comps.items()} == {"tube": "resources/MiuraTube.fmu", "bus": "resources/BusBody.fmu"}
    conns = {n: {k.get("name"): k.get("kind") for k in c.iterfind("ssd:Connectors/ssd:Connector", NS)} for n, c in comps.items()}
    assert conns["tube"]["base_acc_x"] == "input" and conns["tube"]["momentum_x"] == "output"
    assert "tip_force_x" not in conns["tube"] and "theta[1]" not in conns["tube"]  # unconnected input, indexed output
    assert conns["bus"] == {"force_x": "input", "force_y": "input", **{n: "output" for n in BUS_SIGNALS}}
    links = [tuple(c.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector"))
             for c in root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)]
    assert links == list(CONNECTIONS)
    de = root.find("ssd:DefaultExperiment", NS)
    assert (float(de.get("startTime")), float(de.get("stopTime"))) == (0.0, 6.0)
    assert ssp_step_size(ssp) == H
    # the parameter values: the scene's, exactly (the FMU's start attributes are rounded to 16 digits)
    sc = load_scene(SCENE)
    tube = ssv_values(ssp, "resources/tube.ssv")
    for name in ("k", "mu", "lambda", "c0", "theta0", "theta_init", "gamma_B", "contact_angle"):
        v = sc.params.get(name)
        assert float(tube[name]) == float(v[0] if isinstance(v, tuple) else v), name
    assert (tube["tolerance"], tube["solver_method"]) == ("1e-08", "1")
    assert ssv_values(ssp, "resources/bus.ssv") == {"M_b": "0.5", "thrust_x": "0.0", "thrust_y": "0.0",
                                                   "thrust_t0": "0.0", "thrust_t1": "0.0"}


def test_bus_parameters_come_from_set(ssp_thrust):
    assert ssv_values(ssp_thrust, "resources/bus.ssv") == {"M_b": repr(M_BUS), **{k: repr(v) for k, v in THRUST.items()}}


def test_ssd_and_ssv_validate_against_the_ssp_schema(ssp, tmp_path):
    assert validate_ssp(ssp) == []  # SSP 1.0 (XSD 1.0), the copies FMPy ships; the build also checks this
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(ssp), validate=True)  # FMPy's reader, with its schema check
    assert [c.name for c in ssd.system.elements] == ["tube", "bus"] and len(ssd.system.connections) == 4
    import pyssp_standard.ssd as pyssp
    from pyssp_standard.ssv import SSV

    with zipfile.ZipFile(ssp) as z:
        z.extractall(tmp_path)
    with pyssp.SSD(tmp_path / "SystemStructure.ssd") as s:  # pyssp-standard's compliance check (XSD 1.1 schema)
        s.__check_compliance__()
        assert s.check_connections(unconnected_inputs=True, connector_not_in_system=True) == []
    for name in ("tube", "bus"):
        with SSV(tmp_path / "resources" / f"{name}.ssv") as v:
            v.__check_compliance__()


def test_validation_finds_a_broken_system_description(ssp, tmp_path):
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(broken, "w") as zout:
        for name in zin.namelist():
            data = zin.read(name)
            if name == "SystemStructure.ssd":
                data = data.replace(b'kind="input"', b'kind="sideways"', 1)
            zout.writestr(name, data)
    problems = validate_ssp(broken)
    assert problems and "sideways" in problems[0], problems


# -- the bus FMU ---------------------------------------------------------------------------------
def test_bus_fmu_refuses_bad_values_and_goes_on(ssp, tmp_path, capsys):
    with zipfile.ZipFile(ssp) as z:
        z.extract("resources/BusBody.fmu", tmp_path)
    path = str(tmp_path / "resources" / "BusBody.fmu")
    md = read_model_description(path)
    assert {u.variable.name: u.dependencies for u in md.outputs} == {n: [] for n in BUS_SIGNALS}
    vr = {v.name: v.valueReference for v in md.modelVariables}
    assert {v.name: v.unit for v in md.modelVariables}["M_b"] == "kg"
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="BusBody", instanceName="bus")
    s.instantiate(loggingOn=False)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    for name, value in (("M_b", -1.0), ("force_x", math.nan), ("v_x", 1.0)):
        with pytest.raises(Exception, match=r"status 3 \(error\)"):
            s.setReal([vr[name]], [value])
    assert s.getReal([vr["M_b"], vr["force_x"], vr["v_x"]]) == [M_BUS, 0.0, 0.0]  # unchanged
    s.setReal([vr["force_x"], vr["thrust_x"], vr["thrust_t1"]], [0.2, 0.1, 1.0])
    s.doStep(0.0, 0.5)
    acc = (0.2 + 0.1) / M_BUS
    assert s.getReal([vr["acc_x"], vr["v_x"], vr["impulse_x"]]) == [acc, 0.5 * acc, 0.5 * 0.1]
    s.terminate()
    s.freeInstance()
    log = capsys.readouterr().out  # FMPy's default logger prints the FMU's messages (debug logging off)
    for text in ("`M_b` = -1.0 is invalid", "> 0 (kg)", "`force_x` = nan", "`v_x` is an output"):
        assert text in log, log


# -- libcosim --------------------------------------------------------------------------------------
def run_libcosim_ssp(ssp: Path, h: float | None = None) -> dict:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    # without a step size libcosim takes the algorithm of the .ssd's OSP annotation (and fails without one)
    ex = CosimExecution.from_ssp_file(str(ssp)) if h is None else \
        CosimExecution.from_ssp_file(str(ssp), step_size=int(round(h * 1e9)))
    h = h or ssp_step_size(ssp)
    slaves = {n: ex.slave_index_from_instance_name(n) for n in ("tube", "bus")}
    return observe_libcosim(ex, slaves, h, int(round(T_COUPLED / h)))


@pytest.fixture(scope="module")
def libcosim(ssp, ssp_thrust, tmp_path_factory):
    import libcosimpy  # noqa: F401 (a test dependency: its absence is a failure)
    d = tmp_path_factory.mktemp("unpacked")
    with zipfile.ZipFile(ssp) as z:
        z.extractall(d)
    return {H: run_libcosim_ssp(ssp), 1e-4: run_libcosim_ssp(ssp, 1e-4), "thrust": run_libcosim_ssp(ssp_thrust),
            "by hand": run_libcosim(d / "resources" / "MiuraTube.fmu", d / "resources" / "BusBody.fmu", H)}


def check_jacobi_closure(r: dict, h: float, m: float) -> tuple[float, float]:
    """|P(t) - P(0) - impulse(t)| within the one-step-delay bound; returns (|err| at the end, peak |err|)."""
    ex, ey = momentum_error(r, m)
    for c, e in (("x", ex), ("y", ey)):
        assert np.max(np.abs(e)) < closure_bound(r, h, m, c), (h, c, np.max(np.abs(e)), closure_bound(r, h, m, c))
    return math.hypot(ex[-1], ey[-1]), float(np.max(np.hypot(ex, ey)))


def test_libcosim_runs_the_ssp_and_closes_momentum_to_the_delay_bound(libcosim, m):
    r = libcosim[H]
    n = int(round(T_COUPLED / H))
    assert np.max(np.abs(r["t"] - np.arange(n + 1) * H)) < 1e-12  # the step size of the .ssd
    assert np.max(np.abs(r["momentum_x"])) > 0.1 and np.max(np.abs(r["v_x"])) > 0.1 * 0.1 / (M_BUS + m)
    end3, peak3 = check_jacobi_closure(r, H, m)
    end4, peak4 = check_jacobi_closure(libcosim[1e-4], 1e-4, m)
    assert 5 < end3 / end4 < 20 and 4 < peak3 / peak4 < 40, (end3, end4, peak3, peak4)  # O(h)


def test_the_ssp_is_the_system_wired_by_hand(libcosim):
    """Its FMUs connected in libcosim by hand (tests/test_fmu_effects.py's coupling): the same run, bit for bit."""
    a, b = libcosim[H], libcosim["by hand"]
    for nm in ("t",) + TUBE_SIGNALS + BUS_SIGNALS:
        assert np.array_equal(a[nm], b[nm]), nm


def check_thrust(r: dict, m: float, h: float = H) -> None:
    assert abs(r["impulse_x"][-1] - 0.05 * 0.2) < 1e-12 and abs(r["impulse_y"][-1] + 0.02 * 0.2) < 1e-12
    check_jacobi_closure(r, h, m)
    P = (M_BUS + m) * r["v_x"] + r["momentum_x"]
    assert abs(P[-1] - P[0] - 0.01) < 2e-3  # the pulse (0.01 N.s) is there, far above the delay error


def test_libcosim_applies_the_parameter_values_of_the_ssp(libcosim, m):
    assert np.all(libcosim[H]["impulse_x"] == 0.0)
    check_thrust(libcosim["thrust"], m)  # bus.ssv's thrust pulse: libcosim applies each component's first set


# -- ecos ------------------------------------------------------------------------------------------
def record_ecos(sim, n: int) -> dict:
    names = [("tube", s) for s in TUBE_SIGNALS] + [("bus", s) for s in BUS_SIGNALS]
    rows, times = [], []
    for k in range(n + 1):
        if k:
            sim.step()
        rows.append([sim.get_real(f"{e}::{s}") for e, s in names])
        times.append(sim.get_time())
    R = np.array(rows)
    return {"t": np.array(times), **{s: R[:, j] for j, (_, s) in enumerate(names)}}


def run_ecos(ssp: Path, parameter_set: str | None = PARAMETER_SET) -> dict:
    ecospy = import_ecospy()
    ecospy.EcosLib.set_log_level("warn")
    sim = ecospy.EcosSimulation(ssp_path=str(ssp), step_size=ssp_step_size(ssp))
    try:
        assert sim.init(parameter_set=parameter_set)  # ecos applies a parameter set only when named
        r = record_ecos(sim, int(round(T_COUPLED / H)))
        sim.terminate()
    finally:
        sim.free()
    return r


@pytest.fixture(scope="module")
def ecos(ssp, ssp_thrust):
    return {"plain": run_ecos(ssp), "thrust": run_ecos(ssp_thrust), "thrust, no set": run_ecos(ssp_thrust, None)}


def test_ecos_runs_two_pythonfmu_fmus_and_closes_momentum_as_libcosim(ecos, libcosim, m):
    r, ref = ecos["plain"], libcosim[H]
    assert np.max(np.abs(r["t"] - ref["t"])) < 1e-12  # accumulated time, 1e-13 s off k h
    check_jacobi_closure(r, H, m)
    # the same algorithm: the same values (ecos reads the outputs again after setting the next step's
    # inputs, so its base_force_* samples have the next step's base_acc_*; the states are the same)
    for nm in STATES:
        scale = max(1.0, float(np.max(np.abs(ref[nm]))))
        assert np.max(np.abs(r[nm] - ref[nm])) < 1e-10 * scale, (nm, np.max(np.abs(r[nm] - ref[nm])))


def test_ecos_applies_the_parameter_set_it_is_given(ecos, m):
    check_thrust(ecos["thrust"], m)
    assert np.all(ecos["thrust, no set"]["impulse_x"] == 0.0)  # init() without a set: the FMUs' start values


PROBE = '''
import threading

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer


class ThreadProbe(Fmi2Slave):
    """Counts its steps, and those not run on Python's main thread."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.steps = self.off_main = 0
        for n in ("steps", "off_main"):
            self.register_variable(Integer(n, causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))

    def do_step(self, current_time, step_size):
        self.steps += 1
        self.off_main += threading.get_ident() != threading.main_thread().ident
        return True
'''


def test_ecos_on_its_own_thread_equals_the_run_stepped_from_python(ssp, ecos, tmp_path):
    """ecos's runner steps on a native thread of its own (and TBB's workers): every pythonfmu call takes
    the GIL there. The system built from the .ssp's FMUs, with a probe FMU, gives the same values."""
    import time

    from pythonfmu.builder import FmuBuilder

    (tmp_path / "thread_probe.py").write_text(PROBE)
    probe = FmuBuilder.build_FMU(tmp_path / "thread_probe.py", dest=tmp_path / "ThreadProbe.fmu")
    with zipfile.ZipFile(ssp) as z:
        z.extractall(tmp_path / "ssp")
    ecospy = import_ecospy()
    from ecospy.EcosSimulationRunner import EcosSimulationRunner

    with ecospy.EcosSimulationStructure() as ss:
        ss.add_model("tube", str(tmp_path / "ssp" / "resources" / "MiuraTube.fmu"))
        ss.add_model("bus", str(tmp_path / "ssp" / "resources" / "BusBody.fmu"))
        ss.add_model("probe", str(probe))
        for se, sc, ee, ec in CONNECTIONS:
            ss.make_real_connection(f"{se}::{sc}", f"{ee}::{ec}")
        with ecospy.EcosSimulation(structure=ss, step_size=H) as sim:
            assert sim.init()
            runner = EcosSimulationRunner(sim)
            runner.set_real_time_factor(1.0)  # paced at real time: stopping it overshoots 0.2 s by what the poll lags
            runner.start()
            t0 = time.monotonic()
            while sim.get_time() < 0.2 and time.monotonic() - t0 < 120:
                time.sleep(0.005)
            runner.stop()
            runner.free()
            k = int(round(sim.get_time() / H))
            got = {nm: sim.get_real(f"{'bus' if nm in BUS_SIGNALS else 'tube'}::{nm}") for nm in STATES}
            steps, off_main = sim.get_integer("probe::steps"), sim.get_integer("probe::off_main")
            sim.terminate()
    assert 0.2 <= k * H <= T_COUPLED, k
    assert steps == off_main == k  # no step on the main thread
    ref = ecos["plain"]
    for nm, v in got.items():
        assert abs(v - ref[nm][k]) <= 1e-12 * max(1.0, abs(ref[nm][k])), (nm, v, ref[nm][k])


# -- FMPy ------------------------------------------------------------------------------------------
def run_fmpy(ssp: Path, F0: tuple[float, float], with_parameters: bool = True) -> dict:
    """`fmpy.ssp.simulate_ssp`; it reads the bindings of the .ssd but does not apply them: the parameter set
    is passed, with names prefixed by the component. Its rows: the time a step starts, the values after it;
    none at t = 0, where the tube and the bus are at rest and the tube's force is F0 (tip_x: not needed)."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    ps = None
    if with_parameters:
        ps = ParameterSet(name=PARAMETER_SET)
        for comp in read_ssd(str(ssp)).system.elements:
            for binding in comp.parameterBindings:
                for values in binding.parameterValues:
                    ps.parameters += [Parameter(name=f"{comp.name}.{p.name}", type=p.type, value=p.value)
                                      for p in values.parameters]
    h = ssp_step_size(ssp)  # fmpy.ssp does not read it
    rows = simulate_ssp(str(ssp), stop_time=T_COUPLED, step_size=h, parameter_set=ps)
    n = int(round(T_COUPLED / h))
    assert rows.size == n and abs(rows["time"][-1] - (n - 1) * h) < 1e-12
    out = {"t": np.arange(n + 1) * h}
    for nm in TUBE_SIGNALS + BUS_SIGNALS:
        col = rows[("bus." if nm in BUS_SIGNALS else "tube.") + nm]
        start = {"base_force_x": F0[0], "base_force_y": F0[1], "tip_x": math.nan}.get(nm, 0.0)
        out[nm] = np.concatenate([[start], col])
    return out


@pytest.fixture(scope="module")
def fmpy_runs(ssp, ssp_thrust, F0):
    return {"plain": run_fmpy(ssp, F0), "thrust": run_fmpy(ssp_thrust, F0), "thrust, no set": run_fmpy(ssp_thrust, F0, False)}


def test_fmpy_co_simulates_the_ssp_with_its_zero_start_offset(fmpy_runs, ecos, F0, m):
    r, ref = fmpy_runs["plain"], ecos["plain"]
    assert abs(F0[0]) > 0.5 and abs(F0[1]) > 0.5  # N: the released tube pulls on the base from the start
    errs = momentum_error(r, m)
    for c, e, f0 in zip("xy", errs, F0):
        assert np.max(np.abs(e + H * f0)) < closure_bound(r, H, m, c), (c, np.max(np.abs(e + H * f0)))
    # the offset is FMPy's own: against the same algorithm started from the outputs (ecos), -h F(0) once
    # the first steps (where the tube too rides on the bus's zero start) are past; observed within 1 percent
    for e, e_ref, f0 in zip(errs, momentum_error(ref, m), F0):
        d = (e - e_ref)[3:]
        assert np.max(np.abs(d + H * f0)) < 0.05 * H * abs(f0), (np.max(np.abs(d + H * f0)), H * f0)


def test_fmpy_applies_only_the_parameter_set_it_is_given(fmpy_runs, F0, m):
    r = fmpy_runs["thrust"]
    assert abs(r["impulse_x"][-1] - 0.05 * 0.2) < 1e-12 and abs(r["impulse_y"][-1] + 0.02 * 0.2) < 1e-12
    ex, _ = momentum_error(r, m)
    P = (M_BUS + m) * r["v_x"] + r["momentum_x"]
    assert abs(P[-1] - P[0] - 0.01 + H * F0[0]) < 2e-3 and np.max(np.abs(ex + H * F0[0])) < 2e-3
    assert np.all(fmpy_runs["thrust, no set"]["impulse_x"] == 0.0)  # the .ssd's bindings alone: not applied
