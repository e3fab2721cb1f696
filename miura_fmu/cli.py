"""The `miura` command: a thin layer over the library.

    miura simulate [SCENE] [--set NAME=VALUE ...] [--json] [--csv FILE] [--plot FILE.png]
                   [--method M] [--rtol R] [--atol A] [--h H]
    miura scenes
    miura animate SCENE -o FILE.gif|.mp4|.png [--fps N] [--every K] [--t-end T] [--times T1,T2,...]
                  [--set NAME=VALUE ...]
    miura sweep [SCENE] --grid NAME=a:b:n[:log] | --grid NAME=v1,v2 | --list POINTS.csv [--set NAME=VALUE]
                --out FILE.csv [--workers N] [--scheduler ADDRESS] [--batch B] [--no-progress]
    miura optimize-damping [SCENE] [--per-half-cell] [--set NAME=VALUE] [--xhat-max M|none] [--json] ...
    miura build-fmu [--scene SCENE | --ssp SCENE] [--set NAME=VALUE ...] [--step-size H] [-o FILE]

Exit codes: 0 success, 1 the simulation failed (solver status; for sweep: any point failed), 2 bad input.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace

from .overrides import jsonable as _jsonable, parse_set
from .runtime.methods import METHODS

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def _parse_set(items: list[str]) -> dict:
    return parse_set(items)


def _print_summary(r) -> None:
    s = r.summary()
    sc = r.scene
    print(f"scene {sc.name}: N = {sc.params.N} ({2 * sc.params.N} half-cells), effects: {', '.join(sc.effects) or 'none'}")
    print(f"  t_end = {sc.t_end} s, output every {sc.dt_out * 1e3:g} ms, solver {sc.solver.method}")
    print(f"  status: {s['status']} ({s['message']})")
    print(f"  settling time   Ts,x = {s['settling_time_x']:.4f} s   Ts,y = {s['settling_time_y']:.4f} s")
    print(f"  overshoot       x^ = {s['overshoot_x'] * 1e3:.3f} mm   y^+ = {s['overshoot_y_plus'] * 1e3:.3f} mm"
          f"   y^- = {s['overshoot_y_minus'] * 1e3:.3f} mm")
    print(f"  final tip       x = {s['x_tip_final'] * 1e3:.3f} mm   y = {s['y_tip_final'] * 1e3:.4f} mm")
    print(f"  theta range     {math.degrees(s['min_theta']):.2f} .. {math.degrees(s['max_theta']):.2f} deg")
    terms = " ".join(f"{'+' if sign > 0 else '-'} {name}" for name, (_, sign) in r.accounts.items())
    print(f"  energy balance  max |T + V {terms + ' ' if terms else ''}- E0| / E0 = {s['energy_residual_relative']:.2e}")
    if r.accounts:
        print("  energy accounts " + "   ".join(f"{name} = {v[-1] * 1e3:.4g} mJ" for name, (v, _) in r.accounts.items()))
    print(f"  work            {s['steps']} steps ({s['rejected_steps']} rejected), {s['rhs_evaluations']} RHS, "
          f"{s['jacobian_evaluations']} Jacobians, {s['wall_time'] * 1e3:.1f} ms integrating")
    for w in s["warnings"]:
        print(f"  warning: {w}")


def cmd_simulate(args) -> int:
    # lazy: keeps `miura --help` fast
    from .scenes import load_scene
    from .simulate import simulate

    scene = load_scene(args.scene)
    if args.set:
        scene = scene.with_overrides(_parse_set(args.set))
    sopts = {k: getattr(args, k) for k in ("method", "rtol", "atol", "h") if getattr(args, k) is not None}
    if sopts:
        scene = replace(scene, solver=replace(scene.solver, **sopts))
    result = simulate(scene)
    if args.csv:
        result.write_csv(args.csv)
    if args.plot:
        from .plots import plot_tip  # lazy: matplotlib only for --plot

        plot_tip(result, args.plot)
    if args.json:
        print(json.dumps(_jsonable(result.summary()), indent=1))
    else:
        _print_summary(result)
        if args.csv:
            print(f"  wrote {args.csv}")
        if args.plot:
            print(f"  wrote {args.plot}")
    return EXIT_OK if result.success else EXIT_FAILED


def cmd_scenes(args) -> int:
    from .scenes import list_scenes, load_scene  # lazy: keeps `miura --help` fast

    for name in list_scenes():
        sc = load_scene(name)
        print(f"{name:24s} N={sc.params.N:<3d} [{', '.join(sc.effects)}]  {sc.description}")
    return EXIT_OK


def cmd_sweep(args) -> int:
    from .studies.sweep_cli import cli_sweep  # lazy: keeps `miura --help` fast

    return cli_sweep(args)


def cmd_animate(args) -> int:
    # lazy: keeps `miura --help` fast
    from .animate import animate, check_output
    from .scenes import load_scene

    times = None
    if args.times:
        try:
            times = [float(v) for v in args.times.split(",") if v.strip()]
        except ValueError:
            raise ValueError(f"--times expects comma-separated seconds, got {args.times!r}") from None
    check_output(args.output)  # a bad suffix or a missing ffmpeg fails before simulating
    scene = load_scene(args.scene)
    if args.set:
        scene = scene.with_overrides(_parse_set(args.set))
    out = animate(scene, args.output, fps=args.fps, every=args.every, t_end=args.t_end, times=times)
    r = out["result"]
    what = "frame strip" if str(out["path"]).lower().endswith(".png") else f"{out['frames']} frames"
    print(f"wrote {out['path']}: {what}, t = 0 .. {out['t_end']:.3f} s, every {out['every']} outputs "
          f"({out['every'] * r.scene.dt_out * 1e3:g} ms) at {out['fps']:g} fps")
    for w in r.warnings:
        print(f"  warning: {w}")
    return EXIT_OK if r.success else EXIT_FAILED


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="miura", description="Transient deployment dynamics of a Miura-origami tube")
    sub = ap.add_subparsers(dest="command")
    s = sub.add_parser("simulate", help="simulate a scene and print its summary")
    s.add_argument("scene", nargs="?", default="paper-nominal", help="scene name (see `miura scenes`) or path to a .toml")
    s.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter by its scene name (SI units, angles in rad); repeatable")
    s.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    s.add_argument("--csv", metavar="FILE", help="write time, tip_x, tip_y, theta[1..2N] at every output time")
    s.add_argument("--plot", metavar="FILE.png", help="draw the tip histories with bands, settling times and overshoots")
    s.add_argument("--method", choices=list(METHODS), help="integration method")
    s.add_argument("--rtol", type=float, help="relative tolerance (adaptive methods)")
    s.add_argument("--atol", type=float, help="absolute tolerance (adaptive methods)")
    s.add_argument("--h", type=float, help="step size of rk4 (s)")
    s.set_defaults(func=cmd_simulate)
    sc = sub.add_parser("scenes", help="list the shipped scenes")
    sc.set_defaults(func=cmd_scenes)
    an = sub.add_parser("animate", help="render the 3-D tube deploying as a GIF, an MP4 or a PNG strip of frames")
    an.add_argument("scene", nargs="?", default="paper-nominal", help="scene name (see `miura scenes`) or path to a .toml")
    an.add_argument("-o", "--output", required=True, metavar="FILE",
                    help="FILE.gif (pillow), FILE.mp4 (needs ffmpeg) or FILE.png (a strip of frames)")
    an.add_argument("--fps", type=float, default=25.0, help="frames per second of the animation (default 25)")
    an.add_argument("--every", type=int, metavar="K",
                    help="one frame per K outputs (default: real time, 1 / (fps dt_out))")
    an.add_argument("--t-end", type=float, dest="t_end", metavar="T",
                    help="animate t = 0 .. T s (default: the first 2 s, or to 0.5 s past the last input change; "
                         "at most the scene's t_end)")
    an.add_argument("--times", metavar="T1,T2,...", help="for a .png: the times of the frames in the strip")
    an.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter by its scene name (SI units, angles in rad); repeatable")
    an.set_defaults(func=cmd_animate)
    sw = sub.add_parser("sweep", help="simulate a grid or list of parameter points; one CSV row of indexes each")
    sw.add_argument("scene", nargs="?", default="paper-nominal", help="scene name or path to a .toml")
    sw.add_argument("--grid", action="append", default=[], metavar="NAME=SPEC",
                    help="a grid axis: a:b:n (linspace), a:b:n:log (geomspace) or v1,v2,...; repeatable (cartesian product)")
    sw.add_argument("--list", metavar="POINTS.csv", help="explicit points: a CSV with a header of parameter names")
    sw.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a fixed value for every point; repeatable")
    sw.add_argument("--out", required=True, metavar="FILE.csv",
                    help="results CSV; rows are appended as points finish and points already in it are skipped (resume)")
    sw.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: all cores)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask distributed cluster, e.g. tcp://127.0.0.1:8786")
    sw.add_argument("--batch", type=int, default=4, metavar="B",
                    help="points a worker takes at a time, integrated in lockstep where they can share a run "
                         "(1..4, default 4; 1: every point alone)")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    sw.set_defaults(func=cmd_sweep)
    from .studies.design.cli import add_parser as add_optimize_damping  # lazy (miura optimize-damping): `import miura_fmu.cli` stays light

    add_optimize_damping(sub)
    from .fmu import cli as fmu_cli  # lazy (miura build-fmu): `import miura_fmu.cli` stays light

    b = fmu_cli.add_arguments(sub.add_parser("build-fmu", help=fmu_cli.SUMMARY))
    b.set_defaults(func=fmu_cli.run)
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        argv = ["simulate"]
    args = ap.parse_args(argv)
    if args.command is None:
        args = ap.parse_args(["simulate", *argv])
    try:
        return args.func(args)
    except BrokenPipeError:  # `miura scenes | head`: the reader left; nothing more to say
        sys.stderr.close()
        return 0
    except (ValueError, TypeError) as e:
        print(f"miura: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as e:
        print(f"miura: error: {e}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
