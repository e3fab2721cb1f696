"""The shipped scenes side by side: generated code size, states, integration cost, and what leaving
an optional effect out saves.

    python3 benchmarks/scene_table.py [--repeats 3] [--out benchmarks/results/scene_table]

For every scene of `miura_fmu.scenes.list_scenes()` (effects as shipped) it measures:

- the generated code: CasADi instructions in total and per generated function (meta.json of the
  compiled model; the Jacobian counted as its 2n forward-AD columns) and the lines of the generated C it compiles;
- the number of states (q, q', energy accounts) and of DOF;
- the integration time of the scene: the minimum over `--repeats` runs of `simulate()` of its
  `wall_time` (the compiled integrator only), with the steps and RHS evaluations of that run.

"Time saved by leaving effects out": for scenes with optional effects (contact, gravity, tip_load,
base_motion) the same scene without each of them (its inputs dropped), measured the same way; ratios
are with / without (> 1: leaving it out is cheaper). The time ratio includes the change of the motion
(without contact half-cell 1 folds through; without the loads nothing happens after deployment), the
ratio per RHS evaluation isolates the cost of the model code. And the rigid-folding twin against the
full model for stiff-creases.

Writes <out>.csv (one row per measured variant) and <out>.md (the tables). Building a model the
first time generates and compiles C (about 10 s at N = 6); the cache keeps it.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from miura_fmu.scenes import EFFECT_INPUTS, list_scenes, load_scene  # noqa: E402
from miura_fmu.simulate import model_library, simulate  # noqa: E402

OPTIONAL = ("contact", "gravity", "tip_load", "base_motion")
FUNCTIONS = ("mass", "force", "power", "jacobian", "outputs", "vertices")
TWINS = (("stiff-creases", "stiff-creases-rigid"),)


def without(scene, effect: str):
    """The scene with `effect` off (and its inputs dropped)."""
    drop = set(EFFECT_INPUTS.get(effect, {}).values())
    return replace(scene, effects=tuple(e for e in scene.effects if e != effect),
                   inputs={k: v for k, v in scene.inputs.items() if k not in drop})


def measure(name: str, scene, repeats: int, variant: str) -> dict:
    lib = model_library(scene.params.N, scene.effects)
    meta = json.loads((lib / "meta.json").read_text())
    best, cpu = None, float("inf")
    for _ in range(repeats):
        c0 = time.thread_time()
        r = simulate(scene, library=lib)
        cpu = min(cpu, time.thread_time() - c0)
        if not r.success:
            raise RuntimeError(f"{name} ({variant}): {r.message}")
        if best is None or r.wall_time < best.wall_time:
            best = r
    ins = meta["instructions"]
    row = {
        "scene": name,  # the scene's file name (list_scenes), not Scene.name
        "variant": variant,
        "effects": " ".join(scene.effects),
        "N": scene.params.N,
        "n_dof": meta["n_dof"],
        "n_state": meta["n_state"],
        "instructions_total": meta["instructions_total"],
        **{f"instructions_{f}": ins.get(f, 0) for f in FUNCTIONS},
        "model_c_lines": meta["model_c_lines"],
        "build_time_s": round(meta["time_symbolic"] + meta["time_codegen"] + meta["time_compile"], 2),
        "method": scene.solver.method,
        "rtol": scene.solver.rtol,
        "t_end_s": scene.t_end,
        "integration_time_s": best.wall_time,
        "simulate_cpu_time_s": cpu,
        "steps": best.stats["steps"],
        "rhs_evaluations": best.stats["rhs_evaluations"],
        "jacobian_evaluations": best.stats["jacobian_evaluations"],
        "us_per_rhs": 1e6 * best.wall_time / max(best.stats["rhs_evaluations"], 1),
        "x_tip_final_mm": 1e3 * float(best.tip_x[-1]),
        "max_theta_deg": float(best.theta.max()) * 57.29577951308232,
    }
    return row


def fmt_time(s: float) -> str:
    return f"{s * 1e3:.1f} ms" if s < 1 else f"{s:.2f} s"


def markdown(rows: list[dict], repeats: int, measured: bool = True) -> str:
    shipped = [r for r in rows if r["variant"] == "as shipped"]
    by_scene = {r["scene"]: r for r in shipped}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") and measured else float("nan")
    out = [f"Measured by `python3 benchmarks/scene_table.py` on {platform.machine()}, {os.cpu_count()} cores, "
           f"Python {platform.python_version()}, load average {load:.1f} at the end; "
           f"integration time: the minimum of {repeats} runs of `simulate()` (`wall_time`: the compiled integrator, "
           "whole t_end, 1 ms output grid). Instructions: CasADi instructions of the generated functions "
           "mass / force / power / jacobian (2n AD columns) / outputs / vertices. CPU of simulate(): the minimum thread "
           "CPU time of the whole call (with its Python set-up and reduction), less disturbed by other load than the "
           "wall time; steps, RHS evaluations and code sizes are deterministic.", "",
           "| scene | effects | DOF | states | instructions (total) | mass / force / power / jacobian / outputs / vertices "
           "| generated C lines | method | integration | CPU of simulate() | steps | RHS evals | us / RHS |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in shipped:
        per = " / ".join(str(r[f"instructions_{f}"]) for f in FUNCTIONS)
        out.append(f"| {r['scene']} | {r['effects'].replace(' ', ', ')} | {r['n_dof']} | {r['n_state']} "
                   f"| {r['instructions_total']} | {per} | {r['model_c_lines']} | {r['method']} "
                   f"| {fmt_time(r['integration_time_s'])} | {fmt_time(r['simulate_cpu_time_s'])} | {r['steps']} "
                   f"| {r['rhs_evaluations']} | {r['us_per_rhs']:.2f} |")
    out += ["", "Time saved by leaving an optional effect out (ratios with / without: > 1 means leaving it out is "
            "cheaper; the time ratio includes the change of the motion, the ratio per RHS evaluation only the model code):",
            "", "| scene | without | effects left | instructions | code ratio | generated C lines | integration "
            "| time ratio | CPU ratio | steps | RHS evals | us / RHS | per-RHS ratio | tip x final |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if not r["variant"].startswith("without "):
            continue
        base = by_scene[r["scene"]]
        out.append(f"| {r['scene']} | {r['variant'][8:]} | {r['effects'].replace(' ', ', ')} | {r['instructions_total']} "
                   f"| {base['instructions_total'] / r['instructions_total']:.2f}x | {r['model_c_lines']} "
                   f"| {fmt_time(r['integration_time_s'])} "
                   f"| {base['integration_time_s'] / r['integration_time_s']:.2f}x "
                   f"| {base['simulate_cpu_time_s'] / r['simulate_cpu_time_s']:.2f}x | {r['steps']} "
                   f"| {r['rhs_evaluations']} | {r['us_per_rhs']:.2f} | {base['us_per_rhs'] / r['us_per_rhs']:.2f}x "
                   f"| {r['x_tip_final_mm']:.2f} mm (shipped {base['x_tip_final_mm']:.2f}) |")
    out += ["", "Rigid-folding twin against the full model (goal: >= 100x faster):", "",
            "| full | rigid twin | full: integration (method) | rigid: integration (method) | speed-up "
            "| speed-up (CPU of simulate()) | code ratio | tip x final full / rigid | goal met |",
            "|---|---|---|---|---|---|---|---|---|"]
    for full, rigid in TWINS:
        a, b = by_scene.get(full), by_scene.get(rigid)
        if a is None or b is None:
            continue
        sp = a["integration_time_s"] / b["integration_time_s"]
        spc = a["simulate_cpu_time_s"] / b["simulate_cpu_time_s"]
        out.append(f"| {full} | {rigid} | {fmt_time(a['integration_time_s'])} ({a['method']}, {a['steps']} steps) "
                   f"| {fmt_time(b['integration_time_s'])} ({b['method']}, {b['steps']} steps) | {sp:.0f}x | {spc:.0f}x "
                   f"| {a['instructions_total'] / b['instructions_total']:.0f}x "
                   f"| {a['x_tip_final_mm']:.2f} / {b['x_tip_final_mm']:.2f} mm | {'yes' if sp >= 100 else 'no'} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="runs of simulate() per variant (the minimum is kept)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "scene_table"),
                    help="output path without suffix (.csv and .md are written)")
    ap.add_argument("--scenes", nargs="*", help="only these scenes (default: all shipped)")
    ap.add_argument("--from-csv", action="store_true", help="re-render <out>.md from <out>.csv without measuring")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.from_csv:
        def num(v):
            for f in (int, float):
                try:
                    return f(v)
                except ValueError:
                    pass
            return v
        with open(out.with_suffix(".csv")) as fh:
            rows = [{k: num(v) for k, v in r.items()} for r in csv.DictReader(fh)]
        repeats = args.repeats
        md = markdown(rows, repeats, measured=False)
        out.with_suffix(".md").write_text(md)
        print(md)
        return 0
    rows = []
    for name in args.scenes or list_scenes():
        sc = load_scene(name)
        print(f"{name} ...", file=sys.stderr, flush=True)
        rows.append(measure(name, sc, args.repeats, "as shipped"))
        for eff in OPTIONAL:
            if eff in sc.effects:
                print(f"{name} without {eff} ...", file=sys.stderr, flush=True)
                rows.append(measure(name, without(sc, eff), args.repeats, f"without {eff}"))
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    md = markdown(rows, args.repeats)
    out.with_suffix(".md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
