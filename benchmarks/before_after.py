"""The code now against a commit before it, end to end, in one session: warm `simulate()` of paper-nominal per method,
the damping designs, the cold first `miura simulate` (an empty model cache), a Fig. 8 grid sweep
(`benchmarks/sweep_fig8.py`) and, with --paper, the whole of Section IV (`benchmarks/reproduce_paper.py`, its full
grids, Fig. 8 swept 19 x 25), each run in its own process for old and new in turn (`baseline.py`), alternating.

    python3 benchmarks/before_after.py                   # against baseline.BEFORE_FUSED_RHS, 2 rounds, 12 x 12 grid
    python3 benchmarks/before_after.py --grid 46x50      # the whole Fig. 8 grid
    python3 benchmarks/before_after.py --paper           # and Section IV (about 10 minutes a round)
    python3 benchmarks/before_after.py --quick           # one round, no designs, a 4 x 4 grid (a smoke test)

Per part: the minimum over the rounds (each round's own value the best of 5 runs where a part repeats), the ratio
now / before and the work counts. Results: benchmarks/results/before_after[_quick].json and .md.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from baseline import BEFORE_FUSED_RHS, checkout, env_for, run_python  # noqa: E402
from md_report import Report  # noqa: E402

WARM = """
import dataclasses, json, time
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import simulate
sc, out = load_scene("paper-nominal"), {}
for m in ("cvode", "rodas4", "dopri5"):
    opt = dataclasses.replace(sc.solver, method=m)
    r = simulate(sc, options=opt)
    best = min((lambda t0: (simulate(sc, options=opt), time.perf_counter() - t0)[1])(time.perf_counter()) for _ in range(5))
    out[m] = {"seconds": best, "rhs_evaluations": r.stats["rhs_evaluations"], "steps": r.stats["steps"]}
print(json.dumps(out))
"""
DESIGNS = """
import json, time
from miura_fmu.scenes import load_scene
from miura_fmu.studies.design.optimize import optimize_damping
from miura_fmu.studies.design.settings import DesignSettings
sc, out = load_scene("paper-nominal"), {}
for solver in ("dopri5", "cvodes"):
    for phc in (False, True):
        s = DesignSettings(solver=solver, per_half_cell=phc)
        optimize_damping(sc, s)
        best = min((lambda t0: (optimize_damping(sc, s), time.perf_counter() - t0)[1])(time.perf_counter()) for _ in range(3))
        out[f"design {solver}{' per half-cell' if phc else ''}"] = {"seconds": best}
print(json.dumps(out))
"""
COLD = """
import json, os, subprocess, sys, tempfile, time
with tempfile.TemporaryDirectory() as d:
    env = dict(os.environ, MIURA_CACHE_DIR=os.path.join(d, "cache"))
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import sys; from miura_fmu.cli import main; sys.exit(main(['simulate']))"],
                   env=env, cwd=d, check=True, capture_output=True)
    print(json.dumps({"cold miura simulate": {"seconds": time.perf_counter() - t0}}))
"""


def sweep(tree: Path, grid: str) -> dict:
    """The Fig. 8 grid by the tree's own benchmarks/sweep_fig8.py; its timing row."""
    subprocess.run([sys.executable, str(tree / "benchmarks" / "sweep_fig8.py"), "--grid", grid, "--no-dask", "--no-plot",
                    "--no-progress"], cwd=tree, env=env_for(tree), check=True, capture_output=True)
    rows = (tree / "benchmarks" / "results" / "sweep_fig8_timing.csv").read_text().splitlines()
    head, last = rows[0].split(","), rows[-1].split(",")
    row = dict(zip(head, last))
    return {f"Fig. 8 grid {grid}": {"seconds": float(row["wall_time_s"]), "rhs_evaluations": int(row["rhs_evaluations"]),
                                    "steps": int(row["steps"]), "integration_seconds": float(row["sum_integration_s"])}}


def paper(tree: Path) -> dict:
    """Section IV by the tree's own benchmarks/reproduce_paper.py (full grids, Fig. 8 19 x 25, CSVs and figures into a
    temporary folder); its wall time."""
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, str(tree / "benchmarks" / "reproduce_paper.py"), "--no-reuse", "--results", d,
                        "--figures", d], cwd=tree, env=env_for(tree), check=True, capture_output=True)
        return {"Section IV (reproduce_paper.py)": {"seconds": time.perf_counter() - t0}}


def part(tree: Path, code: str) -> dict:
    return json.loads(run_python(tree, code).strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=BEFORE_FUSED_RHS, help="the commit to compare with")
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds (the minimum is kept)")
    ap.add_argument("--grid", default=None, help="the Fig. 8 grid N_KxN_MU (default 12x12, --quick 4x4)")
    ap.add_argument("--no-designs", action="store_true", help="skip the damping designs")
    ap.add_argument("--paper", action="store_true", help="also the whole of Section IV (reproduce_paper.py)")
    ap.add_argument("--quick", action="store_true", help="one round, no designs, a 4 x 4 grid")
    args = ap.parse_args()
    rounds, grid = (1, args.grid or "4x4") if args.quick else (args.rounds, args.grid or "12x12")
    designs = not (args.quick or args.no_designs)
    old_tree = checkout(args.baseline)
    # the code now, as a tree of its own too: its sweep writes its timing CSV there, not into benchmarks/results
    new_tree = Path(tempfile.mkdtemp(prefix="miura-now-"))
    for name in ("miura_fmu", "casadi_model", "benchmarks", "scenes", "pyproject.toml"):
        src = ROOT / name
        (shutil.copytree if src.is_dir() else shutil.copy)(src, new_tree / name)
    best: dict[str, dict] = {"before": {}, "now": {}}
    for _ in range(rounds):
        for tag, tree in (("before", old_tree), ("now", new_tree)):
            res = {**part(tree, WARM), **part(tree, COLD), **sweep(tree, grid)}
            if designs:
                res |= part(tree, DESIGNS)
            if args.paper:
                res |= paper(tree)
            for k, v in res.items():
                if k not in best[tag] or v["seconds"] < best[tag][k]["seconds"]:
                    best[tag][k] = v
    rep = Report()
    rep.say(f"# The code now against {args.baseline}\n")
    rep.say(f"`python3 benchmarks/before_after.py{' --quick' if args.quick else ''}`: minimum over {rounds} alternating "
            "round(s); warm simulate() the best of 5 runs, the designs of 3.\n")
    rep.say("| part | before | now | now / before | work before | work now |")
    rep.say("|---|---:|---:|---:|---|---|")
    for k, b in best["before"].items():
        n = best["now"][k]
        work = lambda v: ", ".join(f"{w} {v[w]:,}" for w in ("rhs_evaluations", "steps") if w in v) or "-"  # noqa: E731
        rep.say(f"| {k} | {b['seconds']:.4g} s | {n['seconds']:.4g} s | {n['seconds'] / b['seconds']:.3f} | {work(b)} | "
                f"{work(n)} |")
    suffix = "_quick" if args.quick else ""
    out = HERE / "results" / f"before_after{suffix}.json"
    out.write_text(json.dumps({"baseline": args.baseline, "grid": grid, "rounds": rounds, **best}, indent=1))
    rep.write(out.with_suffix(".md"))
    shutil.rmtree(old_tree, ignore_errors=True)
    shutil.rmtree(new_tree, ignore_errors=True)


if __name__ == "__main__":
    main()
