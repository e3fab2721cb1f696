"""One row of a sweep (`miura_fmu.studies.sweep`): a point, or a batch of points, simulated and reduced to its
parameters and INDEX_COLUMNS; what a sweep's worker runs. Never raises: a failed point is a row whose `status`
says so."""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..scenes import Scene
from ..simulate import model_library, simulate

#: the columns after the parameter columns, in order
INDEX_COLUMNS = (
    "settling_time_x", "settling_time_y", "overshoot_x", "overshoot_y_plus", "overshoot_y_minus",
    "settled", "x_tip_final", "y_tip_final", "max_theta", "status", "status_code", "message",
    "warnings", "method", "rhs_evaluations", "steps", "wall_time", "point_time",
)
#: what joins a point's warnings in its `warnings` cell
WARNING_SEPARATOR = " | "


_LIBRARIES: dict[tuple, Path] = {}


#: glibc's mallopt parameters: free memory kept at the top of the heap up to this many bytes, and blocks from this
#: size on mapped on their own (each then page-faulted in afresh)
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
HEAP_KEPT = 256 << 20


def keep_heap() -> None:
    """A sweep's worker process keeps the memory it frees (glibc: mallopt): a point's arrays (its states and outputs,
    megabytes) then reuse the last point's pages instead of mapping fresh ones, whose page faults cost as much as
    computing the outputs (measured: 3.1 against 1.3 ms for the outputs of 6001 states). Elsewhere nothing."""
    import ctypes
    import ctypes.util
    import platform

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    libc.mallopt(M_TRIM_THRESHOLD, HEAP_KEPT)
    libc.mallopt(M_MMAP_THRESHOLD, 32 << 20)  # the largest glibc documents


def model_key(scene: Scene) -> tuple:
    """What selects a scene's compiled model: (N, effects, the per-half-cell parameters)."""
    return scene.params.N, tuple(scene.effects), tuple(scene.params.per_half_cell)


def _library(key: tuple, hint: str | None) -> Path:
    """The compiled model's folder: the parent's hint if it exists here, else build/find it once per process."""
    if key not in _LIBRARIES:
        if hint and (Path(hint) / "meta.json").exists():
            _LIBRARIES[key] = Path(hint)
        else:
            _LIBRARIES[key] = model_library(*key)
    return _LIBRARIES[key]


def error_row(message: str, t0: float | None = None) -> dict:
    row = {c: math.nan for c in INDEX_COLUMNS}
    row.update(settled=False, status="error", status_code=-1, message=message, warnings="",
               rhs_evaluations=0, steps=0, point_time=0.0 if t0 is None else time.perf_counter() - t0)
    return row


def _result_row(r) -> dict:
    s = r.summary()
    row = {c: s[c] for c in INDEX_COLUMNS if c in s}
    row["warnings"] = WARNING_SEPARATOR.join(s["warnings"])
    return row


def run_point(scene: Scene, point: Mapping[str, Any], libraries: Mapping | None = None) -> dict:
    """Simulate one point and reduce it to a row (parameters then INDEX_COLUMNS); never raises."""
    t0 = time.perf_counter()
    try:
        sc = scene.with_overrides(dict(point))
        key = model_key(sc)
        row = _result_row(simulate(sc, library=_library(key, (libraries or {}).get(key))))
        row["point_time"] = time.perf_counter() - t0
    except Exception as e:  # a study keeps going past a failed run and records it
        row = error_row(f"{type(e).__name__}: {e}", t0)
    return {**dict(point), **row}


def run_points(scene: Scene, points: Sequence[Mapping[str, Any]], libraries: Mapping | None = None) -> list[dict]:
    """Simulate a batch of points (`miura_fmu.lockstep.simulate_many`: in lockstep where they can share a run) and
    reduce each to its row, in order; never raises (a point that fails alone is an error row)."""
    from ..lockstep import simulate_many

    t0 = time.perf_counter()
    scenes: list = []
    for p in points:
        try:
            sc = scene.with_overrides(dict(p))
            key = model_key(sc)
            scenes.append((sc, _library(key, (libraries or {}).get(key))))
        except Exception as e:
            scenes.append(error_row(f"{type(e).__name__}: {e}"))
    rows: list = list(scenes)
    runnable = [i for i, v in enumerate(scenes) if isinstance(v, tuple)]
    i = 0
    while i < len(runnable):  # consecutive points of one model library, in one call
        j = i + 1
        while j < len(runnable) and scenes[runnable[j]][1] == scenes[runnable[i]][1]:
            j += 1
        idx = runnable[i:j]
        try:
            results = simulate_many([scenes[k][0] for k in idx], library=scenes[idx[0]][1])
            for k, r in zip(idx, results):
                rows[k] = _result_row(r)
        except Exception:  # one of them raised: run each alone, so that only its own row is an error
            for k in idx:
                rows[k] = {c: v for c, v in run_point(scene, points[k], libraries).items() if c in INDEX_COLUMNS}
        i = j
    share = (time.perf_counter() - t0) / max(len(points), 1)
    return [{**dict(p), **row, "point_time": share} for p, row in zip(points, rows)]


__all__ = ["INDEX_COLUMNS", "WARNING_SEPARATOR", "error_row", "keep_heap", "model_key", "run_point", "run_points"]
