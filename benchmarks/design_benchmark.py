"""What the damping design costs, against brute force and against one simulation, from one run.

    python3 benchmarks/design_benchmark.py [--quick] [--skip-per-half-cell] [--robust] [--large]
                                           [--solver auto] [--compare casadi|none]

Measures on paper-nominal (N = 6; ``--quick``: N = 1 and a 1 s horizon, the smoke test CI runs):

- the 91-point brute-force sweep `miura sweep --grid c0=0.005:0.05:91 --workers 1` (in process);
- `optimize_damping` with one uniform c0 (default overshoot limit 0.1 mm), to IPOPT success;
- `optimize_damping --per-half-cell` (2N dampers), to IPOPT's status;
- one gradient of J and the KS overshoot aggregate with 2N dampers against one forward evaluation of J
  at the same point and tolerances, at a uniform point, a random one and the per-half-cell optimum, for
  the designs' solver and for ``--compare`` (default the former path, CVODES through CasADi), with the
  compiled run's work (forward and backward seconds, adjoint products); each timed GRADIENT_REPEATS
  times in turn, the best of each the figure, the ratio of the medians beside it;
- the per-half-cell optimum's J recomputed by simulate() (0.1 ms, Simpson);
- with ``--robust``: the robust per-half-cell designs over lambda = 2e3 and 2e5, and over 2e3, 2e4, 2e5
  (worst case), with their IPOPT iterations;
- with ``--large``: N = 12, its 91-point sweep, its uniform and its per-half-cell design (24 dampers).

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
from miura_fmu.reference import BAND_X, BAND_Y  # noqa: E402
from dataclasses import replace  # noqa: E402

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


def j_by_simulate(scene, c, horizon: float, x_f: float, y_f: float) -> float:
    """J of damping c by simulate()'s tip history (0.1 ms, rtol 1e-11) and Simpson's rule: the
    objective recomputed independently of the design's integration."""
    sc = scene.with_overrides({"c0": [float(v) for v in c], "t_end": horizon, "dt_out": 1e-4})
    sim = simulate(replace(sc, solver=replace(sc.solver, rtol=1e-11, atol=1e-13)))
    f = sim.t * ((sim.tip_x - x_f) ** 2 / BAND_X ** 2 + (sim.tip_y - y_f) ** 2 / BAND_Y ** 2)
    dt = sim.t[1] - sim.t[0]
    return float(dt / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum()))


#: timings of one J and one gradient, interleaved; the best of each is the figure (tens of milliseconds, where
#: this machine's one-shot times scatter by 20%)
GRADIENT_REPEATS = 5


def gradient_row(prob, w, repeats: int = GRADIENT_REPEATS) -> dict:
    """One forward evaluation of J (and the limits) and one gradient of J and KS at w, each timed alone,
    ``repeats`` times in turn (the best of each, the median beside it); the work counts of one gradient."""
    t_J, t_g = [], []
    for _ in range(repeats):
        prob.fg(w * (1 + 1e-9))  # elsewhere: the next evaluation runs
        t_J.append(timed(prob.fg, w)[1])
        prob.fg(w * (1 + 1e-9))
        work0 = dict(getattr(prob.integrator, "work", {}))
        g, t = timed(prob.gradient, w)
        t_g.append(t)
        work = {k: v - work0.get(k, 0) for k, v in getattr(prob.integrator, "work", {}).items()}
    return {"J_seconds": min(t_J), "gradient_seconds": min(t_g), "ratio": min(t_g) / min(t_J),
            "median_ratio": float(np.median(t_g) / np.median(t_J)), "repeats": repeats, "J": g["J"], "work": work}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 1, 1 s horizon, 11-point sweep (a smoke test)")
    ap.add_argument("--skip-per-half-cell", action="store_true", help="leave out the per-half-cell design")
    ap.add_argument("--robust", action="store_true",
                    help="also the robust per-half-cell designs over lambda = 2e3 and 2e5, and over 2e3, 2e4, 2e5")
    ap.add_argument("--large", action="store_true", help="also N = 12: the 91-point sweep and the per-half-cell design")
    ap.add_argument("--solver", default="auto", help="DesignSettings.solver of the designs (default auto)")
    ap.add_argument("--compare", default="casadi", help="a solver whose gradients are measured beside (default casadi; "
                    "'none': no comparison)")
    args = ap.parse_args(argv)
    scene = load_scene("paper-nominal")
    if args.quick:
        scene = scene.with_overrides({"N": 1, "t_end": 2.0})
        base = dict(horizon=1.0, intervals=100, xhat_max=XHAT_MAX_DEFAULT, solver=args.solver)
        grid = np.linspace(0.0005, 0.005, 11)
    else:
        base = dict(xhat_max=XHAT_MAX_DEFAULT, solver=args.solver)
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

    # -- designs ----------------------------------------------------------------------------------
    r1, t1 = timed(optimize_damping, scene, DesignSettings(**base))
    rows["uniform"] = {"seconds": t1, "status": r1.status, "iterations": r1.iterations, "c0": r1.c0, "solver": r1.stats["solver"],
                       "objective": r1.objective, **{k: r1.stats[k] for k in ("integrations", "gradients",
                                                                              "integration_seconds", "gradient_seconds")}}
    r2 = None
    if not args.skip_per_half_cell:
        r2, t2 = timed(optimize_damping, scene, DesignSettings(**base, per_half_cell=True))
        if not args.quick:
            plot_per_half_cell(scene, r1, r2, FIGURES / "damping-per-half-cell.png")
        rows["per_half_cell"] = {"seconds": t2, "status": r2.status, "iterations": r2.iterations, "c": list(r2.c),
                                 "objective": r2.objective, "active": r2.active, "work": r2.stats.get("work"),
                                 "objective_by_simulate": j_by_simulate(scene, r2.c, r2.settings.horizon, r2.x_final,
                                                                        r2.y_final),
                                 **{k: r2.stats[k] for k in ("integrations", "gradients", "integration_seconds",
                                                             "gradient_seconds")}}

    # -- one objective, one gradient, at three points; the former path beside ------------------------
    rng = np.random.default_rng(1)
    points = {"uniform": np.full(2 * N, 0.02 if not args.quick else 0.003),
              "random": rng.uniform(0.005, 0.04, 2 * N) if not args.quick else rng.uniform(0.001, 0.005, 2 * N)}
    if r2 is not None:
        points["per-half-cell optimum"] = r2.c
    rows["gradients"] = {}
    for solver in [args.solver] + ([args.compare] if args.compare != "none" else []):
        prob = problem_for_scene(scene, DesignSettings(**{**base, "solver": solver}, per_half_cell=True))
        prob.gradient(prob.w_of(points["uniform"]))  # CasADi builds its adjoint functions on first use
        rows["gradients"][prob.solver] = {label: gradient_row(prob, prob.w_of(c)) for label, c in points.items()}
    h = base.get("horizon", 3.0)
    sim = simulate(scene.with_overrides({"t_end": h}))
    rows["simulate"] = {"seconds": sim.wall_time, "rhs": sim.stats["rhs_evaluations"], "steps": sim.stats["steps"]}

    if args.robust:
        for label, scen in (("robust, lambda 2e3 and 2e5", ({"lambda": 2e3}, {"lambda": 2e5})),
                            ("robust, lambda 2e3, 2e4, 2e5", ({"lambda": 2e3}, {"lambda": 2e4}, {"lambda": 2e5}))):
            r3, t3 = timed(optimize_damping, scene, DesignSettings(**base, per_half_cell=True, scenarios=scen))
            rows[label] = {"seconds": t3, "status": r3.status, "iterations": r3.iterations, "c": list(r3.c),
                           "objective": r3.objective, "scenario_objectives": r3.stats["scenario_objectives"],
                           "scenarios": len(scen), **{k: r3.stats[k] for k in ("integrations", "gradients",
                                                                               "integration_seconds", "gradient_seconds")}}
    if args.large and not args.quick:
        big = scene.with_overrides({"N": 12})
        design_model(12, big.effects)
        model_library(12, big.effects)
        model_library(12, big.effects, ("c0",))
        res12, t_sw12 = timed(sweep, big, {"c0": list(grid)}, workers=1, progress=False)
        r12u, t12u = timed(optimize_damping, big, DesignSettings(**base))
        r12, t12 = timed(optimize_damping, big, DesignSettings(**base, per_half_cell=True))
        rows["N = 12"] = {"sweep_seconds": t_sw12, "uniform_seconds": t12u, "uniform_objective": r12u.objective,
                          "per_half_cell_seconds": t12, "status": r12.status, "iterations": r12.iterations,
                          "objective": r12.objective, "c": list(r12.c),
                          "objective_by_simulate": j_by_simulate(big, r12.c, r12.settings.horizon, r12.x_final, r12.y_final)}
    if not args.quick:  # after the measurements: the figures of docs/damping-design.md
        sweep_figure(scene, res.rows, grid, base, FIGURES / "damping-sweep.png")
    return report(rows, args, scene, grid, best, t_model, t_model_phc, t_deriv)


def report(rows: dict, args, scene, grid, best, t_model, t_model_phc, t_deriv) -> int:
    """The ratios against the runs of the same run, and the tables of benchmarks/results/design_benchmark.md."""
    N = scene.params.N
    sw, t1 = rows["sweep"]["seconds"], rows["uniform"]["seconds"]
    ratios = {"uniform / sweep": t1 / sw}
    for solver, g in rows["gradients"].items():
        for label, e in g.items():
            ratios[f"gradient / J, {2 * N} dampers, {label} ({solver})"] = e["ratio"]
    if "per_half_cell" in rows:
        ratios["per-half-cell / sweep"] = rows["per_half_cell"]["seconds"] / sw
    for label in ("robust, lambda 2e3 and 2e5", "robust, lambda 2e3, 2e4, 2e5"):
        if label in rows and "per_half_cell" in rows:
            ratios[f"{label} / per-half-cell"] = rows[label]["seconds"] / rows["per_half_cell"]["seconds"]
    if "N = 12" in rows:
        ratios["N = 12 per-half-cell / its sweep"] = rows["N = 12"]["per_half_cell_seconds"] / rows["N = 12"]["sweep_seconds"]
    rows["ratios"] = ratios
    RESULTS.mkdir(parents=True, exist_ok=True)
    stem = "design_benchmark_quick" if args.quick else "design_benchmark"
    (RESULTS / f"{stem}.json").write_text(json.dumps(jsonable(rows), indent=1))
    lines = [f"# Damping design benchmark ({rows['machine']}, N = {N}{', quick' if args.quick else ''}; designs by "
             f"solver {rows['uniform']['solver']})", "",
             "| run | wall (s) | work |", "|---|---:|---|",
             f"| brute-force sweep, {len(grid)} uniform c0, 1 worker | {sw:.2f} | best Ts,x {best['settling_time_x']:.4f} s "
             f"at c0 = {best['c0']:.4g} |",
             f"| simulate() of the horizon | {rows['simulate']['seconds']:.4f} | {rows['simulate']['steps']} steps, "
             f"{rows['simulate']['rhs']} RHS |"]
    for solver, g in rows["gradients"].items():
        for label, e in g.items():
            w = e["work"]
            work = (f"; forward {w['steps']} steps, {w['forward_seconds']:.4f} s; backward {w.get('backward_steps', '-')} "
                    f"steps, {w['backward_seconds']:.4f} s, {w['adjoint_products']} adjoint products"
                    if w.get("backward_runs") else "")
            lines.append(f"| J ({solver}, {label}) | {e['J_seconds']:.4f} | one forward run |")
            lines.append(f"| J, KS and their gradients, {2 * N} dampers ({solver}, {label}) | {e['gradient_seconds']:.4f} | "
                         f"{e['ratio']:.2f}x J (best of {e['repeats']}; medians {e['median_ratio']:.2f}x){work} |")
    u = rows["uniform"]
    lines.append(f"| uniform c0 design | {t1:.2f} | {u['status']}, {u['iterations']} iterations, {u['integrations']} integrations, "
                 f"{u['gradients']} gradients ({u['gradient_seconds']:.2f} s) |")
    if "per_half_cell" in rows:
        p = rows["per_half_cell"]
        lines.append(f"| per-half-cell design, {2 * N} dampers | {p['seconds']:.2f} | {p['status']}, {p['iterations']} iterations, "
                     f"{p['integrations']} integrations, {p['gradients']} gradients ({p['gradient_seconds']:.2f} s); J "
                     f"{p['objective']:.5f}, by simulate {p['objective_by_simulate']:.5f} |")
    for label in ("robust, lambda 2e3 and 2e5", "robust, lambda 2e3, 2e4, 2e5"):
        if label in rows:
            p = rows[label]
            lines.append(f"| {label} (worst case, per half-cell) | {p['seconds']:.2f} | {p['status']}, {p['iterations']} "
                         f"iterations, worst J {p['objective']:.4f}, {p['integrations']} x {p['scenarios']} integrations |")
    if "N = 12" in rows:
        p = rows["N = 12"]
        lines += [f"| N = 12: brute-force sweep, {len(grid)} uniform c0, 1 worker | {p['sweep_seconds']:.2f} | |",
                  f"| N = 12: uniform c0 design | {p['uniform_seconds']:.2f} | J {p['uniform_objective']:.4f} |",
                  f"| N = 12: per-half-cell design, 24 dampers | {p['per_half_cell_seconds']:.2f} | {p['status']}, "
                  f"{p['iterations']} iterations, J {p['objective']:.4f}, by simulate {p['objective_by_simulate']:.4f} |"]
    lines += ["", "| ratio | value |", "|---|---:|"] + [f"| {k} | {v:.2f} |" for k, v in ratios.items()]
    lines += ["", f"Builds (cold or cached, apart): model {t_model:.1f} s, per-half-cell model {t_model_phc:.1f} s, "
              f"derivatives {t_deriv:.1f} s."]
    (RESULTS / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
