"""FMI unit definitions from unit strings: ``"N.m.s/rad3"`` -> base-unit exponents.

A unit string is a product of symbols with integer powers, ``.``-separated, optionally over a
denominator after ``/`` (``"kg/m3"``, ``"N.m/rad3"``, ``"m/s2"``). The symbols are the SI base units
of FMI's BaseUnit (kg, m, s, rad) and the derived N, J, W; ``"1"`` is dimensionless. The display
units shown by FMI tools (``mm`` for ``m``, ...) come from `DISPLAY` and from a parameter's declared
display unit. Any unit a declaration uses is thus defined without a table to extend.
"""
from __future__ import annotations

import math
import re

#: symbols and their exponents in FMI's base units
SYMBOLS: dict[str, dict[str, int]] = {
    "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2}, "J": {"kg": 1, "m": 2, "s": -2}, "W": {"kg": 1, "m": 2, "s": -3},
}
#: display units by unit: [(name, factor, offset)], value_display = factor * value + offset
DISPLAY: dict[str, list[tuple[str, float, float]]] = {
    "m": [("mm", 1000.0, 0.0)],
    "rad": [("deg", 180.0 / math.pi, 0.0)],
    "rad/s": [("deg/s", 180.0 / math.pi, 0.0)],
    "J": [("mJ", 1000.0, 0.0)],
    "s": [("ms", 1000.0, 0.0)],
    "N/rad": [("mN/rad", 1000.0, 0.0)],
    "kg/m2": [("g/m2", 1000.0, 0.0)],
    "N": [("mN", 1000.0, 0.0)],
    "N.s": [("mN.s", 1000.0, 0.0)],
}
#: the display unit a variable of this unit starts in
DEFAULT_DISPLAY = {"m": "mm", "rad": "deg", "rad/s": "deg/s"}

_TERM = re.compile(r"^([A-Za-z]+?)(-?\d+)?$")


def base_exponents(unit: str) -> dict[str, int]:
    """{base unit: exponent} of a unit string; ValueError names the unit and the grammar."""
    num, _, den = unit.partition("/")
    out: dict[str, int] = {}
    for part, sign in ((num, 1), (den, -1)):
        if not part:
            continue
        for term in part.split("."):
            m = _TERM.match(term)
            if not m or m.group(1) not in SYMBOLS:
                raise ValueError(f"unit {unit!r} is invalid: `{term}` is not one of {', '.join(SYMBOLS)} with an "
                                 "optional integer power (e.g. 'N.m.s/rad3')")
            power = sign * int(m.group(2) or 1)
            for base, e in SYMBOLS[m.group(1)].items():
                out[base] = out.get(base, 0) + power * e
    return {b: e for b, e in out.items() if e}


def unit_definitions(units, extra_display: dict[str, list[tuple[str, float, float]]] | None = None) -> dict:
    """{unit: (base exponents, display units)} for these unit strings (dimensionless left out)."""
    extra = extra_display or {}
    out = {}
    for u in dict.fromkeys(units):
        if u in (None, "1"):
            continue
        displays = list(DISPLAY.get(u, []))
        for d in extra.get(u, []):
            if d[0] not in {x[0] for x in displays}:
                displays.append(d)
        out[u] = (base_exponents(u), displays)
    return out
