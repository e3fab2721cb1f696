"""The native FMU on every platform it is built for, and its sources built where they are needed.

- aarch64-linux: the binary (cross-compiled, needing only the C library and libm) run by the project's C hosts,
  built for aarch64 with the same cross-compiler, under qemu-user: the nominal scene's tip at every 1 ms agrees
  with linux64's within 1e-9 m, FMI 2.0 and FMI 3.0 (measured: bit for bit, since the build turns off the
  contraction into fused multiply-adds that gcc does by default on aarch64).
- --sources: every file the sources include is in sources/ (the compiler's own dependency list), they compile
  under gcc and clang with -std=c99 -Wall -Wextra -Werror and no -I or -D; FMPy builds them (CMake, Release,
  -O3) with the checkout and the model cache out of sight, and the FMU it makes runs under FMPy, co-simulation
  and Model Exchange, within 1e-12 m of the shipped binary (measured: bit for bit); the mingw-w64 build of the
  same sources runs under wine within 1e-9 m of linux64.
- FMI 3.0 carries its reference result in extra/org.fmi-standard.fmi-ls-ref/ with the layered standard's
  manifest.

The tools (gcc-aarch64-linux-gnu with libc6-dev-arm64-cross, qemu-user, clang, cmake, gcc-mingw-w64-x86-64, wine64)
are Debian packages (.ci/run installs them): missing, the test that needs one fails under CI=true and is skipped
elsewhere, naming the package.
"""
from __future__ import annotations

import os
import re
import shutil
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from fmu_helpers import tool

from miura_fmu.fmu.builder import build_fmu

HERE = Path(__file__).resolve().parent
PLAIN = {"PATH": "/usr/bin:/bin", "LANG": "C"}
QEMU_ROOT = "/usr/aarch64-linux-gnu"
#: ELF e_machine of each platform's binary
MACHINE = {"linux64": 62, "aarch64-linux": 183}


def _run(cmd: list, env=None, timeout: float = 900, cwd=None) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, env=env or PLAIN, timeout=timeout, cwd=cwd)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} exited with {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    return proc


def history(stdout: str) -> np.ndarray:
    """The `at T X Y` lines of a C host's --history output."""
    rows = [line.split()[1:] for line in stdout.splitlines() if line.startswith("at ")]
    assert rows, f"no history in the host's output:\n{stdout[-2000:]}"
    return np.array(rows, dtype=float)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[int, SimpleNamespace]:
    """The nominal native FMU, FMI 2.0 and 3.0, for linux64 and aarch64-linux (and win64 where mingw-w64 is), with
    its sources; unzipped, with the GUID and the tip's value references."""
    tool("aarch64-linux-gnu-gcc", package="gcc-aarch64-linux-gnu")
    d = tmp_path_factory.mktemp("platforms")
    platforms = ("linux64", "aarch64-linux") + (("win64",) if shutil.which("x86_64-w64-mingw32-gcc") else ())
    out = {}
    for fmi in (2, 3):
        path = build_fmu("paper-nominal", None, d / f"tube{fmi}.fmu", native=True, platforms=platforms, fmi=fmi, sources=True)
        folder = d / f"x{fmi}"
        with zipfile.ZipFile(path) as z:
            z.extractall(folder)
        root = ET.parse(folder / "modelDescription.xml").getroot()
        if fmi == 2:
            vr = {v.get("name"): v.get("valueReference") for v in root.iter("ScalarVariable")}
            compiled = [f.get("name") for f in root.find("CoSimulation").iter("File")]
        else:
            vr = {v.get("name"): v.get("valueReference") for v in root.find("ModelVariables")}
            compiled = [f.get("name") for f in ET.parse(folder / "sources/buildDescription.xml").getroot().iter("SourceFile")]
        folders = {"linux64": "linux64", "aarch64-linux": "aarch64-linux", "win64": "win64"} if fmi == 2 else \
            {"linux64": "x86_64-linux", "aarch64-linux": "aarch64-linux", "win64": "x86_64-windows"}
        out[fmi] = SimpleNamespace(path=path, folder=folder, guid=root.get("guid") or root.get("instantiationToken"), vr=vr,
                                   compiled=compiled, binary={p: folder / "binaries" / folders[p] /
                                                              ("MiuraTube.dll" if p == "win64" else "MiuraTube.so") for p in platforms})
    return out


def elf(path: Path) -> tuple[int, list[str]]:
    """The ELF machine of `path` and the libraries it needs (readelf -d)."""
    data = path.read_bytes()
    assert data[:4] == b"\x7fELF", f"{path} is not an ELF file"
    needed = re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", _run(["readelf", "-d", path]).stdout)
    return struct.unpack_from("<H", data, 18)[0], needed


@pytest.mark.parametrize("fmi", [2, 3])
def test_validates_with_every_option(fmus, fmi):
    from fmpy.validation import validate_fmu

    f = fmus[fmi]
    assert validate_fmu(str(f.path)) == []
    for platform in ("linux64", "aarch64-linux"):
        machine, needed = elf(f.binary[platform])
        assert machine == MACHINE[platform], f"{f.binary[platform]}: ELF machine {machine}, not {platform}'s"
        assert all(lib.startswith(("libc.so", "libm.so", "ld-linux")) for lib in needed), f"{platform} needs {needed}"
    names = set(zipfile.ZipFile(f.path).namelist())
    assert {f"sources/{n}" for n in f.compiled} <= names
    ref = "extra/org.fmi-standard.fmi-ls-ref/"
    if fmi == 3:
        assert {ref + "fmi-ls-manifest.xml", ref + "MiuraTube_ref.csv", ref + "MiuraTube_ref.opt"} <= names
        assert "documentation/MiuraTube_ref.csv" not in names
        manifest = ET.fromstring(zipfile.ZipFile(f.path).read(ref + "fmi-ls-manifest.xml"))
        ns = "{http://fmi-standard.org/fmi-ls-manifest}"
        assert manifest.get(ns + "fmi-ls-name") == "org.fmi-standard.fmi-ls-ref" and manifest.get(ns + "fmi-ls-version") == "1.0.0-alpha.1"
        assert [(r.get("source"), r.get("role")) for r in manifest.iter("Related")] == [("MiuraTube_ref.csv", "result")]
    else:
        assert not any(n.startswith("extra/") for n in names) and "documentation/MiuraTube_ref.csv" in names


def qemu_host(fmus, fmi: int, tmp: Path) -> tuple[list[str], list[str]]:
    """The C host of `fmi` for aarch64 (run under qemu-user) and for linux64; their command prefixes."""
    from miura_fmu.fmu.native import fmi_headers

    cross = tool("aarch64-linux-gnu-gcc", package="gcc-aarch64-linux-gnu")
    qemu = tool("qemu-aarch64", package="qemu-user")
    if not Path(QEMU_ROOT, "lib", "ld-linux-aarch64.so.1").exists():
        tool("ld-linux-aarch64.so.1 in " + QEMU_ROOT, package="libc6-dev-arm64-cross")
    source = HERE / ("native_host.c" if fmi == 2 else "native_fmi3_host.c")
    exes = []
    for cc, name in ((cross, "host_aarch64"), (tool("gcc", package="gcc"), "host_x86_64")):
        exe = tmp / f"{name}_fmi{fmi}"
        _run([cc, "-O2", "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers()}", "-o", exe, source, "-ldl", "-lm"], env=os.environ)
        exes.append(str(exe))
    return [qemu, "-L", QEMU_ROOT, exes[0]], [exes[1]]


@pytest.mark.parametrize("fmi", [2, 3])
def test_aarch64_under_qemu_matches_linux64(fmus, fmi, tmp_path):
    f = fmus[fmi]
    arm, x86 = qemu_host(fmus, fmi, tmp_path)
    histories = {}
    for platform, prefix in (("aarch64-linux", arm), ("linux64", x86)):
        if fmi == 2:
            args = ["--history", f.binary[platform], f.guid, "file:///unused", "6.0", "0.001", f.vr["tip_x"], f.vr["tip_y"]]
        else:
            args = ["--history", f.binary[platform], f.guid, "cs", "6.0", "0.001", f.vr["tip_x"], f.vr["fold_through"]]
        histories[platform] = history(_run([*prefix, *args]).stdout)
    a, b = histories["aarch64-linux"], histories["linux64"]
    assert a.shape == b.shape == (6000, 3) and np.array_equal(a[:, 0], b[:, 0])
    diff = np.abs(a[:, 1:] - b[:, 1:]).max()
    print(f"FMI {fmi}: aarch64 (qemu) against linux64, the tip at every 1 ms of 6 s: largest difference {diff:.3g} m")
    assert diff <= 1e-9, f"aarch64's tip differs from linux64's by {diff:.3g} m"


def _dependencies(cc: str, source: Path) -> list[Path]:
    out = _run([cc, "-std=c99", "-M", source.name], cwd=source.parent, env=os.environ).stdout
    return [Path(w) for w in out.replace("\\\n", " ").split()[1:]]


@pytest.mark.parametrize("fmi", [2, 3])
def test_sources_are_self_contained_and_warning_free(fmus, fmi, tmp_path):
    """Every include of every compiled file resolves inside sources/ or to the compiler's own headers; no
    absolute include; clang compiles them with -std=c99 -Wall -Wextra -Werror (gcc's -O2 builds of the same files
    with these warnings are the FMU's own binaries; here gcc checks the C99 dialect)."""
    src = fmus[fmi].folder / "sources"
    gcc, clang = tool("gcc", package="gcc"), tool("clang", package="clang")
    system = ("/usr/include/", "/usr/lib/gcc/", "/usr/lib/llvm", "/usr/local/include/")
    for name in fmus[fmi].compiled:
        assert not re.search(r'#\s*include\s*[<"]/', (src / name).read_text()), f"{name} includes by absolute path"
        for dep in _dependencies(gcc, src / name):
            full = (src / dep) if not dep.is_absolute() else dep
            assert full.resolve().parent == src.resolve() or str(full).startswith(system), \
                f"{name} includes {dep}, which is not in the FMU's sources"
    jobs = []
    for name in fmus[fmi].compiled:
        extra = ["-Wno-unused-parameter"] if name.startswith("unit_") else []
        for cmd in ([gcc, "-std=c99", "-fsyntax-only", "-Wall", "-Wextra", "-Werror", *extra, name],
                    [clang, "-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Werror", *extra, "-c", "-o",
                     str(tmp_path / (name + ".o")), name]):
            jobs.append(subprocess.Popen(cmd, cwd=src, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
            while sum(j.poll() is None for j in jobs) >= 2:
                jobs[[j.poll() is None for j in jobs].index(True)].wait()
    for job in jobs:
        _, err = job.communicate()
        assert job.returncode == 0, f"{' '.join(job.args)} failed:\n{err[-3000:]}"


def hidden_build(folder: Path) -> str:
    """FMPy's build of the extracted FMU `folder` (CMake, Release) in a child process that sees neither the checkout
    nor the model cache: under `unshare -m` both are covered by empty file systems (where the kernel lets this
    process do that), else the model cache is pointed elsewhere and the checkout moved off sys.path. Returns how."""
    from casadi_model.codegen import cache_root

    tool("cmake", package="cmake")
    checkout = Path(__file__).resolve().parents[1]
    script = "from fmpy.build import build_platform_binary; import sys; build_platform_binary(sys.argv[1])"
    import fmpy

    env = {**{k: v for k, v in os.environ.items() if not k.startswith("PYTHON")},
           "MIURA_CACHE_DIR": str(folder.parent / "no-cache"), "CMAKE_BUILD_PARALLEL_LEVEL": "2"}
    # (not what the build itself needs: Python, FMPy and CMake, should a virtual environment live in the checkout)
    needed = [Path(sys.prefix).resolve(), Path(fmpy.__file__).resolve(), Path(shutil.which("cmake")).resolve()]
    hide = [p for p in (checkout, cache_root()) if p.is_dir() and not any(n.is_relative_to(p.resolve()) for n in needed)]
    probe = subprocess.run(["unshare", "-m", "true"], capture_output=True) if shutil.which("unshare") else None
    if probe is not None and probe.returncode == 0:
        mounts = " && ".join(["true", *(f"mount -t tmpfs none '{p}'" for p in hide)])
        cmd = ["unshare", "-m", "sh", "-c", f"{mounts} && cd / && exec '{sys.executable}' -c '{script}' '{folder}'"]
        how = f"under unshare -m with {', '.join(map(str, hide)) or 'nothing'} covered"
    else:
        cmd = [sys.executable, "-c", script, str(folder)]
        how = "with the model cache moved away (unshare -m is not permitted here)"
    _run(cmd, env=env, timeout=1800, cwd="/")
    return how


@pytest.mark.long
@pytest.mark.parametrize("fmi", [2, 3])
def test_fmpy_builds_the_sources_and_runs_them(fmus, fmi, tmp_path):
    from fmpy import simulate_fmu

    f = fmus[fmi]
    folder = tmp_path / "rebuilt"
    with zipfile.ZipFile(f.path) as z:
        z.extractall(folder)
    shutil.rmtree(folder / "binaries")
    how = hidden_build(folder)
    built = folder / "binaries" / ("linux64" if fmi == 2 else "x86_64-linux") / "MiuraTube.so"
    assert built.is_file(), f"FMPy's build made no {built}"
    for kind in ("CoSimulation", "ModelExchange"):
        runs = [simulate_fmu(str(p), fmi_type=kind, stop_time=6.0, output_interval=1e-3, output=["tip_x", "tip_y"])
                for p in (f.path, folder)]
        assert len(runs[0]) == len(runs[1])
        diff = max(float(np.abs(runs[0][n] - runs[1][n]).max()) for n in ("tip_x", "tip_y"))
        print(f"FMI {fmi} {kind}: FMPy's build of the sources ({how}) against the shipped binary: largest tip "
              f"difference {diff:.3g} m{' (bit for bit)' if runs[0].tobytes() == runs[1].tobytes() else ''}")
        assert diff <= 1e-12


@pytest.mark.long
def test_sources_built_by_mingw_run_under_wine(fmus, tmp_path):
    """The FMI 2.0 sources compiled by mingw-w64 alone (no -I, no -D) into a DLL that the C host runs under wine:
    the tip at every 1 ms within 1e-9 m of linux64's shipped binary."""
    mingw = tool("x86_64-w64-mingw32-gcc", package="gcc-mingw-w64-x86-64")
    wine = tool("wine64", "wine", package="wine64")
    f = fmus[2]
    src = f.folder / "sources"
    objects, jobs = [], []
    for name in f.compiled:
        obj = tmp_path / (name[:-2] + ".o")
        objects.append(obj)
        jobs.append(subprocess.Popen([mingw, "-std=c99", "-O2", "-c", "-o", str(obj), name], cwd=src, stderr=subprocess.PIPE, text=True))
        while sum(j.poll() is None for j in jobs) >= 2:
            jobs[[j.poll() is None for j in jobs].index(True)].wait()
    for job in jobs:
        _, err = job.communicate()
        assert job.returncode == 0, err[-3000:]
    dll = tmp_path / "MiuraTube.dll"
    _run([mingw, "-shared", "-static", "-static-libgcc", "-o", dll, *objects, "-lm"], env=os.environ)
    exe = tmp_path / "native_host.exe"
    _run([mingw, "-O2", "-Wall", "-Werror", "-static", "-o", exe, HERE / "native_host.c"], env=os.environ)
    env = {**PLAIN, "WINEDEBUG": "-all", "HOME": os.environ.get("HOME", "/tmp"),
           **{k: v for k, v in os.environ.items() if k == "WINEPREFIX"}}
    args = ["--history", "Z:" + str(dll).replace("/", "\\"), f.guid, "file:///C:/x", "6.0", "0.001", f.vr["tip_x"], f.vr["tip_y"]]
    win = history(_run([wine, exe, *args], env=env, timeout=900).stdout)
    linux = history(_linux_history(f, tmp_path))
    diff = np.abs(win[:, 1:] - linux[:, 1:]).max()
    shipped = history(_run([wine, exe, "--history", "Z:" + str(f.binary["win64"]).replace("/", "\\"), *args[2:]], env=env, timeout=900).stdout
                      ) if "win64" in f.binary else None
    same = "" if shipped is None else f"; against the shipped win64 binary {np.abs(win - shipped).max():.3g} m"
    print(f"mingw-w64's build of the sources under wine against linux64's shipped binary: largest tip difference {diff:.3g} m{same}")
    assert win.shape == linux.shape and diff <= 1e-9
    assert shipped is None or np.abs(win - shipped).max() <= 1e-12


def _linux_history(f, tmp: Path) -> str:
    exe = tmp / "native_host"
    _run([tool("gcc", package="gcc"), "-O2", "-Wall", "-Werror", "-o", exe, HERE / "native_host.c", "-ldl"], env=os.environ)
    return _run([exe, "--history", f.binary["linux64"], f.guid, "file:///unused", "6.0", "0.001", f.vr["tip_x"], f.vr["tip_y"]]).stdout


def test_bad_options_are_refused_with_what_is_valid(tmp_path, monkeypatch, capsys):
    from miura_fmu.fmu.builder import FmuBuildError
    from miura_fmu.fmu.cli import main
    from miura_fmu.fmu.native import NativeBuildError, platform_compiler

    with pytest.raises(FmuBuildError, match="sources = True is for the native FMU"):
        build_fmu("paper-nominal", None, tmp_path / "a.fmu", sources=True)
    with pytest.raises(FmuBuildError, match="platforms arm64 are invalid: give one or more of linux64, win64, aarch64-linux"):
        build_fmu("paper-nominal", None, tmp_path / "a.fmu", native=True, platforms=("arm64",))
    assert main(["--sources", "-o", str(tmp_path / "a.fmu")]) == 2
    assert "--sources: the source FMU is the native tube FMU: add --native" in capsys.readouterr().err
    assert main(["--native", "--sources", "--ssp", "boom-on-spacecraft", "-o", str(tmp_path)]) == 2
    assert "leave out --ssp" in capsys.readouterr().err
    monkeypatch.setenv("PATH", str(tmp_path))  # no cross-compiler on it
    with pytest.raises(NativeBuildError, match=r"aarch64-linux-gnu-gcc`, which is not installed \(install Debian's gcc-aarch64-linux-gnu\)"):
        platform_compiler("aarch64-linux")
