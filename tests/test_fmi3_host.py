"""The FMI 3.0 native FMU in a C host with no Python in the process (tests/native_fmi3_host.c, the standard's
FMI 3 headers): co-simulation at 1 ms equals FMPy's run of the same FMU bit for bit; with early return and an
intermediate-update callback it returns at the in-process fold-through time and is called once per in-process
step; Model Exchange with explicit Euler and with a linearly implicit Euler whose Jacobian comes from
fmi3GetDirectionalDerivative over the state arrays matches in-process cvode; on linux64 and, under wine, win64
(the same results).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path
from types import SimpleNamespace

import pytest
from fmu_helpers import tool
from test_model_exchange import reference

from miura_fmu.fmu.builder import build_fmu

HOST_C = Path(__file__).resolve().parent / "native_fmi3_host.c"
ENV = {"PATH": "/usr/bin:/bin", "LANG": "C"}


@pytest.fixture(scope="module")
def fmu3(tmp_path_factory) -> SimpleNamespace:
    from fmpy import read_model_description

    d = tmp_path_factory.mktemp("fmi3_host")
    platforms = ("x86_64-linux", "x86_64-windows") if shutil.which("x86_64-w64-mingw32-gcc") else ("x86_64-linux",)
    path = build_fmu("paper-nominal", None, d / "tube3.fmu", native=True, fmi=3, platforms=platforms)
    with zipfile.ZipFile(path) as z:
        z.extractall(d / "x")
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return SimpleNamespace(path=path, folder=d / "x", token=md.guid, vr=vr)


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    from miura_fmu.fmu.native import fmi_headers

    exe = tmp_path_factory.mktemp("fmi3_host_exe") / "native_fmi3_host"
    subprocess.run([tool("gcc", package="gcc"), "-O2", "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers()}", "-o", str(exe),
                    str(HOST_C), "-ldl", "-lm"], check=True)
    return exe


def command(d: SimpleNamespace, binary: str, mode: str, stop: float, h: float) -> list[str]:
    states = ",".join(str(d.vr[n]) for n in ("theta", "omega", "E_dissipated"))
    ders = ",".join(str(d.vr[n]) for n in ("der(theta)", "der(omega)", "der(E_dissipated)"))
    return [binary, d.token, mode, repr(stop), repr(h), str(d.vr["tip_x"]), str(d.vr["fold_through"]), states, ders]


def run(cmd: list[str], env=ENV) -> dict:
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, (proc.returncode, proc.stdout, proc.stderr[-3000:])
    words = proc.stdout.split()
    return {"tip": (float(words[1]), float(words[2])), **{words[k]: float(words[k + 1]) for k in range(3, len(words) - 1, 2)}}


def test_c_host_cosimulation_equals_fmpy(fmu3, host):
    from fmpy import simulate_fmu

    out = run([str(host), *command(fmu3, str(fmu3.folder / "binaries/x86_64-linux/MiuraTube.so"), "cs", 1.0, 1e-3)])
    r = simulate_fmu(str(fmu3.path), fmi_type="CoSimulation", output_interval=1e-3, stop_time=1.0, output=["tip_x", "tip_y"])
    assert out["tip"] == (r["tip_x"][-1], r["tip_y"][-1]) and out["fold_max"] == 1


def test_c_host_early_return_and_intermediate_updates(fmu3, host):
    """earlyReturnAllowed and an intermediate-update callback in a C host: the first early return at the in-process
    fold-through time (1e-9 s), one update per accepted step of the in-process run of the same method, and the tip at
    the end equal to the run without them."""
    from miura_fmu.scenes import load_scene
    from miura_fmu.simulate import simulate

    so = str(fmu3.folder / "binaries/x86_64-linux/MiuraTube.so")
    out = run([str(host), *command(fmu3, so, "cs-events", 0.3, 1e-3)])
    plain = run([str(host), *command(fmu3, so, "cs", 0.3, 1e-3)])
    scene = load_scene("paper-nominal").with_overrides({"t_end": 0.3})
    ref = simulate(scene, options=scene.fmu_solver)
    event = next(e for e in ref.events if e["kind"] == "fold_through")
    print(f"FMI 3.0 C host: first early return {out['first_return']!r} s (in-process {event['time']!r} s), "
          f"{out['events']:.0f} early returns, {out['updates']:.0f} intermediate updates")
    assert abs(out["first_return"] - event["time"]) <= 1e-9 and out["events"] == 2
    assert out["updates"] == ref.stats["accepted_steps"]
    assert abs(out["tip"][0] - plain["tip"][0]) <= 1e-9 and abs(out["tip"][1] - plain["tip"][1]) <= 1e-9


@pytest.mark.parametrize("mode,h,tol", [("euler", 1e-4, 1e-4), ("implicit", 1e-3, 1e-3)])
def test_c_host_model_exchange(fmu3, host, mode, h, tol):
    out = run([str(host), *command(fmu3, str(fmu3.folder / "binaries/x86_64-linux/MiuraTube.so"), mode, 1.0, h)])
    ref = reference("paper-nominal", 1.0)
    err = abs(out["tip"][0] - ref.tip_x[-1])
    print(f"FMI 3.0 C host, {mode} h = {h}: tip_x at 1 s error {err:.3g} m, {out['events']:.0f} events")
    assert out["events"] >= 2 and out["fold_max"] == 1 and err < tol


@pytest.mark.parametrize("mode,h", [("cs", 1e-3), ("cs-events", 1e-3), ("implicit", 1e-3)])
def test_c_host_under_wine(fmu3, host, mode, h, tmp_path):
    from miura_fmu.fmu.native import fmi_headers

    mingw = tool("x86_64-w64-mingw32-gcc", package="gcc-mingw-w64-x86-64")
    wine = tool("wine64", "wine", package="wine64")
    dll = fmu3.folder / "binaries" / "x86_64-windows" / "MiuraTube.dll"
    assert dll.is_file(), "the FMU has no binaries/x86_64-windows/MiuraTube.dll"
    exe = tmp_path / "native_fmi3_host.exe"
    subprocess.run([mingw, "-O2", "-Wall", "-Werror", f"-I{fmi_headers()}", "-static", "-o", str(exe), str(HOST_C)], check=True)
    env = {**ENV, "HOME": os.environ.get("HOME", "/tmp"), "WINEDEBUG": "-all",
           **{k: v for k, v in os.environ.items() if k == "WINEPREFIX"}}
    win = run([wine, str(exe), *command(fmu3, "Z:" + str(dll).replace("/", "\\"), mode, 0.5, h)], env)
    lin = run([str(host), *command(fmu3, str(fmu3.folder / "binaries/x86_64-linux/MiuraTube.so"), mode, 0.5, h)])
    print(f"FMI 3.0 win64 under wine, {mode}: linux64 - win64 tip = {lin['tip'][0] - win['tip'][0]:.3g} m")
    assert win["events"] == lin["events"] and abs(win["tip"][0] - lin["tip"][0]) <= 1e-9
    if mode == "cs-events":  # early returns and intermediate updates as on linux
        assert win["events"] == 2 and abs(win["first_return"] - lin["first_return"]) <= 1e-12
        assert win["updates"] == lin["updates"] > 0
