#!/usr/bin/env python3
"""Build the Miura tube FMI 2.0 co-simulation FMU.

    python build_fmu.py [--scene paper-nominal] [--set NAME=VALUE ...] [-o FILE.fmu]

--set takes the names of `Scene.with_overrides` (N, k, mu, lambda, c0, rho, theta0, theta_init, a_A,
b, gamma_A, gamma_B, t_end, dt_out, contact_*, gravity_*; SI units, angles in rad). N and the effects
are fixed in the FMU; the other values become the start values of its parameters. The FMU has the
variables of the scene's effects only; inputs (tip_force_*, base_acc_*) start at the scene schedule's
value at t = 0 and are driven by the master afterwards (see docs/fmu.md). Exit codes: 0 built, 2 bad arguments or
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
    ap.add_argument("--scene", default="paper-nominal", help="scene name (under scenes/) or path to a .toml")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                    help="override a scene value (repeatable)")
    ap.add_argument("-o", "--output", default=None, help="FMU file (default MiuraTube.fmu)")
    args = ap.parse_args(argv)
    from miura_fmu.fmu.builder import FmuBuildError, build_fmu
    from miura_fmu.scenes import SceneError

    try:
        overrides = parse_set(args.sets)
        path = build_fmu(args.scene, overrides, args.output, quiet=False)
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
