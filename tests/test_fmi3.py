"""The FMI 3.0 native FMU (build_fmu(..., native=True, fmi=3)): the FMI 3.0 layer over the same tube model.

- the description validates (FMPy) and describes the FMI 2.0 FMU's variables: an FMI 2.0 ``theta[3]`` is element
  3 of the FMI 3.0 array ``theta`` (value reference vr(theta) + 2), with the same unit, display unit, causality
  and variability; the event indicators are variables listed in <EventIndicator>;
- FMPy's co-simulation of the FMI 3.0 FMU equals the FMI 2.0 FMU's bit for bit; its Model Exchange (CVode,
  rtol 1e-8) matches in-process cvode (tip within 1e-6 m);
- every adjoint product equals the transpose of the directional derivatives (1e-12 of the largest entry) and
  central differences of the state derivatives (1e-6);
- refusals are fmi3Error with a message naming the call, and the instance goes on; an FMU state serialized
  in one process continues bit for bit in another.
"""
from __future__ import annotations

import ctypes
import subprocess
import sys
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from miura_fmu.fmu.builder import build_fmu

OK, ERROR = 0, 3


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> SimpleNamespace:
    d = tmp_path_factory.mktemp("fmi3")
    return SimpleNamespace(fmi2=build_fmu("paper-nominal", None, d / "tube2.fmu", native=True),
                           fmi3=build_fmu("paper-nominal", None, d / "tube3.fmu", native=True, fmi=3), folder=d)


class Log:
    """The messages an instance logged (status, category, message)."""

    def __init__(self):
        self.messages: list[tuple[int, str, str]] = []

    def __call__(self, env, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def last(self) -> str:
        return self.messages[-1][2] if self.messages else ""


def open_fmu(path: Path, kind: str, folder: Path, **options):
    """An instantiated FMPy FMU3Model / FMU3Slave of `path` (`options`: fmi3InstantiateCoSimulation's, as FMPy
    takes them), with its log, and the description."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Model, FMU3Slave

    md = read_model_description(str(path))
    unzip = extract(str(path), str(folder / f"{kind}-{len(list(folder.iterdir()))}"))
    cls = FMU3Model if kind == "ME" else FMU3Slave
    fmu = cls(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="tube")
    log = Log()
    fmu.instantiate(logMessage=log, **options)
    return fmu, log, md


def vrs(md) -> dict[str, int]:
    return {v.name: v.valueReference for v in md.modelVariables}


def test_description_validates_and_describes_the_fmi2_variables(fmus):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmus.fmi3)) == []
    md2, md3 = read_model_description(str(fmus.fmi2)), read_model_description(str(fmus.fmi3))
    assert md3.fmiVersion == "3.0" and md3.modelExchange is not None and md3.coSimulation is not None
    by_name3 = {v.name: v for v in md3.modelVariables}
    seen = set()
    for v2 in md2.modelVariables:
        name, index = v2.name, None
        if name not in by_name3:  # an array's element: theta[3] is element 3 of theta
            base, _, rest = name.replace("der(", "").partition("[")
            index = int(rest.rstrip(")]"))
            name = f"der({base})" if v2.name.startswith("der(") else base
        v3 = by_name3[name]
        seen.add(name)
        assert v3.valueReference + (index - 1 if index else 0) == v2.valueReference, v2.name
        assert (v3.causality, v3.variability, v3.unit, v3.displayUnit) == (v2.causality, v2.variability, v2.unit,
                                                                          v2.displayUnit), v2.name
        assert (index is None) == (not v3.dimensions), v2.name
    assert by_name3["theta"].dimensions[0].start == 12 and by_name3["theta"].type == "Float64"
    assert by_name3["fold_through"].type == "Int32"
    extra = {v.name for v in md3.modelVariables} - seen
    assert extra == {"time", "fold_indicator", "snap_indicator"}
    assert [u.variable.name for u in md3.eventIndicators] == ["fold_indicator", "snap_indicator"]
    assert md3.numberOfEventIndicators == md2.numberOfEventIndicators == 24
    assert md3.numberOfContinuousStates == md2.numberOfContinuousStates == 25
    with zipfile.ZipFile(fmus.fmi3) as z:
        assert "binaries/x86_64-linux/MiuraTube.so" in z.namelist() and "terminalsAndIcons/icon.png" in z.namelist()


def test_cosimulation_equals_the_fmi2_fmu_bit_for_bit(fmus):
    from fmpy import simulate_fmu

    out = ["tip_x", "tip_y", "E_dissipated", "fold_through"]
    r2 = simulate_fmu(str(fmus.fmi2), fmi_type="CoSimulation", output_interval=1e-3, output=[*out, "theta[3]", "dx[12]"])
    r3 = simulate_fmu(str(fmus.fmi3), fmi_type="CoSimulation", output_interval=1e-3, output=[*out, "theta", "dx"])
    assert len(r2) == len(r3) == 6001
    for name in out:
        assert np.array_equal(r2[name], r3[name]), name
    assert np.array_equal(r2["theta[3]"], r3["theta"][:, 2]) and np.array_equal(r2["dx[12]"], r3["dx"][:, 11])


def test_model_exchange_matches_in_process_cvode(fmus):
    from fmpy import simulate_fmu

    from test_model_exchange import reference

    r = simulate_fmu(str(fmus.fmi3), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8,
                     output_interval=1e-3, output=["tip_x", "tip_y", "fold_through"])
    ref = reference("paper-nominal")
    dx = np.max(np.abs(np.interp(ref.t, r["time"], r["tip_x"]) - ref.tip_x))
    dy = np.max(np.abs(np.interp(ref.t, r["time"], r["tip_y"]) - ref.tip_y))
    assert dx <= 1e-6 and dy <= 1e-6
    on = r["time"][r["fold_through"] > 0]  # the fold-through of half-cell 1, 0.0173 .. 0.154 s
    assert on.size and abs(on[0] - 0.0173) < 2e-3 and abs(on[-1] - 0.154) < 2e-3


def continuous_time(fmu, n: int, x=None):
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.updateDiscreteStates()
    fmu.enterContinuousTimeMode()
    if x is not None:
        fmu.setContinuousStates((ctypes.c_double * n)(*x), n)


def test_adjoint_is_the_transpose_of_the_directional_derivatives_and_of_differences(fmus):
    fmu, log, md = open_fmu(fmus.fmi3, "ME", fmus.folder)
    v = vrs(md)
    n = md.numberOfContinuousStates
    rng = np.random.default_rng(3)
    x0 = np.array([*np.full(12, 1.2), *np.zeros(12), 0.0]) + rng.normal(0, 0.05, n)
    continuous_time(fmu, n, x0)
    states, unknowns = [v["theta"], v["omega"], v["E_dissipated"]], [v["der(theta)"], v["der(omega)"], v["der(E_dissipated)"]]
    outputs = [v["tip_x"], v["T"], v["x"]]
    for rows, n_rows in ((unknowns, n), (outputs, 14)):
        J = np.array([fmu.getDirectionalDerivative(rows, states, np.eye(n)[j], n_rows) for j in range(n)]).T
        scale = np.max(np.abs(J))
        for _ in range(3):
            w = rng.normal(size=n_rows)
            adj = np.array(fmu.getAdjointDerivative(rows, states, w, n))
            assert np.max(np.abs(adj - J.T @ w)) <= 1e-12 * scale * np.sum(np.abs(w))
    # the state derivatives' Jacobian against central differences of fmi3GetContinuousStateDerivatives
    J = np.array([fmu.getDirectionalDerivative(unknowns, states, np.eye(n)[j], n) for j in range(n)]).T

    def rhs(x):
        fmu.setContinuousStates((ctypes.c_double * n)(*x), n)
        dx = (ctypes.c_double * n)()
        fmu.getContinuousStateDerivatives(dx, n)
        return np.array(dx)

    for j in range(n):
        h = 1e-6 * max(1.0, abs(x0[j]))
        e = np.eye(n)[j] * h
        fd = (rhs(x0 + e) - rhs(x0 - e)) / (2 * h)
        assert np.max(np.abs(fd - J[:, j])) <= 1e-6 * max(1.0, np.max(np.abs(J[:, j]))), j
    fmu.terminate()
    fmu.freeInstance()


def status(fmu, name: str, *args) -> int:
    """The status of the FMU's raw fmi3 function `name` called with the instance and `args` (no exception)."""
    return getattr(fmu.dll, name)(fmu.component, *args)


def test_refusals_are_fmi3_errors_with_a_message_and_the_instance_goes_on(fmus):
    fmu, log, md = open_fmu(fmus.fmi3, "CS", fmus.folder)
    v = vrs(md)
    u32, f64, i32, size = ctypes.c_uint32, ctypes.c_double, ctypes.c_int32, ctypes.c_size_t
    theta = (u32 * 1)(v["theta"])
    buf = (f64 * 12)()
    assert status(fmu, "fmi3GetFloat64", theta, size(1), buf, size(12)) == ERROR
    assert "not allowed in state Instantiated" in log.last()
    fmu.enterInitializationMode()
    assert status(fmu, "fmi3GetFloat64", theta, size(1), buf, size(11)) == ERROR
    assert "nValues = 11 is invalid" in log.last() and "fmi3GetFloat64" in log.last()
    assert status(fmu, "fmi3GetFloat64", theta, size(1), buf, size(12)) == OK and abs(buf[0] - 1.5079644737231006) < 1
    assert status(fmu, "fmi3GetInt32", theta, size(1), (i32 * 12)(), size(12)) == ERROR
    assert "is of type Float64, not Int32: use fmi3GetFloat64" in log.last()
    assert status(fmu, "fmi3SetFloat64", theta, size(1), (f64 * 12)(), size(12)) == ERROR
    assert "fmi3SetFloat64: variable `theta` (value reference 0) is an output" in log.last()
    assert status(fmu, "fmi3SetFloat64", (u32 * 1)(v["time"]), size(1), (f64 * 1)(), size(1)) == ERROR
    assert "independent variable time" in log.last()
    assert status(fmu, "fmi3SetFloat64", (u32 * 1)(v["k"]), size(1), (f64 * 1)(float("nan")), size(1)) == ERROR
    assert "fmi3SetFloat64: parameter `k` = nan is invalid" in log.last()
    assert status(fmu, "fmi3GetBoolean", (u32 * 1)(v["k"]), size(1), (ctypes.c_bool * 1)(), size(1)) == ERROR
    assert "is of type Float64, not Boolean" in log.last()
    assert status(fmu, "fmi3EnterEventMode") == ERROR and "no Event Mode" in log.last()
    fmu.exitInitializationMode()
    b, ts = ctypes.c_bool(), ctypes.c_double()
    assert status(fmu, "fmi3DoStep", f64(0.5), f64(1e-3), ctypes.c_bool(True), ctypes.byref(b), ctypes.byref(b),
                  ctypes.byref(b), ctypes.byref(ts)) == ERROR
    assert "currentCommunicationPoint = 0.5 s does not match" in log.last() and ts.value == 0.0
    assert status(fmu, "fmi3SetContinuousStates", (f64 * 25)(), size(25)) == ERROR
    assert "not allowed in a co-simulation instance" in log.last()
    assert status(fmu, "fmi3SetFloat64", (u32 * 1)(v["theta0"]), size(1), (f64 * 1)(1.0), size(1)) == ERROR
    assert "can only be set before fmi3ExitInitializationMode" in log.last()
    fmu.doStep(0.0, 1e-3)  # the instance goes on
    assert fmu.getFloat64([v["time"]])[0] == 1e-3
    assert all(m[0] != 4 for m in log.messages)
    fmu.terminate()
    assert status(fmu, "fmi3DoStep", f64(1e-3), f64(1e-3), ctypes.c_bool(True), ctypes.byref(b), ctypes.byref(b),
                  ctypes.byref(b), ctypes.byref(ts)) == ERROR
    assert "fmi3DoStep is not allowed in state Terminated" in log.last() and "fmi3Reset" in log.last()
    fmu.freeInstance()


CONTINUE = """
import sys
from pathlib import Path
sys.path.insert(0, {tests!r})
from test_fmi3 import open_fmu
fmu, log, md = open_fmu(Path({fmu!r}), "CS", Path({folder!r}))
state = fmu.deserializeFMUState(Path({state!r}).read_bytes())
fmu.setFMUState(state)
t = {t!r}
for _ in range(250):
    fmu.doStep(t, 1e-3)
    t += 1e-3
print(repr(fmu.getFloat64([{vr}], 12)))
"""


def test_fmu_state_serialized_in_one_process_continues_bit_for_bit_in_another(fmus, tmp_path):
    fmu, log, md = open_fmu(fmus.fmi3, "CS", fmus.folder)
    v = vrs(md)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    t = 0.0
    for _ in range(250):
        fmu.doStep(t, 1e-3)
        t += 1e-3
    (tmp_path / "state.bin").write_bytes(fmu.serializeFMUState(fmu.getFMUState()))
    t_saved = t
    for _ in range(250):
        fmu.doStep(t, 1e-3)
        t += 1e-3
    here = fmu.getFloat64([v["theta"]], 12)
    script = CONTINUE.format(tests=str(Path(__file__).parent), fmu=str(fmus.fmi3), folder=str(tmp_path),
                             state=str(tmp_path / "state.bin"), vr=v["theta"], t=t_saved)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout
    assert eval(out.strip().splitlines()[-1]) == here  # repr of doubles: bit for bit
    fmu.terminate()
    fmu.freeInstance()


def test_early_return_at_the_fold_through_and_the_run_after_it_unchanged(fmus):
    """With earlyReturnAllowed, fmi3DoStep returns at the first root of a fold- or snap-through indicator inside
    the step (lastSuccessfulTime there), within 1e-9 s of the in-process event time of the FMU's method; the master
    goes on from there, and its values on the 1 ms grid equal those of the run without early return."""
    from fmpy import read_model_description

    from miura_fmu.scenes import load_scene
    from miura_fmu.simulate import simulate

    md = read_model_description(str(fmus.fmi3))
    assert md.coSimulation.mightReturnEarlyFromDoStep
    v = vrs(md)

    def run(early: bool):
        fmu, log, _ = open_fmu(fmus.fmi3, "CS", fmus.folder, earlyReturnAllowed=early)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t, k, grid, returns = 0.0, 0, [], []
        while k < 300:
            _, _, early_return, t = fmu.doStep(t, (k + 1) * 1e-3 - t)
            if early_return:
                returns.append((t, fmu.getInt32([v["fold_through"]])[0]))
            else:
                k += 1
                grid.append(fmu.getFloat64([v["tip_x"], v["tip_y"], v["theta"]], 14))
        fmu.terminate()
        fmu.freeInstance()
        return np.array(grid), returns

    plain, none = run(False)
    grid, returns = run(True)
    scene = load_scene("paper-nominal")
    event = next(e for e in simulate(scene, options=scene.fmu_solver).events if e["kind"] == "fold_through")
    assert none == [] and len(returns) == 2  # half-cell 1 folds through and back within 0.3 s
    assert abs(returns[0][0] - event["time"]) <= 1e-9 and returns[0][1] == 1 and returns[1][1] == 0
    assert np.max(np.abs(grid - plain)) <= 1e-9


def test_intermediate_updates_at_every_internal_step_with_the_dense_output_there(fmus):
    """With an intermediate-update callback, fmi3DoStep calls it at the end of every accepted step of the
    integrator (in time order, inside the communication step), and theta read there is the in-process run's
    (the same method, the same steps) at that time; setting or stepping there is refused."""
    import dataclasses

    from fmpy import read_model_description

    from casadi_model.codegen import build_library
    from miura_fmu.runtime import CompiledModel
    from miura_fmu.scenes import load_scene
    from miura_fmu.simulate import initial_state

    md = read_model_description(str(fmus.fmi3))
    assert md.coSimulation.providesIntermediateUpdate
    v = vrs(md)
    seen, refused = [], []
    fmu = None

    def update(env, t, set_requested, get_allowed, finished, can_return_early, early_requested, early_time):
        seen.append((t, fmu.getFloat64([v["theta"]], 12)))
        if len(seen) == 1:
            refused.append(status(fmu, "fmi3SetFloat64", (ctypes.c_uint32 * 1)(v["k"]), ctypes.c_size_t(1),
                                  (ctypes.c_double * 1)(0.01), ctypes.c_size_t(1)))

    fmu, log, _ = open_fmu(fmus.fmi3, "CS", fmus.folder, intermediateUpdate=update)
    fmu.enterInitializationMode(stopTime=0.3)
    fmu.exitInitializationMode()
    t, bounds = 0.0, []
    for k in range(300):
        n = len(seen)
        fmu.doStep(t, (k + 1) * 1e-3 - t)
        bounds.append((t, (k + 1) * 1e-3, seen[n:]))
        t = (k + 1) * 1e-3
    fmu.terminate()
    fmu.freeInstance()
    assert refused == [ERROR] and "Intermediate Update Mode" in next(m for m in log.messages if m[0] == ERROR)[2]
    assert all(a < s[0] <= b for a, b, within in bounds for s in within)  # each update inside its step
    times = np.array([s[0] for s in seen])
    assert np.all(np.diff(times) > 0) and times[-1] == 0.3
    scene = load_scene("paper-nominal").with_overrides({"t_end": 0.3})
    model = CompiledModel.load(build_library(scene.params.N, scene.effects, jacobian=True))
    inst = model.instance()
    X, _, st, _ = inst.simulate(np.array([0.0, *times]), initial_state(scene, model),
                                np.array(scene.params.values_for(model.param_names)), np.zeros(1),
                                dataclasses.replace(scene.fmu_solver, dense=True))
    assert st == 0 and len(seen) == inst.stats()["accepted_steps"]
    theta = np.array([s[1] for s in seen])
    assert np.max(np.abs(theta - X[1:, :12])) <= 1e-12
