"""What an effect declares about itself, as plain data (no casadi): the one place each fact lives.

An effect module (``casadi_model/effects/<name>.py``) opens with its equations and holds one
`EffectDeclaration`: its parameters (unit, display unit, range, default, tunability, scene option),
inputs, outputs and energy accounts (each with its sign in the balance). Everything else derives
from these declarations: `miura_fmu.runtime.params` (validation, units), `miura_fmu.scenes` (scene
options, --set names), the FMU's variables (units, tunability, ModelStructure) and the energy
balance of `miura_fmu.simulate`. They reach the FMU as data: the compiled model's ``meta.json``
holds `as_dict()` of each effect built in, and `from_dict` reads it back without casadi.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping


@dataclass(frozen=True)
class Parameter:
    """A model parameter (SI units). ``lower``/``upper`` bound its range (None: unbounded), open or
    closed; ``rule`` overrides the generated wording of the range in error messages. ``option``
    names it in the effect's scene table (``[effects.<effect>]``); ``option_index`` places it in a
    vector option (e.g. ``g = [gx, gy, gz]``). ``display`` is (unit, factor) for FMU display units."""

    name: str
    unit: str
    description: str
    default: float
    lower: float | None = None
    upper: float | None = None
    lower_open: bool = False
    upper_open: bool = False
    tunable: bool = True
    option: str | None = None
    option_index: int | None = None
    rule: str | None = None
    display: tuple[str, float] | None = None

    def check(self, value: float) -> str | None:
        """None if `value` is in range, else the rule it breaks (for the error message)."""
        lo_bad = self.lower is not None and (value <= self.lower if self.lower_open else value < self.lower)
        hi_bad = self.upper is not None and (value >= self.upper if self.upper_open else value > self.upper)
        if not (lo_bad or hi_bad) and math.isfinite(value):
            return None
        return self.rule_text()

    def rule_text(self) -> str:
        """The range in words, as error messages say it ("> 0", "inside [0, 1] 1", or `rule`)."""
        if self.rule:
            return self.rule
        if self.lower is not None and self.upper is not None:
            return (f"inside {'(' if self.lower_open else '['}{self.lower:g}, {self.upper:g}"
                    f"{')' if self.upper_open else ']'} {self.unit}")
        if self.lower is not None:
            return f"{'>' if self.lower_open else '>='} {self.lower:g}"
        if self.upper is not None:
            return f"{'<' if self.upper_open else '<='} {self.upper:g}"
        return "a finite number"


@dataclass(frozen=True)
class Input:
    """An input of the model (an FMU input): held constant over each step, 0 unless a schedule says."""

    name: str
    unit: str
    description: str
    option: str | None = None


@dataclass(frozen=True)
class Output:
    """An output of the effect; ``per_half_cell``: one per half-cell, ``name[1..2N]``. ``event`` is
    (kind, measure) if the output marks an event while it is > 0 (contact while a half-cell's
    penetration is): `simulate` reports each such event with its start, count, duration and the
    largest value as ``max_<measure>``."""

    name: str
    unit: str
    description: str
    per_half_cell: bool = False
    event: tuple[str, str] | None = None


@dataclass(frozen=True)
class Account:
    """An energy account: a quadrature state E' = power. ``sign`` is its sign in the balance
    T + V + sum(sign E) = const: +1 for energy dissipated, -1 for work done on the tube."""

    name: str
    description: str
    sign: float = 1.0
    unit: str = "J"


@dataclass(frozen=True)
class EffectDeclaration:
    """One effect: its name, what it is, where it sits in the canonical order and what it declares."""

    name: str
    description: str
    order: int
    parameters: tuple[Parameter, ...] = ()
    inputs: tuple[Input, ...] = ()
    outputs: tuple[Output, ...] = ()
    accounts: tuple[Account, ...] = ()
    requires: tuple[str, ...] = field(default=())
    #: a parameter every |theta_init| must stay below with this effect on, and why (`params.start_problem`)
    start_below: str | None = None
    start_reason: str = ""

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON-able data (what ``meta.json`` holds)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "EffectDeclaration":
        def tup(v):
            return tuple(v) if isinstance(v, list) else v

        return cls(
            name=d["name"], description=d["description"], order=int(d["order"]),
            parameters=tuple(Parameter(**{k: tup(v) for k, v in p.items()}) for p in d.get("parameters", ())),
            inputs=tuple(Input(**i) for i in d.get("inputs", ())),
            outputs=tuple(Output(**{k: tup(v) for k, v in o.items()}) for o in d.get("outputs", ())),
            accounts=tuple(Account(**a) for a in d.get("accounts", ())),
            requires=tuple(d.get("requires", ())),
            start_below=d.get("start_below"), start_reason=d.get("start_reason", ""),
        )
