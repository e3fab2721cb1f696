"""The native FMU against the pythonfmu FMU: one engine, the same facts, the same results.

- both modelDescription.xml files come from one generator and differ only in needsExecutionTool, guid,
  generationTool and canNotUseMemoryManagementFunctions; parameters declare the min/max of the rules the
  engine enforces, and a value outside them is refused with fmi2Error by both FMUs alike;
- on every shipped scene that has an FMU method, the two FMUs give the same outputs under FMPy at 1 ms
  communication steps (tip history within 1e-12 m; fold_through and work counts equal) and the same
  as in-process simulate with that method (1e-9 m); the scenes run 1 s in one test, their whole
  length in another;
- the pythonfmu FMU in a host without Python: fmi2Instantiate returns NULL with a message that names the
  cause and points to the native FMU; with Python in the host (libpython loaded), several instances run
  and the host exits 0 (pythonfmu's teardown is avoided by the shim, docs/fmu.md);
- the native FMU logs fold-through events under logEvents when it is switched on, and only then.
"""
from __future__ import annotations

import dataclasses
import subprocess
import sysconfig
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmi2_binary import Binary, Instance

from miura_fmu.fmu.builder import build_fmu, state_contents
from miura_fmu.runtime import CompiledModel
from miura_fmu.scenes import SCENES_DIR, load_scene
from miura_fmu.simulate import model_library, simulate

HOST_C = Path(__file__).resolve().parent / "native_host.c"
DIFFERENT = {"needsExecutionTool", "guid", "generationTool", "canNotUseMemoryManagementFunctions"}
OUTPUTS = ["tip_x", "tip_y", "theta[1]", "E_dissipated"]


def fmu_scenes() -> list[str]:
    """The shipped scenes that have an FMU method."""
    from miura_fmu.runtime.methods import FMU_METHODS

    return [p.stem for p in sorted(SCENES_DIR.glob("*.toml")) if load_scene(p.stem).fmu_solver.method in FMU_METHODS]


def attributes(xml: bytes) -> dict:
    """Every element's attributes by its path and position: what two descriptions are compared by."""
    out = {}
    root = ET.fromstring(xml)
    for k, el in enumerate(root.iter()):
        for a, v in el.attrib.items():
            out[(k, el.tag, a)] = v
    return out


@pytest.fixture(scope="module")
def pair(tmp_path_factory, short_fmus, native_fmus):
    return short_fmus["nominal"], native_fmus["nominal"]


def co_simulation_part(xml: bytes) -> bytes:
    """The description without what Model Exchange adds (its element and the number of event indicators) and
    the list of its C sources (a native FMU built with `sources=True`)."""
    root = ET.fromstring(xml)
    for me in root.findall("ModelExchange"):
        root.remove(me)
    for cs in root.findall("CoSimulation"):
        for files in cs.findall("SourceFiles"):
            cs.remove(files)
    root.attrib.pop("numberOfEventIndicators", None)
    return ET.tostring(root)


def test_one_description_for_both(pair):
    """The pythonfmu FMU's description is the native one's without Model Exchange, which pythonfmu has not."""
    py, nat = (zipfile.ZipFile(f).read("modelDescription.xml") for f in pair)
    me = ET.fromstring(nat).find("ModelExchange")
    assert me is not None and me.get("providesDirectionalDerivative") == "true"
    assert ET.fromstring(py).find("ModelExchange") is None
    n_dof = sum(sv.get("name").startswith("der(theta[") for sv in ET.fromstring(nat).iter("ScalarVariable"))
    assert ET.fromstring(nat).get("numberOfEventIndicators") == str(2 * n_dof) and n_dof == 12
    a, b = attributes(py), attributes(co_simulation_part(nat))
    assert a.keys() == b.keys()
    differ = {key[2] for key in a if a[key] != b[key]}
    assert differ == DIFFERENT, differ
    root = ET.fromstring(nat)
    assert root.find("CoSimulation").get("needsExecutionTool") == "false"
    names = {sv.get("name"): sv for sv in root.iter("ScalarVariable")}
    assert names["k"][0].get("min") == "0.0" and names["gamma_A"][0].get("max") == repr(np.pi / 2)
    assert names["theta_init"][0].get("min") == repr(-np.pi / 2) and names["max_steps"][0].get("min") == "1"
    assert {c.get("name") for c in root.iter("Category")} >= {"logEvents", "logStatusError"}


def test_native_fmu_validates_and_needs_nothing_but_libc(pair):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(pair[1])) == []
    names = zipfile.ZipFile(pair[1]).namelist()
    assert "binaries/linux64/MiuraTube.so" in names and not any("pythonfmu" in n or n.endswith(".py") for n in names)


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan")])
def test_both_refuse_a_value_outside_the_declared_range(pair, value):
    messages = []
    for fmu in pair:
        from fmpy import extract, read_model_description

        md = read_model_description(str(fmu))
        vr = next(v.valueReference for v in md.modelVariables if v.name == "k")
        inst = Instance(Binary(extract(str(fmu)), "MiuraTube"), md.guid)
        assert inst.set("Real", [vr], [value]) == 3
        messages.append([m for _, _, m in inst.take_messages()])
        inst.free()
    rule = "a finite number" if value != value else "> 0"
    assert messages[0] == messages[1] and "parameter `k`" in messages[0][-1] and rule in messages[0][-1], messages


def run_fmu(path: Path, t_end: float, h: float = 1e-3):
    """FMPy's FMU2Slave over [0, t_end] at h: the outputs after every step, fold_through, the work counts."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier="MiuraTube", instanceName="x")
    s.instantiate()
    s.setupExperiment(startTime=0.0, stopTime=t_end)
    s.enterInitializationMode()
    s.exitInitializationMode()
    n = int(round(t_end / h))
    Y, F = np.empty((n + 1, len(OUTPUTS))), np.empty(n + 1, dtype=int)
    Y[0], F[0] = s.getReal([vr[o] for o in OUTPUTS]), s.getInteger([vr["fold_through"]])[0]
    for k in range(n):
        s.doStep(k * h, h)
        Y[k + 1], F[k + 1] = s.getReal([vr[o] for o in OUTPUTS]), s.getInteger([vr["fold_through"]])[0]
    st = s.getFMUstate()
    carry = state_contents(s.serializeFMUstate(st))["carry"]
    s.freeFMUstate(st)
    s.terminate()
    s.freeInstance()
    return Y, F, carry


def check_scene(name: str, t_end: float | None, tmp: Path) -> None:
    scene = load_scene(name)
    t_end = scene.t_end if t_end is None else min(t_end, scene.t_end)
    over = {"t_end": t_end}
    py = run_fmu(build_fmu(name, over, tmp / f"{name}.fmu"), t_end)
    nat = run_fmu(build_fmu(name, over, tmp / f"{name}-native.fmu", native=True), t_end)
    assert np.max(np.abs(py[0][:, :2] - nat[0][:, :2])) <= 1e-12, name
    assert np.array_equal(py[1], nat[1]) and py[2][:7] == nat[2][:7], name  # fold_through and the work counts
    # the FMU holds its inputs at the schedules' values at t = 0 (the master drives them): so does the
    # in-process run it is compared with
    from miura_fmu.fmu.builder import schedule_value

    held = {n: ((0.0, schedule_value(scene.input_schedule(n), 0.0)),) for n in scene.inputs}
    fmu_scene = dataclasses.replace(scene.with_overrides(over), solver=scene.fmu_solver, fmu_method=None, inputs=held)
    ref = simulate(fmu_scene)
    layout = CompiledModel.load(model_library(scene.params.N, scene.effects)).layout
    assert ref.t.size == nat[0].shape[0]
    assert np.max(np.abs(ref.tip_x - nat[0][:, 0])) <= 1e-9 and np.max(np.abs(ref.tip_y - nat[0][:, 1])) <= 1e-9, name
    steps = dict(zip(layout.carry, nat[2]))["steps"]
    assert steps > 0


@pytest.mark.parametrize("name", fmu_scenes())
def test_same_results_on_every_shipped_scene(name, tmp_path):
    check_scene(name, 1.0, tmp_path)


@pytest.mark.parametrize("name", fmu_scenes())
def test_same_results_on_every_shipped_scene_whole(name, tmp_path):
    check_scene(name, None, tmp_path)


def host(tmp_path: Path) -> Path:
    exe = tmp_path / "native_host"
    subprocess.run(["gcc", "-O2", "-Wall", "-Werror", "-o", str(exe), str(HOST_C), "-ldl"], check=True)
    return exe


def unpacked(fmu: Path, into: Path) -> tuple[Path, str]:
    zipfile.ZipFile(fmu).extractall(into)
    return into, ET.fromstring((into / "modelDescription.xml").read_bytes()).get("guid")


def test_pythonfmu_fmu_in_a_host_without_python(short_fmus, tmp_path):
    folder, guid = unpacked(short_fmus["nominal"], tmp_path / "fmu")
    proc = subprocess.run([str(host(tmp_path)), str(folder / "binaries/linux64/MiuraTube.so"), guid,
                           (folder / "resources").as_uri(), "0.1", "0.001"], capture_output=True, text=True,
                          env={"PATH": "/usr/bin:/bin"})
    assert proc.returncode != 0 and proc.returncode != -6  # refused, not aborted
    assert "no Python interpreter" in proc.stderr and "native FMU" in proc.stderr, proc.stderr


def test_pythonfmu_fmu_in_a_c_host_with_python_exits_cleanly(short_fmus, tmp_path):
    folder, guid = unpacked(short_fmus["nominal"], tmp_path / "fmu")
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    if not libpython.exists():
        pytest.skip(f"no shared libpython ({libpython}) to load into the C host")
    import os

    env = {**os.environ, "LD_PRELOAD": str(libpython)}
    proc = subprocess.run([str(host(tmp_path)), "--instances", "3", str(folder / "binaries/linux64/MiuraTube.so"), guid,
                           (folder / "resources").as_uri(), "0.2", "0.001"], capture_output=True, text=True, env=env,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]  # no abort at exit (pythonfmu's teardown, avoided)
    assert "corrupted" not in proc.stderr and "free()" not in proc.stderr


def test_fold_through_is_logged_under_log_events(native_fmus):
    from fmpy import extract, read_model_description

    fmu = native_fmus["nominal"]
    md = read_model_description(str(fmu))
    for on in (False, True):
        inst = Instance(Binary(extract(str(fmu)), "MiuraTube"), md.guid)
        if on:
            assert inst.call("fmi2SetDebugLogging", 1, 1, (__import__("ctypes").c_char_p * 1)(b"logEvents")) == 0
        inst.call("fmi2SetupExperiment", 0, 0.0, 0.0, 1, 0.1)
        inst.call("fmi2EnterInitializationMode")
        inst.call("fmi2ExitInitializationMode")
        for k in range(50):
            assert inst.call("fmi2DoStep", k * 1e-3, 1e-3, 1) == 0
        events = [m for _, cat, m in inst.take_messages() if cat == "logEvents"]
        inst.free()
        if on:  # half-cell 1 folds through at 0.017 s
            assert any("fold-through: half-cell 1" in m for m in events), events
        else:
            assert events == []


@pytest.mark.long  # 50 s from an empty model cache: the model's objects compiled with the sanitizers
def test_engine_under_address_and_undefined_behaviour_sanitizers(tmp_path):
    """The engine, the integrators and the generated code built with ASan and UBSan, in a C host built
    with them: two interleaved instances over 0.3 s, then instantiate / step / state / free cycles; any
    report (a leak included) fails the host."""
    import os

    from miura_fmu.fmu.builder import scene_config
    from miura_fmu.fmu.native import SANITIZERS, deterministic_guid, engine_binary
    from miura_fmu.fmu.variable_table import variable_table
    from miura_fmu.runtime.library import CompiledModel
    from casadi_model.codegen import build_library

    scene = load_scene("paper-nominal")
    scene = dataclasses.replace(scene, solver=scene.fmu_solver, fmu_method=None)
    library = build_library(scene.params.N, scene.effects, jacobian=True)
    model, cfg = CompiledModel.load(library), scene_config(scene)
    guid = deterministic_guid("sanitized", model.meta["key"], cfg)
    lib = engine_binary(model, library, variable_table(model, cfg), cfg, guid, "linux64", tmp_path / "MiuraTube.so",
                        sanitize=True)
    exe = tmp_path / "host"
    subprocess.run(["gcc", "-O1", *SANITIZERS, "-o", str(exe), str(HOST_C), "-ldl"], check=True)
    env = {"PATH": "/usr/bin:/bin", "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:exitcode=23",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1:exitcode=24"}
    for args in (["--instances", "2"], ["--cycles", "300"]):
        proc = subprocess.run([str(exe), *args, str(lib), guid, "file:///nowhere", "0.3", "0.001"], capture_output=True,
                              text=True, env=env, timeout=600)
        assert proc.returncode == 0 and "runtime error" not in proc.stderr and "Sanitizer" not in proc.stderr, \
            proc.stderr[-4000:]
    assert os.path.getsize(lib) > 0
