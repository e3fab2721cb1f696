"""The Model Exchange part of benchmarks/fmu_overhead.py: the native FMU in a C host (benchmarks/me_bench.c) and
under FMPy, and the rows they give. See fmu_overhead.py for what is measured and how to run it."""
from __future__ import annotations

import subprocess
import time
from pathlib import Path

from miura_fmu.runtime import CompiledModel
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import initial_state

ME_BENCH_C = Path(__file__).resolve().parent / "me_bench.c"


def me_bench(fmu, folder: Path, repeats: int, calls: int) -> dict:
    """benchmarks/me_bench.c on the native FMU's linux64 binary and the model library it was built from:
    seconds per call of each loop (rhs, set_get, dd, jac, jac_dd)."""
    from casadi_model.codegen import build_library
    from miura_fmu.fmu.native import fmi_headers

    exe = folder / "me_bench"
    if not exe.exists():
        subprocess.run(["gcc", "-O2", f"-I{fmi_headers()}", "-o", str(exe), str(ME_BENCH_C), "-ldl", "-lm"], check=True)
    sc = load_scene("paper-nominal")
    library = build_library(sc.params.N, sc.effects, jacobian=True)  # the FMU's own model library
    model = CompiledModel.load(library)
    p = sc.params.values_for(model.param_names)
    x = initial_state(sc, model)
    md = fmu.md
    states = [v for v in md.modelVariables if v.derivative is not None]
    xs = [v.derivative.valueReference for v in states]
    ds = [v.valueReference for v in states]
    out = subprocess.run([str(exe), str(Path(fmu.dir) / "binaries" / "linux64" / "MiuraTube.so"), md.guid,
                          str(library / model.meta["library"]), ",".join(map(repr, p)), ",".join(map(repr, map(float, x))),
                          ",".join(map(str, xs)), ",".join(map(str, ds)), str(repeats), str(calls)],
                         capture_output=True, text=True, check=True, env={"PATH": "/usr/bin:/bin"})
    return {k: float(v) for k, v in (line.split() for line in out.stdout.splitlines())}


def fmpy_model_exchange(fmu, t_end: float) -> tuple[float, int]:
    """FMPy's Model Exchange run (CVode, rtol 1e-8): (wall time, the FMU's right-hand sides: fmi2GetDerivatives
    calls, counted in a second, logged run)."""
    from fmpy import simulate_fmu

    kw = dict(fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8, output_interval=1e-3, stop_time=t_end,
              output=["tip_x", "tip_y"])
    t0 = time.perf_counter()
    simulate_fmu(fmu.dir, model_description=fmu.md, **kw)
    wall = time.perf_counter() - t0
    calls = [0]

    def count(line: str) -> None:
        if line.startswith("fmi2GetDerivatives"):
            calls[0] += 1

    simulate_fmu(fmu.dir, model_description=fmu.md, fmi_call_logger=count, **kw)
    return wall, calls[0]



def model_exchange_rows(rows: list, row, mb: dict, cvode_wall: float) -> tuple[float, float]:
    """Append the Model Exchange rows (the C host's loops `mb` of `me_bench`, FMPy's run against in-process
    cvode) to `rows`; return (set states + get derivatives beyond one RHS, one directional derivative) in s."""
    me_over = mb["set_get"] - mb["rhs"]
    dd = mb["dd"] - mb["set_get"]
    for run, wall, ratio, base in (
            ("Model Exchange in a C host: one compiled RHS (miura_rhs)", mb["rhs"], "", ""),
            ("  fmi2SetContinuousStates + fmi2GetDerivatives", mb["set_get"], mb["set_get"] / mb["rhs"],
             f"compiled RHS; {me_over * 1e6:.2f} us beyond it"),
            ("  one directional derivative (a column of df/dx)", dd, dd / mb["set_get"], "fmi2GetDerivatives"),
            ("  the full Jacobian by directional derivatives", mb["jac_dd"] - mb["set_get"],
             (mb["jac_dd"] - mb["set_get"]) / mb["jac"], "the generated Jacobian (miura_jac)"),
            ("  the generated Jacobian (miura_jac)", mb["jac"], mb["jac"] / mb["rhs"], "compiled RHS")):
        rows.append({"run": run, "wall_s": wall, "steps": "", "rhs_evaluations": "", "communication_steps": "",
                     "ratio": ratio, "baseline": base, "note": ""})
    row("in process, cvode rtol 1e-8 (the Model Exchange baseline)", "cvode")
    row("native FMU, Model Exchange under FMPy (CVode rtol 1e-8)", "fmpy_me", "in process, cvode", cvode_wall,
        note="RHS: the FMU's fmi2GetDerivatives calls")
    return me_over, dd


__all__ = ["fmpy_model_exchange", "me_bench", "model_exchange_rows"]
