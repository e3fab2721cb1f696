"""The native tube FMU in Model Exchange in a C host with no Python in the process.

tests/native_me_host.c (the standard's headers) runs the standard Model Exchange loop (event indicators,
event iterations, completed integrator steps) with explicit Euler and with a linearly implicit Euler whose
Jacobian comes from fmi2GetDirectionalDerivative, on linux64 and under wine on win64 (the same tip).
"""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace

import pytest
from fmu_helpers import tool
from test_model_exchange import describe, reference

from miura_fmu.fmu.builder import build_fmu

HOST_C = Path(__file__).resolve().parent / "native_me_host.c"


@pytest.fixture(scope="module")
def me(tmp_path_factory) -> dict[str, SimpleNamespace]:
    d = tmp_path_factory.mktemp("me_host_fmu")
    platforms = ("linux64", "win64") if shutil.which("x86_64-w64-mingw32-gcc") else ("linux64",)
    return {"nominal": describe(build_fmu("paper-nominal", None, d / "nominal.fmu", native=True, platforms=platforms),
                                d / "nominal")}


def host_command(d: SimpleNamespace, binary: str, method: str, stop: float, h: float) -> list[str]:
    return [binary, d.guid, repr(stop), repr(h), method, str(d.vr["tip_x"]), str(d.vr["tip_y"]), str(d.vr["fold_through"]),
            ",".join(map(str, d.states)), ",".join(map(str, d.ders)), str(d.nz)]


def parse(proc: subprocess.CompletedProcess) -> dict:
    assert proc.returncode == 0, (proc.returncode, proc.stdout, proc.stderr[-3000:])
    words = proc.stdout.split()
    return {"tip": (float(words[1]), float(words[2])), **{words[k]: float(words[k + 1]) for k in range(3, len(words) - 1, 2)}}


@pytest.fixture(scope="module")
def me_host(tmp_path_factory) -> Path:
    from miura_fmu.fmu.native import fmi_headers

    exe = tmp_path_factory.mktemp("me_host") / "native_me_host"
    subprocess.run([tool("gcc", package="gcc"), "-O2", "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers()}", "-o", str(exe),
                    str(HOST_C), "-ldl", "-lm"], check=True)
    return exe


ENV = {"PATH": "/usr/bin:/bin", "LANG": "C"}
RUNS = (("euler", 1e-4), ("implicit", 1e-3))


@pytest.mark.parametrize("method,h", RUNS)
def test_c_host_model_exchange_loop(me, me_host, method, h):
    d = me["nominal"]
    so = str(d.folder / "binaries" / "linux64" / "MiuraTube.so")
    out = parse(subprocess.run([str(me_host), *host_command(d, so, method, 1.0, h)], capture_output=True, text=True,
                               env=ENV, timeout=600))
    ref = reference("paper-nominal", 1.0)
    err = abs(out["tip"][0] - ref.tip_x[-1])
    print(f"C host, {method} h = {h}: tip_x at 1 s {out['tip'][0]!r} (cvode {ref.tip_x[-1]!r}, error {err:.3g} m), "
          f"{out['events']:.0f} events, {out['seconds']:.3f} s")
    assert out["events"] >= 2 and out["fold_max"] == 1  # half-cell 1 folds through and back
    assert err < (1e-4 if method == "euler" else 1e-3)


@pytest.mark.parametrize("method,h", RUNS)
def test_c_host_model_exchange_under_wine(me, me_host, method, h, tmp_path):
    from miura_fmu.fmu.native import fmi_headers

    mingw = tool("x86_64-w64-mingw32-gcc", package="gcc-mingw-w64-x86-64")
    wine = tool("wine64", "wine", package="wine64")
    d = me["nominal"]
    dll = d.folder / "binaries" / "win64" / "MiuraTube.dll"
    assert dll.is_file(), "the FMU has no binaries/win64/MiuraTube.dll"
    exe = tmp_path / "native_me_host.exe"
    subprocess.run([mingw, "-O2", "-Wall", "-Werror", f"-I{fmi_headers()}", "-static", "-o", str(exe), str(HOST_C)],
                   check=True)
    env = {**ENV, "HOME": os.environ.get("HOME", "/tmp"), "WINEDEBUG": "-all",
           **{k: v for k, v in os.environ.items() if k == "WINEPREFIX"}}
    win = parse(subprocess.run([wine, str(exe), *host_command(d, "Z:" + str(dll).replace("/", "\\"), method, 1.0, h)],
                               capture_output=True, text=True, env=env, timeout=600))
    so = str(d.folder / "binaries" / "linux64" / "MiuraTube.so")
    lin = parse(subprocess.run([str(me_host), *host_command(d, so, method, 1.0, h)], capture_output=True, text=True,
                               env=ENV, timeout=600))
    print(f"win64 under wine, {method}: linux64 - win64 tip = {lin['tip'][0] - win['tip'][0]:.3g} m")
    assert win["events"] == lin["events"] and abs(win["tip"][0] - lin["tip"][0]) <= 1e-9
