"""Model Exchange of the native tube FMU: the host's solver integrates the continuous states.

- FMPy's Model Exchange run (CVode, rtol 1e-8) of the nominal, boom and contact scenes matches in-process
  cvode at the same tolerance (tip within 1e-6 m), and FMPy's Euler at h = 1e-4 s runs the nominal scene to 6 s;
- fmi2GetDerivatives is the in-process right-hand side bit for bit at random states and parameters, and
  every directional derivative is the product with the in-process Jacobian (1e-10 of the column's
  largest entry) and central differences of fmi2GetDerivatives (1e-6 of the column's largest entry);
- fold_through changes in Event Mode only; FMU states go back in Model Exchange;
- bad input (NaN states, a state vector of the wrong length, a known that is not a state, calls out of
  order) is fmi2Error with a message; a state outside the model's domain is fmi2Discard;
- (tests/test_model_exchange_host.py: the same FMU in a C host with no Python in the process.)
"""
from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import zipfile
from pathlib import Path
from types import SimpleNamespace
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from miura_fmu.fmu.builder import build_fmu, schedule_value
from miura_fmu.runtime import CompiledModel
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import simulate

HOST_C = Path(__file__).resolve().parent / "native_me_host.c"
OK, DISCARD, ERROR = 0, 2, 3


def describe(fmu: Path, folder: Path) -> SimpleNamespace:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    root = ET.parse(folder / "modelDescription.xml").getroot()
    svs = list(root.iter("ScalarVariable"))
    vr = {sv.get("name"): int(sv.get("valueReference")) for sv in svs}
    ders = [sv for sv in svs if sv.find("Real") is not None and sv.find("Real").get("derivative")]
    states = [int(svs[int(sv.find("Real").get("derivative")) - 1].get("valueReference")) for sv in ders]
    return SimpleNamespace(fmu=fmu, folder=folder, root=root, guid=root.get("guid"), vr=vr, states=states,
                           ders=[int(sv.get("valueReference")) for sv in ders], nz=int(root.get("numberOfEventIndicators")))


@pytest.fixture(scope="module")
def me(tmp_path_factory) -> dict[str, SimpleNamespace]:
    d = tmp_path_factory.mktemp("me")
    platforms = ("linux64", "win64") if shutil.which("x86_64-w64-mingw32-gcc") else ("linux64",)
    return {"nominal": describe(build_fmu("paper-nominal", None, d / "nominal.fmu", native=True, platforms=platforms),
                                d / "nominal"),
            "boom": describe(build_fmu("boom-on-spacecraft", {"t_end": 2.0}, d / "boom.fmu", native=True), d / "boom"),
            "contact": describe(build_fmu("physical-deployment", {"t_end": 1.0}, d / "contact.fmu", native=True),
                                d / "contact")}


def reference(name: str, t_end: float | None = None, rtol: float = 1e-8):
    """In-process cvode at `rtol`, the inputs held at their t = 0 values (as a master that sets none)."""
    scene = load_scene(name)
    over = {"dt_out": 1e-3, **({"t_end": t_end} if t_end else {})}
    held = {n: ((0.0, schedule_value(scene.input_schedule(n), 0.0)),) for n in scene.inputs}
    scene = dataclasses.replace(scene.with_overrides(over), inputs=held)
    return simulate(dataclasses.replace(scene, solver=dataclasses.replace(scene.solver, method="cvode", rtol=rtol)))


def test_description_validates_and_declares_model_exchange(me):
    from fmpy.validation import validate_fmu

    for d in me.values():
        assert validate_fmu(str(d.fmu)) == []
        n_dof = sum(1 for v in d.states if 0 <= v < d.vr["omega[1]"])
        assert d.nz == (3 if "contact_angle" in d.vr else 2) * n_dof  # fold, snap (and contact) per half-cell
        mex = d.root.find("ModelExchange")
        assert mex is not None and mex.get("providesDirectionalDerivative") == "true"
        assert d.root.find("CoSimulation").get("providesDirectionalDerivative") in (None, "false")
        derivatives = d.root.find("ModelStructure/Derivatives")
        assert derivatives is not None and len(derivatives) == len(d.states)
        names = {v: k for k, v in d.vr.items()}
        assert [names[s] for s in d.states[:2]] == ["theta[1]", "theta[2]"] and names[d.states[-1]].startswith(("E_", "W_"))


SCENES = {"nominal": "paper-nominal", "boom": "boom-on-spacecraft", "contact": "physical-deployment"}


@pytest.mark.parametrize("name", list(SCENES))
def test_fmpy_model_exchange_matches_in_process_cvode(me, name):
    import time

    from fmpy import simulate_fmu

    d = me[name]
    t_end = float(d.root.find("DefaultExperiment").get("stopTime"))
    t0 = time.perf_counter()
    r = simulate_fmu(str(d.fmu), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8, output_interval=1e-3,
                     stop_time=t_end, output=["tip_x", "tip_y", "fold_through"])
    wall = time.perf_counter() - t0
    ref = reference(SCENES[name], t_end)
    dx = np.max(np.abs(np.interp(ref.t, r["time"], r["tip_x"]) - ref.tip_x))
    dy = np.max(np.abs(np.interp(ref.t, r["time"], r["tip_y"]) - ref.tip_y))
    print(f"{name}: FMPy Model Exchange (CVode 1e-8) {wall:.3f} s, tip within ({dx:.3g}, {dy:.3g}) m of in-process cvode "
          f"({ref.stats['rhs_evaluations']} RHS)")
    assert dx <= 1e-6 and dy <= 1e-6
    if name == "nominal":  # the fold-through of half-cell 1, 0.0173 .. 0.154 s
        on = r["time"][r["fold_through"] > 0]
        assert on.size and abs(on[0] - 0.0173) < 2e-3 and abs(on[-1] - 0.154) < 2e-3


def test_fmpy_model_exchange_after_in_process_cvode_in_one_process(me):
    """In-process cvode loads its SUNDIALS process-wide; FMPy's CVode (its own SUNDIALS) must still run in the
    same process afterwards (miura_fmu.cvode binds FMPy's libraries first). In a child: a crash fails the
    test instead of the run."""
    import sys

    script = f"""
import dataclasses
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import simulate
from fmpy import simulate_fmu
sc = load_scene("paper-nominal").with_overrides({{"t_end": 0.2}})
r = simulate(dataclasses.replace(sc, solver=dataclasses.replace(sc.solver, method="cvode")))
m = simulate_fmu({str(me["nominal"].fmu)!r}, fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8,
                 stop_time=0.2, output=["tip_x"])
assert abs(m["tip_x"][-1] - r.tip_x[-1]) < 1e-6, (m["tip_x"][-1], r.tip_x[-1])
print("both ran")
"""
    root = Path(__file__).resolve().parent.parent
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600, cwd=root,
                          env={**os.environ, "PYTHONPATH": str(root)})
    assert proc.returncode == 0 and "both ran" in proc.stdout, (proc.returncode, proc.stderr[-3000:])


def test_fmpy_euler_runs_the_nominal_scene(me):
    from fmpy import simulate_fmu

    d = me["nominal"]
    r = simulate_fmu(str(d.fmu), fmi_type="ModelExchange", solver="Euler", step_size=1e-4, output_interval=1e-3,
                     stop_time=6.0, output=["tip_x", "tip_y"])
    ref = reference("paper-nominal", 6.0)
    err = np.max(np.abs(np.interp(ref.t, r["time"], r["tip_x"]) - ref.tip_x))
    print(f"FMPy Euler h = 1e-4 s to 6 s: tip_x error {err:.3g} m (final {r['tip_x'][-1]!r} m, cvode {ref.tip_x[-1]!r})")
    assert r["time"][-1] == pytest.approx(6.0) and np.all(np.isfinite(r["tip_x"]))
    assert err < 5e-3 and abs(r["tip_x"][-1] - ref.tip_x[-1]) < 1e-6  # first order over the motion; settled at the end


# -- the FMU's functions against the in-process model -------------------------------------------------------------
def model(d):
    from fmpy.fmi2 import FMU2Model

    m = FMU2Model(guid=d.guid, unzipDirectory=str(d.folder), modelIdentifier="MiuraTube", instanceName="me")
    m.instantiate(loggingOn=False)
    return m


def put(m, x) -> None:
    from fmpy.fmi2 import fmi2Real

    assert m.fmi2SetContinuousStates(m.component, (fmi2Real * len(x))(*x), len(x)) == OK


def take(m, what: str, n: int) -> np.ndarray:
    """fmi2GetContinuousStates, fmi2GetDerivatives or fmi2GetEventIndicators."""
    from fmpy.fmi2 import fmi2Real

    out = (fmi2Real * n)()
    assert getattr(m, f"fmi2Get{what}")(m.component, out, n) == OK
    return np.array(out[:])


def continuous(d, params: dict | None = None):
    """An instance in Continuous-Time Mode, with `params` set in Initialization Mode."""
    m = model(d)
    m.setupExperiment(startTime=0.0)
    m.enterInitializationMode()
    for name, value in (params or {}).items():
        m.setReal([d.vr[name]], [value])
    m.exitInitializationMode()
    info = m.newDiscreteStates()
    assert not info[0]  # newDiscreteStatesNeeded
    m.enterContinuousTimeMode()
    return m


def random_points(d, k: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    nx = len(d.states)
    n_dof = sum(1 for s in d.states if s < d.vr["omega[1]"])
    for _ in range(k):
        x = np.empty(nx)
        x[:n_dof] = rng.uniform(0.3, 1.5, n_dof)
        x[n_dof:2 * n_dof] = rng.normal(0.0, 5.0, n_dof)
        x[2 * n_dof:] = rng.uniform(0.0, 0.3, nx - 2 * n_dof)
        yield x, {"k": float(rng.uniform(0.5, 2.0) * 0.0115), "mu": float(rng.uniform(5.0, 15.0)),
                  "c0": float(rng.uniform(0.5, 2.0) * 1e-4)}


def in_process(d, params):
    """The compiled model and its parameter vector for the FMU's values of the parameters."""
    from miura_fmu.simulate import model_library

    scene = load_scene("paper-nominal")
    lib = CompiledModel.load(model_library(scene.params.N, scene.effects))
    lib.ensure_jacobian()
    return lib.instance(), np.array(scene.params.replace(**params).values_for(lib.param_names))


def test_derivatives_are_the_in_process_right_hand_side_bit_for_bit(me):
    d = me["nominal"]
    for x, params in random_points(d, 5):
        m = continuous(d, params)
        put(m, x)
        dx = take(m, 'Derivatives', len(x))
        inst, p = in_process(d, params)
        assert np.array_equal(dx, inst.rhs(x, p)), (x, params)
        assert np.array_equal(np.array(m.getReal(d.ders)), dx)  # der(...) read as variables
        assert np.array_equal(np.array(m.getReal(d.states)), x)  # the state variables are the states
        m.terminate()
        m.freeInstance()


def test_directional_derivatives_are_the_jacobian(me):
    d = me["nominal"]
    for x, params in random_points(d, 3, seed=7):
        m = continuous(d, params)
        put(m, x)
        inst, p = in_process(d, params)
        J = inst.jacobian(x, p)
        f = take(m, 'Derivatives', len(x))
        for j, known in enumerate(d.states):
            col = np.array(m.getDirectionalDerivative(d.ders, [known], [1.0]))
            scale = max(np.max(np.abs(J[:, j])), 1e-300)
            assert np.max(np.abs(col - J[:, j])) <= 1e-10 * scale, j
            # central differences of fmi2GetDerivatives, extrapolated (Richardson: O(h^4), so a step large
            # against the roundoff of accelerations of 1e3 rad/s2 is still accurate)
            def central(h):
                xp, xm = x.copy(), x.copy()
                xp[j] += h
                xm[j] -= h
                put(m, xp)
                fp = take(m, 'Derivatives', len(x))
                put(m, xm)
                fm = take(m, 'Derivatives', len(x))
                return (fp - fm) / (2 * h)

            h = 1e-3 * max(1.0, abs(x[j]))
            fd = (4 * central(h / 2) - central(h)) / 3
            put(m, x)
            assert np.max(np.abs(col - fd)) <= 1e-6 * max(scale, 1e-12), (j, np.max(np.abs(col - fd)) / scale)
        # one call with a seed over every state: the Jacobian times the seed
        seed = np.linspace(-1.0, 1.0, len(x))
        assert np.allclose(m.getDirectionalDerivative(d.ders, d.states, list(seed)), J @ seed, rtol=0, atol=1e-10 * np.abs(J).max())
        assert np.array_equal(take(m, 'Derivatives', len(x)), f)
        m.terminate()
        m.freeInstance()


def test_directional_derivatives_of_outputs_and_with_respect_to_inputs(me):
    """The boom (inputs base_acc_x, ...; outputs through the accelerations): every unknown (der(...), the Real
    outputs) against every known (the states, the inputs), column by column, against extrapolated central
    differences of fmi2GetDerivatives and fmi2GetReal."""
    d = me["boom"]
    root = d.root
    names = {v: k for k, v in d.vr.items()}
    outputs = [int(sv.get("valueReference")) for sv in root.iter("ScalarVariable")
               if sv.get("causality") == "output" and sv.find("Real") is not None]
    inputs = [int(sv.get("valueReference")) for sv in root.iter("ScalarVariable") if sv.get("causality") == "input"]
    assert inputs and outputs
    m = continuous(d)
    nx = len(d.states)
    x = take(m, "ContinuousStates", nx)
    x[:12] -= 0.2  # a state in motion, away from the start and from contact (at 88 deg)
    x[12:24] -= 3.0
    put(m, x)
    u0 = np.array([0.3, -0.2, 0.1, 0.05][:len(inputs)])
    m.setReal(inputs, list(u0))
    unknowns = d.ders + outputs

    def values():
        return np.concatenate([take(m, "Derivatives", nx), np.array(m.getReal(outputs))])

    svs = list(root.iter("ScalarVariable"))
    index_vr = {i: int(sv.get("valueReference")) for i, sv in enumerate(svs, start=1)}
    declared = {index_vr[int(u.get("index"))]: {index_vr[int(k)] for k in u.get("dependencies", "").split()}
                for u in root.find("ModelStructure/Derivatives")}
    for known in d.states + inputs:
        col = np.array(m.getDirectionalDerivative(unknowns, [known], [1.0]))
        is_state = known in d.states
        # ModelStructure/Derivatives declares every dependency the Jacobian has (CasADi's sparsity)
        for z, value in zip(d.ders, col[:nx]):
            assert value == 0.0 or known in declared[z], (names[z], names[known], value)

        def central(h, known=known, is_state=is_state):
            out = []
            for sign in (1, -1):
                if is_state:
                    xs = x.copy()
                    xs[d.states.index(known)] += sign * h
                    put(m, xs)
                else:
                    us = u0.copy()
                    us[inputs.index(known)] += sign * h
                    m.setReal(inputs, list(us))
                out.append(values())
            put(m, x)
            m.setReal(inputs, list(u0))
            return (out[0] - out[1]) / (2 * h)

        h = 1e-3 * max(1.0, abs(x[d.states.index(known)]) if is_state else 1.0)
        fd = (4 * central(h / 2) - central(h)) / 3
        scale = max(np.max(np.abs(col)), np.max(np.abs(fd)), 1e-12)
        worst = int(np.argmax(np.abs(col - fd)))
        assert np.max(np.abs(col - fd)) <= 1e-6 * scale, (names[known], names[unknowns[worst]], col[worst], fd[worst])
    m.terminate()
    m.freeInstance()


def test_fold_through_changes_in_event_mode_only_and_states_go_back(me):
    d = me["nominal"]
    m = continuous(d)
    x = take(m, 'ContinuousStates', len(d.states))
    fold = [d.vr["fold_through"]]
    assert m.getInteger(fold) == [0]
    x2 = x.copy()
    x2[0] = 1.7  # beyond pi/2
    put(m, x2)
    z = take(m, 'EventIndicators', d.nz)
    assert z[0] == pytest.approx(1.7 - np.pi / 2) and z[1] == 1.7
    assert m.getInteger(fold) == [0]  # Continuous-Time Mode: as at the last event
    state = m.getFMUstate()
    m.enterEventMode()
    m.newDiscreteStates()
    assert m.getInteger(fold) == [1]
    m.enterContinuousTimeMode()
    m.setFMUstate(state)
    assert m.getInteger(fold) == [0] and np.array_equal(take(m, 'ContinuousStates', len(x)), x2)
    data = m.serializeFMUstate(state)
    m.freeFMUstate(state)
    s2 = m.deSerializeFMUstate(data)
    m.setFMUstate(s2)
    assert np.array_equal(take(m, 'ContinuousStates', len(x)), x2)
    m.freeFMUstate(s2)
    m.terminate()
    m.freeInstance()


def test_bad_input_in_model_exchange(me):
    from fmpy.fmi2 import fmi2Real, fmi2ValueReference

    from fmpy.fmi1 import FMICallException

    def call(m, name, *args) -> int:  # FMPy raises on a status above fmi2Warning: the status
        try:
            return getattr(m, name)(m.component, *args)
        except FMICallException as e:
            return e.status

    d = me["nominal"]
    m = continuous(d)
    nx = len(d.states)
    x = (fmi2Real * nx)(*take(m, 'ContinuousStates', nx))
    bad = (fmi2Real * nx)(*x)
    bad[3] = float("nan")
    assert call(m, 'fmi2SetContinuousStates', bad, nx) == ERROR
    assert call(m, 'fmi2SetContinuousStates', x, nx - 1) == ERROR
    assert call(m, 'fmi2GetDerivatives', (fmi2Real * nx)(), nx + 1) == ERROR
    vr = (fmi2ValueReference * 1)(d.vr["tip_x"])
    one, out = (fmi2Real * 1)(1.0), (fmi2Real * nx)()
    ders = (fmi2ValueReference * nx)(*d.ders)
    assert call(m, 'fmi2GetDirectionalDerivative', ders, nx, vr, 1, one, out) == ERROR  # tip_x is not a state
    assert call(m, 'fmi2GetDirectionalDerivative', ders, nx, (fmi2ValueReference * 1)(10**6), 1, one, out) == ERROR
    assert call(m, 'fmi2NewDiscreteStates', None) == ERROR  # a NULL event info
    assert call(m, 'fmi2EnterContinuousTimeMode') == ERROR  # already in Continuous-Time Mode: from Event Mode only
    assert call(m, 'fmi2SetReal', (fmi2ValueReference * 1)(d.vr["k"]), 1, one) == ERROR  # tunable: in Event Mode
    import ctypes

    do_step = m.dll.fmi2DoStep  # a co-simulation function, in a Model Exchange instance
    do_step.argtypes, do_step.restype = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int], ctypes.c_int
    assert do_step(m.component, 0.0, 0.1, 1) == ERROR
    far = (fmi2Real * nx)(*x)
    far[0] = 3.2  # |theta| >= pi: outside the model's domain
    assert call(m, 'fmi2SetContinuousStates', far, nx) == OK
    assert call(m, 'fmi2GetDerivatives', (fmi2Real * nx)(), nx) == DISCARD
    assert call(m, 'fmi2SetContinuousStates', x, nx) == OK and call(m, 'fmi2GetDerivatives', (fmi2Real * nx)(), nx) == OK
    m.enterEventMode()
    m.setReal([d.vr["k"]], [0.02])  # a tunable parameter in Event Mode
    m.terminate()
    m.freeInstance()
