"""The native FMU run by a host in plain C (tests/native_host.c), without Python or FMPy: on linux64 (gcc,
dlopen) its tip at 6 s is FMPy's; several interleaved instances and instantiate / step / FMU state / free
cycles run and do not grow the resident set; valgrind finds no leak and no error; on win64 (mingw-w64,
run under wine) its tip is the linux64 one.

The tools beyond gcc (mingw-w64, wine, valgrind) are Debian packages (.ci/run installs them): missing, the
test that needs one is skipped, or fails when the environment variable CI is "true".
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from types import SimpleNamespace

import fmu_helpers
import pytest

HOST_C = Path(__file__).resolve().parent / "native_host.c"
MINGW = "x86_64-w64-mingw32-gcc"
PACKAGES = "gcc-mingw-w64-x86-64, wine64, valgrind"
#: what the FMU's linux64 binary may link: the C library, libm, the dynamic loader, the vDSO
ALLOWED_LIBS = ("libc.so", "libm.so", "ld-linux", "linux-vdso.so")
TIP = re.compile(r"^tip (\S+) (\S+) steps (\d+) seconds (\S+)$", re.M)


def tool(*names: str, package: str) -> str:
    return fmu_helpers.tool(*names, package=package, packages=PACKAGES)


def plain_env(**extra: str) -> dict[str, str]:
    """An environment with no Python in it (no PYTHON*, no LD_LIBRARY_PATH / LD_PRELOAD, system PATH)."""
    env = {"PATH": "/usr/bin:/bin", "LANG": "C", "HOME": os.environ.get("HOME", "/tmp")}
    env.update(extra)
    return env


def run(cmd: list[str], timeout: float = 300, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(c) for c in cmd], env=plain_env(**env), capture_output=True, text=True, timeout=timeout)


def parse_tip(proc: subprocess.CompletedProcess) -> SimpleNamespace:
    assert proc.returncode == 0, f"native_host exited with {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr[-3000:]}"
    m = TIP.search(proc.stdout)
    assert m, f"no tip line in the output of native_host:\n{proc.stdout}"
    return SimpleNamespace(x=float(m[1]), y=float(m[2]), steps=int(m[3]), seconds=float(m[4]))


def ldd_libs(path: Path) -> list[str]:
    """The names of the shared libraries `ldd` lists for `path`."""
    out = subprocess.run(["ldd", str(path)], capture_output=True, text=True, check=True).stdout
    return [Path(line.split()[0]).name for line in out.splitlines() if line.strip()]


@pytest.fixture(scope="module")
def native(tmp_path_factory) -> SimpleNamespace:
    """The native nominal FMU (linux64, and win64 when mingw-w64 is installed), unzipped, with its GUID,
    default experiment and the value references of tip_x, tip_y."""
    from miura_fmu.fmu.builder import build_fmu

    d = tmp_path_factory.mktemp("native_host")
    platforms = ("linux64", "win64") if shutil.which(MINGW) else ("linux64",)
    fmu = build_fmu("paper-nominal", None, d / "MiuraTube.fmu", native=True, platforms=platforms)
    folder = d / "unzipped"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    root = ET.parse(folder / "modelDescription.xml").getroot()
    vr = {v.get("name"): v.get("valueReference") for v in root.iter("ScalarVariable")}
    exp = root.find("DefaultExperiment")
    return SimpleNamespace(fmu=fmu, folder=folder, dir=d, guid=root.get("guid"), vr=(vr["tip_x"], vr["tip_y"]),
                           stop=exp.get("stopTime"), step=exp.get("stepSize"), so=folder / "binaries" / "linux64" / "MiuraTube.so",
                           dll=folder / "binaries" / "win64" / "MiuraTube.dll", uri=(folder / "resources").as_uri())


@pytest.fixture(scope="module")
def host(native) -> Path:
    """native_host.c compiled with gcc."""
    gcc = tool("gcc", package="gcc")
    exe = native.dir / "native_host"
    subprocess.run([gcc, "-O2", "-Wall", "-Werror", "-o", str(exe), str(HOST_C), "-ldl"], check=True)
    return exe


def host_args(native, *options, stop=None, step=None) -> list:
    return [*options, native.so, native.guid, native.uri, stop or native.stop, step or native.step, *native.vr]


@pytest.fixture(scope="module")
def linux_tip(native, host) -> SimpleNamespace:
    """The linux64 host's run of the nominal scene (6 s at 1e-3)."""
    return parse_tip(run([host, *host_args(native)]))


def test_linux64_host_matches_fmpy(native, host, linux_tip):
    assert (native.stop, native.step) == ("6.0", "0.001")
    for binary in (native.so, host):
        libs = ldd_libs(binary)
        assert not [lib for lib in libs if "python" in lib], f"{binary} links Python: {libs}"
    libs = ldd_libs(native.so)
    assert all(lib.startswith(ALLOWED_LIBS) for lib in libs), f"the FMU binary links more than libc/libm: {libs}"

    from fmpy import simulate_fmu

    assert linux_tip.steps == 6000
    ref = simulate_fmu(str(native.fmu), stop_time=6.0, output_interval=1e-3, output=["tip_x", "tip_y"])
    assert ref["time"][-1] == pytest.approx(6.0, abs=1e-9)
    print(f"native host: tip ({linux_tip.x!r}, {linux_tip.y!r}) at 6 s, stepping loop {linux_tip.seconds:.3f} s")
    assert abs(linux_tip.x - ref["tip_x"][-1]) <= 1e-12 and abs(linux_tip.y - ref["tip_y"][-1]) <= 1e-12, \
        f"native host tip ({linux_tip.x}, {linux_tip.y}), FMPy ({ref['tip_x'][-1]}, {ref['tip_y'][-1]})"


def test_interleaved_instances_and_state_cycles(native, host, linux_tip):
    cycles = 10_000
    proc = run([host, *host_args(native, "--instances", 3, "--cycles", cycles)])
    tip = parse_tip(proc)
    assert (tip.x, tip.y) == (linux_tip.x, linux_tip.y), "3 interleaved instances end elsewhere than 1 instance"
    m = re.search(r"^cycles (\d+) rss_growth_kB (-?\d+)$", proc.stdout, re.M)
    assert m and int(m[1]) == cycles, proc.stdout
    growth = int(m[2])
    print(f"resident set growth over {cycles} instantiate / state / free cycles: {growth} kB")
    assert 0 <= growth <= 64, f"the resident set grew by {growth} kB over {cycles} cycles"


@pytest.mark.long
def test_valgrind_no_leak_no_error(native, host):
    valgrind = tool("valgrind", package="valgrind")
    proc = run([valgrind, "--leak-check=full", "--error-exitcode=9", "--errors-for-leak-kinds=definite,indirect",
                host, *host_args(native, "--instances", 2, "--cycles", 1000, stop="0.01")], timeout=1200)
    report = proc.stderr
    summary = "\n".join(line for line in report.splitlines() if re.search(r"lost:|reachable:|ERROR SUMMARY", line))
    print(summary)
    assert proc.returncode == 0, f"valgrind exited with {proc.returncode}:\n{report[-6000:]}"
    assert re.search(r"definitely lost: 0 bytes", report) or "All heap blocks were freed" in report, summary
    assert re.search(r"indirectly lost: 0 bytes", report) or "All heap blocks were freed" in report, summary
    assert re.search(r"ERROR SUMMARY: 0 errors", report), summary


def test_win64_host_under_wine_matches_linux64(native, linux_tip, tmp_path):
    mingw = tool(MINGW, package="gcc-mingw-w64-x86-64")
    wine = tool("wine64", "wine", package="wine64")
    assert native.dll.is_file(), "the FMU has no binaries/win64/MiuraTube.dll"
    exe = tmp_path / "native_host.exe"
    subprocess.run([mingw, "-O2", "-Wall", "-Werror", "-static", "-o", str(exe), str(HOST_C)], check=True)
    dll = "Z:" + str(native.dll).replace("/", "\\")  # wine's drive Z: is the Unix root
    proc = run([wine, exe, dll, native.guid, "file:///C:/x", native.stop, native.step, *native.vr],
               timeout=600, WINEDEBUG="-all", **{k: v for k, v in os.environ.items() if k == "WINEPREFIX"})
    tip = parse_tip(proc)
    print(f"win64 under wine: tip ({tip.x!r}, {tip.y!r}), linux64 - win64 = ({linux_tip.x - tip.x:.3g}, "
          f"{linux_tip.y - tip.y:.3g}) m, stepping loop {tip.seconds:.3f} s")
    assert tip.steps == linux_tip.steps
    assert abs(tip.x - linux_tip.x) <= 1e-9 and abs(tip.y - linux_tip.y) <= 1e-9, \
        f"win64 tip ({tip.x}, {tip.y}), linux64 ({linux_tip.x}, {linux_tip.y})"
