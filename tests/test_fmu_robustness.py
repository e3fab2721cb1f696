"""Robustness of the FMU (the FMU part of "hard cases stay numerically stable, and bad input gets a
clear error"): bad input and wrong call order, instance life cycles, hard cases through the FMU.

1. Bad input (`BAD_INPUT`, 30+ cases): every one must return fmi2Error (FMPy raises "... failed with
   status 3 (error)"), log with debug logging off a message that names what is wrong and what is
   valid, change nothing (the value, the FMU's time and outputs stay), and leave an instance that can
   go on stepping and be freed. The cases run in a child process (`python this_file.py bad-input`),
   so that a crash (segfault after an fmi2Fatal, as pythonfmu gave before the slave caught
   everything) or a hang (timeout) fails the tests instead of killing pytest.
   FMI 2.0 facts used: communicationStepSize must be > 0; tc_{i+1} = tc_i + hc_i (a
   currentCommunicationPoint that is not the FMU's time cannot be honoured, so it is refused);
   fmi2SetupExperiment is allowed in Instantiated only (calling it twice there is allowed: the last
   call counts); after fmi2Error the master may only reset, free or restore a state - the FMU is more
   lenient (the state is left as before the failed call), but the test checks fmi2Reset and reuse.
2. Life cycles: 500 instantiate / 5 steps / free cycles (child process, RSS from /proc/self/statm),
   two interleaved instances with different parameters equal their solo runs bit for bit, fmi2Reset
   returns to the start state exactly and a re-run reproduces the first run bit for bit.
3. Hard cases through the FMU: tests/test_fmu_hard_cases.py. The FMUs of both (`short_fmus`) are
   built once per session, in tests/conftest.py.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

# the FMU test helpers (a module beside this file: the child processes import it too)
from fmu_helpers import LogCapture, child_memory, close, open_slave, unpacked  # noqa: E402

HERE = Path(__file__).resolve()
ROOT = HERE.parent.parent
DEG = math.pi / 180
ERROR = r"failed with status 3 \(error\)"


# -- 1. bad input ------------------------------------------------------------------------------------
NAN, INF = float("nan"), float("inf")
#: name -> (fmu, phase, call, expected substrings of the logged error). phase: "instantiated",
#: "init" (in Initialization Mode), "step" (after 3 steps of 1 ms), "terminated".
#: call: ("real", var, value) | ("int", var, value) | ("step", t or None (= the FMU's time), h) |
#: ("getReal", vr) | ("getInteger", var) | ("setBoolean",) | ("setup",) | ("enter",) | ("exit",)
BAD_INPUT = {
    "k = nan": ("nominal", "init", ("real", "k", NAN), ["`k`", "nan", "finite"]),
    "k = +inf": ("nominal", "step", ("real", "k", INF), ["`k`", "inf", "finite"]),
    "k = 0": ("nominal", "step", ("real", "k", 0.0), ["`k`", "0.0", "> 0"]),
    "k = -0.01": ("nominal", "init", ("real", "k", -0.01), ["`k`", "-0.01", "> 0"]),
    "c0 = -1e-3": ("nominal", "step", ("real", "c0", -1e-3), ["`c0`", "-0.001", ">= 0"]),
    "c0 = -inf": ("nominal", "init", ("real", "c0", -INF), ["`c0`", "-inf", "finite"]),
    "lambda = 0": ("nominal", "step", ("real", "lambda", 0.0), ["`lambda`", "> 0"]),
    "lambda = nan": ("nominal", "init", ("real", "lambda", NAN), ["`lambda`", "nan", "finite"]),
    "lambda = 2e15 (beyond the limit)": ("nominal", "step", ("real", "lambda", 2e15),
                                         ["`lambda`", "1e+15", "stiff-creases-rigid"]),
    "lambda = 1e100": ("nominal", "init", ("real", "lambda", 1e100), ["`lambda`", "1e+100", "1e+15", "stiff-creases-rigid"]),
    "mu = -1": ("nominal", "init", ("real", "mu", -1.0), ["`mu`", "> 0"]),
    "gamma_A >= gamma_B": ("nominal", "init", ("real", "gamma_A", 1.4), ["`gamma_A` = 1.4", "gamma_A < gamma_B"]),
    "gamma_B < gamma_A": ("nominal", "init", ("real", "gamma_B", 1.0), ["`gamma_B` = 1.0", "gamma_A < gamma_B"]),
    "theta_init = pi/2": ("nominal", "init", ("real", "theta_init", math.pi / 2), ["`theta_init`", "(-pi/2, pi/2)"]),
    "theta_init = -2": ("nominal", "init", ("real", "theta_init", -2.0), ["`theta_init`", "-2.0", "(-pi/2, pi/2)"]),
    "theta_init = nan": ("nominal", "init", ("real", "theta_init", NAN), ["`theta_init`", "nan", "finite"]),
    "rho = 0": ("nominal", "init", ("real", "rho", 0.0), ["`rho`", "> 0"]),
    "tolerance = 0": ("nominal", "step", ("real", "tolerance", 0.0), ["`tolerance`", "0.0", "[1e-14, inf)"]),
    "tolerance = -1": ("nominal", "init", ("real", "tolerance", -1.0), ["`tolerance`", "[1e-14, inf)"]),
    "abs_tolerance = nan": ("nominal", "step", ("real", "abs_tolerance", NAN), ["`abs_tolerance`", "nan", "> 0"]),
    "max_step = -1e-3": ("nominal", "step", ("real", "max_step", -1e-3), ["`max_step`", "-0.001", ">= 0"]),
    "rk4_step = 0": ("nominal", "init", ("real", "rk4_step", 0.0), ["`rk4_step`", "> 0"]),
    "solver_method = 7": ("nominal", "init", ("int", "solver_method", 7), ["`solver_method` = 7", "0 (rk4)", "2 (rodas4)"]),
    "max_steps = 0": ("nominal", "step", ("int", "max_steps", 0), ["`max_steps` = 0", ">= 1"]),
    "contact_angle = pi/2": ("contact", "init", ("real", "contact_angle", math.pi / 2),
                             ["`contact_angle`", "(0, pi/2)"]),
    "contact_angle below theta_init": ("contact", "init", ("real", "contact_angle", 1.0),
                                       ["`contact_angle`", "theta_init", "below"]),
    "contact_stiffness = nan": ("contact", "step", ("real", "contact_stiffness", NAN), ["`contact_stiffness`", "finite"]),
    "input base_acc_x = nan": ("boom", "step", ("real", "base_acc_x", NAN),
                               ["input `base_acc_x`", "nan", "finite", "m/s2", "unchanged (still 0.0)"]),
    "input tip_force_y = -inf": ("boom", "init", ("real", "tip_force_y", -INF), ["input `tip_force_y`", "-inf", "(N)"]),
    "fixed parameter after init": ("nominal", "step", ("real", "rho", 2.0),
                                   ["`rho` is fixed", "before fmi2ExitInitializationMode", "unchanged"]),
    "fixed solver_method after init": ("nominal", "step", ("int", "solver_method", 2), ["`solver_method` is fixed"]),
    "set an output": ("nominal", "step", ("real", "tip_x", 0.1), ["`tip_x`", "is an output", "cannot be set"]),
    "set an Integer output": ("nominal", "step", ("int", "fold_through", 3), ["`fold_through`", "is an output"]),
    "unknown vr in fmi2SetReal": ("nominal", "step", ("real", 99999, 1.0), ["value reference 99999 is unknown", "0 .. "]),
    "unknown vr in fmi2GetReal": ("nominal", "step", ("getReal", 99999), ["fmi2GetReal", "99999 is unknown"]),
    "fmi2GetInteger of a Real": ("nominal", "step", ("getInteger", "tip_x"), ["`tip_x`", "not Integer", "fmi2GetReal"]),
    "fmi2SetBoolean (no Booleans)": ("nominal", "step", ("setBoolean",), ["fmi2SetBoolean", "no Boolean variables"]),
    "doStep in Instantiated": ("nominal", "instantiated", ("step", 0.0, 1e-3),
                               ["fmi2DoStep is not allowed in state Instantiated", "fmi2ExitInitializationMode first"]),
    "doStep in Initialization Mode": ("nominal", "init", ("step", 0.0, 1e-3),
                                      ["fmi2DoStep is not allowed in state Initialization Mode"]),
    "setupExperiment after init": ("nominal", "step", ("setup",), ["fmi2SetupExperiment is not allowed",
                                                                   "Instantiated"]),
    "enterInitializationMode twice": ("nominal", "init", ("enter",), ["fmi2EnterInitializationMode is not allowed"]),
    "exitInitializationMode when stepping": ("nominal", "step", ("exit",), ["fmi2ExitInitializationMode is not allowed"]),
    "doStep h = 0": ("nominal", "step", ("step", None, 0.0), ["communicationStepSize = 0.0", "> 0"]),
    "doStep h < 0": ("nominal", "step", ("step", None, -1e-3), ["communicationStepSize = -0.001", "> 0"]),
    "doStep h = nan": ("nominal", "step", ("step", None, NAN), ["communicationStepSize = nan", "finite"]),
    "doStep at the wrong time": ("nominal", "step", ("step", 0.5, 1e-3),
                                 ["currentCommunicationPoint = 0.5", "does not match the FMU's time", "0.003"]),
    "doStep after terminate": ("nominal", "terminated", ("step", None, 1e-3),
                               ["not allowed in state Terminated", "fmi2Reset"]),
}


def run_bad_input_case(paths: dict, name: str) -> None:
    """One case of `BAD_INPUT`: the call is fmi2Error with its message, changes nothing, and the
    instance goes on (steps) and is freed; after fmi2Reset it runs again."""
    key, phase, call, expect = BAD_INPUT[name]
    log = LogCapture()
    s, vr = open_slave(paths[key], "bad", log, setup=False, init=False)
    t, h = 0.0, 1e-3
    if phase != "instantiated":
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
    if phase in ("step", "terminated"):
        s.exitInitializationMode()
        for _ in range(3):
            s.doStep(t, h)
            t += h
    watch = [vr["tip_x"], vr["theta[1]"], vr["k"]]
    if call[0] in ("real", "int") and isinstance(call[1], str):
        watch.append(vr[call[1]])
    getter = s.getInteger if call[0] == "int" else s.getReal
    # variables are read from Initialization Mode on (FMI 2.0.4, 4.2.4): in Instantiated "nothing
    # changed" is checked against a fresh instance once both are in Initialization Mode
    readable = phase != "instantiated"
    before = (getter(watch[-1:]) if call[0] == "int" else s.getReal(watch)) if readable else None
    if phase == "terminated":
        s.terminate()
    n_before = len(log.errors())
    with pytest.raises(Exception, match=ERROR):
        kind = call[0]
        if kind == "real":
            s.setReal([vr[call[1]] if isinstance(call[1], str) else call[1]], [call[2]])
        elif kind == "int":
            s.setInteger([vr[call[1]]], [call[2]])
        elif kind == "step":
            s.doStep(t if call[1] is None else call[1], call[2])
        elif kind == "getReal":
            s.getReal([call[1]])
        elif kind == "getInteger":
            s.getInteger([vr[call[1]]])
        elif kind == "setBoolean":
            s.setBoolean([vr["tip_x"]], [True])
        elif kind == "setup":
            s.setupExperiment(startTime=0.0)
        elif kind == "enter":
            s.enterInitializationMode()
        elif kind == "exit":
            s.exitInitializationMode()
    errors = log.errors()[n_before:]
    assert errors, f"no error logged with debug logging off: {log.messages}"
    for e in expect:
        assert e in errors[-1], (e, errors[-1])
    if not readable:
        ref, _ = open_slave(paths[key], "reference", setup=True, init=False)
        ref.enterInitializationMode()
        before = ref.getInteger(watch[-1:]) if call[0] == "int" else ref.getReal(watch)
        ref.exitInitializationMode()
        ref.terminate()
        ref.freeInstance()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        phase = "init"
    after = getter(watch[-1:]) if call[0] == "int" else s.getReal(watch)
    assert np.array_equal(before, after, equal_nan=True), (before, after)  # nothing changed
    if phase == "init":
        s.exitInitializationMode()
    if phase in ("init", "step"):
        s.doStep(t, h)  # the instance goes on from its own time
        assert all(math.isfinite(v) for v in s.getReal(watch[:2]))
    # the FMU may refuse to continue after fmi2Error only by the standard's letter; fmi2Reset always works
    s.reset()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.doStep(0.0, h)
    assert all(math.isfinite(v) for v in s.getReal(watch[:2]))
    s.terminate()
    s.freeInstance()


def _child_bad_input(paths: dict) -> None:
    import traceback

    for name in BAD_INPUT:
        print(json.dumps({"case": name, "started": True}), flush=True)
        try:
            run_bad_input_case(paths, name)
            res = {"case": name, "ok": True}
        except BaseException as e:  # noqa: BLE001 - report everything to the parent
            res = {"case": name, "ok": False, "error": f"{type(e).__name__}: {e}\n{traceback.format_exc()}"}
        print(json.dumps(res), flush=True)


def run_child(mode: str, paths: dict, *args, timeout: float = 300) -> list[dict]:
    proc = subprocess.run([sys.executable, str(HERE), mode, json.dumps({k: str(v) for k, v in paths.items()}),
                           *map(str, args)], capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    lines = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    if proc.returncode != 0:
        started = [r["case"] for r in lines if r.get("started")]
        raise AssertionError(f"the child process died with code {proc.returncode} (signal {-proc.returncode} if < 0)"
                             f" during case {started[-1] if started else '?'}:\n{proc.stderr[-3000:]}")
    return [r for r in lines if not r.get("started")]


# -- fixtures -----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bad_input_results(short_fmus) -> dict[str, dict]:
    return {r["case"]: r for r in run_child("bad-input", short_fmus, timeout=300)}


# -- 1. tests ---------------------------------------------------------------------------------------
def test_bad_input_matrix_is_large_enough():
    assert len(BAD_INPUT) >= 15 and len({c[2][0] for c in BAD_INPUT.values()}) >= 8


@pytest.mark.parametrize("name", list(BAD_INPUT))
def test_bad_input_is_a_clear_error(bad_input_results, name):
    r = bad_input_results.get(name)
    assert r is not None, f"case {name} did not run"
    assert r["ok"], r["error"]


def test_setup_experiment_twice_is_allowed_and_the_last_one_counts(short_fmus):
    """FMI 2.0 allows fmi2SetupExperiment in Instantiated without a once-only rule."""
    log = LogCapture()
    s, vr = open_slave(short_fmus["nominal"], "twice", log, setup=False, init=False)
    s.setupExperiment(startTime=0.0)
    s.setupExperiment(startTime=0.25)
    s.enterInitializationMode()
    s.exitInitializationMode()
    with pytest.raises(Exception, match=ERROR):
        s.doStep(0.0, 1e-3)
    assert "t = 0.25 s" in log.errors()[-1]
    s.doStep(0.25, 1e-3)
    close(s)


def test_state_restored_after_an_error_continues_exactly(short_fmus):
    """After fmi2Error a master may restore a state saved before: the run is the same as one without
    the error."""
    v = unpacked(short_fmus["nominal"])[2]
    runs = []
    for fail in (False, True):
        s, _ = open_slave(short_fmus["nominal"], f"restore{fail}", LogCapture())
        for k in range(10):
            s.doStep(k * 1e-3, 1e-3)
        state = s.getFMUstate()
        if fail:
            with pytest.raises(Exception, match=ERROR):
                s.doStep(0.5, 1e-3)
            with pytest.raises(Exception, match=ERROR):
                s.setReal([v["k"]], [NAN])
            s.setFMUstate(state)
        for k in range(10, 30):
            s.doStep(k * 1e-3, 1e-3)
        runs.append(s.getReal([v["tip_x"], v["theta[12]"], v["T"]]))
        s.freeFMUstate(state)
        close(s)
    assert runs[0] == runs[1]


# -- 2. life cycles -----------------------------------------------------------------------------------
CYCLES = 500
#: RSS growth per cycle. pythonfmu 0.7.0 compiles and executes the slave script at every
#: fmi2Instantiate and never releases a reference to the class it finds, so every instance leaves its
#: class and the script's namespace behind. The script is a thin class (`miura_fmu/fmu/script.py`);
#: the engine, tables and logic are in a module imported once, so what stays is small: measured
#: 9.7 kB per cycle, against 3.3 kB for a trivial pythonfmu FMU in the same process (before: 106 kB,
#: the whole slave module per instance). The slave-level checks (no instance or engine object, no C
#: workspace left) are exact. The trivial FMU is tests/conftest.py's `trivial_fmu`.
MEMORY_BOUND_KB = 20.0


def test_500_instantiate_free_cycles_grow_memory_by_at_most_20_kb_each(short_fmus, trivial_fmu):
    """Measured beside a trivial pythonfmu FMU in the same process (pythonfmu's own leak is the floor)."""
    r, t = run_child("memory", {"tip_x": short_fmus["nominal"], "a": trivial_fmu}, CYCLES, 50, timeout=300)
    per_cycle = {x["fmu"]: 1024 * (x["rss_after"] - x["rss_before"]) / CYCLES for x in (r, t)}
    print(f"RSS growth per instantiate / 5 steps / free cycle over {CYCLES} cycles: MiuraTube "
          f"{per_cycle['tip_x']:.1f} kB, trivial FMU {per_cycle['a']:.1f} kB; {r['classes']} MiuraTube classes alive")
    assert r["tips"] == 1  # every cycle computed the same
    assert r["alive"] == 0 and r["workspaces"] == 0  # no slave or engine object, no C workspace survives
    assert per_cycle["tip_x"] <= MEMORY_BOUND_KB, per_cycle


def _run(s, vr, t0, h, n, names):
    out = []
    for k in range(n):
        s.doStep(t0 + k * h, h)
        out.append(s.getReal([vr[nm] for nm in names]))
    return np.array(out)


def test_two_instances_with_different_parameters_do_not_interfere(short_fmus):
    names = ["tip_x", "tip_y", "theta[1]", "omega[12]", "energy_residual", "T"]
    pa, pb = {"k": 0.02, "c0": 0.005}, {"k": 0.05, "c0": 0.02, "theta_init": 80 * DEG}
    h, n = 1e-3, 200
    solo = []
    for p in (pa, pb):
        s, vr = open_slave(short_fmus["nominal"], "solo", real=p)
        solo.append(_run(s, vr, 0.0, h, n, names))
        close(s)
    a, vr = open_slave(short_fmus["nominal"], "a", real=pa)
    b, _ = open_slave(short_fmus["nominal"], "b", real=pb)
    ra, rb = [], []
    for k in range(n):  # interleaved, b steps twice as often in halves
        a.doStep(k * h, h)
        b.doStep(k * h, h / 2)
        b.doStep(k * h + h / 2, h / 2)
        ra.append(a.getReal([vr[nm] for nm in names]))
        rb.append(b.getReal([vr[nm] for nm in names]))
    close(a, b)
    assert np.array_equal(np.array(ra), solo[0])  # bit for bit
    # b took half steps: the same trajectory to the solver's accuracy, and different from a
    assert np.max(np.abs(np.array(rb)[:, 0] - solo[1][:, 0])) < 1e-9
    assert np.max(np.abs(solo[0][:, 0] - solo[1][:, 0])) > 1e-3
    # and interleaved with b taking whole steps: bit for bit as well
    a, _ = open_slave(short_fmus["nominal"], "a", real=pa)
    b, _ = open_slave(short_fmus["nominal"], "b", real=pb)
    ra, rb = [], []
    for k in range(n):
        b.doStep(k * h, h)
        a.doStep(k * h, h)
        ra.append(a.getReal([vr[nm] for nm in names]))
        rb.append(b.getReal([vr[nm] for nm in names]))
    close(a, b)
    assert np.array_equal(np.array(ra), solo[0]) and np.array_equal(np.array(rb), solo[1])


def test_reset_returns_to_the_initial_state_exactly(short_fmus):
    md, _, vr = unpacked(short_fmus["boom"])
    real_outs = [v.valueReference for v in md.modelVariables if v.type == "Real"]
    int_vars = [v.valueReference for v in md.modelVariables if v.type == "Integer"]
    fresh, _ = open_slave(short_fmus["boom"], "fresh")
    y_fresh, i_fresh = fresh.getReal(real_outs), fresh.getInteger(int_vars)
    close(fresh)
    s, _ = open_slave(short_fmus["boom"], "reset", real={"k": 0.03, "theta_init": 80 * DEG},
                      integer={"solver_method": 2})
    s.setReal([vr["base_acc_x"]], [5.0])
    first = _run(s, vr, 0.0, 1e-3, 100, ["tip_x", "base_force_x", "W_external"])
    s.reset()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    assert s.getReal(real_outs) == y_fresh and s.getInteger(int_vars) == i_fresh  # every start value back
    s.reset()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setInteger([vr["solver_method"]], [2])
    s.setReal([vr["k"], vr["theta_init"]], [0.03, 80 * DEG])
    s.exitInitializationMode()
    s.setReal([vr["base_acc_x"]], [5.0])
    again = _run(s, vr, 0.0, 1e-3, 100, ["tip_x", "base_force_x", "W_external"])
    close(s)
    assert np.array_equal(first, again)  # bit for bit


# -- the child process -----------------------------------------------------------------------------------
if __name__ == "__main__":
    mode, paths = sys.argv[1], {k: Path(v) for k, v in json.loads(sys.argv[2]).items()}
    if mode == "bad-input":
        _child_bad_input(paths)
    elif mode == "memory":
        child_memory(paths, int(sys.argv[3]), int(sys.argv[4]))
    else:
        raise SystemExit(f"unknown mode {mode}")
