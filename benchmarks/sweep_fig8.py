"""Benchmark: the paper's Fig. 8 parameter grid as a sweep, locally and on a Dask cluster.

Fig. 8 maps the transient indexes over the crease stiffness k = 0.005 .. 0.05 N/rad and the
stiffness ratio mu = 1 .. 50 (paper-nominal scene otherwise: N = 6, t_end = 6 s, its default
solver: cvode at rtol 1e-8). The full grid is 46 x 50 = 2300 points (k in steps of 1 mN/rad, mu in steps of 1).

    python3 benchmarks/sweep_fig8.py            # full grid on all cores, then 1 vs 2 Dask workers
    python3 benchmarks/sweep_fig8.py --quick    # 5 x 5 grid, and 1 vs 2 Dask workers on 4 x 4
    python3 benchmarks/sweep_fig8.py --workers 2 --dask-grid 8x8 --no-plot
    python3 benchmarks/sweep_fig8.py --set dt_out=0.01 --no-dask   # output every 10 ms instead of 1 ms
    python3 benchmarks/sweep_fig8.py --batch 1,4 --no-dask         # every point alone, then in lockstep batches of 4

Writes to benchmarks/results/: fig8_<grid>.csv (one row per point, `miura sweep` format),
fig8_dask_<n>w.csv, sweep_fig8_timing<suffix>.csv (one row per run: wall time, points, failures,
work counts, speed-up) and fig8_<grid>.png (the index maps). Every run starts from an empty CSV
(so the time is a full computation, not a resume).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from miura_fmu.reference import K_RANGE_PAPER, MU_RANGE_PAPER  # noqa: E402
from miura_fmu.plots import pyplot  # noqa: E402
from miura_fmu.studies.sweep import parse_set, sweep  # noqa: E402
from miura_fmu.tables import read_csv, write_csv  # noqa: E402

RESULTS = HERE / "results"


def fig8_grid(n_k: int, n_mu: int) -> dict:
    return {"k": np.linspace(*K_RANGE_PAPER, n_k).tolist(), "mu": np.linspace(*MU_RANGE_PAPER, n_mu).tolist()}


def _shape(text: str) -> tuple[int, int]:
    try:
        a, b = text.lower().split("x")
        return int(a), int(b)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a grid is N_KxN_MU, e.g. 8x8; got {text!r}") from None


def _fresh(path: Path) -> Path:
    if path.exists():
        path.unlink()
    return path


def _row(run: str, executor: str, res, csv_path: Path) -> dict:
    rows = read_csv(csv_path)
    return {
        "run": run, "executor": executor, "workers": res.workers, "points": res.computed, "failed": res.failed,
        "wall_time_s": res.wall_time, "ms_per_point": 1e3 * res.wall_time / max(res.computed, 1),
        "sum_point_time_s": sum(r["point_time"] for r in rows),
        "sum_integration_s": sum(r["wall_time"] for r in rows if math.isfinite(r["wall_time"])),
        "rhs_evaluations": sum(r["rhs_evaluations"] for r in rows), "steps": sum(r["steps"] for r in rows),
        "speedup": float("nan"), "csv": csv_path.name,
    }


def run_local(shape, workers, progress, fixed=None, batch=4) -> tuple[dict, Path]:
    grid = fig8_grid(*shape)
    tag = "".join(f"_{k}{v:g}" for k, v in (fixed or {}).items())
    out = _fresh(RESULTS / f"fig8_{shape[0]}x{shape[1]}{tag}.csv")
    res = sweep("paper-nominal", grid, fixed=fixed, out=out, workers=workers, progress=progress, batch=batch)
    return _row(f"fig8 {shape[0]}x{shape[1]}{tag} batch {batch}", "local processes", res, out), out


def run_dask(shape, n_workers_list, progress) -> list[dict]:
    from dask.distributed import LocalCluster

    grid = fig8_grid(*shape)
    rows = []
    for n in n_workers_list:
        out = _fresh(RESULTS / f"fig8_dask_{n}w.csv")
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster:
            res = sweep("paper-nominal", grid, out=out, scheduler=cluster.scheduler_address, progress=progress)
        rows.append(_row(f"dask {shape[0]}x{shape[1]}", "dask LocalCluster (127.0.0.1)", res, out))
    base = rows[0]["wall_time_s"]
    for r in rows:
        r["speedup"] = base / r["wall_time_s"]
    return rows


def plot(csv_path: Path, png: Path) -> None:
    plt = pyplot()
    rows = read_csv(csv_path)
    ks, mus = sorted({r["k"] for r in rows}), sorted({r["mu"] for r in rows})
    panels = [("settling_time_x", "$T_{s,x}$ (s)", 1), ("settling_time_y", "$T_{s,y}$ (s)", 1),
              ("overshoot_x", r"$\hat x$ (mm)", 1e3), ("overshoot_y_plus", r"$\hat y^+$ (mm)", 1e3)]
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6), constrained_layout=True)
    for ax, (col, label, scale) in zip(axes, panels):
        Z = np.full((len(mus), len(ks)), np.nan)
        for r in rows:
            if r["status"] == "success":
                Z[mus.index(r["mu"]), ks.index(r["k"])] = r[col] * scale
        m = ax.pcolormesh(np.array(ks) * 1e3, mus, Z, shading="nearest")
        fig.colorbar(m, ax=ax, label=label)
        ax.set_xlabel("k (mN/rad)")
        ax.set_ylabel(r"$\mu$")
        ax.set_title(label)
    fig.suptitle(f"paper-nominal, {len(ks)} x {len(mus)} grid over k and mu (Fig. 8)")
    fig.savefig(png, dpi=110)
    plt.close(fig)


def print_table(rows: list[dict]) -> None:
    cols = [("run", 22, "s"), ("executor", 30, "s"), ("workers", 7, "d"), ("points", 6, "d"), ("failed", 6, "d"),
            ("wall_time_s", 11, ".1f"), ("ms_per_point", 12, ".1f"), ("sum_point_time_s", 16, ".1f"),
            ("rhs_evaluations", 15, "d"), ("steps", 10, "d"), ("speedup", 7, ".2f")]
    print("  ".join(f"{c:>{w}s}" for c, w, _ in cols))
    for r in rows:
        cells = []
        for c, w, f in cols:
            v = r[c]
            cells.append(f"{'':>{w}s}" if isinstance(v, float) and math.isnan(v) else f"{v:>{w}{f}}")
        print("  ".join(cells))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="5 x 5 grid (and a 4 x 4 grid for the Dask comparison)")
    ap.add_argument("--grid", type=_shape, help="local grid N_KxN_MU (default 46x50, --quick 5x5)")
    ap.add_argument("--workers", type=int, default=os.cpu_count(), help="local worker processes (default: all cores)")
    ap.add_argument("--dask-grid", type=_shape, help="grid of the 1 vs 2 Dask workers comparison (default 10x10, --quick 4x4)")
    ap.add_argument("--dask-workers", default="1,2", help="Dask worker counts to compare (default 1,2)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a fixed value for the local grid, e.g. dt_out=0.01 (coarser output)")
    ap.add_argument("--batch", default="4", help="the sweep's batches (1: every point alone; 4: lockstep), one local "
                                                 "run each, e.g. 1,4 (default 4)")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask comparison")
    ap.add_argument("--no-local", action="store_true", help="skip the local grid")
    ap.add_argument("--no-plot", action="store_true", help="no index maps")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    a = ap.parse_args(argv)
    shape = a.grid or ((5, 5) if a.quick else (46, 50))
    dshape = a.dask_grid or ((4, 4) if a.quick else (10, 10))
    RESULTS.mkdir(parents=True, exist_ok=True)
    suffix = ("_quick" if a.quick else "") + "".join(f"_{x.replace('=', '')}" for x in a.set)
    rows = []
    t0 = time.perf_counter()
    if not a.no_local:
        for batch in (int(b) for b in a.batch.split(",")):
            print(f"local sweep: {shape[0]} x {shape[1]} = {shape[0] * shape[1]} points on {a.workers} workers, "
                  f"batch {batch}", file=sys.stderr)
            row, out = run_local(shape, a.workers, not a.no_progress, parse_set(a.set) if a.set else None, batch)
            rows.append(row)
        if not a.no_plot:
            plot(out, out.with_suffix(".png"))
    if not a.no_dask:
        counts = [int(x) for x in a.dask_workers.split(",")]
        print(f"dask: {dshape[0]} x {dshape[1]} = {dshape[0] * dshape[1]} points on {counts} workers", file=sys.stderr)
        rows += run_dask(dshape, counts, not a.no_progress)
    table = RESULTS / f"sweep_fig8_timing{suffix}.csv"
    write_csv(table, rows, list(rows[0]))
    print(f"machine: {os.cpu_count()} cores; total benchmark time {time.perf_counter() - t0:.1f} s")
    print_table(rows)
    print(f"wrote {table}")
    return 0 if all(r["failed"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
