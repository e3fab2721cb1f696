"""What one right-hand side (and one Jacobian, one output evaluation) costs now against the code before the fused
right-hand side, by N: the model library of each built for the nominal effects, its entry points timed from C
(benchmarks/rhs_timer.c, no Python in the process) at the scene's start state, old and new alternating.

    python3 benchmarks/rhs_cost.py                  # N = 6, 12, 20 against the commit before (baseline.BEFORE_FUSED_RHS)
    python3 benchmarks/rhs_cost.py --quick          # N = 6, fewer calls (CI's smoke test)
    python3 benchmarks/rhs_cost.py --baseline none  # the code now alone

Per N and entry point: ns per call (the minimum over ``--rounds`` alternating rounds, each the best of 5 runs of
``--calls`` calls, fewer where a run would exceed 0.1 s), the ratio new/old, and the generated functions' instruction counts (the work of one call, from
each library's meta.json). "post" is the outputs and derived outputs of one stored state after the integration (4 a
call), against the outputs of one state inside it before. Results: benchmarks/results/rhs_cost[_quick].json, .md.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from baseline import BEFORE_FUSED_RHS, checkout, run_python  # noqa: E402
from md_report import Report  # noqa: E402
from casadi_model.codegen import LIBRARY_NAME, build_library  # noqa: E402
from casadi_model.separate import build_jacobian_library  # noqa: E402
from miura_fmu.runtime.library import CompiledModel  # noqa: E402
from miura_fmu.scenes import load_scene  # noqa: E402
from miura_fmu.simulate import initial_state  # noqa: E402

NS = (6, 12, 20)
#: the entry points timed; "post" (the outputs after the integration, per state) now against "outputs" (per state,
#: inside the integration) before
WHAT = ("rhs", "jac", "outputs", "post")
BEFORE = {"post": "outputs"}
#: what one call of each entry point evaluates (the instruction counts of meta.json that make it up)
WORK = {"rhs": ("dynamics",), "jac": ("dynamics", "inertia", "jacobian"), "outputs": ("outputs",), "post": ("post",)}
WORK_BEFORE = {"rhs": ("mass", "force", "power"), "jac": ("mass", "force", "power", "mass", "jacobian"),
               "outputs": ("outputs",), "post": ("outputs", "derived")}
BUILD = ("import sys; from casadi_model.codegen import build_library, build_jacobian_library; "
         "N, e = int(sys.argv[1]), tuple(e for e in sys.argv[2].split(',') if e); "
         "print(build_library(N, e)); print(build_jacobian_library(N, e))")
JACOBIAN_LIBRARY = "libmiura_jacobian.so"
#: the longest run of calls timed (s)
RUN_SECONDS = 0.1


def timer(folder: Path) -> Path:
    exe = folder / "rhs_timer"
    subprocess.run([shutil.which("cc") or "gcc", "-O2", "-o", str(exe), str(HERE / "rhs_timer.c"), "-ldl"], check=True)
    return exe


def time_call(exe: Path, libs: tuple[Path, Path], what: str, x, p, u, calls: int) -> float:
    """ns per call of ``what`` of the model library libs[0] (libs[1]: its Jacobian library)."""
    data = " ".join(repr(float(v)) for v in [*x, *p, *u])
    lib = libs[0] / LIBRARY_NAME
    separate = json.loads((libs[0] / "meta.json").read_text()).get("jacobian") == "separate"
    jac = [str(libs[1] / JACOBIAN_LIBRARY)] if what == "jac" and separate else []  # else linked in
    out = subprocess.run([str(exe), str(lib), what, str(len(x)), str(len(p)), str(len(u)), str(calls), "5", *jac],
                         input=data, capture_output=True, text=True, check=True).stdout.split()
    if out[1] != "0":
        raise RuntimeError(f"{lib} {what}: status {out[1]}")
    return float(out[0])


def instructions(folder: Path, parts) -> int:
    sizes = json.loads((folder / "meta.json").read_text())["instructions"]
    return sum(int(sizes[k]) for k in parts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 6 and fewer calls")
    ap.add_argument("--baseline", default=BEFORE_FUSED_RHS, help="the commit to compare with, or none")
    ap.add_argument("--rounds", type=int, default=5, help="alternating rounds (the minimum is kept)")
    ap.add_argument("--calls", type=int, default=None, help="calls per run (default 20000, --quick 2000)")
    args = ap.parse_args()
    Ns = (6,) if args.quick else NS
    calls = args.calls or (2000 if args.quick else 20000)
    rounds = 2 if args.quick else args.rounds
    rep = Report()
    work = Path(tempfile.mkdtemp(prefix="miura-rhs-cost-"))
    exe = timer(work)
    tree = None if args.baseline.lower() == "none" else checkout(args.baseline)
    base = load_scene("paper-nominal")
    rows = []
    rep.say(f"# One call of the model library's entry points: now against {args.baseline}\n")
    rep.say(f"`python3 benchmarks/rhs_cost.py{' --quick' if args.quick else ''}`: {calls} calls a run (fewer where a run "
            f"would exceed {RUN_SECONDS} s), best of 5 runs, "
            f"minimum over {rounds} alternating rounds; paper-nominal's effects, its start state.\n")
    rep.say("| N | DOF | call | before (ns) | now (ns) | now / before | instructions before | instructions now |")
    rep.say("|---:|---:|---|---:|---:|---:|---:|---:|")
    for N in Ns:
        sc = base.with_overrides({"N": N})
        new = (build_library(N, sc.effects), build_jacobian_library(N, sc.effects))
        model = CompiledModel.load(new[0])
        x = initial_state(sc, model)
        x[model.n_dof:2 * model.n_dof] = 0.5  # moving: the Coriolis terms count
        p = np.array(sc.params.values_for(model.param_names))
        u = np.zeros(model.n_input)
        old = None
        if tree is not None:
            old = tuple(Path(v) for v in run_python(tree, BUILD, str(N), ",".join(sc.effects)).strip().splitlines()[-2:])
            old_params = json.loads((old[0] / "meta.json").read_text())["param_names"]
            if list(old_params) != list(model.param_names):
                raise RuntimeError(f"the baseline's parameters differ: {old_params} against {model.param_names}")
        for what in WHAT:
            best = {"new": np.inf, "old": np.inf}
            # calls per run: ``calls``, fewer where one run would take over RUN_SECONDS (the Jacobians at N >= 12)
            ns = time_call(exe, new, what, x, p, u, 20)
            n_calls = int(max(20, min(calls, RUN_SECONDS * 1e9 / ns)))
            for _ in range(rounds):
                for tag, folder in (("old", old), ("new", new)):
                    if folder is not None:
                        call = BEFORE.get(what, what) if tag == "old" else what
                        best[tag] = min(best[tag], time_call(exe, folder, call, x, p, u, n_calls))
            row = {"N": N, "dof": model.n_dof, "call": what, "ns_new": best["new"],
                   "instructions_new": instructions(new[0], WORK[what]), "calls": n_calls, "rounds": rounds}
            if old is not None:
                row |= {"ns_old": best["old"], "ratio": best["new"] / best["old"],
                        "instructions_old": instructions(old[0], WORK_BEFORE[what])}
            rows.append(row)
            rep.say(f"| {N} | {model.n_dof} | {what} | {row.get('ns_old', float('nan')):.0f} | {row['ns_new']:.0f} | "
                    f"{row.get('ratio', float('nan')):.3f} | {row.get('instructions_old', '-')} | {row['instructions_new']} |")
    suffix = "_quick" if args.quick else ""
    out = HERE / "results" / f"rhs_cost{suffix}.json"
    out.write_text(json.dumps({"baseline": args.baseline, "rows": rows}, indent=1))
    rep.write(out.with_suffix(".md"))
    shutil.rmtree(work, ignore_errors=True)
    if tree is not None:
        shutil.rmtree(tree, ignore_errors=True)


if __name__ == "__main__":
    main()
