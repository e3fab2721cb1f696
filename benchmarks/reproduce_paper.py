"""Reproduce the parameter studies of the paper's Section IV (Figs. 7-12).

    python3 benchmarks/reproduce_paper.py                # full grids (see docs/reproduction.md)
    python3 benchmarks/reproduce_paper.py --quick        # tiny grids, t_end = 2 s (a smoke test)
    python3 benchmarks/reproduce_paper.py --only fig9 fig12 --workers 2

Writes benchmarks/results/paper_*.csv (SI units) and docs/figures/fig7*.png .. fig12*.png, plus
benchmarks/results/paper_points.csv (the named points P, Q, R, S and the two configurations) and
benchmarks/results/paper_timing.csv (wall time per study). Grids of the full run:
Fig. 7 50 lambda values (+ P1..P6), Fig. 8 the 46 x 50 grid of benchmarks/results/fig8_46x50.csv
if it exists (else 19 x 25), Fig. 9 40 c0 values (+ R1..R5), Fig. 10 25 x 25 (stability 12 x 12),
Fig. 11 N = 1..8.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from miura_fmu.studies import paper as studies  # noqa: E402
from miura_fmu.tables import read_csv, write_csv  # noqa: E402


def _old_rows(path: Path) -> list[dict]:
    return read_csv(path, parse=False) if path.exists() else []


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--quick", action="store_true", help="tiny grids and t_end = 2 s")
    ap.add_argument("--only", nargs="+", choices=list(studies.STUDIES), help="run only these studies")
    ap.add_argument("--workers", type=int, default=None, help="local processes (default: all cores)")
    ap.add_argument("--results", type=Path, default=studies.RESULTS, help="folder of the CSVs")
    ap.add_argument("--figures", type=Path, default=studies.FIGURES, help="folder of the PNGs")
    ap.add_argument("--no-reuse", action="store_true", help="Fig. 8: sweep 19 x 25 even if fig8_46x50.csv exists")
    ap.add_argument("--progress", action="store_true", help="tqdm progress bars")
    a = ap.parse_args(argv)
    names = a.only or list(studies.STUDIES)
    out, timing = [], []
    t_all = time.perf_counter()
    for name in names:
        kw = dict(quick=a.quick, workers=a.workers, progress=a.progress, results_dir=a.results, figures_dir=a.figures)
        if name == "fig8" and a.no_reuse:
            kw["reuse"] = None
        t0 = time.perf_counter()
        res = studies.STUDIES[name](**kw)
        dt = time.perf_counter() - t0
        out.append(res)
        failed = sum(1 for r in res.rows if r.get("status") != "success")
        timing.append({"study": name, "points": len(res.rows), "failed": failed, "named_points": len(res.points),
                       "wall_time": dt, "quick": a.quick})
        print(f"{name}: {len(res.rows)} points ({failed} failed), {len(res.points)} named points, {dt:.1f} s "
              f"-> {res.csv.name}, {res.png.name}", flush=True)
    suffix = "_quick" if a.quick else ""
    points_csv = a.results / f"paper_points{suffix}.csv"
    timing_csv = a.results / f"paper_timing{suffix}.csv"
    # with --only, the rows of the studies not rerun are kept from the previous files
    kept_pts = [r for r in _old_rows(points_csv) if r["study"] not in names] if a.only else []
    kept_tim = [r for r in _old_rows(timing_csv) if r["study"] not in names and r["study"] != "total"] if a.only else []
    write_csv(points_csv, kept_pts + [p for r in out for p in r.points], studies.POINT_COLUMNS,
              digits=studies.STUDY_DIGITS)
    timing = sorted(kept_tim + timing, key=lambda r: list(studies.STUDIES).index(r["study"]))
    timing.append({"study": "total", "points": sum(int(float(t["points"])) for t in timing),
                   "failed": sum(int(float(t["failed"])) for t in timing),
                   "named_points": sum(int(float(t["named_points"])) for t in timing),
                   "wall_time": sum(float(t["wall_time"]) for t in timing), "quick": a.quick})
    write_csv(timing_csv, timing, ("study", "points", "failed", "named_points", "wall_time", "quick"),
              digits=studies.STUDY_DIGITS)
    print(f"total {time.perf_counter() - t_all:.1f} s this run; the sum over all studies in {timing_csv.name}: "
          f"{timing[-1]['wall_time']:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
