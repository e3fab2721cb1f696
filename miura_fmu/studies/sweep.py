"""Parameter sweeps: many scenes, one row of indexes each, on all local cores or a Dask cluster.

A sweep is a list of *points*, each mapping scene parameter names to numbers: a grid, an explicit
list, or both, plus fixed values (`miura_fmu.studies.sweep_points`, whose names are importable from
here too). Each point is simulated with `simulate()` and reduced to one row (`run_point`)::

    <parameter columns>  settling_time_x settling_time_y overshoot_x overshoot_y_plus
    overshoot_y_minus settled x_tip_final y_tip_final max_theta status status_code message
    warnings rhs_evaluations steps wall_time point_time

SI units (m, s, rad). `status` is "success", "failure" (the integrator stopped: `message` says
why) or "error" (an exception, e.g. an invalid value such as k = -1: `message` is its text).
A failed point never stops the sweep. The CSV is written and read by `miura_fmu.tables` (floats by
repr, so they round-trip exactly; `tables.read_csv` gives the rows back with their numbers).

Resume: with `out=FILE.csv`, rows are appended and flushed as points finish; on restart the
existing rows are read and every point already present (matched on its parameter values, each
rounded to 12 significant digits, `point_key`) is skipped, so only the missing points are computed.

Batches: a worker takes `batch` consecutive points at a time (default `LANES` = 4) and simulates them with
`miura_fmu.lockstep.simulate_many`: points that can share a run (one model, grid, inputs and solver options, run by
cvode) are integrated in lockstep, four in one vector right-hand side, each held to the sweep's tolerances; the rest,
and a batch whose lockstep run fails, run alone. `batch=1` runs every point alone. A batched point's `wall_time` and
`point_time` are its share of its batch's (the batch's divided by its points).

Execution: `workers` processes on this machine (concurrent.futures), or `scheduler="tcp://..."`
for a Dask distributed cluster. The parent builds (or finds in the cache) each distinct compiled
model before any worker starts, so workers never compile the same model concurrently; the
workers get the cache folder and load the library once per process. The command `miura sweep`
is `miura_fmu.studies.sweep_cli`.
"""
from __future__ import annotations

import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from ..lockstep import LANES, lanes_available
from ..runtime.library import CompiledModel
from ..scenes import Scene, load_scene
from ..simulate import model_library
from ..tables import CsvAppender, read_records, write_csv
from .sweep_rows import INDEX_COLUMNS, WARNING_SEPARATOR, error_row, keep_heap, model_key, run_point, run_points
from .sweep_points import (KEY_DIGITS, SweepError, grid_points, make_points, parse_grid, parse_set,
                           parse_values, point_key, read_points_csv)

#: how long a sweep waits for the first worker of a Dask cluster, and to connect to its scheduler (s)
DASK_WORKER_TIMEOUT = 30
DASK_CONNECT_TIMEOUT = "20s"


# -- results ------------------------------------------------------------------------------------

@dataclass
class SweepResult:
    """What a sweep did. `rows` are the rows computed in this run, in completion order."""

    columns: list[str]
    parameters: list[str]
    rows: list[dict] = field(default_factory=list)
    total: int = 0            # distinct points in the sweep
    computed: int = 0         # points computed in this run
    failed: int = 0           # of those, status != success
    skipped: int = 0          # already in the output file
    duplicates: int = 0       # repeated points in the specification (computed once)
    wall_time: float = 0.0    # s, whole sweep including the model build
    out: Path | None = None
    scheduler: str | None = None
    workers: int = 0

    @property
    def success(self) -> bool:
        return self.failed == 0

    def summary(self) -> dict:
        return {"total": self.total, "computed": self.computed, "failed": self.failed, "skipped": self.skipped,
                "duplicates": self.duplicates, "wall_time": self.wall_time, "workers": self.workers,
                "scheduler": self.scheduler, "out": str(self.out) if self.out else None}

    def write_csv(self, path: str | Path) -> Path:
        """The rows of this run as a sweep CSV (the format of `out`)."""
        return write_csv(path, self.rows, self.columns)


def _prepare_out(path: Path, columns: list[str], parameters: list[str]) -> set[tuple]:
    """Read the keys already in `path` (and repair a torn last line); the header of a new or empty
    file is written by the CsvAppender that `sweep` opens next."""
    if not path.exists() or path.stat().st_size == 0:
        return set()
    text = path.read_text()
    if not text.endswith("\n"):  # a run was killed while writing a row: drop the torn row
        text = text[: text.rfind("\n") + 1]
        path.write_text(text)
    records = read_records(text.splitlines())
    if not records:
        return set()
    header, rows = records[0], records[1:]
    have = [h for h in header if h not in INDEX_COLUMNS]
    if set(have) != set(parameters) or header[len(have):] != list(INDEX_COLUMNS):
        raise SweepError(
            f"--out {path}: the existing file has the parameter columns {have} but this sweep sets "
            f"{parameters}; resume with the same parameters or write to another file")
    done = set()
    for row in rows:
        if len(row) != len(header):
            continue
        rec = dict(zip(header, row))
        try:
            done.add(point_key(rec, parameters))
        except ValueError:
            continue
    return done


# -- the sweep ----------------------------------------------------------------------------------

def _prebuild(scene: Scene, points: Sequence[Mapping], batch: int = 1) -> tuple[dict, dict]:
    """Build each distinct compiled model once, in this process (with the Jacobian library if the scene's
    method needs it, and the four-lane right-hand side if batches may run in lockstep), so that no build message
    runs into the progress bar: {model_key: folder}, {model_key: error}."""
    needed = set()
    for p in points:
        try:
            needed.add(model_key(scene.with_overrides(dict(p))))
        except Exception:  # the worker records this point's error
            continue
    libs, errors = {}, {}
    for N, eff, phc in sorted(needed):
        try:
            libs[(N, eff, phc)] = str(model_library(N, eff, phc))
            model = CompiledModel.load(libs[(N, eff, phc)])
            if _may_need_jacobian(scene, model):  # its second library too, before any progress bar
                model.ensure_jacobian()
            if batch > 1 and scene.solver.method_info.runs_in in ("auto", "sundials"):
                lanes_available(model)  # builds the lockstep runs' right-hand side where they may run
        except Exception as e:
            errors[(N, eff, phc)] = f"building the model for N = {N}, effects = {list(eff)} failed: {type(e).__name__}: {e}"
    return libs, errors


def _may_need_jacobian(scene: Scene, model: CompiledModel) -> bool:
    """Whether a point of this scene may run the generated Jacobian: its method needs it (rodas4), is ``auto``
    (which may choose rodas4), or is cvode over a model whose generated Jacobian is the cheaper one."""
    info = scene.solver.method_info
    if info.needs_jacobian or info.runs_in == "auto":
        return True
    if info.runs_in == "sundials":
        from ..cvode import SETTINGS, cheaper_jacobian

        return SETTINGS["jacobian"] == "analytic" or (SETTINGS["jacobian"] == "auto" and cheaper_jacobian(model) == "analytic")
    return False


def _progress(total: int, enabled: bool, desc: str):
    from tqdm import tqdm  # lazy: tqdm costs ~50 ms; workers need none

    return tqdm(total=total, disable=not enabled, desc=desc, unit="pt", file=sys.stderr, dynamic_ncols=True)


def sweep(scene: Scene | str | None = None, grid: Mapping[str, Iterable] | None = None,
          points: Sequence[Mapping] | None = None, fixed: Mapping[str, Any] | None = None, *,
          out: str | Path | None = None, workers: int | None = None, scheduler: str | Any | None = None,
          progress: bool = True, batch: int = LANES) -> SweepResult:
    """Run a parameter sweep; see the module docstring.

    scene:     a Scene, scene name or path (default paper-nominal).
    grid:      {name: values}: the cartesian product of the values.
    points:    explicit points [{name: value}, ...] (crossed with the grid if both are given).
    fixed:     {name: value} added to every point.
    out:       CSV file: rows are appended as points finish; points already in it are skipped.
    workers:   local processes (default: all cores); 1 runs in this process.
    scheduler: a Dask scheduler address ("tcp://host:port") or a dask.distributed.Client.
    progress:  show a tqdm progress bar on stderr.
    batch:     points a worker takes at a time (module docstring; 1: every point alone).
    """
    t_start = time.perf_counter()
    if scene is None or isinstance(scene, (str, Path)):
        scene = load_scene(scene or "paper-nominal")
    if not isinstance(scene, Scene):
        raise TypeError(f"`scene` must be a Scene, a scene name or a path, got {type(scene).__name__}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SweepError(f"`workers` = {workers!r} is invalid: it must be a whole number >= 1")
    if isinstance(batch, bool) or not isinstance(batch, int) or not 1 <= batch <= LANES:
        raise SweepError(f"`batch` = {batch!r} is invalid: it must be a whole number from 1 to {LANES}")
    all_points = make_points(grid, points, fixed)
    parameters = list(all_points[0])
    columns = parameters + list(INDEX_COLUMNS)

    unique, seen = [], set()
    for p in all_points:
        k = point_key(p, parameters)
        if k not in seen:
            seen.add(k)
            unique.append(p)
    res = SweepResult(columns=columns, parameters=parameters, total=len(unique),
                      duplicates=len(all_points) - len(unique))
    out = Path(out) if out is not None else None
    res.out = out
    done = _prepare_out(out, columns, parameters) if out is not None else set()
    todo = [p for p in unique if point_key(p, parameters) not in done]
    res.skipped = len(unique) - len(todo)

    appender = CsvAppender(out, columns) if out is not None else None

    def record(row: dict) -> None:
        res.rows.append(row)
        res.computed += 1
        if row.get("status") != "success":
            res.failed += 1
        if appender:
            appender.append(row)

    try:
        if todo:
            libs, build_errors = _prebuild(scene, todo, batch)
            runnable = []
            for p in todo:
                err = None
                try:
                    err = build_errors.get(model_key(scene.with_overrides(dict(p))))
                except Exception:  # the worker records this point's error
                    pass
                if err:
                    record({**p, **error_row(err)})
                else:
                    runnable.append(p)
            if scheduler is not None:
                res.scheduler = scheduler if isinstance(scheduler, str) else str(scheduler.scheduler.address)
                res.workers = _run_dask(scene, runnable, libs, scheduler, record, progress, batch)
            else:
                n = workers or os.cpu_count() or 1
                res.workers = min(n, max(len(runnable), 1))
                _run_local(scene, runnable, libs, res.workers, record, progress, batch)
    finally:
        if appender:
            appender.close()
    res.wall_time = time.perf_counter() - t_start
    return res


def _batches(todo: list, batch: int) -> list[list]:
    return [todo[i:i + batch] for i in range(0, len(todo), batch)]


def _run_batch(scene: Scene, points: list, libs: Mapping) -> list[dict]:
    """A worker's task: one point alone (`run_point`, as a sweep of batch 1 runs it) or a batch (`run_points`)."""
    return [run_point(scene, points[0], libs)] if len(points) == 1 else run_points(scene, points, libs)


def _run_local(scene, todo, libs, workers, record, progress, batch=LANES) -> None:
    bar = _progress(len(todo), progress, "sweep")
    try:
        if workers == 1:
            for chunk in _batches(todo, batch):
                for row in _run_batch(scene, chunk, libs):
                    record(row)
                    bar.update()
            return
        ex = ProcessPoolExecutor(max_workers=workers, initializer=keep_heap)
        try:
            futs = {ex.submit(_run_batch, scene, chunk, libs): chunk for chunk in _batches(todo, batch)}
            pending = set(futs)
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    try:
                        rows = f.result()
                    except BrokenProcessPool as e:  # every pending point fails with it: keep them for a resume
                        raise RuntimeError(
                            f"a worker process died ({e}); the finished points are saved: rerun to compute the "
                            "rest (with --workers 1 to see which point kills it)") from e
                    except Exception as e:  # the points could not be sent or returned (pickling, ...)
                        rows = [{**p, **error_row(f"{type(e).__name__}: {e}")} for p in futs[f]]
                    for row in rows:
                        record(row)
                        bar.update()
        finally:  # on Ctrl-C do not run the rest: the finished rows are in the CSV already
            ex.shutdown(wait=True, cancel_futures=True)
    finally:
        bar.close()


def _run_dask(scene, todo, libs, scheduler, record, progress, batch=LANES) -> int:
    try:
        from dask.distributed import Client, as_completed  # optional: dask
    except ImportError:
        raise SweepError("`scheduler` needs dask.distributed: pip install 'dask[distributed]'") from None
    own = isinstance(scheduler, str)
    if own:
        try:
            client = Client(scheduler, timeout=DASK_CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as e:
            raise SweepError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler there ({e}); start one "
                             "with `dask scheduler` and workers with `dask worker ADDRESS`") from None
    else:
        client = scheduler
    bar = _progress(len(todo), progress, "sweep (dask)")
    futs: dict = {}
    try:
        n_workers = len(client.nthreads())
        if n_workers == 0:
            try:
                client.wait_for_workers(1, timeout=DASK_WORKER_TIMEOUT)
            except TimeoutError:
                raise SweepError(f"--scheduler {client.scheduler.address}: no Dask workers connected within "
                                 f"{DASK_WORKER_TIMEOUT} s; "
                                 "start some with `dask worker ADDRESS`") from None
            n_workers = len(client.nthreads())
        if not todo:
            return n_workers
        scene_f = client.scatter(scene, broadcast=True)
        futs = {client.submit(_run_batch, scene_f, chunk, libs, pure=False): chunk for chunk in _batches(todo, batch)}
        for f in as_completed(list(futs)):
            chunk = futs.pop(f)
            try:
                rows = f.result()
            except Exception as e:  # a worker died or the task could not run
                rows = [{**p, **error_row(f"{type(e).__name__}: {e}")} for p in chunk]
            for row in rows:
                record(row)
                bar.update()
        return n_workers
    except BaseException:
        client.cancel(list(futs))
        raise
    finally:
        bar.close()
        if own:
            client.close()


__all__ = ["sweep", "SweepResult", "run_point", "run_points", "INDEX_COLUMNS", "WARNING_SEPARATOR", "LANES",
           # the specification (miura_fmu.studies.sweep_points)
           "SweepError", "make_points", "grid_points", "parse_grid", "parse_values", "parse_set", "read_points_csv",
           "point_key", "KEY_DIGITS"]
