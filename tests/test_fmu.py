"""The built FMU: validation, units, parity with the in-process simulation, communication-step
independence, FMU state, co-simulation in libcosim, error handling, contents, and running without casadi.

The FMU of the default scene (paper-nominal) is built once per session into a temporary folder.
Tolerances are stated where they are used.
"""
from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

import fmpy
from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402
from fmu_helpers import LogCapture, build_script_fmu, open_slave, run_without  # noqa: E402

from miura_fmu.fmu.builder import MODEL_IDENTIFIER, build_fmu  # noqa: E402
from miura_fmu.simulate import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def fmu_path(tmp_path_factory) -> Path:
    return build_fmu("paper-nominal", output=tmp_path_factory.mktemp("fmu") / f"{MODEL_IDENTIFIER}.fmu")


@pytest.fixture(scope="session")
def md(fmu_path):
    return read_model_description(str(fmu_path))


@pytest.fixture(scope="session")
def reference():
    from miura_fmu.scenes import load_scene

    sc = load_scene("paper-nominal")
    return simulate(sc, options=sc.fmu_solver)  # the FMU's own method, in process


@pytest.fixture(scope="session")
def fmpy_nominal(fmu_path):
    return simulate_fmu(str(fmu_path), stop_time=6.0, output_interval=1e-3,
                        output=["tip_x", "tip_y", "fold_through", "energy_residual", "length", "theta[1]"])


def vrs(md) -> dict[str, int]:
    return {v.name: v.valueReference for v in md.modelVariables}


# -- the model description ---------------------------------------------------------------------
def test_validates_without_problems(fmu_path):
    assert validate_fmu(str(fmu_path)) == []


def test_variables_units_causality(md, fmu_path, capsys):
    v = {x.name: x for x in md.modelVariables}
    n2 = 12
    for i in range(1, n2 + 1):
        for base in ("theta", "omega", "x", "y", "dx", "dy"):
            assert f"{base}[{i}]" in v
    assert v["tip_x"].unit == "m" and v["tip_x"].displayUnit == "mm"
    assert v["theta[1]"].unit == "rad" and v["theta[1]"].displayUnit == "deg"
    assert v["omega[3]"].unit == "rad/s"
    assert v["T"].unit == v["V"].unit == v["E_dissipated"].unit == v["energy_residual"].unit == "J"
    assert v["k"].unit == "N/rad" and v["c0"].unit == "N.s/rad" and v["rho"].unit == "kg/m2"
    assert v["fold_through"].type == "Integer" and v["fold_through"].causality == "output"
    for name in ("k", "mu", "lambda", "c0", "tolerance", "max_step"):
        assert (v[name].causality, v[name].variability) == ("parameter", "tunable"), name
    for name in ("rho", "theta0", "theta_init", "a_A", "b", "gamma_A", "gamma_B", "solver_method"):
        assert (v[name].causality, v[name].variability) == ("parameter", "fixed"), name
    assert all(x.description for x in md.modelVariables)
    units = {u.name: [d.name for d in u.displayUnits] for u in md.unitDefinitions}
    assert "mm" in units["m"] and "deg" in units["rad"] and {"J", "s", "N/rad"} <= set(units)
    # outputs depend on no input: no false algebraic loops for masters
    outs = [x for x in md.modelVariables if x.causality == "output"]
    assert len(md.outputs) == len(outs) and all(u.dependencies == [] for u in md.outputs)
    # the initial unknowns: the outputs and the state derivatives (ModelStructure/Derivatives)
    ders = {x.name for x in md.modelVariables if x.derivative is not None}
    assert len(ders) == 25 and {u.variable.name for u in md.derivatives} == ders
    assert {u.variable.name for u in md.initialUnknowns} == {x.name for x in outs} | ders
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.defaultExperiment.stopTime == "6.0" and float(md.defaultExperiment.stepSize) == 1e-3
    # what `fmpy info` shows
    fmpy.dump(str(fmu_path))
    text = capsys.readouterr().out
    rows = {line.split()[0]: line for line in text.splitlines() if line.strip()}
    assert " m " in rows["tip_x"] and " rad " in rows["theta[1]"] and " J " in rows["T"]


# -- parity and step independence ------------------------------------------------------------
def test_fmpy_agrees_with_in_process_simulation(fmpy_nominal, reference):
    """Same solver, same tolerance, dt_out = 1 ms: the same trajectory to 1e-9 m."""
    r = fmpy_nominal
    assert r["time"].size == reference.t.size
    assert np.max(np.abs(r["time"] - reference.t)) < 1e-12
    assert np.max(np.abs(r["tip_x"] - reference.tip_x)) < 1e-9
    assert np.max(np.abs(r["tip_y"] - reference.tip_y)) < 1e-9
    assert np.array_equal(r["length"], r["tip_x"])
    # fold-through of half-cell 1 near t = 0.09 s is reported (docs/model.md), and the energy balances
    assert r["fold_through"].max() == 1 and r["fold_through"][r["time"] < 0.01].max() == 0
    assert np.max(np.abs(r["energy_residual"])) < 1e-6 * abs(reference.T[0] + reference.V[0]) + 1e-9


COMM_STEPS = (1e-4, 1e-3, 1e-2, 0.1)
#: bound on |tip(h1) - tip(h2)| over common times: the solver's global error at rtol 1e-8, atol 1e-10
STEP_BOUND = 1e-9  # m: observed 6e-17 m (the same integrator steps, interpolated); the tube is 50-300 mm long


def test_communication_step_independence(fmu_path):
    stop = 1.5  # the transient (settling in x at 1.23 s) with the fold-through
    runs = {h: simulate_fmu(str(fmu_path), stop_time=stop, step_size=h, output_interval=h,
                            output=["tip_x", "tip_y"]) for h in COMM_STEPS}
    t_common = np.round(np.arange(0.0, stop + 1e-9, 0.1), 10)

    def at(r, h):
        idx = np.round(t_common / h).astype(int)
        assert np.allclose(r["time"][idx], t_common, atol=1e-9)
        return r["tip_x"][idx], r["tip_y"][idx]

    base_x, base_y = at(runs[1e-3], 1e-3)
    spread = 0.0
    for h, r in runs.items():
        x, y = at(r, h)
        spread = max(spread, float(np.max(np.abs(x - base_x))), float(np.max(np.abs(y - base_y))))
    assert spread < STEP_BOUND, f"tip spread over communication steps {COMM_STEPS}: {spread:.3g} m"


# -- FMU state -----------------------------------------------------------------------------------
def test_get_set_serialize_state_reproduces_outputs(fmu_path, md):
    s, _ = open_slave(fmu_path, "miura")
    real_outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    int_outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Integer"]
    h = 1e-3
    for k in range(50):
        s.doStep(k * h, h)
    state = s.getFMUstate()
    blob = s.serializeFMUstate(state)

    def run():
        Y, I = [], []
        for k in range(50, 150):
            s.doStep(k * h, h)
            Y.append(s.getReal(real_outs))
            I.append(s.getInteger(int_outs))
        return np.array(Y), np.array(I)

    A, Ai = run()
    s.setFMUstate(state)
    B, Bi = run()
    restored = s.deSerializeFMUstate(blob)
    s.setFMUstate(restored)
    C, Ci = run()
    assert np.max(np.abs(A - B)) <= 1e-12 and np.max(np.abs(A - C)) <= 1e-12
    assert np.array_equal(Ai, Bi) and np.array_equal(Ai, Ci)
    s.freeFMUstate(state)
    s.freeFMUstate(restored)
    s.terminate()
    s.freeInstance()


def test_tuning_takes_effect_in_the_next_step(fmu_path, md):
    v = vrs(md)
    (a, _), (b, _) = open_slave(fmu_path, "a"), open_slave(fmu_path, "b")
    h = 1e-3
    for k in range(100):
        a.doStep(k * h, h)
        b.doStep(k * h, h)
    b.setReal([v["c0"]], [0.02])  # 4x the damping from t = 0.1 s
    a.doStep(0.1, h)
    b.doStep(0.1, h)
    ya, yb = a.getReal([v["omega[12]"]])[0], b.getReal([v["omega[12]"]])[0]
    assert ya != yb
    assert b.getReal([v["c0"]]) == [0.02]
    for s in (a, b):
        s.terminate()
        s.freeInstance()


# -- co-simulation in libcosim with a second FMU ------------------------------------------------
PROBE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class TipProbe(Fmi2Slave):
    """Reads tip_x (m), outputs it in mm and its running maximum."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.tip_x = 0.0
        self.tip_mm = 0.0
        self.max_tip_mm = 0.0
        self.register_variable(Real("tip_x", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        self.register_variable(Real("tip_mm", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous))
        self.register_variable(Real("max_tip_mm", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))

    def do_step(self, current_time, step_size):
        self.tip_mm = 1000.0 * self.tip_x
        self.max_tip_mm = max(self.max_tip_mm, self.tip_mm)
        return True
'''


@pytest.fixture(scope="session")
def probe_path(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("probe")
    return build_script_fmu(d, "tip_probe", PROBE, dest=d / "TipProbe.fmu")


def test_libcosim_coupling_agrees_with_fmpy(fmu_path, probe_path, fmpy_nominal):
    import libcosimpy.CosimExecution as cosim
    from libcosimpy import CosimConstants
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    h_ns = 1_000_000  # 1 ms
    n = 1000  # 1 s: the transient with the fold-through
    ex = cosim.CosimExecution.from_step_size(step_size=h_ns)
    i_tube = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu_path), instance_name="tube"))
    i_probe = ex.add_local_slave(CosimLocalSlave(fmu_path=str(probe_path), instance_name="probe"))
    tv = {v.name: v.reference for v in ex.slave_variables(i_tube)}
    pv = {v.name: v.reference for v in ex.slave_variables(i_probe)}
    key = (lambda d, k: d[k.encode()] if k.encode() in d else d[k])
    assert ex.connect_real_variables(i_tube, key(tv, "tip_x"), i_probe, key(pv, "tip_x")) == CosimConstants.success
    obs = CosimObserver.create_time_series()
    ex.add_observer(obs)
    obs.start_time_series(i_tube, key(tv, "tip_x"), CosimVariableType.REAL)
    obs.start_time_series(i_probe, key(pv, "tip_mm"), CosimVariableType.REAL)
    assert ex.simulate_until(target_time=n * h_ns)
    t_ns, _, tip = obs.time_series_real_samples(i_tube, key(tv, "tip_x"), from_step=0, sample_count=n + 1)
    _, _, tip_mm = obs.time_series_real_samples(i_probe, key(pv, "tip_mm"), from_step=0, sample_count=n + 1)
    t = np.array(t_ns) * 1e-9
    tip, tip_mm = np.array(tip), np.array(tip_mm)
    ref_t, ref_x = fmpy_nominal["time"], fmpy_nominal["tip_x"]
    idx = np.round(t / 1e-3).astype(int)
    assert np.allclose(ref_t[idx], t, atol=1e-12)
    # libcosim's times are whole nanoseconds: the same steps as FMPy's, so the same trajectory
    assert np.max(np.abs(tip - ref_x[idx])) < 1e-9
    # the probe saw the tube's tip (one communication step later: Jacobi-style transfer)
    k = np.nonzero(idx >= 2)[0]
    lag = [np.max(np.abs(tip_mm[k] - 1000 * ref_x[idx[k] - d])) for d in (0, 1)]
    assert min(lag) < 1e-6


# -- errors --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name,value,expect", [
    ("k", float("nan"), "finite"),
    ("k", -0.01, "> 0"),
    ("gamma_A", 1.4, "gamma_A < gamma_B"),
    ("theta_init", 1.6, "(-pi/2, pi/2)"),
    ("tolerance", 0.0, "tolerance"),
])
def test_invalid_set_real_is_an_error_with_a_visible_message(fmu_path, md, name, value, expect):
    v = vrs(md)
    log = LogCapture()
    s, _ = open_slave(fmu_path, "bad", log, init=False)
    s.enterInitializationMode()
    before = s.getReal([v[name]])
    with pytest.raises(Exception, match=r"fmi2SetReal failed with status 3 \(error\)"):
        s.setReal([v[name]], [value])
    errors = [m for st, m in log.messages if st == 3]
    assert errors and f"`{name}`" in errors[-1] and expect in errors[-1], log.messages
    assert repr(value) in errors[-1] or str(value) in errors[-1]
    assert s.getReal([v[name]]) == before  # unchanged, the instance still works
    s.exitInitializationMode()
    s.doStep(0.0, 1e-3)
    s.terminate()
    s.freeInstance()


def test_failed_step_is_an_error_with_a_visible_message(fmu_path, md):
    v = vrs(md)
    log = LogCapture()
    s, _ = open_slave(fmu_path, "fail", log)
    s.doStep(0.0, 1e-3)
    x_before = s.getReal([v["tip_x"]])
    s.setInteger([v["max_steps"]], [2])
    with pytest.raises(Exception, match=r"fmi2DoStep failed with status 3 \(error\)"):
        s.doStep(1e-3, 0.5)
    errors = [m for st, m in log.messages if st == 3]
    assert errors and "max_steps" in errors[-1] and "t = 0.001" in errors[-1], log.messages
    assert s.getReal([v["tip_x"]]) == x_before  # the state is left where the step started
    s.setInteger([v["max_steps"]], [1_000_000])
    s.doStep(1e-3, 1e-3)  # and the instance goes on
    assert math.isfinite(s.getReal([v["tip_x"]])[0])
    s.terminate()
    s.freeInstance()


def test_failed_step_leaves_the_solver_state_untouched(fmu_path, md):
    """After a failed step the run goes on exactly as if the step had never been tried."""
    v = vrs(md)
    outs = [v["tip_x"], v["tip_y"], v["theta[1]"]]
    runs = []
    for fail in (False, True):
        s, _ = open_slave(fmu_path, f"carry{int(fail)}", LogCapture())
        s.doStep(0.0, 1e-3)
        if fail:
            s.setInteger([v["max_steps"]], [2])
            with pytest.raises(Exception):
                s.doStep(1e-3, 0.5)
            s.setInteger([v["max_steps"]], [10_000_000])
        t = 1e-3
        for _ in range(50):
            s.doStep(t, 1e-3)
            t += 1e-3
        runs.append(s.getReal(outs))
        s.terminate()
        s.freeInstance()
    assert runs[0] == runs[1]


# -- contents --------------------------------------------------------------------------------------
def test_fmu_contents(fmu_path, reference):
    with zipfile.ZipFile(fmu_path) as z:
        names = set(z.namelist())
        assert {"documentation/index.html", "model.png", "documentation/model.png",
                f"documentation/{MODEL_IDENTIFIER}_ref.csv", f"documentation/{MODEL_IDENTIFIER}_ref.opt",
                "resources/model/libmiura_fmu.so",
                "resources/miura_fmu/__init__.py", "resources/miura_fmu/runtime/library.py",
                "resources/miura_fmu/runtime/params.py", "resources/miura_fmu/runtime/fmu_engine.py",
                f"binaries/linux64/{MODEL_IDENTIFIER}.so"} <= names
        assert z.read("model.png")[:8] == b"\x89PNG\r\n\x1a\n" and len(z.read("model.png")) > 20_000
        index = z.read("documentation/index.html").decode()
        for word in ("paper-nominal", "tip_x", "numpy", "casadi", "fold_through", "mm"):
            assert word in index
        opt = dict(line.split(", ") for line in z.read(f"documentation/{MODEL_IDENTIFIER}_ref.opt").decode().split("\n") if line)
        assert float(opt["StopTime"]) == 6.0 and float(opt["StepSize"]) == 1e-3 and float(opt["RelTol"]) == 1e-8
        lines = z.read(f"documentation/{MODEL_IDENTIFIER}_ref.csv").decode().splitlines()
    assert lines[0].startswith('"time","tip_x","tip_y"')
    data = np.array([[float(c) for c in line.split(",")] for line in lines[1:]])
    assert data.shape[0] == reference.t.size
    assert np.max(np.abs(data[:, 1] - reference.tip_x)) < 1e-12  # 12 significant digits of <= 0.35 m
    for name in names:
        assert "casadi" not in name.lower()


# -- no casadi at run time ------------------------------------------------------------------------
def test_runs_where_casadi_cannot_be_imported(fmu_path, reference, tmp_path):
    proc = run_without(tmp_path, ("casadi", "casadi_model", "miura_fmu"), f"""
        import sys
        from fmpy import simulate_fmu
        r = simulate_fmu({str(fmu_path)!r}, stop_time=0.5, output_interval=1e-3, output=["tip_x"])
        assert sys.modules.get("casadi") is None
        mod = sys.modules["miura_tube_slave"]
        assert mod.TubeParameters.__module__ == "miura_fmu.runtime.params", mod.TubeParameters.__module__
        # the run time the FMU ships, not the checkout's (which this interpreter cannot import)
        assert "/resources/miura_fmu/runtime/" in sys.modules["miura_fmu.runtime.fmu_engine"].__file__
        print(repr(float(r["tip_x"][-1])), len(r))
    """)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    tip, n = proc.stdout.split()[-2:]
    assert int(n) == 501
    assert abs(float(tip) - reference.tip_x[500]) < 1e-9
