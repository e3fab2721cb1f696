#!/usr/bin/env python3
"""The FMI 3.0 FMU against the FMI 2.0 FMU of the same scene, in one run, in a C host with no Python.

    python benchmarks/fmi3_overhead.py [--quick] [--repeats 5]

paper-nominal (N = 6, 25 states), both native FMUs built here (`build_fmu(..., native=True, fmi=2 / 3)`),
benchmarks/fmi3_bench.c compiled with gcc -O2, the loops interleaved in one process and the best of the
repeats (seconds):

- co-simulation from 0 to 6 s at 1 ms (fmi2DoStep / fmi3DoStep, tip_x and tip_y read after every step): the
  FMI 3.0 FMU against the FMI 2.0 FMU (goal <= 1.05x); both take the same integrator steps (their tips are
  equal bit for bit, which the run checks);
- Model Exchange (FMI 3.0): fmi3SetContinuousStates with a new state + fmi3GetContinuousStateDerivatives, and
  the same followed by one directional derivative (dF/dx v over all 25 states) or one adjoint derivative
  (w' dF/dx): each product against the derivatives alone (goal for the adjoint <= 3x).

`--quick` (1 repeat, 1 s of co-simulation, fewer calls) is what CI runs. Time it with nothing else running.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmpy import read_model_description  # noqa: E402

from miura_fmu.fmu.builder import build_fmu  # noqa: E402
from miura_fmu.fmu.native import fmi_headers  # noqa: E402

BENCH_C = Path(__file__).resolve().parent / "fmi3_bench.c"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1 repeat, 1 s of co-simulation, fewer calls (CI)")
    ap.add_argument("--repeats", type=int, default=None, help="repeats (default 5; --quick: 1)")
    args = ap.parse_args(argv)
    repeats = args.repeats or (1 if args.quick else 5)
    stop, calls = (1.0, 2000) if args.quick else (6.0, 20000)
    with tempfile.TemporaryDirectory(prefix="fmi3_bench_") as tmp:
        tmp = Path(tmp)
        fmu2 = build_fmu("paper-nominal", None, tmp / "tube2.fmu", native=True)
        fmu3 = build_fmu("paper-nominal", None, tmp / "tube3.fmu", native=True, fmi=3)
        for f in (fmu2, fmu3):
            with zipfile.ZipFile(f) as z:
                z.extractall(tmp / f.stem)
        md2, md3 = read_model_description(str(fmu2)), read_model_description(str(fmu3))
        vr2 = {v.name: v.valueReference for v in md2.modelVariables}
        vr3 = {v.name: v.valueReference for v in md3.modelVariables}
        exe = tmp / "fmi3_bench"
        subprocess.run(["gcc", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers()}", "-o", str(exe), str(BENCH_C),
                        "-ldl", "-lm"], check=True)
        states = ",".join(str(vr3[n]) for n in ("theta", "omega", "E_dissipated"))
        ders = ",".join(str(vr3[n]) for n in ("der(theta)", "der(omega)", "der(E_dissipated)"))
        out = subprocess.run([str(exe), str(tmp / "tube2" / "binaries/linux64/MiuraTube.so"), md2.guid,
                              str(tmp / "tube3" / "binaries/x86_64-linux/MiuraTube.so"), md3.guid, repr(stop), "0.001",
                              str(vr2["tip_x"]), str(vr3["tip_x"]), states, ders, str(repeats), str(calls)],
                             capture_output=True, text=True, check=True, env={"PATH": "/usr/bin:/bin"}).stdout
    r = {k: float(v) for k, v in (line.split() for line in out.splitlines())}
    if r["tip2"] != r["tip3"]:
        print(f"the FMI 2.0 and FMI 3.0 FMUs end at different tips ({r['tip2']!r}, {r['tip3']!r})", file=sys.stderr)
        return 1
    cs, adj, dd = r["cs3"] / r["cs2"], r["adj3"] / r["deriv3"], r["dd3"] / r["deriv3"]
    print(f"paper-nominal, C host, best of {repeats} (interleaved); {int(r['steps2'])} communication steps of 1 ms to "
          f"{stop:g} s in each FMU, tips equal bit for bit")
    print(f"{'run':58s} {'seconds':>12s} {'ratio':>7s}  goal")
    print(f"{'FMI 2.0 co-simulation (fmi2DoStep + 2 fmi2GetReal)':58s} {r['cs2']:12.6f} {1.0:7.3f}")
    print(f"{'FMI 3.0 co-simulation (fmi3DoStep + fmi3GetFloat64 of 2)':58s} {r['cs3']:12.6f} {cs:7.3f}  <= 1.05")
    print(f"{'FMI 3.0 set states + get derivatives (per call)':58s} {r['deriv3']:12.3e} {1.0:7.3f}")
    print(f"{'  + one directional derivative, 25 states':58s} {r['dd3']:12.3e} {dd:7.3f}")
    print(f"{'  + one adjoint derivative, 25 states':58s} {r['adj3']:12.3e} {adj:7.3f}  (product {adj - 1:.2f}x) <= 3")
    return 0


if __name__ == "__main__":
    sys.exit(main())
