#!/usr/bin/env python3
"""Build the Miura tube FMI 2.0 co-simulation FMU, or an SSP system of it on a spacecraft bus.

    python build_fmu.py [--scene paper-nominal] [--set NAME=VALUE ...] [-o FILE.fmu]
    python build_fmu.py --ssp boom-on-spacecraft [--set NAME=VALUE ...] [--step-size H] [-o DIR]

--set takes the names of `Scene.with_overrides` (N, k, mu, lambda, c0, rho, theta0, theta_init, a_A,
b, gamma_A, gamma_B, t_end, dt_out, contact_*, gravity_*; SI units, angles in rad). N and the effects
are fixed in the FMU; the other values become the start values of its parameters. The FMU has the
variables of the scene's effects only; inputs (tip_force_*, base_acc_*) start at the scene schedule's
value at t = 0 and are driven by the master afterwards (see docs/fmu.md).

--ssp SCENE writes DIR/SCENE.ssp (DIR from -o, default the working directory): an SSP 1.0 system of the
scene's tube FMU on a rigid bus FMU (miura_fmu/fmu/bus.py), connected base_force -> force and acc ->
base_acc, with the parameter values, a default experiment and the base step size H (default: the scene's
dt_out) as libcosim reads it. --set then also takes the bus's parameters as bus.NAME (bus.M_b,
bus.thrust_x, bus.thrust_y, bus.thrust_t0, bus.thrust_t1). Exit codes: 0 built, 2 bad arguments or
scene, 1 build failure.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def parse_set(items: list[str]) -> dict:
    """The one `--set` parser of every command (miura_fmu.overrides)."""
    from miura_fmu.overrides import parse_set as parse

    return parse(items)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=None, help="scene name (under scenes/) or path to a .toml (default paper-nominal)")
    ap.add_argument("--ssp", default=None, metavar="SCENE",
                    help="write DIR/SCENE.ssp: the scene's tube FMU on a rigid bus FMU, an SSP 1.0 system")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                    help="override a scene value (repeatable); with --ssp also bus.NAME")
    ap.add_argument("--step-size", default=None, metavar="H", help="with --ssp: the base step size in s (default dt_out)")
    ap.add_argument("-o", "--output", default=None,
                    help="FMU file (default MiuraTube.fmu); with --ssp the folder (default the working directory)")
    args = ap.parse_args(argv)
    from miura_fmu.fmu.builder import FmuBuildError, build_fmu
    from miura_fmu.scenes import SceneError

    try:
        overrides = parse_set(args.sets)
        if args.ssp is not None:
            from miura_fmu.fmu.ssp import build_ssp
            from miura_fmu.overrides import parse_value

            if args.scene is not None:
                raise ValueError(f"--scene {args.scene} and --ssp {args.ssp}: give one (--scene builds an FMU, "
                                 "--ssp a system)")
            h = None if args.step_size is None else parse_value("step size", args.step_size, f"--step-size {args.step_size}")
            path = build_ssp(args.ssp, args.output, overrides, step_size=h, quiet=False)
        elif args.step_size is not None:
            raise ValueError(f"--step-size {args.step_size}: the base step size is a property of a system; "
                             "it needs --ssp SCENE")
        else:
            path = build_fmu(args.scene or "paper-nominal", overrides, args.output, quiet=False)
    except (SceneError, ValueError, TypeError) as e:
        print(f"build_fmu: {e}", file=sys.stderr)
        return 2
    except FmuBuildError as e:
        print(f"build_fmu: {e}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
