"""Parameter sweeps: many scenes, one row of indexes each, on all local cores or a Dask cluster.

A sweep is a list of *points*; a point maps scene parameter names (`Scene.with_overrides`, the
CLI's --set names) to numbers. Points come from a grid (the cartesian product of per-parameter
value lists, `grid_points`), from an explicit list (a CSV file whose header names the
parameters, `read_points_csv`), or both (every listed point crossed with the grid). Fixed values
(`fixed`, the CLI's --set) are added to every point and appear as columns too.

Each point is simulated with `simulate()` and reduced to one row (`run_point`)::

    <parameter columns>  settling_time_x settling_time_y overshoot_x overshoot_y_plus
    overshoot_y_minus settled x_tip_final y_tip_final max_theta status status_code message
    warnings rhs_evaluations steps wall_time point_time

SI units (m, s, rad). `status` is "success", "failure" (the integrator stopped: `message` says
why) or "error" (an exception, e.g. an invalid value such as k = -1: `message` is its text).
A failed point never stops the sweep.

Resume: with `out=FILE.csv`, rows are appended and flushed as points finish; on restart the
existing rows are read and every point already present (matched on its parameter values, each
rounded to 12 significant digits) is skipped, so only the missing points are computed.

Execution: `workers` processes on this machine (concurrent.futures), or `scheduler="tcp://..."`
for a Dask distributed cluster. The parent builds (or finds in the cache) each distinct compiled
model before any worker starts, so workers never compile the same model concurrently; the
workers get the cache folder and load the library once per process.
"""
from __future__ import annotations

import csv
import difflib
import itertools
import math
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..scenes import OVERRIDES, Scene, load_scene

#: the columns after the parameter columns, in order
INDEX_COLUMNS = (
    "settling_time_x", "settling_time_y", "overshoot_x", "overshoot_y_plus", "overshoot_y_minus",
    "settled", "x_tip_final", "y_tip_final", "max_theta", "status", "status_code", "message",
    "warnings", "rhs_evaluations", "steps", "wall_time", "point_time",
)
#: what joins a point's warnings in its `warnings` cell
WARNING_SEPARATOR = " | "
#: significant digits of the float key that matches a point to a CSV row on resume
KEY_DIGITS = 12


class SweepError(ValueError):
    """A sweep specification (grid, list, fixed values, output file) is invalid."""


# -- specification ------------------------------------------------------------------------------

def _check_name(name: str, where: str) -> str:
    name = name.strip()
    if name not in OVERRIDES:
        hint = difflib.get_close_matches(name, OVERRIDES, n=1)
        extra = f" (did you mean `{hint[0]}`?)" if hint else ""
        raise SweepError(f"{where}: unknown parameter `{name}`{extra}; sweepable parameters: {', '.join(OVERRIDES)}")
    return name


def _number(name: str, value: Any, where: str) -> float | int:
    """A finite number (int for N when whole); strings are parsed."""
    v = value
    if isinstance(v, str):
        s = v.strip()
        try:
            v = float(s)
        except ValueError:
            raise SweepError(f"{where}: `{name}` = {value!r} is not a number") from None
    elif isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise SweepError(f"{where}: `{name}` = {value!r} is not a number (got {type(value).__name__})")
    v = float(v)
    if not math.isfinite(v):
        raise SweepError(f"{where}: `{name}` = {value!r} is invalid: it must be a finite number")
    if name == "N" and v.is_integer():
        return int(v)
    return v


def parse_values(name: str, spec: str) -> list[float | int]:
    """Values of one grid axis from text.

    ``a:b:n`` is numpy.linspace(a, b, n), ``a:b:n:log`` numpy.geomspace(a, b, n), ``v1,v2,...`` a
    list, ``v`` one value.
    """
    where = f"--grid {name}={spec}"
    spec = spec.strip()
    if not spec:
        raise SweepError(f"{where}: empty grid: give a:b:n, a:b:n:log or v1,v2,...")
    if ":" in spec:
        parts = [p.strip() for p in spec.split(":")]
        log = len(parts) == 4 and parts[3].lower() in ("log", "geom")
        if len(parts) not in (3, 4) or (len(parts) == 4 and not log):
            raise SweepError(f"{where}: a range is a:b:n (linspace) or a:b:n:log (geomspace), got {spec!r}")
        a = _number(name, parts[0], where)
        b = _number(name, parts[1], where)
        try:
            n = float(parts[2])
        except ValueError:
            raise SweepError(f"{where}: the number of points n = {parts[2]!r} is not a whole number >= 1") from None
        if not n.is_integer() or n < 1:
            raise SweepError(f"{where}: the number of points n = {parts[2]!r} is not a whole number >= 1")
        if log and (a == 0 or b == 0 or (a < 0) != (b < 0)):
            raise SweepError(f"{where}: a log range needs a and b nonzero and of the same sign, got a = {a!r}, b = {b!r}")
        vals = (np.geomspace if log else np.linspace)(float(a), float(b), int(n))
        return [_number(name, float(v), where) for v in vals]
    items = [s for s in spec.split(",")]
    if any(not s.strip() for s in items):
        raise SweepError(f"{where}: empty value in the list {spec!r}")
    return [_number(name, s, where) for s in items]


def parse_grid(items: Sequence[str]) -> dict[str, list]:
    """``["mu=1:50:50", "k=0.005,0.01"]`` -> {"mu": [...], "k": [...]}."""
    axes: dict[str, list] = {}
    for item in items:
        if "=" not in item:
            raise SweepError(f"--grid expects NAME=VALUES (e.g. mu=1:50:50 or k=0.005,0.01), got {item!r}")
        name, spec = item.split("=", 1)
        name = _check_name(name, f"--grid {item}")
        if name in axes:
            raise SweepError(f"--grid {item}: `{name}` is given twice; give each parameter once")
        axes[name] = parse_values(name, spec)
    return axes


def grid_points(axes: Mapping[str, Iterable]) -> list[dict]:
    """The cartesian product of the axes (the last axis varies fastest)."""
    names, lists = [], []
    for name, values in axes.items():
        name = _check_name(name, "grid")
        vals = [_number(name, v, f"grid `{name}`") for v in values]
        if not vals:
            raise SweepError(f"grid: `{name}` has no values (empty grid)")
        names.append(name)
        lists.append(vals)
    return [dict(zip(names, combo)) for combo in itertools.product(*lists)]


def read_points_csv(path: str | Path) -> list[dict]:
    """Points from a CSV file: a header of parameter names, one point a row."""
    path = Path(path)
    if not path.exists():
        raise SweepError(f"--list {path}: the file does not exist")
    with open(path, newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise SweepError(f"--list {path}: the file is empty; it needs a header of parameter names and one row per point")
    header = [_check_name(h, f"--list {path} (header)") for h in rows[0]]
    if len(set(header)) != len(header):
        raise SweepError(f"--list {path}: the header {rows[0]} names a parameter twice")
    points = []
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise SweepError(f"--list {path}, row {i}: {len(row)} values for {len(header)} columns ({', '.join(header)})")
        points.append({h: _number(h, v, f"--list {path}, row {i}") for h, v in zip(header, row)})
    if not points:
        raise SweepError(f"--list {path}: no points (only a header)")
    return points


def make_points(grid: Mapping[str, Iterable] | None = None, points: Sequence[Mapping] | None = None,
                fixed: Mapping[str, Any] | None = None) -> list[dict]:
    """Listed points crossed with the grid, plus the fixed values; validated names and numbers."""
    fixed = {_check_name(k, "fixed value"): _number(k, v, f"fixed value `{k}`") for k, v in (fixed or {}).items()}
    gp = grid_points(grid) if grid else [{}]
    if points is None:
        lp = [{}]
    else:
        lp = [{_check_name(k, f"point {i + 1}"): _number(k, v, f"point {i + 1}") for k, v in p.items()}
              for i, p in enumerate(points)]
        if not lp:
            raise SweepError("the list of points is empty")
        names = list(lp[0])
        for i, p in enumerate(lp):
            if list(p) != names:
                raise SweepError(f"point {i + 1} sets {sorted(p)}, but point 1 sets {sorted(names)}; every point must set the same parameters")
    if not grid and points is None:
        raise SweepError("nothing to sweep: give a grid (--grid NAME=a:b:n) or a list of points (--list FILE.csv)")
    gnames, lnames = set(gp[0]), set(lp[0])
    for a, b, what in ((gnames, lnames, "the grid and the list"), (gnames | lnames, set(fixed), "the sweep and the fixed values (--set)")):
        both = a & b
        if both:
            raise SweepError(f"{what} both set {', '.join(sorted(both))}; set each parameter in one place")
    return [{**l, **g, **fixed} for l in lp for g in gp]


def point_key(point: Mapping[str, Any], names: Sequence[str]) -> tuple:
    """A key that matches a point to a CSV row: each value rounded to KEY_DIGITS significant digits."""
    out = []
    for n in names:
        v = float(point[n])
        out.append(repr(float(f"{v:.{KEY_DIGITS}g}")) if math.isfinite(v) else repr(v))
    return tuple(out)


# -- one point ----------------------------------------------------------------------------------

_LIBRARIES: dict[tuple, Path] = {}


def _library(N: int, effects: tuple, hint: str | None, per_half_cell: tuple = ()) -> Path:
    """The compiled model's folder: the parent's hint if it exists here, else build/find it once per process."""
    key = (N, tuple(effects), tuple(per_half_cell))
    if key not in _LIBRARIES:
        if hint and (Path(hint) / "meta.json").exists():
            _LIBRARIES[key] = Path(hint)
        else:
            from ..simulate import model_library

            _LIBRARIES[key] = model_library(N, effects, per_half_cell)
    return _LIBRARIES[key]


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return "" if v is None else str(v)


def _error_row(message: str, t0: float | None = None) -> dict:
    row = {c: math.nan for c in INDEX_COLUMNS}
    row.update(settled=False, status="error", status_code=-1, message=message, warnings="",
               rhs_evaluations=0, steps=0, point_time=0.0 if t0 is None else time.perf_counter() - t0)
    return row


def run_point(scene: Scene, point: Mapping[str, Any], libraries: Mapping | None = None) -> dict:
    """Simulate one point and reduce it to a row (parameters then INDEX_COLUMNS); never raises."""
    t0 = time.perf_counter()
    try:
        from ..simulate import simulate

        sc = scene.with_overrides(dict(point))
        spec = (sc.params.N, tuple(sc.effects), sc.params.per_half_cell)
        hint = (libraries or {}).get(spec)
        r = simulate(sc, library=_library(*spec[:2], hint, spec[2]))
        s = r.summary()
        row = {c: s[c] for c in INDEX_COLUMNS if c in s}
        row["warnings"] = WARNING_SEPARATOR.join(s["warnings"])
        row["point_time"] = time.perf_counter() - t0
    except Exception as e:  # a study keeps going past a failed run and records it
        row = _error_row(f"{type(e).__name__}: {e}", t0)
    return {**dict(point), **row}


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

    def write_csv(self, path: str | Path) -> None:
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(self.columns)
            for row in self.rows:
                w.writerow([_fmt(row.get(c)) for c in self.columns])


def read_results(path: str | Path) -> list[dict]:
    """Rows of a sweep CSV as dicts of strings (see `parse_row` for numbers)."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def parse_row(row: Mapping[str, str]) -> dict:
    """Numbers back from a sweep CSV row (floats; ints for the counts; bool for `settled`)."""
    out: dict[str, Any] = {}
    for k, v in row.items():
        if k in ("status", "message", "warnings"):
            out[k] = v
        elif k == "settled":
            out[k] = v == "True"
        elif k in ("status_code", "rhs_evaluations", "steps", "N"):
            out[k] = int(float(v))
        else:
            out[k] = float(v)
    return out


def _prepare_out(path: Path, columns: list[str], parameters: list[str]) -> set[tuple]:
    """Read the keys already in `path` (and repair a torn last line); write the header if new."""
    if not path.exists() or path.stat().st_size == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="") as fh:
            csv.writer(fh).writerow(columns)
        return set()
    text = path.read_text()
    if not text.endswith("\n"):  # a run was killed while writing a row: drop the torn row
        text = text[: text.rfind("\n") + 1]
        path.write_text(text)
    reader = csv.reader(text.splitlines())
    header = next(reader, None)
    if header is None:
        with open(path, "w", newline="") as fh:
            csv.writer(fh).writerow(columns)
        return set()
    have = [h for h in header if h not in INDEX_COLUMNS]
    if set(have) != set(parameters) or header[len(have):] != list(INDEX_COLUMNS):
        raise SweepError(
            f"--out {path}: the existing file has the parameter columns {have} but this sweep sets "
            f"{parameters}; resume with the same parameters or write to another file")
    done = set()
    for row in reader:
        if len(row) != len(header):
            continue
        rec = dict(zip(header, row))
        try:
            done.add(point_key(rec, parameters))
        except ValueError:
            continue
    return done


# -- the sweep ----------------------------------------------------------------------------------

def _prebuild(scene: Scene, points: Sequence[Mapping]) -> tuple[dict, dict]:
    """Build each distinct compiled model once, in this process; {(N, effects): folder}, {(N, effects): error}."""
    from ..simulate import model_library

    needed = set()
    for p in points:
        try:
            sc = scene.with_overrides(dict(p))
        except Exception:  # the worker records this point's error
            continue
        needed.add((sc.params.N, tuple(sc.effects), sc.params.per_half_cell))
    libs, errors = {}, {}
    for N, eff, phc in sorted(needed):
        try:
            libs[(N, eff, phc)] = str(model_library(N, eff, phc))
        except Exception as e:
            errors[(N, eff, phc)] = f"building the model for N = {N}, effects = {list(eff)} failed: {type(e).__name__}: {e}"
    return libs, errors


def _progress(total: int, enabled: bool, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, disable=not enabled, desc=desc, unit="pt", file=sys.stderr, dynamic_ncols=True)


def sweep(scene: Scene | str | None = None, grid: Mapping[str, Iterable] | None = None,
          points: Sequence[Mapping] | None = None, fixed: Mapping[str, Any] | None = None, *,
          out: str | Path | None = None, workers: int | None = None, scheduler: str | Any | None = None,
          progress: bool = True) -> SweepResult:
    """Run a parameter sweep; see the module docstring.

    scene:     a Scene, scene name or path (default paper-nominal).
    grid:      {name: values}: the cartesian product of the values.
    points:    explicit points [{name: value}, ...] (crossed with the grid if both are given).
    fixed:     {name: value} added to every point.
    out:       CSV file: rows are appended as points finish; points already in it are skipped.
    workers:   local processes (default: all cores); 1 runs in this process.
    scheduler: a Dask scheduler address ("tcp://host:port") or a dask.distributed.Client.
    progress:  show a tqdm progress bar on stderr.
    """
    t_start = time.perf_counter()
    if scene is None or isinstance(scene, (str, Path)):
        scene = load_scene(scene or "paper-nominal")
    if not isinstance(scene, Scene):
        raise TypeError(f"`scene` must be a Scene, a scene name or a path, got {type(scene).__name__}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SweepError(f"`workers` = {workers!r} is invalid: it must be a whole number >= 1")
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

    fh = open(out, "a", newline="") if out is not None else None
    writer = csv.writer(fh) if fh else None

    def record(row: dict) -> None:
        res.rows.append(row)
        res.computed += 1
        if row.get("status") != "success":
            res.failed += 1
        if writer:
            writer.writerow([_fmt(row.get(c)) for c in columns])
            fh.flush()

    try:
        if todo:
            libs, build_errors = _prebuild(scene, todo)
            runnable = []
            for p in todo:
                err = None
                try:
                    sc = scene.with_overrides(dict(p))
                    err = build_errors.get((sc.params.N, tuple(sc.effects), sc.params.per_half_cell))
                except Exception:
                    pass
                if err:
                    record({**p, **_error_row(err)})
                else:
                    runnable.append(p)
            if scheduler is not None:
                res.scheduler = scheduler if isinstance(scheduler, str) else str(scheduler.scheduler.address)
                res.workers = _run_dask(scene, runnable, libs, scheduler, record, progress)
            else:
                n = workers or os.cpu_count() or 1
                res.workers = min(n, max(len(runnable), 1))
                _run_local(scene, runnable, libs, res.workers, record, progress)
    finally:
        if fh:
            fh.close()
    res.wall_time = time.perf_counter() - t_start
    return res


def _run_local(scene, todo, libs, workers, record, progress) -> None:
    bar = _progress(len(todo), progress, "sweep")
    try:
        if workers == 1:
            for p in todo:
                record(run_point(scene, p, libs))
                bar.update()
            return
        ex = ProcessPoolExecutor(max_workers=workers)
        try:
            futs = {ex.submit(run_point, scene, p, libs): p for p in todo}
            pending = set(futs)
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    try:
                        row = f.result()
                    except BrokenProcessPool as e:  # every pending point fails with it: keep them for a resume
                        raise RuntimeError(
                            f"a worker process died ({e}); the finished points are saved: rerun to compute the "
                            "rest (with --workers 1 to see which point kills it)") from e
                    except Exception as e:  # the point could not be sent or returned (pickling, ...)
                        row = {**futs[f], **_error_row(f"{type(e).__name__}: {e}")}
                    record(row)
                    bar.update()
        finally:  # on Ctrl-C do not run the rest: the finished rows are in the CSV already
            ex.shutdown(wait=True, cancel_futures=True)
    finally:
        bar.close()


def _run_dask(scene, todo, libs, scheduler, record, progress) -> int:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise SweepError("`scheduler` needs dask.distributed: pip install 'dask[distributed]'") from None
    own = isinstance(scheduler, str)
    if own:
        try:
            client = Client(scheduler, timeout="20s")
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
                client.wait_for_workers(1, timeout=30)
            except TimeoutError:
                raise SweepError(f"--scheduler {client.scheduler.address}: no Dask workers connected within 30 s; "
                                 "start some with `dask worker ADDRESS`") from None
            n_workers = len(client.nthreads())
        if not todo:
            return n_workers
        scene_f = client.scatter(scene, broadcast=True)
        futs = {client.submit(run_point, scene_f, p, libs, pure=False): p for p in todo}
        for f in as_completed(list(futs)):
            p = futs.pop(f)
            try:
                row = f.result()
            except Exception as e:  # a worker died or the task could not run
                row = {**p, **_error_row(f"{type(e).__name__}: {e}")}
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


# -- command line (`miura sweep`, registered in cli.py) ------------------------------------------

def parse_set(items: Sequence[str]) -> dict:
    """``["t_end=2", "k=0.01"]`` -> {"t_end": 2.0, "k": 0.01}."""
    from ..overrides import parse_value, split_assignment

    out: dict[str, Any] = {}
    for item in items:
        try:
            name, value = split_assignment(item)
        except ValueError as e:
            raise SweepError(str(e)) from None
        name = _check_name(name, f"--set {item}")
        if name in out:
            raise SweepError(f"--set {item}: `{name}` is given twice")
        try:
            out[name] = parse_value(name, value, f"--set {item}")
        except ValueError as e:
            raise SweepError(str(e)) from None
    return out


def print_summary(res: SweepResult, file=None) -> None:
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
        for m, n in sorted(msgs.items(), key=lambda kv: -kv[1])[:5]:
            print(f"  failed x{n}: {m}", file=file)


def cli_sweep(args) -> int:
    """The `miura sweep` handler: 0 all points succeeded, 1 some failed, 130 interrupted (resumable);
    a SweepError (bad input) is exit 2 in cli.main."""
    grid = parse_grid(args.grid) if args.grid else None
    points = read_points_csv(args.list) if args.list else None
    fixed = parse_set(args.set) if args.set else None
    try:
        res = sweep(args.scene, grid, points, fixed, out=args.out, workers=args.workers, scheduler=args.scheduler,
                    progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"miura sweep: interrupted; the finished points are in {args.out}: rerun the same command to "
              "compute the rest", file=sys.stderr)
        return 130
    print_summary(res)
    return 0 if res.success else 1


__all__ = ["sweep", "SweepResult", "SweepError", "run_point", "make_points", "grid_points", "parse_grid",
           "parse_values", "parse_set", "read_points_csv", "read_results", "parse_row", "point_key", "cli_sweep",
           "print_summary", "INDEX_COLUMNS"]
