"""The boom on a spacecraft bus as an SSP 1.0 system of native FMUs (`build_fmu.py --ssp ... --native`):
the tube's FMU engine and the bus in C (the FMI layer over miura_fmu/fmu/engine/bus_model.c), no Python at run time.

- the archive: both FMUs validate (FMPy), say needsExecutionTool="false" and hold no pythonfmu binary;
  the native bus's modelDescription is the pythonfmu bus's but for what the brief of the native FMU
  changes (GUID, generation tool, needsExecutionTool, FMU-state and memory capabilities); win64 builds;
- the system in libcosim equals the pythonfmu system (tests/test_ssp.py): same step, same outputs;
- the native bus called directly (tests/fmi2_binary.py): the same statuses, values and messages as the
  pythonfmu bus over a script of good and bad calls (M_b = 0, NaN, outputs, unknown value references,
  wrong states, bad steps), FMU states and their bytes, the functions it does not provide;
- the native bus in FMPy's simulate_fmu equals the pythonfmu bus for a thrust pulse.
The systems are short (t_end = 0.5 s) to keep the builds and runs fast.
"""
from __future__ import annotations

import math
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

import build_fmu as build_fmu_cli
from coupling import BUS_SIGNALS, THRUST, TUBE_SIGNALS, closure_bound, momentum_error, observe_libcosim, tube_mass
from fmi2_binary import ERROR, FATAL, OK, Binary, Instance
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from miura_fmu.fmu.builder import FmuBuildError
from miura_fmu.fmu.ssp import build_bus_fmu, ssp_step_size, validate_ssp
from miura_fmu.scenes import load_scene

SCENE = "boom-on-spacecraft"
H = 1e-3
T_END = 0.5
N_STEPS = 450  # libcosim samples t_0 .. t_450 (it steps to 0.451 s, within t_end); the pulse is over at 0.4 s
SETS = ["t_end=0.5"] + [f"bus.{k}={v!r}" for k, v in THRUST.items()]
NAN, INF = math.nan, math.inf


def build_system(d: Path, native: bool) -> Path:
    args = ["--ssp", SCENE, "-o", str(d)] + [a for s in SETS for a in ("--set", s)] + (["--native"] if native else [])
    assert build_fmu_cli.main(args) == 0
    return d / f"{SCENE}.ssp"


@pytest.fixture(scope="module")
def systems(tmp_path_factory) -> dict[str, Path]:
    """{"native": .ssp, "python": .ssp}, each unpacked beside it."""
    out = {}
    for kind in ("native", "python"):
        d = tmp_path_factory.mktemp(kind)
        out[kind] = build_system(d, kind == "native")
        with zipfile.ZipFile(out[kind]) as z:
            z.extractall(d / "unpacked")
    return out


def fmu(systems, kind: str, name: str) -> Path:
    return systems[kind].parent / "unpacked" / "resources" / f"{name}.fmu"


def description(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


# -- the archive ---------------------------------------------------------------------------------
def test_native_fmus_validate_and_need_no_python(systems):
    assert validate_ssp(systems["native"]) == []
    assert ssp_step_size(systems["native"]) == H
    for name in ("MiuraTube", "BusBody"):
        path = fmu(systems, "native", name)
        assert validate_fmu(str(path)) == [], name
        assert description(path).find("CoSimulation").get("needsExecutionTool") == "false", name
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            assert f"binaries/linux64/{name}.so" in names, names
            assert not [n for n in names if "pythonfmu" in n], names
            assert b"libpython" not in z.read(f"binaries/linux64/{name}.so")


def test_native_bus_description_is_the_pythonfmu_bus_description(systems):
    native, python = (description(fmu(systems, k, "BusBody")) for k in ("native", "python"))
    assert native.get("generationTool").startswith("miura-fmu") and native.get("guid") != python.get("guid")
    cs = native.find("CoSimulation")
    assert {a: cs.get(a) for a in ("needsExecutionTool", "canGetAndSetFMUstate", "canSerializeFMUstate",
                                   "canNotUseMemoryManagementFunctions")} == \
        {"needsExecutionTool": "false", "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
         "canNotUseMemoryManagementFunctions": "false"}
    for root in (native, python):  # what the native build changes; the rest is the same, byte for byte
        for a in ("guid", "generationTool", "generationDateAndTime"):
            root.attrib.pop(a, None)
        for a in ("needsExecutionTool", "canGetAndSetFMUstate", "canSerializeFMUstate", "canNotUseMemoryManagementFunctions"):
            root.find("CoSimulation").attrib.pop(a)
    assert ET.tostring(native) == ET.tostring(python)


def test_native_bus_builds_for_win64_and_the_pythonfmu_bus_does_not(tmp_path):
    path = build_bus_fmu(tmp_path / "BusBody.fmu", native=True, platforms=("linux64", "win64"))
    with zipfile.ZipFile(path) as z:
        assert sorted(z.namelist()) == ["binaries/linux64/BusBody.so", "binaries/win64/BusBody.dll", "modelDescription.xml"]
        dll = z.read("binaries/win64/BusBody.dll")
    assert dll[:2] == b"MZ" and b"fmi2DoStep" in dll and b"python" not in dll.lower()
    assert validate_fmu(str(path)) == []
    again = build_bus_fmu(tmp_path / "again" / "BusBody.fmu", native=True)  # deterministic: the same GUID
    assert description(again).get("guid") == description(path).get("guid")
    with pytest.raises(FmuBuildError, match="linux64 only"):
        build_bus_fmu(tmp_path / "py.fmu", platforms=("win64",))


# -- the system in libcosim --------------------------------------------------------------------------
def run_libcosim_ssp(ssp: Path) -> dict:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(ssp))  # the step size of the .ssd's OSP annotation
    slaves = {n: ex.slave_index_from_instance_name(n) for n in ("tube", "bus")}
    return observe_libcosim(ex, slaves, ssp_step_size(ssp), N_STEPS)


@pytest.fixture(scope="module")
def libcosim(systems):
    return {k: run_libcosim_ssp(p) for k, p in systems.items()}


def test_native_system_in_libcosim_equals_the_pythonfmu_system(libcosim):
    nat, py = libcosim["native"], libcosim["python"]
    assert np.array_equal(nat["t"], py["t"]) and abs(nat["t"][-1] - N_STEPS * H) < 1e-12  # the same steps
    for nm in TUBE_SIGNALS + BUS_SIGNALS:
        scale = max(1.0, float(np.max(np.abs(py[nm]))))
        assert np.max(np.abs(nat[nm] - py[nm])) <= 1e-12 * scale, (nm, float(np.max(np.abs(nat[nm] - py[nm]))))
    # and the run is the coupled system: the pulse is there, momentum closes to the one-step-delay bound
    assert abs(nat["impulse_x"][-1] - 0.05 * 0.2) < 1e-12 and abs(nat["impulse_y"][-1] + 0.02 * 0.2) < 1e-12
    m = tube_mass(load_scene(SCENE).params)
    for c, e in zip("xy", momentum_error(nat, m)):
        assert np.max(np.abs(e)) < closure_bound(nat, H, m, c), c
    assert np.max(np.abs(nat["momentum_x"])) > 0.1


# -- the native bus called directly -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def buses(systems, tmp_path_factory) -> dict[str, tuple[Binary, str]]:
    """{"native" | "python": (the bus's binary, its GUID)}"""
    out = {}
    for kind in ("native", "python"):
        path = fmu(systems, kind, "BusBody")
        folder = extract(str(path), str(tmp_path_factory.mktemp(f"bus_{kind}")))
        out[kind] = (Binary(folder, "BusBody"), read_model_description(str(path)).guid)
    return out


#: calls on a fresh instance: ("call", fmi2 name, args...) or ("get" | "set", type, vrs[, values])
SCRIPT = [
    ("call", "fmi2DoStep", 0.0, 0.1, 1),            # Instantiated: not yet
    ("get", "Real", [0]),                           # not readable before Initialization Mode
    ("call", "fmi2SetupExperiment", 0, 0.0, INF, 0, 0.0),
    ("call", "fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0),
    ("call", "fmi2ExitInitializationMode"),         # not in Initialization Mode
    ("call", "fmi2EnterInitializationMode"),
    ("set", "Real", [0], [0.0]), ("set", "Real", [0], [NAN]), ("set", "Real", [0], [-1.0]),
    ("set", "Real", [5], [INF]), ("set", "Real", [4], [-INF]), ("set", "Real", [7], [1.0]),
    ("set", "Real", [13], [1.0]), ("get", "Real", [2, 13]),
    ("get", "Integer", [0, 1]), ("get", "Integer", []), ("set", "Boolean", [3], [1]), ("get", "String", [12]),
    ("get", "Real", list(range(13))),
    ("set", "Real", [5, 0, 1, 4], [0.2, 0.0, 0.1, 1.0]),  # M_b = 0 refused, the others set
    ("set", "Real", [0], [0.4]),
    ("call", "fmi2ExitInitializationMode"),
    ("call", "fmi2DoStep", 0.0, 0.0, 1), ("call", "fmi2DoStep", 0.0, NAN, 1), ("call", "fmi2DoStep", 0.0, -1e-3, 1),
    ("call", "fmi2DoStep", 0.5, 0.1, 1), ("call", "fmi2DoStep", NAN, 0.1, 1),
    ("call", "fmi2DoStep", 0.0, 0.5, 1), ("get", "Real", list(range(13))),
    ("call", "fmi2DoStep", 0.5 + 1e-10, 0.25, 1), ("get", "Real", list(range(13))),  # within 1e-9 of t
    ("set", "Real", [1, 6], [-0.3, 0.05]), ("call", "fmi2DoStep", 0.75, 0.125, 1), ("get", "Real", list(range(13))),
    # Python's repr of the values in the messages
    *(("set", "Real", [9], [v]) for v in (1e-5, 1e16, 123.456, -0.0, 1 / 3, 2.5e-300, 1e22, 0.0001, 12345678901234567.0)),
    ("call", "fmi2GetDirectionalDerivative", None, 0, None, 0, None, None),
    ("call", "fmi2CancelStep"),
    ("call", "fmi2Terminate"),
    ("set", "Real", [0], [1.0]), ("call", "fmi2DoStep", 0.875, 0.1, 1), ("get", "Real", [7, 8]),
    ("call", "fmi2Reset"), ("get", "Real", [0]),
    ("call", "fmi2EnterInitializationMode"), ("get", "Real", list(range(13))),  # the start values again, t = 0
    ("call", "fmi2ExitInitializationMode"), ("call", "fmi2DoStep", 0.0, 0.1, 1), ("get", "Real", [7, 9]),
]


def play(binary: Binary, guid: str) -> list:
    inst = Instance(binary, guid, name="bus")
    assert inst.c, inst.take_messages()
    record = []
    try:
        for op in SCRIPT:
            if op[0] == "call":
                got = inst.call(op[1], *op[2:])
            elif op[0] == "get":
                got = inst.get(op[1], op[2])
            else:
                got = inst.set(op[1], op[2], op[3])
            record.append((op, got, inst.take_messages()))
    finally:
        inst.free()
    return record


def test_native_bus_answers_every_call_as_the_pythonfmu_bus(buses):
    native, python = play(*buses["native"]), play(*buses["python"])
    assert len(native) == len(python) == len(SCRIPT)
    for (op, got_n, msg_n), (_, got_p, msg_p) in zip(native, python):
        assert repr(got_n) == repr(got_p), (op, got_n, got_p)  # repr: NaN equals NaN
        assert msg_n == msg_p, (op, msg_n, msg_p)
    statuses = [g if isinstance(g, int) else g[0] for _, g, _ in native]
    assert FATAL not in statuses and statuses.count(ERROR) > 20
    # the rules, as the brief says them
    log = {repr(op): m for op, _, m in native}
    assert log[repr(("set", "Real", [0], [0.0]))] == [(ERROR, "logStatusError", "fmi2SetReal: parameter `M_b` = 0.0 is invalid: "
                                                 "the mass of the bus must be > 0 (kg); value unchanged (still 0.5)")]
    assert log[repr(("set", "Real", [0], [NAN]))] == [(ERROR, "logStatusError", "fmi2SetReal: `M_b` = nan is invalid: it must be "
                                                 "a finite number (kg); value unchanged (still 0.5)")]
    values = [g for op, g, _ in native if op == ("get", "Real", list(range(13)))]
    assert values[0] == (OK, [0.5] + [0.0] * 12)
    st, x = values[1]  # after the step of 0.5 s: M_b = 0.4, force_x = 0.2, thrust_x = 0.1 on (0 <= 0 < 1)
    acc = (0.2 + 0.1) / 0.4
    assert st == OK and x[:7] == [0.4, 0.1, 0.0, 0.0, 1.0, 0.2, 0.0] and x[7:] == [0.5 * acc, 0.0, acc, 0.0, 0.5 * 0.1, 0.0]
    reprs = [m[0][2] for op, _, m in native if op[:3] == ("set", "Real", [9])]
    assert [r.split("(got ")[1].split(")")[0] for r in reprs] == [repr(v) for v in (1e-5, 1e16, 123.456, -0.0, 1 / 3, 2.5e-300,
                                                                                  1e22, 0.0001, 12345678901234567.0)]


def test_native_bus_refuses_a_foreign_guid_and_another_type(buses):
    binary, guid = buses["native"]
    inst = Instance(binary, "not-" + guid)
    assert not inst.c and "is not this FMU's" in inst.take_messages()[0][2]
    import ctypes

    inst = Instance(binary, guid)
    c = binary.f["fmi2Instantiate"](b"me", 0, guid.encode(), b"", ctypes.byref(inst.callbacks), 0, 0)
    assert not c and "co-simulation FMU" in inst.take_messages()[0][2]
    inst.free()


def test_native_bus_states_go_back_and_their_bytes_are_checked(buses):
    binary, guid = buses["native"]
    inst = Instance(binary, guid)
    try:
        assert inst.call("fmi2SetupExperiment", 0, 0.0, 1.0, 0, 0.0) == OK
        assert inst.call("fmi2EnterInitializationMode") == OK
        assert inst.set("Real", [5, 1, 3, 4], [0.3, 0.2, 0.0, 0.2]) == OK
        assert inst.call("fmi2ExitInitializationMode") == OK
        assert inst.call("fmi2DoStep", 1.0, 0.1, 1) == OK
        st, s1 = inst.get_state()
        assert st == OK and s1
        st, at1 = inst.get("Real", list(range(13)))
        for k in range(3):
            assert inst.call("fmi2DoStep", 1.1 + 0.1 * k, 0.1, 1) == OK
        st, later = inst.get("Real", list(range(13)))
        assert later != at1
        assert inst.call("fmi2SetFMUstate", s1) == OK
        assert inst.get("Real", list(range(13))) == (OK, at1)
        assert inst.call("fmi2DoStep", 1.1, 0.1, 1) == OK  # the time came back with it
        st, data = inst.serialize(s1)
        assert st == OK and data[:8] == b"MIURABS1" and guid.encode() in data
        st, s2 = inst.deserialize(data)
        assert st == OK and s2 not in (None, s1)
        assert inst.call("fmi2SetFMUstate", s2) == OK and inst.get("Real", list(range(13))) == (OK, at1)
        inst.take_messages()
        flipped = data[:-3] + bytes([data[-3] ^ 1]) + data[-2:]
        for bad, text in ((flipped, "checksum mismatch"), (b"XXXXXXXX" + data[8:], "not a serialized state"),
                          (data[:-8], "damaged or truncated"), (data.replace(guid.encode(), guid.encode()[::-1]), "another build")):
            st, h = inst.deserialize(bad)
            assert st == ERROR and h is None and text in inst.take_messages()[0][2], text
        assert inst.free_state(s1) == (OK, None)
        assert inst.call("fmi2SetFMUstate", s1) == ERROR  # freed: refused, never dereferenced
        assert inst.call("fmi2SetFMUstate", 0x1234560) == ERROR  # made up
        assert all("not a live FMU state" in m for _, _, m in inst.take_messages())
        assert inst.free_state(s2) == (OK, None)
        for name, args in (("fmi2GetDirectionalDerivative", (None, 0, None, 0, None, None)),
                           ("fmi2SetRealInputDerivatives", (None, 0, None, None)),
                           ("fmi2GetRealOutputDerivatives", (None, 0, None, None))):
            assert inst.call(name, *args) == ERROR
            assert "not provided by this FMU" in inst.take_messages()[0][2], name
    finally:
        inst.free()


# -- the native bus in FMPy -------------------------------------------------------------------------------
def test_native_bus_in_fmpy_equals_the_pythonfmu_bus_for_a_thrust_pulse(systems):
    t = np.linspace(0.0, T_END, 11)
    signals = np.array([(ti, 0.1 * math.sin(3 * ti), -0.05 * ti) for ti in t],
                       dtype=[("time", np.float64), ("force_x", np.float64), ("force_y", np.float64)])
    runs = {k: simulate_fmu(str(fmu(systems, k, "BusBody")), stop_time=T_END, step_size=H, output_interval=H,
                            start_values={"M_b": 0.4, **THRUST}, input=signals, output=list(BUS_SIGNALS))
            for k in ("native", "python")}
    nat, py = runs["native"], runs["python"]
    assert nat.size == py.size == round(T_END / H) + 1
    for nm in ("time",) + BUS_SIGNALS:
        assert np.array_equal(nat[nm], py[nm]), (nm, float(np.max(np.abs(nat[nm] - py[nm]))))
    assert abs(nat["impulse_x"][-1] - 0.05 * 0.2) < 1e-12 and abs(nat["impulse_y"][-1] + 0.02 * 0.2) < 1e-12
    on = (nat["time"] > 0.2 + 1e-9) & (nat["time"] < 0.4 - 1e-9)
    assert np.all(np.abs(np.diff(nat["impulse_x"])[on[1:]] - 0.05 * H) < 1e-15)
