#!/usr/bin/env python3
"""What a first run costs: cold builds (empty model cache) and a cold `miura simulate`.

    python3 benchmarks/cold_build.py            # N = 6, 12, 32 and a cold `miura simulate` (a few minutes)
    python3 benchmarks/cold_build.py --quick    # N = 1 only (CI)
    python3 benchmarks/cold_build.py --what native --n 6,12   # only the native FMU's rows, N = 6 and 12

Each build runs in a fresh cache folder ($MIURA_CACHE_DIR of a temporary directory), in a child
process, so nothing is reused: the model library as a run without rodas4 builds it (no expanded
Jacobian), the Jacobian library rodas4 adds on first use, and the model the FMU links (with the
Jacobian). The stages (symbolic model, code generation, compilation) come from each entry's
meta.json; the wall time is the child's. The rows replace those of the same item and N in
benchmarks/results/work_precision_build.csv (the other rows of that file come from work_precision.py,
whose full run keeps these; both through miura_fmu.tables.replace_rows).
Time it with nothing else running.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from miura_fmu.tables import replace_rows  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "work_precision_build.csv"

BUILD = """
import json, sys, time
from casadi_model.codegen import build_library
from casadi_model.separate import build_jacobian_library
N, what = int(sys.argv[1]), sys.argv[2]
t0 = time.perf_counter()
if what == "model":
    folder = build_library(N, ("transverse", "damping"))
elif what == "jacobian":
    build_library(N, ("transverse", "damping"))
    t0 = time.perf_counter()
    folder = build_jacobian_library(N, ("transverse", "damping"))
elif what == "fmu":
    folder = build_library(N, ("transverse", "damping"), jacobian=True)
else:  # the native FMU: cold (model, its objects per platform, the engine) then warm (everything cached)
    import tempfile
    from pathlib import Path
    from miura_fmu.fmu.builder import build_fmu
    out = Path(tempfile.mkdtemp()) / "Native.fmu"
    # "native": linux64; "platforms": linux64, win64 and aarch64-linux with the sources
    options = {} if what == "native" else {"platforms": ("linux64", "win64", "aarch64-linux"), "sources": True}
    build_fmu("paper-nominal", {"N": N, "t_end": 0.1}, out, native=True, **options)
    wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    build_fmu("paper-nominal", {"N": N, "t_end": 0.1}, out, native=True, **options)
    print(json.dumps({"wall": wall, "warm": time.perf_counter() - t0}))
    sys.exit(0)
wall = time.perf_counter() - t0
meta = json.loads((folder / "meta.json").read_text())
print(json.dumps({"wall": wall, **{k: meta.get(k) for k in ("time_symbolic", "time_codegen", "time_compile", "compile_seconds")}}))
"""


def child(args: list[str], cache: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MIURA_CACHE_DIR": cache, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run(args, env=env, capture_output=True, text=True, cwd=ROOT, timeout=1800)


def cold(N: int, what: str) -> dict:
    with tempfile.TemporaryDirectory(prefix="miura-cold-") as cache:
        proc = child([sys.executable, "-c", BUILD, str(N), what], cache)
    if proc.returncode:
        raise RuntimeError(f"cold build N = {N} ({what}) failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def cold_simulate(scene: str) -> tuple[float, float]:
    """Wall seconds of `miura simulate SCENE` with an empty cache, then with the cache warm."""
    with tempfile.TemporaryDirectory(prefix="miura-cold-") as cache:
        out = []
        for _ in range(2):
            t0 = time.perf_counter()
            proc = child([sys.executable, "-m", "miura_fmu.cli", "simulate", scene], cache)
            out.append(time.perf_counter() - t0)
            if proc.returncode:
                raise RuntimeError(f"miura simulate {scene} failed:\n{proc.stderr[-2000:]}")
    return out[0], out[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 1 only, no cold simulate (CI)")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--what", default="model,jacobian,fmu,native,platforms",
                    help="the builds to time, comma-separated (default all: model,jacobian,fmu,native,platforms)")
    ap.add_argument("--n", default="6,12,32", help="the tube sizes N, comma-separated (default 6,12,32; --quick: 1)")
    a = ap.parse_args(argv)
    whats = set(a.what.split(","))
    Ns = (1,) if a.quick else tuple(int(v) for v in a.n.split(","))
    rows = []
    for N in Ns:
        for what, item in (("model", "cold build: model library, no Jacobian (in process)"),
                           ("jacobian", "cold build: the Jacobian library (rodas4, first use)"),
                           ("fmu", "cold build: model library with the Jacobian (the FMU's)"),
                           ("native", "cold build: the native FMU (linux64; model, objects, engine)"),
                           ("platforms", "cold build: the native FMU, --platforms linux64,win64,aarch64-linux --sources")):
            if what not in whats:
                continue
            r = cold(N, what)
            if what in ("native", "platforms"):
                print(f"N = {N:2d} {what:9s}: {r['wall']:6.1f} s cold, {r['warm']:.1f} s warm (build_fmu --native"
                      f"{'' if what == 'native' else ' --platforms linux64,win64,aarch64-linux --sources'}, t_end 0.1 s)", flush=True)
                warm = ("warm build: the native FMU (linux64, everything cached)" if what == "native" else
                        "warm build: the native FMU, --platforms linux64,win64,aarch64-linux --sources (everything cached)")
                rows += [{"item": item, "N": N, "seconds": round(r["wall"], 3)}, {"item": warm, "N": N, "seconds": round(r["warm"], 3)}]
                continue
            slowest = max((r.get("compile_seconds") or {}).items(), key=lambda kv: kv[1], default=("", 0.0))
            print(f"N = {N:2d} {what:8s}: {r['wall']:6.1f} s wall (symbolic {r['time_symbolic'] or 0:.1f} s, codegen "
                  f"{r['time_codegen'] or 0:.1f} s, compile {r['time_compile'] or 0:.1f} s; slowest unit {slowest[0]} "
                  f"{slowest[1]:.1f} s)", flush=True)
            rows.append({"item": item, "N": N, "seconds": round(r["wall"], 3)})
    if not a.quick and "model" in whats:
        c, w = cold_simulate("paper-nominal")
        print(f"miura simulate paper-nominal: {c:.2f} s with an empty cache, {w:.2f} s warm")
        rows += [{"item": "cold `miura simulate` (empty cache, wall)", "N": 6, "seconds": round(c, 3)},
                 {"item": "warm `miura simulate` (wall)", "N": 6, "seconds": round(w, 3)}]
    if a.quick:
        return 0
    keys = {(r["item"], str(r["N"])) for r in rows}
    replace_rows(a.out, rows, ["item", "N", "seconds"], replaces=lambda r: (r["item"], r["N"]) in keys)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
