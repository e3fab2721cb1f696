"""The validated parameter object of the Miura-ori tube.

Geometry (Table 1 of Wu, Fang, Chen, Xu; SI units)::

    a_A = 38.1 mm, b = 38.1 mm, gamma_A = 60 deg, gamma_B = 75 deg,
    a_B = a_A cos(gamma_A) / cos(gamma_B) = 73.6 mm            (Eq. 1, derived)

Physical parameters (Table 2, in SI; docs/model.md)::

    k      = 0.02 N/rad        crease stiffness per unit crease length
    mu     = 10                stiffness ratio of the top-sheet shared creases
    lambda = 2e4               k* = lambda * k * (1 mm)   (Eq. 16, reference length 1 mm)
    c0     = 0.005 N s/rad     crease damping per unit crease length
    rho    = 1.95 kg/m^2       areal density of the facets
    theta0 = 60 deg            stress-free fold angle theta_A^0
    theta_init = 86.4 deg      initial fold angle of every half-cell (released at rest)

Casadi-free. The effects' own parameters are declared into it by whoever knows them: `casadi_model.effects`
when it is imported (in process), the tube's FMU model from its meta.json (in the FMU).
"""
from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from .declaration import EffectDeclaration, Parameter
from .effect_declarations import DECLARATIONS, LAMBDA_MAX, LAMBDA_RULE

#: parameters that may be given per half-cell (a 2N list) instead of one number
PER_HALF_CELL = ("c0",)

#: reference length that turns lambda into k* = lambda * k * LAMBDA_REFERENCE_LENGTH (m)
LAMBDA_REFERENCE_LENGTH = 1e-3
DEG = math.pi / 180.0

#: the parameters of every model: name -> (unit, meaning); `lambda` and `c0` (declared by the
#: effects `transverse` and `damping`) sit between mu and rho
_CORE_INFO: dict[str, tuple[str, str]] = {
    "N": ("1", "number of stacked Miura-ori cells (2N half-cells)"),
    "a_A": ("m", "crease length a of the bottom sheet A"),
    "b": ("m", "crease length b shared by both sheets"),
    "gamma_A": ("rad", "sector angle of sheet A"),
    "gamma_B": ("rad", "sector angle of sheet B"),
    "k": ("N/rad", "crease rotational stiffness per unit length"),
    "mu": ("1", "stiffness ratio of the shared creases of sheet B"),
    "rho": ("kg/m2", "areal density of the facets"),
    "theta0": ("rad", "stress-free fold angle theta_A^0"),
    "theta_init": ("rad", "initial fold angle theta_A of the half-cells"),
    "theta_dot_init": ("rad/s", "initial fold rate of the half-cells"),
}
_ANGLE_RULE = "strictly inside (-pi/2, pi/2) rad, i.e. (-90, 90) deg"
_SECTOR_RULE = "inside (0, pi/2) rad, i.e. (0, 90) deg"
#: the range of each core parameter (lower, upper, open?): TubeParameters checks them, the FMU declares
#: them as min/max and its engine enforces them; `c0` holds for each c0[i]
CORE_RANGES: dict[str, Parameter] = {
    n: Parameter(n, "", "", math.nan, lower=lo, upper=hi, lower_open=lo_open, upper_open=hi_open, rule=rule)
    for n, lo, hi, lo_open, hi_open, rule in (
        ("a_A", 0.0, None, True, False, None), ("b", 0.0, None, True, False, None),
        ("k", 0.0, None, True, False, None), ("rho", 0.0, None, True, False, None),
        ("mu", 0.0, None, True, False, None), ("lambda", 0.0, LAMBDA_MAX, True, False, LAMBDA_RULE),
        ("c0", 0.0, None, False, False, None),
        ("gamma_A", 0.0, math.pi / 2, True, True, _SECTOR_RULE), ("gamma_B", 0.0, math.pi / 2, True, True, _SECTOR_RULE),
        ("theta0", -math.pi / 2, math.pi / 2, True, True, _ANGLE_RULE),
        ("theta_init", -math.pi / 2, math.pi / 2, True, True, _ANGLE_RULE))}

#: parameters of the paper's model that effects declare but TubeParameters validates itself
PAPER_EFFECT_PARAMETERS = ("lambda", "c0")

#: the parameters the effects declare (`effect_declarations`, declared below when this module is imported)
EFFECT_PARAMETERS: dict[str, Parameter] = {}

#: the names a scene, the CLI (--set) and the FMU use, with their units and meaning (core, then effects)
PARAMETER_INFO: dict[str, tuple[str, str]] = {}


def _rebuild_info() -> None:
    PARAMETER_INFO.clear()
    for name, info in _CORE_INFO.items():
        PARAMETER_INFO[name] = info
        if name == "mu":
            for n in PAPER_EFFECT_PARAMETERS:
                if n in EFFECT_PARAMETERS:
                    PARAMETER_INFO[n] = (EFFECT_PARAMETERS[n].unit, EFFECT_PARAMETERS[n].description)
    for n, d in EFFECT_PARAMETERS.items():
        PARAMETER_INFO.setdefault(n, (d.unit, d.description))


def declare_parameters(parameters: Sequence[Parameter]) -> None:
    """Make effect parameters known (this module declares every effect's when it is imported; the FMU
    declares those of its meta.json again). Declaring a name again replaces its declaration."""
    for d in parameters:
        EFFECT_PARAMETERS[d.name] = d
    _rebuild_info()


def _generic() -> list[Parameter]:
    return [d for n, d in EFFECT_PARAMETERS.items() if n not in PAPER_EFFECT_PARAMETERS]


# every effect's parameters, from the declarations' data (whatever was imported first; inside the FMU the
# model's meta.json declares those built in again, to the same values)
declare_parameters([p for d in DECLARATIONS for p in d.parameters])


def start_problem(params: "TubeParameters", declarations: Sequence[EffectDeclaration]) -> str | None:
    """None if the start values suit the effects of these declarations, else what is wrong: every
    |theta_init| must stay below the parameter an effect names in `EffectDeclaration.start_below`
    (contact: `contact_angle`). The one check of it, for scenes and the FMU alike."""
    worst = max(abs(v) for v in params.theta_init)
    for d in declarations:
        if d.start_below is not None and worst >= (limit := params.get(d.start_below)):
            return (f"the initial angle |theta_init| = {worst!r} rad is beyond `{d.start_below}` = {limit!r} rad: it must "
                    f"stay below it ({d.start_reason})")
    return None


def _fail(name: str, value: Any, rule: str) -> ValueError:
    return ValueError(f"parameter `{name}` = {value!r} is invalid: it must be {rule}")


def _real(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            import numpy as np  # numpy scalars are fine; lazy: params stays numpy-free

            if isinstance(value, np.generic) and np.issubdtype(type(value), np.number):
                value = float(value)
            else:
                raise TypeError
        except TypeError:
            raise TypeError(
                f"parameter `{name}` must be a real number, got {type(value).__name__} {value!r}"
            ) from None
    value = float(value)
    if not math.isfinite(value):
        raise _fail(name, value, "a finite number")
    return value


def _angles(name: str, value: Any, n: int) -> tuple[float, ...]:
    """A scalar (uniform) or one value per half-cell."""
    if isinstance(value, (list, tuple)) or (hasattr(value, "shape") and getattr(value, "ndim", 0) > 0):
        vals = tuple(_real(f"{name}[{i + 1}]", v) for i, v in enumerate(list(value)))
        if len(vals) != n:
            raise ValueError(
                f"parameter `{name}` has {len(vals)} values; give one number (uniform) "
                f"or one per half-cell, i.e. 2N = {n}"
            )
        return vals
    return (_real(name, value),) * n


def _is_sequence(value: Any) -> bool:
    return isinstance(value, (list, tuple)) or (hasattr(value, "shape") and getattr(value, "ndim", 0) > 0)


def _damping(value: Any, n: int) -> float | tuple[float, ...]:
    """c0: one number (uniform), or one per half-cell (2N numbers, each finite and >= 0)."""
    if _is_sequence(value):
        vals = list(value)
        if len(vals) != n:
            raise ValueError(
                f"parameter `c0` = {vals!r} is invalid: a per-half-cell damping needs one value per half-cell, "
                f"i.e. 2N = {n} values (or give one number for a uniform c0)")
        out = []
        for i, v in enumerate(vals, start=1):
            x = _real(f"c0[{i}]", v)
            if x < 0:
                raise ValueError(f"parameter `c0` = {vals!r} is invalid: every c0[i] must be a finite number >= 0 "
                                 f"(N s/rad), but c0[{i}] = {x!r}")
            out.append(x)
        return tuple(out)
    c0 = _real("c0", value)
    if (rule := CORE_RANGES["c0"].check(c0)) is not None:
        raise _fail("c0", c0, rule)
    return c0


def split_index(name: str) -> tuple[str, int | None]:
    """``"c0[3]"`` -> (``"c0"``, 3); ``"k"`` -> (``"k"``, None)."""
    base, bracket, rest = name.partition("[")
    if not bracket or not rest.endswith("]") or not rest[:-1].isdigit():
        return name, None
    return base, int(rest[:-1])


@dataclass(frozen=True)
class TubeParameters:
    """All parameters of one tube, validated when made; SI units, angles in rad.

    ``theta_init`` and ``theta_dot_init`` accept a number (uniform over the 2N half-cells)
    or a sequence of 2N numbers; they are stored as 2N-tuples. ``c0`` is one number (uniform
    damping) or 2N numbers (per-half-cell damping, stored as a 2N-tuple): the model built for a
    per-half-cell c0 has the parameters ``c0[1]`` .. ``c0[2N]`` (`per_half_cell`).
    """

    N: int = 6
    a_A: float = 38.1e-3
    b: float = 38.1e-3
    gamma_A: float = 60.0 * DEG
    gamma_B: float = 75.0 * DEG
    k: float = 0.02
    mu: float = 10.0
    lambda_: float = 2e4
    c0: Any = 0.005
    rho: float = 1.95
    theta0: float = 60.0 * DEG
    theta_init: Any = 86.4 * DEG
    theta_dot_init: Any = 0.0
    a_B: float = field(default=float("nan"), compare=False)
    #: the values of the effects' further parameters (contact_*, gravity_*, ...): ((name, value), ...)
    effect_values: tuple = ()

    def __init__(self, N: int = 6, a_A: float = 38.1e-3, b: float = 38.1e-3, gamma_A: float = 60.0 * DEG,
                 gamma_B: float = 75.0 * DEG, k: float = 0.02, mu: float = 10.0, lambda_: float = 2e4, c0: Any = 0.005,
                 rho: float = 1.95, theta0: float = 60.0 * DEG, theta_init: Any = 86.4 * DEG, theta_dot_init: Any = 0.0,
                 a_B: float = float("nan"), effect_values: Any = (), **effect_parameters: Any) -> None:
        put = lambda n, v: object.__setattr__(self, n, v)  # noqa: E731 (frozen dataclass)
        for n, v in (("N", N), ("a_A", a_A), ("b", b), ("gamma_A", gamma_A), ("gamma_B", gamma_B), ("k", k), ("mu", mu),
                     ("lambda_", lambda_), ("c0", c0), ("rho", rho), ("theta0", theta0), ("theta_init", theta_init),
                     ("theta_dot_init", theta_dot_init), ("a_B", a_B)):
            put(n, v)
        values = dict(effect_values)
        for name, v in effect_parameters.items():
            if name not in EFFECT_PARAMETERS or name in PAPER_EFFECT_PARAMETERS:
                known = list(PARAMETER_INFO)
                hint = difflib.get_close_matches(name, known, n=1)
                extra = f" (did you mean `{hint[0]}`?)" if hint else ""
                raise TypeError(f"unknown parameter `{name}`{extra}; known parameters: {', '.join(known)}")
            values[name] = v
        put("effect_values", tuple((d.name, values.get(d.name, d.default)) for d in _generic()))
        self.__post_init__()

    def __getattr__(self, name: str) -> Any:
        # the effects' further parameters read as attributes (P.contact_angle)
        if not name.startswith("_") and name != "effect_values":
            for n, v in self.__dict__.get("effect_values", ()):
                if n == name:
                    return v
        raise AttributeError(f"{type(self).__name__} has no parameter `{name}`")

    def __post_init__(self) -> None:
        put = lambda n, v: object.__setattr__(self, n, v)  # noqa: E731 (frozen dataclass)
        N = self.N
        if isinstance(N, bool) or not isinstance(N, (int, float)) or isinstance(N, float) and not N.is_integer():
            raise TypeError(f"parameter `N` = {N!r} must be a whole number >= 1")
        N = int(N)
        if N < 1:
            raise _fail("N", N, "a whole number >= 1")
        put("N", N)
        for name in ("a_A", "b", "k", "rho", "mu", "lambda", "gamma_A", "gamma_B", "theta0"):
            attr = "lambda_" if name == "lambda" else name
            v = _real(name, getattr(self, attr))
            if (rule := CORE_RANGES[name].check(v)) is not None:
                raise _fail(name, v, rule)
            put(attr, v)
        put("c0", _damping(self.c0, 2 * N))
        gA, gB = self.gamma_A, self.gamma_B
        if not gA < gB:
            raise ValueError(
                f"parameters `gamma_A` = {gA!r} and `gamma_B` = {gB!r} are invalid: "
                "the sector angles must satisfy 0 < gamma_A < gamma_B < pi/2 (sheet A has the shorter crease a)"
            )
        put("gamma_A", gA)
        put("gamma_B", gB)
        aB = self.a_A * math.cos(gA) / math.cos(gB)
        if not math.isnan(self.a_B):
            given = _real("a_B", self.a_B)
            if abs(given - aB) > 1e-6 * aB:
                raise ValueError(
                    f"parameter `a_B` = {given!r} violates Eq. (1) a_A cos(gamma_A) = a_B cos(gamma_B): "
                    f"with a_A = {self.a_A!r}, gamma_A = {gA!r}, gamma_B = {gB!r} it must be {aB!r} "
                    "(leave a_B out: it is derived)"
                )
        put("a_B", aB)
        ti = _angles("theta_init", self.theta_init, 2 * N)
        for i, v in enumerate(ti):
            if (rule := CORE_RANGES["theta_init"].check(v)) is not None:
                nm = "theta_init" if len(set(ti)) == 1 else f"theta_init[{i + 1}]"
                raise _fail(nm, v, rule)
        put("theta_init", ti)
        put("theta_dot_init", _angles("theta_dot_init", self.theta_dot_init, 2 * N))
        checked = []
        for name, v in self.effect_values:
            v = _real(name, v)
            rule = EFFECT_PARAMETERS[name].check(v)
            if rule is not None:
                raise _fail(name, v, rule)
            checked.append((name, v))
        put("effect_values", tuple(checked))

    # -- construction from scene / CLI names ---------------------------------------------
    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], base: "TubeParameters | None" = None) -> "TubeParameters":
        """Make parameters from scene names (``lambda``, not ``lambda_``); unknown names are errors."""
        known = list(PARAMETER_INFO) + ["a_B"]
        kw: dict[str, Any] = {}
        for name, value in values.items():
            if name not in known:
                hint = difflib.get_close_matches(name, known, n=1)
                extra = f" (did you mean `{hint[0]}`?)" if hint else ""
                raise ValueError(
                    f"unknown parameter `{name}`{extra}; known parameters: {', '.join(known)}"
                )
            kw["lambda_" if name == "lambda" else name] = value
        if base is not None:
            return base.replace(**kw)
        return cls(**kw)

    def replace(self, **changes: Any) -> "TubeParameters":
        if "lambda" in changes:
            changes["lambda_"] = changes.pop("lambda")
        for name in [n for n in changes if split_index(n)[1] is not None]:
            base, i = split_index(name)
            current = getattr(self, base, None) if base in PER_HALF_CELL else None
            if not isinstance(current, tuple) or not 1 <= i <= len(current):
                raise ValueError(f"unknown parameter `{name}`: only a per-half-cell "
                                 f"{' or '.join(PER_HALF_CELL)} has indexed values [1..2N]")
            vals = list(changes.get(base, current))
            vals[i - 1] = changes.pop(name)
            changes[base] = vals
        if "N" in changes and "theta_init" not in changes and len(set(self.theta_init)) == 1:
            changes["theta_init"] = self.theta_init[0]
        if "N" in changes and "theta_dot_init" not in changes and len(set(self.theta_dot_init)) == 1:
            changes["theta_dot_init"] = self.theta_dot_init[0]
        if "N" in changes and "c0" not in changes and isinstance(self.c0, tuple) and len(set(self.c0)) == 1:
            changes["c0"] = self.c0[0]
        # a_B is derived: recompute it unless given
        changes.setdefault("a_B", float("nan"))
        return dataclasses.replace(self, **changes)

    def get(self, name: str) -> Any:
        """Value by scene name; ``c0[i]`` is half-cell i's value of a per-half-cell c0."""
        if name == "lambda":
            return self.lambda_
        base, i = split_index(name)
        if i is not None and base in PER_HALF_CELL:
            v = getattr(self, base)
            if not isinstance(v, tuple) or not 1 <= i <= len(v):
                raise ValueError(f"parameter `{name}` does not exist: `{base}` is "
                                 + ("uniform" if not isinstance(v, tuple) else f"given for {len(v)} half-cells"))
            return v[i - 1]
        if name not in PARAMETER_INFO and name != "a_B":
            raise ValueError(f"unknown parameter `{name}`; known parameters: {', '.join(PARAMETER_INFO)}")
        return getattr(self, name)

    def as_dict(self) -> dict[str, Any]:
        """Scene names to values (SI)."""
        out = {name: self.get(name) for name in PARAMETER_INFO}
        for name in ("theta_init", "theta_dot_init"):
            v = out[name]
            out[name] = v[0] if len(set(v)) == 1 else list(v)
        if isinstance(out["c0"], tuple):
            out["c0"] = list(out["c0"])
        out["a_B"] = self.a_B
        return out

    @property
    def n_half_cells(self) -> int:
        return 2 * self.N

    @property
    def per_half_cell(self) -> tuple[str, ...]:
        """The parameters given per half-cell (the model is built with ``name[1..2N]`` for them)."""
        return tuple(n for n in PER_HALF_CELL if isinstance(getattr(self, n), tuple))

    def start_values(self, n_dof: int) -> list[float]:
        """The start vector s of a model with `n_dof` coordinates: theta_init[1..2N], then
        theta_dot_init[1..2N] (the generated start state ``mz_start`` maps it to x(0), see
        `casadi_model.derived`). The rigid-folding model (one DOF) takes their common value;
        per-half-cell values are then an error."""
        th, thd = list(self.theta_init), list(self.theta_dot_init)
        if n_dof == 1:
            if len(set(th)) > 1 or len(set(thd)) > 1:
                raise ValueError("without the `transverse` effect all half-cells fold alike: `theta_init` and "
                                 "`theta_dot_init` must be uniform (one number), got per-half-cell values")
        elif n_dof != 2 * self.N:
            raise ValueError(f"a model with {n_dof} coordinates does not fit N = {self.N} (it has 1 or 2N = {2 * self.N})")
        return th + thd

    def values_for(self, names: Sequence[str]) -> list[float]:
        """The numeric parameter vector in the order a generated model expects."""
        out = []
        for n in names:
            v = self.get(n)
            if isinstance(v, tuple):
                raise ValueError(f"parameter `{n}` is given per half-cell ({len(v)} values), but this model has one "
                                 f"`{n}`: use the model built for a per-half-cell `{n}` (parameters {n}[1..2N])")
            out.append(float(v))
        return out
