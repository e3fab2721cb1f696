"""`miura sweep` (registered in miura_fmu/cli.py): the command over `sweep`, and its summary.

    miura sweep [SCENE] --grid NAME=a:b:n[:log] | --grid NAME=v1,v2 | --list POINTS.csv [--set NAME=VALUE]
                --out FILE.csv [--workers N] [--scheduler ADDRESS] [--batch B] [--no-progress]

Exit codes: 0 every point succeeded, 1 some failed, 130 interrupted (rerun to resume); a
SweepError (bad input) is exit 2 in cli.main.
"""
from __future__ import annotations

import sys

from .sweep import SweepResult, sweep
from .sweep_points import parse_grid, parse_set, read_points_csv

#: how many distinct failure messages the summary lists (the most frequent first)
FAILURES_LISTED = 5

def print_summary(res: SweepResult, file=None) -> None:
    """What a sweep did, in four lines or so: points, failures, skipped, wall time, the commonest failures."""
    file = file or sys.stdout
    where = (f"{res.workers} Dask workers at {res.scheduler}" if res.scheduler
             else f"{res.workers} local worker process{'es' if res.workers != 1 else ''}")
    print(f"sweep: {res.total} points over {', '.join(res.parameters)}", file=file)
    print(f"  done {res.computed} ({res.failed} failed), skipped {res.skipped} already in {res.out}"
          + (f", {res.duplicates} duplicate points ignored" if res.duplicates else ""), file=file)
    print(f"  wall time {res.wall_time:.2f} s" + (f" on {where}" if res.computed else " (nothing left to compute)"), file=file)
    if res.failed:
        msgs: dict[str, int] = {}
        for r in res.rows:
            if r.get("status") != "success":
                msgs[str(r.get("message"))] = msgs.get(str(r.get("message")), 0) + 1
        for m, n in sorted(msgs.items(), key=lambda kv: -kv[1])[:FAILURES_LISTED]:
            print(f"  failed x{n}: {m}", file=file)


def cli_sweep(args) -> int:
    """The `miura sweep` handler: 0 all points succeeded, 1 some failed, 130 interrupted (resumable);
    a SweepError (bad input) is exit 2 in cli.main."""
    grid = parse_grid(args.grid) if args.grid else None
    points = read_points_csv(args.list) if args.list else None
    fixed = parse_set(args.set) if args.set else None
    try:
        res = sweep(args.scene, grid, points, fixed, out=args.out, workers=args.workers, scheduler=args.scheduler,
                    progress=not args.no_progress, batch=args.batch)
    except KeyboardInterrupt:
        print(f"miura sweep: interrupted; the finished points are in {args.out}: rerun the same command to "
              "compute the rest", file=sys.stderr)
        return 130
    print_summary(res)
    return 0 if res.success else 1


__all__ = ["cli_sweep", "print_summary"]
