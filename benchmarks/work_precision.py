#!/usr/bin/env python3
"""Work-precision benchmark: what accuracy costs in time, for every way of running the tube model.

    python3 benchmarks/work_precision.py            # full run (about 10 min on 2 cores)
    python3 benchmarks/work_precision.py --quick    # CI smoke test (< 1 min): nominal scene, 1 s
    python3 benchmarks/work_precision.py --fmu-only # rerun the FMU rows into an existing full-run CSV
    python3 benchmarks/work_precision.py --strong-baseline   # nominal: dopri5 and cvode against SX + CVODES
    python3 benchmarks/work_precision.py --shipped-scenes    # every scenes/*.toml: dopri5, rodas4, cvode ladders
    python3 benchmarks/work_precision.py --tables CSV        # the report's full tables of a full run's CSV
    options: --repeats R (timings are the minimum of R runs), --out-dir DIR, --no-scaling, --no-fmu

This file is the entry point and the main run (the scenes, the plan of runs, the loop, the files);
the other jobs are modules beside it: wp_runners.py (the runners of every family, one tidy row per
run), wp_scaling.py (cost against N), wp_build.py (build timing, work_precision_build.csv),
wp_summary.py (the figures and the goal ratios), wp_strong_baseline.py (--strong-baseline),
wp_shipped_scenes.py (--shipped-scenes) and wp_tables.py (--tables). Every CSV is written through
miura_fmu.tables.

Conventions (SciMLBenchmarks / DiffEqDevTools, Hairer's test set):
- a tight reference per scene from a different method: the compiled fixed-step RK4 at h = 20 us
  (every adaptive method is measured against it), cross-checked against a second one (DOPRI5 at
  rtol 1e-13 for the non-stiff scenes, RODAS4 at rtol 1e-9 for the stiff ones); the difference
  of the two references is written as the error floor of the scene;
- paired tolerance ladders (atol = rtol / 100, as the defaults 1e-8 / 1e-10);
- errors at the outputs that matter: the maximum tip error over the whole 1 ms history (m, the
  Euclidean distance of vertex (2N,1) from the reference), and the errors of Ts,x, Ts,y and the
  overshoots x-hat, y-hat+, y-hat-;
- cost: wall time (minimum of repeats; runs of more than 2 s are timed once), RHS and Jacobian
  evaluations, LU decompositions, steps;
- failures are rows with status "failure" and the solver's message, never dropped.

Writes (into benchmarks/results/ unless --out-dir): work_precision.csv (one tidy row per run),
work_precision_build.csv (code generation, compilation, FMU build and instantiation; the rows of
benchmarks/cold_build.py in it are kept), work_precision_scaling.csv (cost per simulated second
against N), work_precision_time.png and work_precision_rhs.png (error against wall time / RHS
evaluations, one panel per scene) and work_precision_summary.json (the goal ratios). `--quick`
writes the same files with a `_quick` suffix.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from tqdm import tqdm  # noqa: E402

from miura_fmu.runtime import SolverOptions  # noqa: E402
from miura_fmu.scenes import load_scene  # noqa: E402
from miura_fmu.simulate import model_library  # noqa: E402
from miura_fmu.tables import read_csv, replace_rows, write_csv  # noqa: E402

from wp_build import BUILD_COLUMNS, build_times, cached_build_rows, write_build  # noqa: E402
from wp_runners import (CVODES_VARIANTS, FIELDS, REF_H, compiled_row, cvode_row, cvodes_row, cvodes_sx_row,  # noqa: E402
                        fmu_rows, numpy_row, reference, write_runs)
from wp_scaling import SCALING_NS, scaling  # noqa: E402
from wp_summary import machine, plot, summary  # noqa: E402

#: the FMU's communication steps (s)
COMM_STEPS = (1e-3, 1e-2, 1e-1)


# ---- scenes and the plan of runs --------------------------------------------------------------------
def scenes(quick: bool) -> dict:
    """The scenes of the run by name: paper-nominal over 1 s (quick), else it and five variants of it."""
    base = load_scene("paper-nominal")
    if quick:
        return {"paper-nominal": base.with_overrides({"t_end": 1.0})}
    return {
        "paper-nominal": base,
        "stiff (lambda 2e8)": base.with_overrides({"lambda": 2e8}),
        "overdamped (c0 0.1)": base.with_overrides({"c0": 0.1}),
        "bistable (mu 40)": base.with_overrides({"mu": 40.0}),
        "long tube (N 12)": base.with_overrides({"N": 12}),
        "contact on": dataclasses.replace(base, effects=tuple(base.effects) + ("contact",)),
    }


def is_stiff(name: str) -> bool:
    return name.startswith("stiff")


def plan(quick: bool, sc: dict):
    """The list of runs: (scene name, kind, args)."""
    runs = []
    for name in sc:
        stiff = is_stiff(name)
        if quick:
            runs += [(name, "rk4", 1e-3), (name, "rk4", 2.5e-4)]
            runs += [(name, "dopri5", (rt, True)) for rt in (1e-6, 1e-8)] + [(name, "dopri5", (1e-8, False))]
            runs += [(name, "rodas4", (1e-6, True))]
            runs += [(name, "cvodes", (1e-8, "bdf"))]
            runs += [(name, "cvodes-sx", (1e-6, "bdf"))]
            runs += [(name, "cvode", (1e-6, "bdf"))]
            runs += [(name, "numpy", ("DOP853", 1e-7))]
            runs += [(name, "fmu", None)]
            continue
        runs += [(name, "rk4", h) for h in (1e-3, 5e-4, 2.5e-4, 1e-4)]
        if stiff:
            runs += [(name, "dopri5", (1e-5, True))]
            runs += [(name, "rodas4", (rt, True)) for rt in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)]
            runs += [(name, "rodas4", (1e-4, False))]
            runs += [(name, "cvodes", (rt, "bdf maxord 2")) for rt in (1e-4, 1e-5, 1e-6)]
            runs += [(name, "cvodes", (1e-4, "bdf capped"))]
            # orders 3..5 of BDF are not stable for the lightly damped kHz mode (~4e5 steps): one row shows it
            runs += [(name, "cvode", (1e-4, "bdf"))]
            runs += [(name, "cvode", (rt, "bdf maxord 2")) for rt in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)]
            runs += [(name, "rigid", rt) for rt in (1e-6, 1e-8)]
        else:
            rts = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10) if name == "paper-nominal" else (1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
            runs += [(name, "dopri5", (rt, True)) for rt in rts]
            stop = rts if name == "paper-nominal" else (1e-6, 1e-8)
            runs += [(name, "dopri5", (rt, False)) for rt in stop]
            runs += [(name, "rodas4", (rt, True)) for rt in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)]
            runs += [(name, "cvode", (rt, "bdf")) for rt in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)]
            if name == "paper-nominal":
                runs += [(name, "cvode", (rt, v)) for rt in (1e-5, 1e-6, 1e-8) for v in ("bdf dq-jacobian", "bdf no-stald")]
            if name in ("paper-nominal", "long tube (N 12)"):
                runs += [(name, "cvodes", (rt, v)) for rt in (1e-4, 1e-5, 1e-6, 1e-8, 1e-10)
                         for v in ("bdf", "adams functional")]
                runs += [(name, "cvodes-sx", (rt, v)) for rt in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-10)
                         for v in ("bdf", "adams functional")]
            else:
                runs += [(name, "cvodes", (1e-8, "bdf"))]
        if name == "paper-nominal":
            runs += [(name, "numpy", ("DOP853", rt)) for rt in (1e-4, 1e-5, 1e-6, 1e-8, 1e-10)]
            runs += [(name, "numpy", ("RK45", 1e-8))]
            runs += [(name, "fmu", None)]
    return runs


def run_one(name, scene, kind, arg, ref, repeats, build_rows) -> list[dict]:
    """The rows of one planned run (the FMU's are three, and it adds its build rows to `build_rows`)."""
    if kind == "rk4":
        return [compiled_row(name, scene, SolverOptions(method="rk4", h=arg), ref, repeats)]
    if kind in ("dopri5", "rodas4"):
        rt, dense = arg
        opt = SolverOptions(method=kind, rtol=rt, atol=rt / 100, dense=dense, max_steps=3_000_000 if dense else 10_000_000)
        return [compiled_row(name, scene, opt, ref, repeats)]
    if kind == "rigid":
        rs = dataclasses.replace(scene, effects=tuple(e for e in scene.effects if e != "transverse"))
        model_library(rs.params.N, rs.effects)
        return [compiled_row(name, rs, SolverOptions(method="dopri5", rtol=arg, atol=arg / 100), ref, repeats,
                             family="rigid-folding", variant="1 DOF (no transverse)",
                             note="a different model: errors are model + solver")]
    if kind == "cvode":
        rt, v = arg
        return [cvode_row(name, scene, rt, v, ref, repeats)]
    if kind in ("cvodes", "cvodes-sx"):
        rt, v = arg
        row = cvodes_row if kind == "cvodes" else cvodes_sx_row
        return [row(name, scene, ref, rt, CVODES_VARIANTS[v], v, repeats)]
    if kind == "numpy":
        m, rt = arg
        return [numpy_row(name, scene, ref, m, rt, repeats if rt > 1e-9 else 1)]
    if kind == "fmu":
        return fmu_rows(name, scene, ref, COMM_STEPS, repeats, build_rows)
    raise ValueError(f"unknown kind of run {kind!r}")


# ---- --fmu-only ---------------------------------------------------------------------------------------
def fmu_only(out: Path, repeats: int) -> int:
    """Rerun the FMU rows of the full run: they replace the FMU rows of work_precision.csv and
    work_precision_build.csv (the other rows are kept as they are) and the FMU's ratios of the summary."""
    path, build_path, summary_path = out / "work_precision.csv", out / "work_precision_build.csv", out / "work_precision_summary.json"
    missing = [str(p) for p in (path, build_path, summary_path) if not p.exists()]
    if missing:
        print(f"--fmu-only merges into a full run's files; missing: {', '.join(missing)}", file=sys.stderr)
        return 2
    name = "paper-nominal"
    scene = load_scene(name)
    ref = reference(scene, SolverOptions(method="dopri5", rtol=1e-13, atol=1e-15))
    build_rows = []
    new = fmu_rows(name, scene, ref, COMM_STEPS, repeats, build_rows)
    # family "fmu": the row of a failed earlier try
    replace_rows(path, new, FIELDS, digits=6, replaces=lambda r: r["family"] in ("fmu-fmpy", "fmu"))
    replace_rows(build_path, build_rows, BUILD_COLUMNS, replaces=lambda r: r["item"].startswith("FMU"))
    flag = {"True": True, "False": False}
    rows = [{**r, "dense": flag.get(r["dense"], r["dense"])} for r in read_csv(path)]
    good = [r for r in rows if isinstance(r.get("wall_s"), (int, float))]
    S = json.loads(summary_path.read_text())
    S.update({k: v for k, v in summary(good, [], {}).items()
              if k.startswith("fmu") or k.startswith("speedup") or k.startswith("nominal")})
    summary_path.write_text(json.dumps(S, indent=1, default=str))
    print(json.dumps({k: v for k, v in S.items() if k.startswith("fmu")}, indent=1))
    return 0


# ---- the main run -----------------------------------------------------------------------------------
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="CI smoke test: nominal scene over 1 s, a few runs")
    ap.add_argument("--repeats", type=int, default=None, help="timing repeats (default 3, quick 1)")
    ap.add_argument("--out-dir", default=str(ROOT / "benchmarks" / "results"))
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--no-fmu", action="store_true")
    ap.add_argument("--fmu-only", action="store_true",
                    help="rerun only the FMU rows and merge them into an existing full-run CSV")
    ap.add_argument("--strong-baseline", action="store_true",
                    help="only the nominal scene against CVODES on the SX graph (one run; a few seconds)")
    ap.add_argument("--shipped-scenes", action="store_true",
                    help="only the shipped scenes (scenes/*.toml) with dopri5, rodas4 and cvode ladders (about 10 min)")
    ap.add_argument("--tables", metavar="CSV", help="print the report's full tables of a full run's CSV and exit")
    args = ap.parse_args(argv)
    if args.tables:
        from wp_tables import full_tables

        print(full_tables(Path(args.tables)))
        return 0
    if args.shipped_scenes:
        from wp_shipped_scenes import shipped_scenes

        return shipped_scenes(Path(args.out_dir), args.repeats or 3)
    if args.strong_baseline:
        from wp_strong_baseline import strong_baseline

        return strong_baseline(Path(args.out_dir), args.repeats or 3)
    if args.fmu_only:
        return fmu_only(Path(args.out_dir), args.repeats or 3)
    quick = args.quick
    repeats = args.repeats or (1 if quick else 3)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sfx = "_quick" if quick else ""
    t_start = time.perf_counter()

    sc = scenes(quick)
    rows, build_rows, refs = [], [], {}
    runs = plan(quick, sc)
    if args.no_fmu:
        runs = [r for r in runs if r[1] != "fmu"]
    bar = tqdm(total=len(sc) + len(runs), desc="work-precision", unit="run", file=sys.stderr)
    for name, scene in sc.items():
        bar.set_postfix_str(f"{name}: build + reference")
        model_library(scene.params.N, scene.effects)
        check = (SolverOptions(method="rodas4", rtol=1e-9, atol=1e-11) if is_stiff(name)
                 else SolverOptions(method="dopri5", rtol=1e-13, atol=1e-15))
        refs[name] = reference(scene, check)
        bar.update(1)
    for name, kind, arg in runs:
        bar.set_postfix_str(f"{name}: {kind} {arg}")
        try:
            rows.extend(run_one(name, sc[name], kind, arg, refs[name], repeats, build_rows))
        except Exception as exc:  # a failed run is a row, not the end of the benchmark
            rows.append({"scene": name, "family": kind, "method": kind, "variant": str(arg), "status": "failure",
                         "message": f"{type(exc).__name__}: {exc}"[:300]})
        bar.update(1)
    bar.close()

    scal = []
    if not quick and not args.no_scaling:
        with tqdm(total=len(SCALING_NS), desc="cost against N", unit="N", file=sys.stderr) as b2:
            scal = scaling(SCALING_NS, repeats, b2)
    build_times((1,) if quick else (6,), build_rows)
    build_rows += cached_build_rows({r["N"] for r in scal})

    write_runs(out / f"work_precision{sfx}.csv", rows)
    write_build(out / f"work_precision_build{sfx}.csv", build_rows)
    if scal:
        write_csv(out / f"work_precision_scaling{sfx}.csv", scal, list(scal[0]))
    good = [r for r in rows if "wall_s" in r]
    plot(good, out / f"work_precision_time{sfx}.png", out / f"work_precision_rhs{sfx}.png", refs)
    S = summary(good, scal, refs)
    S["machine"] = machine()
    S["total_benchmark_seconds"] = time.perf_counter() - t_start
    S["reference"] = f"compiled RK4 at h = {REF_H:g} s"
    (out / f"work_precision_summary{sfx}.json").write_text(json.dumps(S, indent=1, default=str))
    print(json.dumps({k: v for k, v in S.items() if k not in ("machine", "reference_floors")}, indent=1, default=str))
    print(f"wrote {out / f'work_precision{sfx}.csv'} ({len(rows)} rows) in {S['total_benchmark_seconds']:.0f} s")
    failed = [r for r in rows if r.get("status") == "failure"]
    if quick and failed:  # every quick run is on the nominal scene and must succeed (CI runs this form)
        for r in failed:
            print(f"FAILED: {r['scene']} {r['family']} {r['method']} {r.get('variant', '')}: {r.get('message', '')}",
                  file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
