"""`miura build-fmu` (and `python3 build_fmu.py`, which calls it): build the Miura tube FMI 2.0
co-simulation FMU, or an SSP system of it on a spacecraft bus.

    miura build-fmu [--scene paper-nominal] [--set NAME=VALUE ...] [-o FILE.fmu]
    miura build-fmu --ssp boom-on-spacecraft [--set NAME=VALUE ...] [--step-size H] [-o DIR]
    miura build-fmu --native [--platforms linux64,win64,aarch64-linux] [--fmi 3] [--sources] [...]

--native builds the native FMU: the FMU engine in C over the compiled model, with no Python at run time
(any FMI host), for each of --platforms (default linux64; win64 needs Debian's gcc-mingw-w64-x86-64,
aarch64-linux its gcc-aarch64-linux-gnu). --sources (with --native) puts the C the binaries are built from
into the FMU (sources/), for a host to build a binary for its own platform (`fmpy compile`).
Without it the pythonfmu FMU is built (linux64, needs Python with numpy and pythonfmu's library in the
host). Both take every other option, --ssp included (with --native the bus is native as well).
--fmi 3 (with --native, not with --ssp) builds the FMI 3.0 FMU: co-simulation and Model Exchange, array
variables; --platforms then takes the FMI 2.0 names or the FMI 3.0 tuples (x86_64-linux, x86_64-windows,
aarch64-linux).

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

from ..overrides import parse_set, parse_value

SUMMARY = "build the Miura tube FMI 2.0 co-simulation FMU, or an SSP system of it on a spacecraft bus"


def add_arguments(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of `miura build-fmu` (and of build_fmu.py)."""
    ap.add_argument("--scene", default=None, help="scene name (see `miura scenes`) or path to a .toml (default paper-nominal)")
    ap.add_argument("--ssp", default=None, metavar="SCENE",
                    help="write DIR/SCENE.ssp: the scene's tube FMU on a rigid bus FMU, an SSP 1.0 system")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                    help="override a scene value (repeatable); with --ssp also bus.NAME")
    ap.add_argument("--step-size", default=None, metavar="H", help="with --ssp: the base step size in s (default dt_out)")
    ap.add_argument("--native", action="store_true",
                    help="the native FMU: the FMU engine in C, no Python at run time (any FMI host)")
    ap.add_argument("--platforms", default="linux64", metavar="P[,P]",
                    help="with --native: linux64, win64, aarch64-linux, comma-separated (default linux64)")
    ap.add_argument("--sources", action="store_true",
                    help="with --native: the FMU also carries its C sources (sources/), which a host builds for its platform")
    ap.add_argument("--fmi", default="2", choices=("2", "3"),
                    help="the FMI version: 2 (default) or, with --native, 3 (co-simulation and Model Exchange, arrays)")
    ap.add_argument("-o", "--output", default=None,
                    help="FMU file (default MiuraTube.fmu); with --ssp the folder (default the working directory)")
    return ap


def run(args: argparse.Namespace, prog: str = "miura build-fmu") -> int:
    """Build what `args` ask for; print its path; return the exit code (messages on stderr)."""
    # lazy: this module builds `miura --help`'s parser
    from ..scenes import SceneError
    from .builder import FmuBuildError, build_fmu

    try:
        overrides = parse_set(args.sets)
        platforms = tuple(p.strip() for p in args.platforms.split(",") if p.strip())
        if platforms != ("linux64",) and not args.native:
            raise ValueError(f"--platforms {args.platforms}: only the native FMU (--native) has other platforms than "
                             "linux64")
        fmi = int(args.fmi)
        if args.sources and (not args.native or args.ssp is not None):
            raise ValueError("--sources: the source FMU is the native tube FMU: add --native (and leave out --ssp)")
        if fmi == 3 and not args.native:
            raise ValueError("--fmi 3: the FMI 3.0 FMU is the native FMU: add --native (pythonfmu has FMI 2.0 only)")
        if fmi == 3 and args.ssp is not None:
            raise ValueError(f"--fmi 3 and --ssp {args.ssp}: the SSP system is built of FMI 2.0 FMUs (libcosim's); leave "
                             "out --fmi 3")
        if args.ssp is not None:
            from .ssp import build_ssp  # lazy: only for --ssp

            if args.scene is not None:
                raise ValueError(f"--scene {args.scene} and --ssp {args.ssp}: give one (--scene builds an FMU, "
                                 "--ssp a system)")
            h = None if args.step_size is None else parse_value("step size", args.step_size, f"--step-size {args.step_size}")
            path = build_ssp(args.ssp, args.output, overrides, step_size=h, quiet=False, native=args.native,
                             platforms=platforms)
        elif args.step_size is not None:
            raise ValueError(f"--step-size {args.step_size}: the base step size is a property of a system; "
                             "it needs --ssp SCENE")
        else:
            path = build_fmu(args.scene or "paper-nominal", overrides, args.output, quiet=False, native=args.native,
                             platforms=platforms, fmi=fmi, sources=args.sources)
    except (SceneError, ValueError, TypeError) as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    except FmuBuildError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 1
    print(path)
    return 0


def main(argv: list[str] | None = None, prog: str = "build_fmu.py") -> int:
    """build_fmu.py's entry point: the options of `miura build-fmu`."""
    ap = add_arguments(argparse.ArgumentParser(prog=prog, description=SUMMARY))
    return run(ap.parse_args(argv), prog)


__all__ = ["add_arguments", "main", "run"]
