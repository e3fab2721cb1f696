"""What the damping design costs, against brute force and against one simulation, from one run.

    python3 benchmarks/design_benchmark.py [--quick] [--skip-per-half-cell]

Measures on paper-nominal (N = 6; ``--quick``: N = 1 and a 1 s horizon, the smoke test CI runs):

- the 91-point brute-force sweep `miura sweep --grid c0=0.005:0.05:91 --workers 1` (in process);
- `optimize_damping` with one uniform c0 (default overshoot limit 0.1 mm), to IPOPT success;
- `optimize_damping --per-half-cell` (2N dampers), to IPOPT's status;
- one gradient of J and the KS overshoot aggregate with 2N dampers (adjoint), against one
  simulate() of the horizon (compiled DOPRI5, dense output) and one CVODES evaluation of J;
- a 3-scenario robust per-half-cell design (lambda in {2e3, 2e4, 2e5}, worst case) if asked (--robust).

Without ``--quick`` it also redraws the figures of docs/damping-design.md: damping-sweep.png (the
brute-force sweep beside J and x-hat on the NLP's grid, with the optima under three overshoot
limits) and damping-per-half-cell.png.

The model caches are warmed first; their build times are reported apart. Times are wall seconds on
this machine; work counts (integrations, adjoint gradients, IPOPT iterations, RHS evaluations) are
printed beside them. Results: benchmarks/results/design_benchmark[_quick].json and .md.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from miura_fmu.studies.design.optimize import (DesignSettings, design_model, objective_curve, optimize_damping,  # noqa: E402
                                 problem_for_scene)
from miura_fmu.overrides import jsonable  # noqa: E402
from miura_fmu.scenes import load_scene  # noqa: E402
from miura_fmu.simulate import model_library, simulate  # noqa: E402
from miura_fmu.studies.design.cli import XHAT_MAX_DEFAULT, plot_design_sweep, plot_per_half_cell  # noqa: E402
from miura_fmu.studies.sweep import sweep  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
FIGURES = ROOT / "docs" / "figures"
#: the overshoot limits (m) of the optima marked on damping-sweep.png: the default, one just below the
#: x-hat where Ts,x is fastest (2.34 mm at c0 = 21 paper units), none
SWEEP_FIGURE_LIMITS = {"x^ <= 0.1 mm": XHAT_MAX_DEFAULT, "x^ <= 2.4 mm": 2.4e-3, "no limit": None}


def timed(f, *a, **kw):
    t0 = time.perf_counter()
    out = f(*a, **kw)
    return out, time.perf_counter() - t0


def sweep_figure(scene, rows: list[dict], grid, base: dict, path: Path) -> None:
    """damping-sweep.png: the brute-force `rows` over `grid`, J and x-hat of the NLP over the same
    grid, and the uniform optima under SWEEP_FIGURE_LIMITS."""
    optima = {label: optimize_damping(scene, DesignSettings(**{**base, "xhat_max": lim})).c0
              for label, lim in SWEEP_FIGURE_LIMITS.items()}
    curve = objective_curve(scene, grid, DesignSettings(**base))
    plot_design_sweep(sorted(rows, key=lambda r: r["c0"]), curve, optima, path, xhat_max=base.get("xhat_max"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 1, 1 s horizon, 11-point sweep (a smoke test)")
    ap.add_argument("--skip-per-half-cell", action="store_true", help="leave out the per-half-cell design")
    ap.add_argument("--robust", action="store_true", help="also the 3-scenario robust per-half-cell design")
    args = ap.parse_args(argv)
    scene = load_scene("paper-nominal")
    if args.quick:
        scene = scene.with_overrides({"N": 1, "t_end": 2.0})
        base = dict(horizon=1.0, intervals=100, xhat_max=XHAT_MAX_DEFAULT)
        grid = np.linspace(0.0005, 0.005, 11)
    else:
        base = dict(xhat_max=XHAT_MAX_DEFAULT)
        grid = np.linspace(0.005, 0.05, 91)
    N = scene.params.N
    rows: dict = {"machine": f"{platform.machine()}, {platform.python_version()}", "N": N, "quick": args.quick}

    # -- warm the caches (reported apart) ---------------------------------------------------------
    _, t_model = timed(model_library, N, scene.effects)
    _, t_model_phc = timed(model_library, N, scene.effects, ("c0",))
    _, t_deriv = timed(design_model, N, scene.effects)
    rows["build_seconds"] = {"model": t_model, "model_per_half_cell": t_model_phc, "derivatives": t_deriv}

    # -- brute force ------------------------------------------------------------------------------
    res, t_sweep = timed(sweep, scene, {"c0": list(grid)}, workers=1, progress=False)
    ok = [r for r in res.rows if r.get("status") == "success"]
    best = min(ok, key=lambda r: r["settling_time_x"])
    rows["sweep"] = {"points": len(grid), "seconds": t_sweep, "best_c0": best["c0"], "best_Ts_x": best["settling_time_x"]}

    # -- one simulation, one objective, one gradient ------------------------------------------------
    h = base.get("horizon", 3.0)
    sim = simulate(scene.with_overrides({"t_end": h}))
    prob = problem_for_scene(scene, DesignSettings(**base, per_half_cell=True))
    rng = np.random.default_rng(1)
    w_uniform = prob.w_of(0.02 if not args.quick else 0.003)
    w_random = prob.w_of(rng.uniform(0.005, 0.04, 2 * N) if not args.quick else rng.uniform(0.001, 0.005, 2 * N))
    prob.gradient(w_uniform)  # CasADi builds its adjoint functions on first use
    evals = {}
    for label, w in (("uniform", w_uniform), ("non-uniform", w_random)):
        _, t_J = timed(prob.fg, w)
        _, t_g = timed(prob.gradient, w)
        evals[label] = {"J_seconds": t_J, "gradient_seconds": t_g}
    rows["one_evaluation"] = {"simulate_seconds": sim.wall_time, "simulate_rhs": sim.stats["rhs_evaluations"],
                              "simulate_steps": sim.stats["steps"], **evals, "dampers": 2 * N}

    # -- designs ----------------------------------------------------------------------------------
    r1, t1 = timed(optimize_damping, scene, DesignSettings(**base))
    rows["uniform"] = {"seconds": t1, "status": r1.status, "iterations": r1.iterations, "c0": r1.c0,
                       "objective": r1.objective, **{k: r1.stats[k] for k in ("integrations", "gradients",
                                                                              "integration_seconds", "gradient_seconds")}}
    if not args.skip_per_half_cell:
        r2, t2 = timed(optimize_damping, scene, DesignSettings(**base, per_half_cell=True))
        if not args.quick:
            plot_per_half_cell(scene, r1, r2, FIGURES / "damping-per-half-cell.png")
        rows["per_half_cell"] = {"seconds": t2, "status": r2.status, "iterations": r2.iterations, "c": list(r2.c),
                                 "objective": r2.objective, "active": r2.active,
                                 **{k: r2.stats[k] for k in ("integrations", "gradients", "integration_seconds",
                                                             "gradient_seconds")}}
    if args.robust:
        scen = ({"lambda": 2e3}, {"lambda": 2e4}, {"lambda": 2e5})
        r3, t3 = timed(optimize_damping, scene, DesignSettings(**base, per_half_cell=True, scenarios=scen))
        rows["robust"] = {"seconds": t3, "status": r3.status, "iterations": r3.iterations, "c": list(r3.c),
                          "objective": r3.objective, "scenario_objectives": r3.stats["scenario_objectives"],
                          **{k: r3.stats[k] for k in ("integrations", "gradients", "integration_seconds",
                                                      "gradient_seconds")}}
    if not args.quick:  # after the measurements: the figures of docs/damping-design.md
        sweep_figure(scene, res.rows, grid, base, FIGURES / "damping-sweep.png")
    # -- ratios -----------------------------------------------------------------------------------
    sw = rows["sweep"]["seconds"]
    ratios = {"uniform / sweep": t1 / sw,
              "gradient (2N dampers, uniform point) / simulate()": evals["uniform"]["gradient_seconds"] / sim.wall_time,
              "gradient (2N dampers, non-uniform point) / simulate()": evals["non-uniform"]["gradient_seconds"] / sim.wall_time}
    if "per_half_cell" in rows:
        ratios["per-half-cell / sweep"] = rows["per_half_cell"]["seconds"] / sw
    if "robust" in rows and "per_half_cell" in rows:
        ratios["robust (3 scenarios) / per-half-cell"] = rows["robust"]["seconds"] / rows["per_half_cell"]["seconds"]
    rows["ratios"] = ratios
    RESULTS.mkdir(parents=True, exist_ok=True)
    opts = sim.scene.solver
    sim_method = f"{opts.method} rtol {opts.rtol:g}" + (", dense" if opts.dense and opts.method != "cvode" else "")
    stem = "design_benchmark_quick" if args.quick else "design_benchmark"
    (RESULTS / f"{stem}.json").write_text(json.dumps(jsonable(rows), indent=1))
    lines = [f"# Damping design benchmark ({rows['machine']}, N = {N}{', quick' if args.quick else ''})", "",
             "| run | wall (s) | work |", "|---|---:|---|",
             f"| brute-force sweep, {len(grid)} uniform c0, 1 worker | {sw:.2f} | best Ts,x {best['settling_time_x']:.4f} s at c0 = {best['c0']:.4g} |",
             f"| simulate() of the {h:g} s horizon ({sim_method}) | {sim.wall_time:.4f} | {sim.stats['steps']} steps, {sim.stats['rhs_evaluations']} RHS |"]
    for label, e in evals.items():
        lines.append(f"| J by CVODES ({label} damping) | {e['J_seconds']:.4f} | one forward integration |")
        lines.append(f"| J, KS and their gradients, {2 * N} dampers ({label}) | {e['gradient_seconds']:.4f} | one forward + one adjoint pass |")
    u = rows["uniform"]
    lines.append(f"| uniform c0 design | {t1:.2f} | {u['status']}, {u['iterations']} iterations, {u['integrations']} integrations, "
                 f"{u['gradients']} gradients ({u['gradient_seconds']:.2f} s) |")
    if "per_half_cell" in rows:
        p = rows["per_half_cell"]
        lines.append(f"| per-half-cell design, {2 * N} dampers | {p['seconds']:.2f} | {p['status']}, {p['iterations']} iterations, "
                     f"{p['integrations']} integrations, {p['gradients']} gradients ({p['gradient_seconds']:.2f} s) |")
    if "robust" in rows:
        p = rows["robust"]
        lines.append(f"| robust per-half-cell design, 3 scenarios (lambda 2e3, 2e4, 2e5; worst case) | {p['seconds']:.2f} | "
                     f"{p['status']}, {p['iterations']} iterations, {p['integrations']} x 3 integrations, "
                     f"{p['gradients']} x 3 gradients |")
    lines += ["", "| ratio | value |", "|---|---:|"] + [f"| {k} | {v:.2f} |" for k, v in ratios.items()]
    lines += ["", f"Builds (cold or cached, apart): model {t_model:.1f} s, per-half-cell model {t_model_phc:.1f} s, "
              f"derivatives {t_deriv:.1f} s."]
    (RESULTS / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
