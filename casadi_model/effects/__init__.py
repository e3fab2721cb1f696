"""Physical effects: separate terms from which a model is assembled, one module each.

A model always has the kinetic energy T (Eq. 8-12) and the crease energy V_b + V_S (Eq. 14-15).
Each effect adds its own terms, and nothing of a disabled effect is built or generated. An effect
is a module of this package that opens with its equations and holds a `DECLARATION`
(`declaration.EffectDeclaration`: plain data, kept in `miura_fmu.runtime.effect_declarations` so that the
runtime knows every effect without casadi or this package) and the hooks it needs, each taking the
`lagrangian.ModelContext` m (q: coordinates, theta/theta_dot: fold angles and rates, p/u: parameter
and input symbols, cells, xs/ys: vertices (i,1), mass_points, r_cm, qdd: accelerations):

- ``potential(m)``: a term of V;
- ``dissipation(m)``: {account: (Rayleigh function R, its dissipated power)}; Q = -dR/dq'. A
  quadratic R dissipates 2R; a term of another degree does not, so each effect states its power;
- ``applied(m)``: ({account: (generalized force Q, its power)}, external force on the tube or None);
- ``external_force(m)``: a force on the tube that is no generalized force (gravity's m g);
- ``outputs(m)``: [(name, expression)], expressions may use m.qdd.

Adding an effect is adding its module and its declaration: this package finds the modules, orders them by
``DECLARATION.order``, and everything else (parameters, scenes, the FMU's variables, units,
ModelStructure and the energy balance T + V + sum(sign E) = const) derives from the declarations.
Importing this package does not import casadi (the hooks do, when a model is built).
"""
from __future__ import annotations

import difflib
import importlib
import pkgutil
from types import ModuleType

from miura_fmu.runtime.declaration import Account, EffectDeclaration, Input, Output, Parameter

_HOOKS = ("potential", "dissipation", "applied", "external_force", "outputs")


class Effect:
    """An effect: its declaration and its hooks (absent hooks contribute nothing)."""

    def __init__(self, module: ModuleType):
        self.module = module
        self.declaration: EffectDeclaration = module.DECLARATION
        d = self.declaration
        self.name, self.description, self.requires = d.name, d.description, d.requires
        self.parameters = tuple(p.name for p in d.parameters)
        self.inputs = tuple(i.name for i in d.inputs)

    def potential(self, m):
        f = getattr(self.module, "potential", None)
        return f(m) if f else 0

    def dissipation(self, m) -> dict:
        f = getattr(self.module, "dissipation", None)
        return f(m) if f else {}

    def applied(self, m):
        f = getattr(self.module, "applied", None)
        return f(m) if f else None

    def external_force(self, m):
        f = getattr(self.module, "external_force", None)
        return f(m) if f else None

    def outputs(self, m) -> list:
        f = getattr(self.module, "outputs", None)
        return f(m) if f else []

    def __repr__(self) -> str:
        return f"Effect({self.name!r})"


def _discover() -> dict[str, Effect]:
    found = []
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(module, "DECLARATION"):
            found.append(Effect(module))
    found.sort(key=lambda e: (e.declaration.order, e.name))
    return {e.name: e for e in found}


#: every effect, in canonical order (the order of parameters, inputs, outputs and accounts)
EFFECTS: dict[str, Effect] = _discover()

#: parameters of every model (T, V_b, V_S)
BASE_PARAMETERS = ("k", "mu", "rho", "theta0", "a_A", "b", "gamma_A", "gamma_B")

#: the effects of the paper's model
PAPER_EFFECTS = ("transverse", "damping")


class EffectSet(tuple):
    """A validated list of effect names, in canonical order: the one value the model's functions take.

    Made once, where a scene or a build enters (`normalize_effects`); every function below passes
    it on as it is. Its `declarations` and `accounts` are those of its effects."""

    def __new__(cls, effects) -> "EffectSet":
        if isinstance(effects, str):
            raise TypeError(f"`effects` must be a list of effect names, got the string {effects!r}")
        names = list(effects)
        for n in names:
            if not isinstance(n, str) or n not in EFFECTS:
                hint = difflib.get_close_matches(str(n), list(EFFECTS), n=1)
                extra = f" (did you mean `{hint[0]}`?)" if hint else ""
                raise ValueError(f"unknown effect `{n}`{extra}; known effects: {', '.join(EFFECTS)}")
        if len(set(names)) != len(names):
            raise ValueError(f"`effects` lists an effect twice: {names}")
        for n in names:
            for r in EFFECTS[n].requires:
                if r not in names:
                    raise ValueError(f"effect `{n}` needs effect `{r}`; add it to `effects`")
        return super().__new__(cls, tuple(n for n in EFFECTS if n in names))

    def __repr__(self) -> str:
        return f"EffectSet({tuple(self)!r})"

    @property
    def declarations(self) -> list[EffectDeclaration]:
        return [EFFECTS[n].declaration for n in self]

    @property
    def accounts(self) -> list[Account]:
        """The energy accounts of these effects, in state order (an account shared by two effects once)."""
        out: dict[str, Account] = {}
        for d in self.declarations:
            for a in d.accounts:
                out.setdefault(a.name, a)
        return list(out.values())


def normalize_effects(effects) -> EffectSet:
    """`effects` as an `EffectSet` (validated and in canonical order); an EffectSet as it is."""
    return effects if type(effects) is EffectSet else EffectSet(effects)


def declarations(effects=None) -> list[EffectDeclaration]:
    """The declarations of these effects (default: all), in canonical order."""
    return (normalize_effects(effects) if effects is not None else EffectSet(EFFECTS)).declarations


def accounts(effects) -> list[Account]:
    """The energy accounts of these effects, in state order (an account shared by two effects once)."""
    return normalize_effects(effects).accounts


def _check_declared() -> None:
    from miura_fmu.runtime.effect_declarations import DECLARATIONS

    runtime = {d.name: d for d in DECLARATIONS}
    for name, effect in EFFECTS.items():
        if runtime.get(name) is not effect.declaration:
            raise ImportError(f"effect `{name}` ({effect.module.__file__}) must take its DECLARATION from "
                              "miura_fmu.runtime.effect_declarations, which the runtime reads")
    missing = set(runtime) - set(EFFECTS)
    if missing:
        raise ImportError(f"miura_fmu.runtime.effect_declarations declares {', '.join(sorted(missing))}, which no module "
                          "of casadi_model.effects implements")


_check_declared()

__all__ = ["EFFECTS", "BASE_PARAMETERS", "PAPER_EFFECTS", "Effect", "EffectDeclaration", "Parameter", "Input",
           "Output", "Account", "EffectSet", "declarations", "accounts", "normalize_effects"]
