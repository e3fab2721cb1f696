"""Helpers of the FMU tests: log capture, opening and closing FMPy slaves, small pythonfmu FMUs, the
integrator's carry layout.

A plain module (not conftest.py) so that the child processes of tests/test_fmu_robustness.py,
which run that file as a script, import it too; tests/conftest.py builds its fixtures on it.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import fmpy
from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

def tool(*names: str, package: str, packages: str = "") -> str:
    """The path of the first of the tools `names` on PATH; missing, the test fails under CI (CI=true) and
    is skipped elsewhere, naming the Debian package that has it."""
    import shutil

    import pytest

    for name in names:
        path = shutil.which(name)
        if path:
            return path
    also = f" (the tools of these tests: {packages})" if packages else ""
    message = f"{' / '.join(names)} not found: install the Debian package {package}{also}"
    if os.environ.get("CI") == "true":
        pytest.fail(message)
    pytest.skip(message)


#: a trivial pythonfmu FMU (two outputs; do_step sets one): the floor of any pythonfmu FMU
TRIVIAL = (Path(__file__).resolve().parent.parent / "benchmarks" / "trivial_slave.py").read_text()


class LogCapture:
    """FMI callbacks that record (status, message) of every logged message."""

    def __init__(self):
        self.messages: list[tuple[int, str]] = []

        def logger(env, instance, status, category, message):
            self.messages.append((status, message.decode("utf-8", "replace")))

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)

    def errors(self) -> list[str]:
        """The messages logged with status fmi2Error."""
        return [m for st, m in self.messages if st == 3]


_UNPACKED: dict[str, tuple] = {}


def unpacked(path) -> tuple:
    """(model description, extracted folder, {name: value reference}) of an FMU, extracted once."""
    key = str(path)
    if key not in _UNPACKED:
        md = read_model_description(key)
        _UNPACKED[key] = (md, extract(key), {v.name: v.valueReference for v in md.modelVariables})
    return _UNPACKED[key]


def open_slave(path, name: str = "slave", log: LogCapture | None = None, *, setup: bool = True, init: bool = True,
               stop: float | None = None, before_init: dict | None = None, real: dict | None = None,
               integer: dict | None = None) -> tuple[FMU2Slave, dict]:
    """Instantiate (debug logging off; `log` records the messages) and return (slave, value references).

    `setup`: fmi2SetupExperiment from t = 0 (to `stop`, None: no stopTime); `before_init`: Real values
    set then, in Instantiated; `init`: enter Initialization Mode, set the `integer` and then the `real`
    start values, and exit it."""
    md, d, vr = unpacked(path)
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate(loggingOn=False, callbacks=log.callbacks if log else None)
    if setup:
        s.setupExperiment(startTime=0.0, stopTime=stop)
    if before_init:
        s.setReal([vr[k] for k in before_init], list(before_init.values()))
    if init:
        s.enterInitializationMode()
        if integer:
            s.setInteger([vr[k] for k in integer], list(integer.values()))
        if real:
            s.setReal([vr[k] for k in real], list(real.values()))
        s.exitInitializationMode()
    return s, vr


def close(*slaves: FMU2Slave) -> None:
    for s in slaves:
        s.terminate()
        s.freeInstance()


def build_script_fmu(folder: Path, script_name: str, source: str, dest: Path | None = None) -> Path:
    """Build a pythonfmu FMU from the slave script `source` (as ``folder/script_name.py``); pythonfmu's
    builder imports the script, which is forgotten afterwards."""
    from miura_fmu.fmu.builder import run_pythonfmu

    script = Path(folder) / f"{script_name}.py"
    script.write_text(source)
    return run_pythonfmu(script, dest or Path(folder))


def carry_layout():
    """The compiled solver's layout (`miura_fmu.runtime.SolverLayout`: carry fields, monitors, codes),
    read from the paper-nominal model library (compiled on first use)."""
    from miura_fmu.runtime import CompiledModel
    from miura_fmu.scenes import load_scene
    from miura_fmu.simulate import model_library

    P = load_scene("paper-nominal").params
    return CompiledModel.load(model_library(P.N, ("transverse", "damping"))).layout


def run_without(folder: Path, blocked: tuple[str, ...], body: str, path: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    """Run the Python `body` in a child interpreter (in `folder`) in which importing any of `blocked`
    fails (casadi must be one of them: the child exits early if it imports anyway), with `path` on its
    PYTHONPATH; returns the finished process."""
    site = folder / "blocked_site"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(f"import sys\nfor name in {blocked!r}:\n    sys.modules[name] = None  # import fails\n")
    script = folder / "run.py"
    script.write_text("try:\n    import casadi  # noqa: F401\nexcept ImportError:\n    pass\nelse:\n"
                      "    raise SystemExit('casadi imported')\n" + textwrap.dedent(body))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = os.pathsep.join([str(site), *path])
    return subprocess.run([sys.executable, str(script)], cwd=folder, env=env, capture_output=True, text=True, timeout=120)


def rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def child_memory(paths: dict, cycles: int, warm: int) -> None:
    """Instantiate / 5 steps / free cycles of each FMU in `paths` in turn (key: the output to read); one JSON
    line of memory figures per FMU on stdout (the memory child of tests/test_fmu_robustness.py)."""
    import gc

    for output, path in paths.items():
        _, _, vr = unpacked(path)

        def cycle(i, path=path, vr=vr, output=output):
            s, _ = open_slave(path, f"cycle{i}")
            for k in range(5):
                s.doStep(k * 1e-3, 1e-3)
            tip = s.getReal([vr[output]])[0]
            close(s)
            return tip

        tips = {cycle(i) for i in range(warm)}
        gc.collect()
        r0 = rss_mb()
        tips |= {cycle(i) for i in range(cycles)}
        gc.collect()
        r1 = rss_mb()
        alive = sum(1 for o in gc.get_objects()
                    if type(o).__name__ in ("MiuraTube", "EngineSlave"))
        workspaces = sum(1 for o in gc.get_objects() if type(o).__name__ == "Instance" and getattr(o, "_ws", None))
        classes = sum(1 for o in gc.get_objects() if isinstance(o, type) and o.__name__ == "MiuraTube")
        print(json.dumps({"fmu": output, "rss_before": r0, "rss_after": r1, "tips": len(tips), "alive": alive,
                          "workspaces": workspaces, "classes": classes, "sys_path": len(sys.path)}), flush=True)
