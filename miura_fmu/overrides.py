"""The one parser of ``NAME=VALUE`` overrides (``--set`` of every command, sweeps, build_fmu.py).

Rules, the same everywhere:

- a value is a number (``k=0.03``, ``lambda=2e5``) or a list written ``[v1, v2, ...]``
  (``c0=[0.01, 0.02, ...]``: one value per half-cell); the comma alone separates grid points in
  ``miura sweep --grid``, so a list needs its brackets;
- an integer parameter (``N``) takes an integer literal: ``N=6``, not ``N=6.0``;
- a name given twice is an error;
- values must be finite.

Names are checked by `Scene.with_overrides` (unknown names get a "did you mean" hint there).
Errors are `ValueError` naming the parameter, the value and what is valid.
"""
from __future__ import annotations

import math
from typing import Sequence

#: parameters that take whole numbers
INTEGER_PARAMETERS = ("N",)


def parse_value(name: str, text: str, where: str | None = None) -> float | int | list[float]:
    """The value of ``name`` from its text (see the module rules)."""
    where = where or f"--set {name}={text}"
    s = text.strip()
    if s.startswith("[") or s.endswith("]"):
        if not (s.startswith("[") and s.endswith("]")):
            raise ValueError(f"{where}: `{name}` = {text!r} is not a list: write [v1, v2, ...]")
        if name in INTEGER_PARAMETERS:
            raise ValueError(f"{where}: `{name}` takes one whole number, not a list")
        body = s[1:-1].strip()
        items = [e.strip() for e in body.split(",")] if body else []
        if not items or any(not e for e in items):
            raise ValueError(f"{where}: `{name}` = {text!r} has an empty entry: write [v1, v2, ...]")
        return [_real(f"{name}[{i}]", e, where) for i, e in enumerate(items, start=1)]
    if name in INTEGER_PARAMETERS:
        try:
            return int(s)
        except ValueError:
            raise ValueError(f"{where}: `{name}` = {text!r} is invalid: it takes a whole number written without "
                             f"a decimal point, e.g. {name}=6") from None
    return _real(name, s, where)


def _real(name: str, s: str, where: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise ValueError(f"{where}: `{name}` = {s!r} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"{where}: `{name}` = {s!r} is invalid: it must be a finite number")
    return v


def split_assignment(item: str, option: str = "--set") -> tuple[str, str]:
    """``"k=0.03"`` -> ("k", "0.03"), with a clear error for text without ``=`` or a name."""
    name, sep, value = item.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ValueError(f"{option} expects NAME=VALUE (e.g. {option} k=0.03), got {item!r}")
    return name, value


def parse_set(items: Sequence[str], option: str = "--set") -> dict:
    """``["t_end=2", "c0=[0.01, 0.02]"]`` -> {"t_end": 2.0, "c0": [0.01, 0.02]}; a name given twice is an error."""
    out: dict = {}
    for item in items:
        name, value = split_assignment(item, option)
        if name in out:
            raise ValueError(f"{option} {item}: `{name}` is given twice")
        out[name] = parse_value(name, value, f"{option} {item}")
    return out


def jsonable(v):
    """Plain JSON values (what `--json` prints, and what `--set NAME=[...]` reads back): numpy scalars
    and arrays unpacked, non-finite floats as null."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if hasattr(v, "tolist") and getattr(v, "ndim", 0) > 0:
        return jsonable(v.tolist())
    if hasattr(v, "item"):
        return jsonable(v.item())
    return v


__all__ = ["parse_set", "parse_value", "split_assignment", "jsonable", "INTEGER_PARAMETERS"]
