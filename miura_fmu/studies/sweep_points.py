"""The points of a parameter sweep: what `miura sweep --grid/--list/--set` and `sweep(grid=, points=, fixed=)` say.

A point maps scene parameter names (`Scene.with_overrides`, the CLI's --set names) to numbers.
Points come from a grid (the cartesian product of per-parameter value lists, `grid_points`, from
text by `parse_grid`), from an explicit list (a CSV file whose header names the parameters,
`read_points_csv`), or both (every listed point crossed with the grid, `make_points`). Fixed values
(the CLI's --set, `parse_set`) are added to every point. `point_key` matches a point to a row of a
sweep's CSV (each value rounded to KEY_DIGITS significant digits), which is how a sweep resumes.
Every mistake is a `SweepError` naming the parameter, the value and what is valid.
"""
from __future__ import annotations

import difflib
import itertools
import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..overrides import parse_value, split_assignment
from ..scenes import OVERRIDES
from ..tables import read_records

#: significant digits of the float key that matches a point to a CSV row on resume
KEY_DIGITS = 12


class SweepError(ValueError):
    """A sweep specification (grid, list, fixed values, output file) is invalid."""


def _check_name(name: str, where: str) -> str:
    name = name.strip()
    if name not in OVERRIDES:
        hint = difflib.get_close_matches(name, OVERRIDES, n=1)
        extra = f" (did you mean `{hint[0]}`?)" if hint else ""
        raise SweepError(f"{where}: unknown parameter `{name}`{extra}; sweepable parameters: {', '.join(OVERRIDES)}")
    return name


def _number(name: str, value: Any, where: str) -> float | int:
    """A finite number (int for N when whole). Text is read by the one override parser
    (`miura_fmu.overrides.parse_value`: N takes an integer literal), as one number, not a list."""
    if isinstance(value, str):
        try:
            v = parse_value(name, value, where)
        except ValueError as e:
            raise SweepError(str(e)) from None
        if isinstance(v, list):
            raise SweepError(f"{where}: `{name}` = {value!r}: a point takes one number here, not a list")
        return v
    v = value
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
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
    rows = read_records(path, comments=True)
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


def parse_set(items: Sequence[str]) -> dict:
    """``["t_end=2", "k=0.01"]`` -> {"t_end": 2.0, "k": 0.01}."""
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


__all__ = ["SweepError", "parse_values", "parse_grid", "grid_points", "read_points_csv", "make_points", "parse_set",
           "point_key", "KEY_DIGITS"]
