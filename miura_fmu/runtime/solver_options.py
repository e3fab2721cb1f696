"""Solver options: the one vocabulary and the one set of rules, for every caller (scenes, the CLI,
simulate, the FMU's model). Numpy only. The methods and their defaults are those of `methods`.

`SolverOptions` holds the method and its settings; its fields, method aside, are the library's
options vector in order (`miura_fmu.runtime.library.SolverLayout.options` is checked against them).
`OPTION_RULES` says what each must be; a bad value raises `SolverOptionError` naming it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .methods import METHODS, OPTION_DEFAULTS

class SolverOptionError(ValueError):
    """A solver option out of its range: `name` (the `SolverOptions` field), `value`, `rule` (what is valid)."""

    def __init__(self, name: str, value, rule: str):
        self.name, self.value, self.rule = name, value, rule
        super().__init__(f"solver option `{name}` = {value!r} is invalid: it must be {rule}")


#: what each solver option must be: the one set of rules, for every caller (scenes, the CLI, the FMU)
OPTION_RULES = {
    "method": "one of " + ", ".join(METHODS),
    "rtol": "a finite number in [1e-14, inf): > 0, and >= 1e-14 (double precision)",
    "atol": "a finite number > 0",
    "h": "a finite number of seconds > 0",
    "h_max": "a finite number of seconds >= 0 (0: no limit)",
    "max_steps": "a whole number >= 1",
    "h_init": "a finite number of seconds >= 0 (0: automatic)",
    "dense": "True or False",
}


def _option_ok(name: str, v) -> bool:
    if name == "method":
        return isinstance(v, str) and v in METHODS
    if name == "dense":
        return isinstance(v, (bool, np.bool_))
    if isinstance(v, bool):
        return False
    if name == "max_steps":
        return isinstance(v, (int, np.integer)) and v >= 1
    if not isinstance(v, (int, float)) or not math.isfinite(v):
        return False
    return v >= 1e-14 if name == "rtol" else v >= 0 if name in ("h_max", "h_init") else v > 0


@dataclass(frozen=True)
class SolverOptions:
    """Integration options. `rtol`/`atol` for the adaptive methods, `h` the RK4 step (s).

    `dense` (adaptive methods): True integrates continuously over the whole output grid and
    interpolates the outputs (DOPRI5's order-4 continuous extension, RODAS4's order-3 one), so the
    output grid does not limit the step size; False stops the integrator at every output time (what
    the FMU does when its master changes an input at every communication point). RK4 is fixed-step and always stops at output times.
    `max_steps` counts per output interval with dense = False, per run with dense = True.
    The fields are the names of the library's options vector (`SolverLayout.options`); `OPTION_RULES`
    says what each must be.
    """

    method: str = "dopri5"
    rtol: float = OPTION_DEFAULTS["rtol"]
    atol: float = OPTION_DEFAULTS["atol"]
    h: float = OPTION_DEFAULTS["h"]
    h_max: float = OPTION_DEFAULTS["h_max"]
    max_steps: int = OPTION_DEFAULTS["max_steps"]
    h_init: float = OPTION_DEFAULTS["h_init"]
    dense: bool = OPTION_DEFAULTS["dense"]

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not _option_ok(f.name, v):
                if f.name == "dense":
                    raise TypeError(f"solver option `dense` = {v!r} is invalid: it must be {OPTION_RULES['dense']}")
                raise SolverOptionError(f.name, v, OPTION_RULES[f.name])

    def vector(self) -> np.ndarray:
        """The C options vector: the fields in order (each loaded library's `SolverLayout.options` is
        checked to be these names in this order)."""
        return np.array([float(getattr(self, f.name)) for f in fields(self) if f.name != "method"])


    @property
    def method_info(self):
        """The method's row of the table (`miura_fmu.runtime.methods.METHODS`)."""
        return METHODS[self.method]


__all__ = ["OPTION_RULES", "SolverOptionError", "SolverOptions"]
