#!/usr/bin/env python3
"""FMU overhead: the FMU driven by FMPy against the same method in process, in one run.

    python benchmarks/fmu_overhead.py [--quick] [--repeats 5] [--fmu MiuraTube.fmu] [--csv out.csv]

Rows (paper-nominal, t_end 6 s, dopri5 rtol 1e-8; wall times are the minimum over the repeats):

- in process, dense output (`simulate`, the default `SolverOptions(dense=True)`): the baseline, its
  `SimulationResult.wall_time`;
- in process, stopping at every 1 ms output (`dense=False`), what the FMU did before it stepped
  across communication points;
- the FMU at 1 ms and at 10 ms communication steps (FMPy `FMU2Slave`, stopTime given, tip_x and tip_y
  read after every step, no inputs): the loop of fmi2DoStep + fmi2GetReal only;
- the boom-on-spacecraft FMU at 1 ms with `base_acc_x` set to a new value before every step (so every
  step restarts and stops at its point), against the same steps in process (`Instance.integrate` per
  step, the same inputs): the FMU's time per communication step beyond the integration;
- the round trip: one fmi2DoStep of 1 ms that needs only the interpolant, plus fmi2GetReal of tip_x
  and tip_y (median of single timed pairs at t = 5..6 s, where the integrator's steps are about
  10 ms), and the same for a trivial pythonfmu FMU (two outputs, do_step sets one): the floor of any
  pythonfmu FMU;
- the native FMU (the FMU engine in C, `build_fmu(..., native=True)`) under FMPy at 1 ms, its round trip,
  and in a plain C host with no Python (tests/native_host.c, compiled here with gcc): the loop's time
  against the dense baseline and per communication step beyond it;
- RSS growth per fmi2Instantiate / 5 steps / fmi2FreeInstance cycle, for the FMUs in this process
  (after 20 warm-up cycles; /proc/self/statm);
- Model Exchange (the native FMU): in a C host (benchmarks/me_bench.c, no Python), interleaved loops with a
  new state before every call, the best of the repeats: fmi2SetContinuousStates + fmi2GetDerivatives
  against one compiled right-hand side (miura_rhs of the same model library), one directional derivative
  (a column of df/dx after the derivatives at that state) against one fmi2GetDerivatives, and the full
  Jacobian by directional derivatives against the generated Jacobian (miura_jac); and FMPy's Model Exchange
  run (CVode, rtol 1e-8, to 6 s) against in-process `cvode` at the same tolerance, with the right-hand
  sides the FMU computed (fmi2GetDerivatives calls, counted in a second run).

Work counts (solver steps, RHS evaluations) come from the FMU state's carry buffer and from
`SimulationResult.stats`. Goals: FMU at 1 ms <= 2x the dense baseline; round trip <= 8 us; boom with an
input change every step <= 8 us per step beyond the integration; the native FMU in the C host <= 1.1x the
dense baseline with equal work counts and <= 0.5 us per step beyond the integration, its round trip under
FMPy <= 1.2x that of a trivial native FMU (benchmarks/trivial_native.c); Model Exchange: set states + get
derivatives <= 0.3 us beyond one compiled RHS, one directional derivative <= 3x one fmi2GetDerivatives.
`--quick` (1 repeat, the boom over 0.2 s, fewer calls in the C host) is what CI runs.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import gc
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from miura_fmu.fmu.builder import build_fmu, run_pythonfmu, state_contents
from miura_fmu.runtime import CompiledModel
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import initial_state, model_library, simulate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fmu_me import fmpy_model_exchange, me_bench, model_exchange_rows  # noqa: E402

#: the trivial pythonfmu FMU, the floor of any pythonfmu FMU, is built from this script
TRIVIAL_SCRIPT = Path(__file__).resolve().parent / "trivial_slave.py"


class Unpacked:
    """An extracted FMU and its value references."""

    def __init__(self, path: str | Path):
        self.md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}

    def open(self, name: str, stop: float | None) -> FMU2Slave:
        s = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                      modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate()
        s.setupExperiment(startTime=0.0, stopTime=stop)
        s.enterInitializationMode()
        s.exitInitializationMode()
        return s


def work(s: FMU2Slave) -> dict:
    """Solver steps and RHS evaluations so far, from the FMU state's carry buffer."""
    state = s.getFMUstate()
    carry = state_contents(s.serializeFMUstate(state))["carry"]
    s.freeFMUstate(state)
    sc = load_scene("paper-nominal")  # the compiled solver's carry fields (one layout for every model)
    c = dict(zip(CompiledModel.load(model_library(sc.params.N, sc.effects)).layout.carry, carry))
    return {"steps": int(c["steps"]), "rhs_evaluations": int(c["rhs_evaluations"])}


def fmu_run(fmu: Unpacked, h: float, t_end: float, outputs: list[str], inputs=None) -> tuple[float, dict, np.ndarray]:
    """n steps of h reading `outputs` after each; `inputs(k)` -> {name: value} set before step k.
    Returns (wall time of the loop, work counts, outputs)."""
    s = fmu.open("bench", stop=t_end)
    vrs = [fmu.vr[o] for o in outputs]
    n = round(t_end / h)
    Y = np.empty((n, len(vrs)))
    if inputs is None:
        t0 = time.perf_counter()
        for k in range(n):
            s.doStep(k * h, h)
            Y[k] = s.getReal(vrs)
        wall = time.perf_counter() - t0
    else:
        names = list(inputs(0))
        ivr = [fmu.vr[nm] for nm in names]
        values = [[inputs(k)[nm] for nm in names] for k in range(n)]
        t0 = time.perf_counter()
        for k in range(n):
            s.setReal(ivr, values[k])
            s.doStep(k * h, h)
            Y[k] = s.getReal(vrs)
        wall = time.perf_counter() - t0
    w = work(s)
    s.terminate()
    s.freeInstance()
    return wall, w, Y


def round_trip(fmu: Unpacked, outputs: list[str], t_from: float, n: int, h: float = 1e-3) -> float:
    """Median time (s) of one fmi2DoStep(h) + fmi2GetReal(outputs), timed pair by pair from t_from."""
    s = fmu.open("round-trip", stop=None)
    vrs = [fmu.vr[o] for o in outputs]
    k0 = round(t_from / h)
    for k in range(k0):
        s.doStep(k * h, h)
    times = []
    clock = time.perf_counter
    for k in range(k0, k0 + n):
        t0 = clock()
        s.doStep(k * h, h)
        s.getReal(vrs)
        times.append(clock() - t0)
    s.terminate()
    s.freeInstance()
    return statistics.median(times)


def rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def rss_per_cycle(fmu: Unpacked, cycles: int, warm: int = 20) -> float:
    """RSS growth (bytes) per instantiate / 5 steps of 1 ms / free cycle, after `warm` cycles."""
    def cycle():
        s = fmu.open("cycle", stop=None)
        for k in range(5):
            s.doStep(k * 1e-3, 1e-3)
        s.terminate()
        s.freeInstance()

    for _ in range(warm):
        cycle()
    gc.collect()
    r0 = rss_bytes()
    for _ in range(cycles):
        cycle()
    gc.collect()
    return (rss_bytes() - r0) / cycles


def in_process_restarts(scene, h: float, n: int, u_of_k) -> tuple[float, dict]:
    """The boom stepped in process as the FMU steps it when an input changes every step: one
    `Instance.integrate` per communication step (stopping there), the input of step k from u_of_k(k)."""
    model = CompiledModel.load(model_library(scene.params.N, scene.effects))
    inst = model.instance()
    x = initial_state(scene, model)
    p = np.array(scene.params.values_for(model.param_names))
    names = model.input_names
    U = [np.array([u_of_k(k).get(nm, 0.0) for nm in names]) for k in range(n)]
    opts = dataclasses.replace(scene.fmu_solver, dense=False).vector()
    method = model.methods[scene.fmu_solver.method]
    integrate = inst.integrate
    t0 = time.perf_counter()
    for k in range(n):
        st = integrate(k * h, k * h + h, x, p, U[k], opts, method)
        if st:
            raise RuntimeError(f"in-process boom step {k} failed with status {st}")
    wall = time.perf_counter() - t0
    stats = inst.stats()
    inst.close()
    return wall, {"steps": stats["steps"], "rhs_evaluations": stats["rhs_evaluations"]}


def build_trivial(folder: Path) -> Path:
    script = folder / TRIVIAL_SCRIPT.name
    script.write_text(TRIVIAL_SCRIPT.read_text())
    return run_pythonfmu(script, folder)


HOST_C = Path(__file__).resolve().parent.parent / "tests" / "native_host.c"


TRIVIAL_NATIVE = Path(__file__).resolve().parent / "trivial_native.c"
TRIVIAL_NATIVE_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="TrivialNative" guid="{guid}" generationTool="benchmarks/fmu_overhead.py"
  variableNamingConvention="flat">
  <CoSimulation modelIdentifier="TrivialNative" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="a" valueReference="0" causality="output" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="b" valueReference="1" causality="output" variability="continuous"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1" dependencies=""/><Unknown index="2" dependencies=""/></Outputs></ModelStructure>
</fmiModelDescription>
"""


def build_trivial_native(folder: Path) -> Path:
    """The trivial native FMU (benchmarks/trivial_native.c): the floor of a native FMU's round trip."""
    import subprocess
    import zipfile

    lib = folder / "TrivialNative.so"
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-fvisibility=hidden", "-o", str(lib), str(TRIVIAL_NATIVE)], check=True)
    out = folder / "TrivialNative.fmu"
    with zipfile.ZipFile(out, "w") as z:
        z.writestr("modelDescription.xml", TRIVIAL_NATIVE_XML.format(guid="{8c4e810f-3df3-4a00-8276-176fa3c9f000}"))
        z.write(lib, "binaries/linux64/TrivialNative.so")
    return out


def c_host_run(fmu: Unpacked, folder: Path, t_end: float, h: float) -> float:
    """The stepping loop's seconds of the plain C host (tests/native_host.c, no Python in its process) on the
    native FMU: fmi2DoStep + fmi2GetReal of tip_x and tip_y per step."""
    import re
    import subprocess

    exe = folder / "native_host"
    if not exe.exists():
        subprocess.run(["gcc", "-O2", "-o", str(exe), str(HOST_C), "-ldl"], check=True)
    lib = Path(fmu.dir) / "binaries" / "linux64" / "MiuraTube.so"
    out = subprocess.run([str(exe), str(lib), fmu.md.guid, "file:///nowhere", repr(t_end), repr(h), str(fmu.vr["tip_x"]),
                          str(fmu.vr["tip_y"])], capture_output=True, text=True, check=True, env={"PATH": "/usr/bin:/bin"})
    return float(re.search(r"seconds (\S+)", out.stdout).group(1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1 repeat, the boom over 0.2 s (CI)")
    ap.add_argument("--repeats", type=int, default=None, help="repeats per row (default 5; --quick: 1)")
    ap.add_argument("--fmu", default=None, help="a built FMU of paper-nominal (default: build one)")
    ap.add_argument("--csv", default=None, help="write the rows as CSV")
    args = ap.parse_args(argv)
    repeats = args.repeats or (1 if args.quick else 5)
    t_end, t_boom = 6.0, (0.2 if args.quick else 1.0)
    outputs = ["tip_x", "tip_y"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        nominal = Unpacked(args.fmu or build_fmu("paper-nominal", output=tmp / "MiuraTube.fmu"))
        boom_scene = load_scene("boom-on-spacecraft")
        boom = Unpacked(build_fmu("boom-on-spacecraft", {"t_end": t_boom}, tmp / "Boom.fmu"))
        trivial = Unpacked(build_trivial(tmp))
        native = Unpacked(build_fmu("paper-nominal", output=tmp / "Native.fmu", native=True))
        trivial_native = Unpacked(build_trivial_native(tmp))
        sc = load_scene("paper-nominal")
        best: dict[str, tuple] = {}

        def keep(key, wall, w, extra=None):
            if key not in best or wall < best[key][0]:
                best[key] = (wall, w, extra)

        amp, f = 0.3, 5.0  # m/s2, Hz: base_acc_x(t_k), a new value every step
        u_boom = (lambda k: {"base_acc_x": amp * math.sin(2 * math.pi * f * k * 1e-3)})
        n_boom = round(t_boom / 1e-3)
        for _ in range(repeats):
            dense = simulate(sc, options=sc.fmu_solver)  # the FMU's own method, in process
            keep("dense", dense.wall_time, dense.stats, dense)
            stop = simulate(sc, options=dataclasses.replace(sc.fmu_solver, dense=False))
            keep("stopping", stop.wall_time, stop.stats)
            for h in (1e-3, 1e-2):
                wall, w, Y = fmu_run(nominal, h, t_end, outputs)
                keep(f"fmu{h}", wall, w, Y)
            wall, w, _ = fmu_run(boom, 1e-3, t_boom, outputs + ["base_force_x"], inputs=u_boom)
            keep("boom_fmu", wall, w)
            wall, w = in_process_restarts(dataclasses.replace(boom_scene, t_end=t_boom), 1e-3, n_boom, u_boom)
            keep("boom_in", wall, w)
            keep("rt", round_trip(nominal, outputs, 5.0, 1000), {})
            keep("rt_trivial", round_trip(trivial, ["a", "b"], 0.0, 1000), {})
            wall, w, Y = fmu_run(native, 1e-3, t_end, outputs)
            keep("native", wall, w, Y)
            keep("native_host", c_host_run(native, tmp, t_end, 1e-3), w)
            keep("rt_native", round_trip(native, outputs, 5.0, 1000), {})
            keep("rt_trivial_native", round_trip(trivial_native, ["a", "b"], 0.0, 1000), {})
            wall, calls = fmpy_model_exchange(native, t_end)
            keep("fmpy_me", wall, {"rhs_evaluations": calls})
            cv = simulate(sc.with_overrides({"dt_out": 1e-3}),
                          options=dataclasses.replace(sc.solver, method="cvode", rtol=1e-8))
            keep("cvode", cv.wall_time, cv.stats)
        keep("me_bench", 0.0, {}, me_bench(native, tmp, 3 if args.quick else 5, 2000 if args.quick else 20000))
        cycles = 50 if args.quick else 200
        rss = {"MiuraTube": rss_per_cycle(nominal, cycles), "trivial": rss_per_cycle(trivial, cycles),
               "native": rss_per_cycle(native, cycles)}

    ref = best["dense"][2]
    w_dense = best["dense"][0]
    err = {h: float(np.max(np.abs(best[f"fmu{h}"][2][:, 0] - ref.tip_x[round(h / 1e-3)::round(h / 1e-3)])))
           for h in (1e-3, 1e-2)}

    def row(run, key, baseline=None, ratio_to=None, n_comm=None, note=""):
        wall, w, _ = best[key]
        r = {"run": run, "wall_s": wall, "steps": int(w["steps"]) if "steps" in w else "",
             "rhs_evaluations": int(w.get("rhs_evaluations", 0)),
             "communication_steps": n_comm or "", "ratio": wall / ratio_to if ratio_to else "",
             "baseline": baseline or "", "note": note}
        rows.append(r)
        return r

    row("in process, dense output (baseline)", "dense", n_comm=None)
    row("in process, stopping at every 1 ms output", "stopping", "dense", w_dense)
    r1 = row("FMU via FMPy, 1 ms steps", "fmu0.001", "dense", w_dense, 6000,
             f"max |tip_x - in process| = {err[1e-3]:.2g} m")
    row("FMU via FMPy, 10 ms steps", "fmu0.01", "dense", w_dense, 600, f"max |tip_x - in process| = {err[1e-2]:.2g} m")
    row("FMU via FMPy, 1 ms steps, against stopping", "fmu0.001", "stopping", best["stopping"][0], 6000)
    per_step_boom = (best["boom_fmu"][0] - best["boom_in"][0]) / n_boom
    row(f"boom in process, stopping at every 1 ms ({t_boom:g} s)", "boom_in", n_comm=n_boom)
    row(f"boom FMU, base_acc_x new every 1 ms step ({t_boom:g} s)", "boom_fmu", "boom in process", best["boom_in"][0],
        n_boom, f"{per_step_boom * 1e6:.1f} us per step beyond the integration")
    rn = row("native FMU via FMPy, 1 ms steps", "native", "dense", w_dense, 6000)
    rh = row("native FMU in the C host (no Python), 1 ms steps", "native_host", "dense", w_dense, 6000,
             "work counts: the native FMU's under FMPy (the same engine and steps)")
    per_step_host = (rh["wall_s"] - w_dense) / 6000
    rt, rt0 = best["rt"][0], best["rt_trivial"][0]
    rtn, rtn0 = best["rt_native"][0], best["rt_trivial_native"][0]
    rows.append({"run": "round trip of the native FMU via FMPy: doStep 1 ms + getReal", "wall_s": rtn,
                 "steps": "", "rhs_evaluations": "", "communication_steps": "", "ratio": rtn / rtn0,
                 "baseline": "trivial native FMU", "note": ""})
    rows.append({"run": "round trip of a trivial native FMU via FMPy (the floor)", "wall_s": rtn0, "steps": "",
                 "rhs_evaluations": "", "communication_steps": "", "ratio": "", "baseline": "", "note": ""})
    rows.append({"run": "round trip: doStep 1 ms (interpolant) + getReal tip_x, tip_y", "wall_s": rt, "steps": "",
                 "rhs_evaluations": "", "communication_steps": "", "ratio": rt / rt0, "baseline": "trivial FMU",
                 "note": ""})
    rows.append({"run": "round trip of a trivial pythonfmu FMU (the floor)", "wall_s": rt0, "steps": "",
                 "rhs_evaluations": "", "communication_steps": "", "ratio": "", "baseline": "", "note": ""})
    mb = best["me_bench"][2]
    me_over, dd = model_exchange_rows(rows, row, mb, best["cvode"][0])
    for name, b in rss.items():
        rows.append({"run": f"RSS per instantiate / 5 steps / free cycle, {name} ({cycles} cycles)", "wall_s": "",
                     "steps": "", "rhs_evaluations": "", "communication_steps": "", "ratio": "", "baseline": "",
                     "note": f"{b / 1024:.1f} kB"})

    print(f"paper-nominal, t_end = {t_end} s, {sc.fmu_solver.method} rtol {sc.fmu_solver.rtol:g}; min of {repeats} repeat(s); "
          "FMPy FMU2Slave, stopTime given, tip_x and tip_y read every step")
    print(f"{'run':62s} {'wall (s)':>10s} {'steps':>6s} {'rhs evals':>9s} {'ratio':>6s}  vs")
    for r in rows:
        if r["run"].startswith("RSS"):
            print(f"{r['run']:62s} {r['note']:>10s}")
            continue
        micro = r["run"].startswith(("round trip", "Model Exchange in", "  "))
        wall = f"{r['wall_s'] * 1e6:8.2f} us" if micro else f"{r['wall_s']:10.4f}"
        ratio = f"{r['ratio']:6.2f}" if r["ratio"] != "" else ""
        print(f"{r['run']:62s} {wall:>10s} {r['steps']!s:>6s} {r['rhs_evaluations']!s:>9s} {ratio:>6s}  "
              f"{r['baseline']}{'; ' + r['note'] if r['note'] else ''}")
    print(f"FMU 1 ms beyond the dense baseline: {(r1['wall_s'] - w_dense) / 6000 * 1e6:.1f} us per communication step")
    goals = [("FMU at 1 ms <= 2x the dense baseline", r1["ratio"] <= 2.0),
             ("round trip <= 8 us", rt <= 8e-6),
             ("boom, input new every step: <= 8 us per step beyond the integration", per_step_boom <= 8e-6),
             ("native FMU in the C host <= 1.1x the dense baseline, equal work counts", rh["ratio"] <= 1.1
              and rn["steps"] == int(best["dense"][1]["steps"])),
             ("native FMU in the C host: <= 0.5 us per step beyond the integration", per_step_host <= 0.5e-6),
             ("native FMU's round trip under FMPy <= 1.2x the trivial native FMU's", rtn <= 1.2 * rtn0),
             ("Model Exchange: set states + get derivatives <= 0.3 us beyond one compiled RHS", me_over <= 0.3e-6),
             ("Model Exchange: one directional derivative <= 3x one fmi2GetDerivatives", dd <= 3 * mb["set_get"])]
    print(f"native FMU in the C host beyond the dense baseline: {per_step_host * 1e6:.2f} us per communication step")
    for text, ok in goals:
        print(f"goal {text}: {'met' if ok else 'NOT met'}")
    err["native"] = float(np.max(np.abs(best["native"][2][:, 0] - ref.tip_x[1:])))
    if max(err.values()) > 1e-9:
        print(f"FMU and in-process dense differ by {max(err.values()):.3g} m (> 1e-9 m)")
        return 1
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
