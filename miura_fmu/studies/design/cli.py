"""`miura optimize-damping`: optimal crease damping (miura_fmu.studies.design.optimize), checked by simulation.

    miura optimize-damping [SCENE] [--per-half-cell] [--vary NAME ...] [--bounds NAME=LO:HI ...]
                           [--scenario NAME=VALUE ...] [--robust worst|mean] [--workers W]
                           [--set NAME=VALUE ...] [--xhat-max M|none] [--horizon T] [--intervals K]
                           [--c-min C] [--c-max C] [--budget C] [--c0-start C] [--sweep a:b:n]
                           [--json] [--no-progress] [--ipopt-print L]

Prints the optimum as ``c0 = <value> N s/rad`` (and ``c0[i] = <value> N s/rad`` per half-cell,
``k = ...`` etc. for the other design variables), the IPOPT status, iterations and time, the
active bounds and limits, and the settling times Ts,x, Ts,y at the start and at the optimum,
simulated by `simulate` over the scene's t_end (a per-half-cell optimum runs as
``--set c0=[...]``, the model's per-half-cell build). ``--sweep`` adds a brute-force sweep of Ts,x
over uniform c0. IPOPT's iterations (objective, constraint violation, step, time) go to stderr as they
happen, one line each (``--no-progress``: none); stdout holds only the result (``--json``: one JSON
object). Exit codes: 0 solved, 1 IPOPT did not succeed, 2 bad input.
"""
from __future__ import annotations

import json

import numpy as np

from miura_fmu.studies.design.settings import DesignSettings
from miura_fmu.reference import BAND_X, CRITICAL_DAMPING_PAPER
from ...overrides import jsonable, parse_set

EXIT_OK, EXIT_FAILED = 0, 1
#: the command's overshoot limit unless --xhat-max says otherwise (m): 0.1 mm
XHAT_MAX_DEFAULT = 1e-4
#: the settings the command leaves at DesignSettings' defaults unless told
DEFAULTS = DesignSettings()
MM = 1e3          # m -> mm
PAPER_C0 = 1e3    # N s/rad -> the paper's kg mm/s (= 1e-3 N s/rad)
#: figures: where the optima's names stand (axes fraction, just above the plot), their colours,
#: and the time window of the tip histories (s)
OPTIMUM_LABEL_Y = 1.02
OPTIMA_COLORS = ("C3", "C2", "C4", "C5")
HISTORY_WINDOW = 2.0


def add_parser(sub) -> None:
    """Register `optimize-damping` on the subparsers of the `miura` command."""
    p = sub.add_parser("optimize-damping",
                       help="find the crease damping c0 (or one per half-cell) that settles the tip fastest (IPOPT)")
    p.add_argument("scene", nargs="?", default="paper-nominal", help="scene name (see `miura scenes`) or path to a .toml")
    p.add_argument("--per-half-cell", action="store_true", help="one c0 per half-cell (2N variables) instead of one")
    p.add_argument("--vary", action="append", default=[], metavar="NAME",
                   help="design variable: c0 (always), k, mu, lambda; repeatable (co-design)")
    p.add_argument("--bounds", action="append", default=[], metavar="NAME=LO:HI",
                   help="bounds of a design variable (SI); repeatable")
    p.add_argument("--base-force-max", type=float, metavar="F",
                   help="limit of the peak force the tube exerts on its base during deployment (N)")
    p.add_argument("--frequency-min", type=float, metavar="F",
                   help="lower limit of the deployed tube's first natural frequency (Hz)")
    p.add_argument("--scenario", action="append", default=[], metavar="NAME=VALUE[,NAME=VALUE]",
                   help="a parameter set the design must serve (repeatable): robust design over the scenarios")
    p.add_argument("--robust", choices=("worst", "mean"), default="worst",
                   help="with --scenario: minimise the worst-case (default) or the mean objective")
    p.add_argument("--workers", type=int, metavar="W",
                   help="with --scenario: processes the scenarios run in (default: one per scenario up to the "
                        "cores; 1: all in this one)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a scene parameter (SI units, angles in rad); repeatable")
    p.add_argument("--xhat-max", default=f"{XHAT_MAX_DEFAULT:g}", metavar="M|none",
                   help="overshoot limit x_tip(t_k) - x_f <= M (m) at the grid times; `none` for no limit "
                        f"(default {XHAT_MAX_DEFAULT:g})")
    p.add_argument("--horizon", type=float, default=DEFAULTS.horizon, metavar="T",
                   help=f"horizon of the objective (s, default {DEFAULTS.horizon:g})")
    p.add_argument("--intervals", type=int, default=DEFAULTS.intervals, metavar="K",
                   help=f"grid of the overshoot limit (default {DEFAULTS.intervals})")
    p.add_argument("--c-min", type=float, default=DEFAULTS.c_min, metavar="C",
                   help=f"lower bound of every c0 (N s/rad, default {DEFAULTS.c_min:g})")
    p.add_argument("--c-max", type=float, default=DEFAULTS.c_max, metavar="C",
                   help=f"upper bound of every c0 (N s/rad, default {DEFAULTS.c_max:g})")
    p.add_argument("--budget", type=float, metavar="C", help="with --per-half-cell: sum_i c0_i <= 2N C (N s/rad)")
    p.add_argument("--c0-start", type=float, metavar="C", help="start value (default: the best of a coarse sweep of J)")
    p.add_argument("--sweep", metavar="a:b:n", help="also simulate n uniform c0 in [a, b] and report the Ts,x minimum")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--no-progress", action="store_true", help="no iteration lines on stderr")
    p.add_argument("--ipopt-print", type=int, default=DEFAULTS.print_level, metavar="L",
                   help=f"IPOPT print_level (default {DEFAULTS.print_level})")
    p.set_defaults(func=cli_optimize_damping)


def _xhat(text: str):
    if text.strip().lower() in ("none", "off", "inf"):
        return None
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"--xhat-max: {text!r} is not a number of metres or `none`") from None


def _sweep_spec(text: str) -> np.ndarray:
    parts = text.split(":")
    try:
        a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
    except (ValueError, IndexError):
        raise ValueError(f"--sweep expects a:b:n (c0 from a to b N s/rad, n points), got {text!r}") from None
    if len(parts) != 3 or not (0 <= a < b and n >= 2):
        raise ValueError(f"--sweep {text!r} is invalid: it needs 0 <= a < b and n >= 2")
    return np.linspace(a, b, n)


def _bounds(items) -> dict:
    """``["k=0.01:0.05"]`` -> {"k": (0.01, 0.05)}; a name given twice is an error."""
    out = {}
    for item in items:
        name, sep, spec = item.partition("=")
        name = name.strip()
        lo, sep2, hi = spec.partition(":")
        if name in out:
            raise ValueError(f"--bounds {item}: `{name}` is given twice")
        try:
            if not (sep and sep2):
                raise ValueError
            out[name] = (float(lo), float(hi))
        except ValueError:
            raise ValueError(f"--bounds expects NAME=LO:HI (SI units), e.g. --bounds k=0.01:0.05, got {item!r}") from None
    return out


def _scenarios(items) -> tuple:
    out = []
    for item in items:
        parts, depth, cur = [], 0, ""
        for ch in item:  # split on commas outside [...] lists
            depth += ch == "["
            depth -= ch == "]"
            if ch == "," and depth == 0:
                parts.append(cur)
                cur = ""
            else:
                cur += ch
        parts.append(cur)
        out.append(tuple(parse_set([p.strip() for p in parts if p.strip()], option="--scenario").items()))
    return tuple(out)


def settling(scene, c, values: dict | None = None) -> dict:
    """Indexes of ``scene`` with damping ``c`` (one value, or 2N: ``--set c0=[...]``) and other design
    values, over its t_end, by simulate()."""
    from ...simulate import simulate  # lazy: this module builds `miura --help`'s parser

    c = np.atleast_1d(np.asarray(c, dtype=float))
    over = dict(values or {})
    over["c0"] = float(c[0]) if np.ptp(c) == 0 else [float(v) for v in c]
    r = simulate(scene.with_overrides(over))
    out = dict(r.indexes)
    out["how"] = "simulate (per-half-cell build)" if isinstance(over["c0"], list) else "simulate"
    out["status"] = "success" if r.success else r.message
    out["rhs_evaluations"] = r.stats["rhs_evaluations"]
    return out


def brute_force_sweep(scene, c0_values) -> list[dict]:
    from ...simulate import simulate  # lazy: this module builds `miura --help`'s parser

    rows = []
    for c0 in c0_values:
        r = simulate(scene.with_overrides({"c0": float(c0)}))
        rows.append({"c0": float(c0), **{k: r.indexes[k] for k in ("settling_time_x", "settling_time_y", "overshoot_x")},
                     "status": "success" if r.success else r.message})
    return rows


def run(scene, settings, sweep=None, progress: bool = False) -> dict:
    """Optimize, verify by simulation, optionally sweep; everything the command prints. `progress`: IPOPT's
    iterations on stderr."""
    # lazy: optimize imports casadi; this module builds `miura --help`'s parser
    from miura_fmu.studies.design.optimize import optimize_damping
    from ...simulate import simulate

    first = simulate(scene)  # the settled state of the scene (the equilibrium search starts there)
    if not first.success:
        raise RuntimeError(f"the scene's own simulation failed: {first.message}")
    res = optimize_damping(scene, settings, q_final_guess=first.theta[-1], progress=progress)
    out = {"result": res, "before": settling(scene, res.c_start), "after": settling(scene, res.c, res.values),
           "scene_c0": scene.params.c0, "sweep": None}
    if sweep is not None:
        rows = brute_force_sweep(scene, sweep)
        ok = [r for r in rows if r["status"] == "success"]
        best = min(ok, key=lambda r: r["settling_time_x"]) if ok else None
        out["sweep"] = {"rows": rows, "best": best,
                        "spacing": float(sweep[1] - sweep[0]) if len(sweep) > 1 else float("nan")}
    return out


def cli_optimize_damping(args) -> int:
    """The `miura optimize-damping` handler: 0 solved, 1 IPOPT did not succeed (bad input: exit 2 in cli.main)."""
    from ...scenes import load_scene  # lazy: this module builds `miura --help`'s parser

    settings = DesignSettings(horizon=args.horizon, intervals=args.intervals, per_half_cell=args.per_half_cell,
                              xhat_max=_xhat(args.xhat_max), c_min=args.c_min, c_max=args.c_max,
                              budget=args.budget, c0_start=args.c0_start, print_level=args.ipopt_print,
                              vary=tuple(args.vary), bounds=tuple(_bounds(args.bounds).items()),
                              scenarios=_scenarios(args.scenario), robust=args.robust, workers=args.workers,
                              base_force_max=args.base_force_max, frequency_min=args.frequency_min)
    sweep = _sweep_spec(args.sweep) if args.sweep else None
    scene = load_scene(args.scene)
    if args.set:
        scene = scene.with_overrides(parse_set(args.set))
    if settings.horizon > scene.t_end:
        raise ValueError(f"--horizon {settings.horizon} s is longer than the scene's t_end = {scene.t_end} s")
    out = run(scene, settings, sweep, progress=not args.no_progress)
    res = out["result"]
    if args.json:
        doc = {"scene": scene.name, "N": scene.params.N, **res.summary(),
               "settling_before": out["before"], "settling_after": out["after"], "sweep": out["sweep"]}
        print(json.dumps(jsonable(doc), indent=1))
    else:
        s = res.settings
        lim = "none" if s.xhat_max is None else f"{s.xhat_max * MM:g} mm"
        print(f"scene {scene.name}: N = {scene.params.N}, horizon {s.horizon:g} s, overshoot limit {lim}, "
              f"{'one c0 per half-cell' if s.per_half_cell else 'uniform c0'}"
              + (f", budget mean {s.budget:g} N s/rad" if s.budget is not None else ""))
        print(f"  IPOPT: {res.status}, {res.iterations} iterations, {res.wall_time:.1f} s "
              f"(setup {res.setup_time:.1f} s), {res.stats['n_eval_f']} objective evaluations")
        print(f"  objective J: {res.objective_start:.5g} s^2 at the start -> {res.objective:.5g} s^2"
              + (f" ({s.robust} of {len(s.scenarios)} scenarios)" if s.scenarios else ""))
        print(f"c0 = {res.c0:.6g} N s/rad")
        if s.per_half_cell:
            for i, v in enumerate(res.c, start=1):
                print(f"c0[{i}] = {v:.6g} N s/rad")
        for name, v in res.values.items():
            print(f"{name} = {v:.6g}")
        sets = " ".join(f"--set '{k}=[{', '.join(f'{x:.6g}' for x in v)}]'" if isinstance(v, list) else f"--set {k}={v:.6g}"
                        for k, v in res.overrides().items())
        own = "".join(f"--set {x} " for x in args.set if x.partition("=")[0].strip() not in res.overrides())
        print(f"  run it: miura simulate {scene.name} {own}{sets}")
        lim = res.stats.get("limits", {})
        print(f"  at the optimum: overshoot (KS) {lim.get('overshoot', float('nan')) * MM:.4f} mm"
              + (f", peak base force {lim['base force']:.4g} N (KS)" if "base force" in lim else "")
              + (f", first natural frequency {lim['frequency']:.4g} Hz" if "frequency" in lim else ""))
        print(f"  active at the optimum: {', '.join(res.active) or 'nothing (an interior optimum)'}")
        b, a = out["before"], out["after"]
        c0s = float(np.mean(res.c_start))
        print(f"  start  c0 = {c0s:.6g} N s/rad: Ts,x = {b['settling_time_x']:.4f} s, Ts,y = {b['settling_time_y']:.4f} s, "
              f"x^ = {b['overshoot_x'] * MM:.3f} mm")
        print(f"  optimum: Ts,x = {a['settling_time_x']:.4f} s, Ts,y = {a['settling_time_y']:.4f} s, "
              f"x^ = {a['overshoot_x'] * MM:.3f} mm  ({a['how']}, t_end = {scene.t_end:g} s)")
        if out["sweep"] is not None and out["sweep"]["best"] is not None:
            bst = out["sweep"]["best"]
            print(f"  brute-force sweep ({len(out['sweep']['rows'])} points, spacing {out['sweep']['spacing']:.4g}): "
                  f"fastest Ts,x = {bst['settling_time_x']:.4f} s at c0 = {bst['c0']:.6g} N s/rad")
    return EXIT_OK if res.success else EXIT_FAILED


def plot_design_sweep(rows: list[dict], curve: list[dict] | None, optima: dict, path, xhat_max=None) -> None:
    """Ts,x and Ts,y over uniform c0 (brute-force simulations), the objective J and the overshoot
    x^ (the NLP's discretization) below, with the optima marked ({label: c0}); c0 shown in paper
    units (1e-3 N s/rad)."""
    from ...plots import pyplot  # lazy: this module builds `miura --help`'s parser

    plt = pyplot()
    c = np.array([r["c0"] for r in rows]) * PAPER_C0
    fig, axes = plt.subplots(2 if curve else 1, 1, figsize=(7.5, 7 if curve else 4), sharex=True, squeeze=False)
    ax = axes[0, 0]
    ax.plot(c, [r["settling_time_x"] for r in rows], "o-", ms=3, label="Ts,x (simulated)")
    ax.plot(c, [r["settling_time_y"] for r in rows], "s-", ms=2.5, alpha=0.6, label="Ts,y (simulated)")
    for (label, v), col in zip(optima.items(), OPTIMA_COLORS):
        for a in axes[:, 0]:
            a.axvline(v * PAPER_C0, color=col, ls="--", lw=1.2)
        ax.text(v * PAPER_C0, OPTIMUM_LABEL_Y, f" {label}", color=col, rotation=90, va="bottom",
                ha="right", transform=ax.get_xaxis_transform(), fontsize=8)
    crit = CRITICAL_DAMPING_PAPER * PAPER_C0
    ax.axvline(crit, color="0.5", ls=":", lw=1)
    ax.text(crit, 0.02, f" critical, paper ({crit:g})", color="0.4", rotation=90, va="bottom", fontsize=8,
            transform=ax.get_xaxis_transform())
    ax.set_ylabel("settling time (s)")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    if curve:
        ax2 = axes[1, 0]
        cc = np.array([r["c0"] for r in curve]) * PAPER_C0
        ax2.plot(cc, [r["objective"] for r in curve], "k-", label="J (s$^2$)")
        ax2.set_ylabel("objective J (s$^2$)")
        ax2.grid(alpha=0.3)
        ax3 = ax2.twinx()
        ax3.plot(cc, [r["overshoot_x"] * MM for r in curve], "C1-", label="x^ on the grid (mm)")
        if xhat_max is not None:
            ax3.axhline(xhat_max * MM, color="C1", ls=":", lw=1)
        ax3.set_ylabel("overshoot x^ (mm)", color="C1")
        ax2.legend(loc="upper left", fontsize=8)
        ax3.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("c0 (paper units, 1e-3 N s/rad)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_per_half_cell(scene, uniform, per_half_cell, path) -> None:
    """The per-half-cell optimum as bars along the tube beside the uniform one (c0 in paper units,
    1e-3 N s/rad), and the two tip histories x_tip(t) - x_f simulated by simulate()."""
    # lazy: this module builds `miura --help`'s parser
    from ...plots import pyplot
    from ...simulate import simulate

    plt = pyplot()
    n2 = 2 * scene.params.N
    i = np.arange(1, n2 + 1)
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(7.5, 7))
    ax.bar(i - 0.2, np.full(n2, uniform.c0) * PAPER_C0, 0.4, label=f"uniform optimum (J = {uniform.objective:.3g} s$^2$)")
    ax.bar(i + 0.2, per_half_cell.c * PAPER_C0, 0.4, label=f"per-half-cell optimum (J = {per_half_cell.objective:.3g} s$^2$)")
    ax.set_xticks(i)
    ax.set_xlabel("half-cell i (1: fixed end, 2N: free end)")
    ax.set_ylabel("c0_i (paper units, 1e-3 N s/rad)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    for label, res, over in (("uniform", uniform, {"c0": uniform.c0}),
                             ("per half-cell", per_half_cell, {"c0": [float(v) for v in per_half_cell.c]})):
        r = simulate(scene.with_overrides(over))
        ts = r.indexes["settling_time_x"]
        bx.plot(r.t, (r.tip_x - res.x_final) * MM, label=f"{label}: Ts,x = {ts:.3f} s")
    bx.axhspan(-BAND_X * MM, BAND_X * MM, color="0.9", zorder=0, label=f"x band ({BAND_X * MM:g} mm)")
    bx.set_xlim(0, min(scene.t_end, HISTORY_WINDOW))
    bx.set_xlabel("t (s)")
    bx.set_ylabel("x_tip - x_f (mm)")
    bx.legend(fontsize=8)
    bx.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
