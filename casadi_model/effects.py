"""Physical effects: separate terms from which a model is assembled.

A model always has the kinetic energy T (Eq. 8-12) and the crease energy V_b + V_S (Eq. 14-15).
Each effect below adds one term, and nothing of a disabled effect is built:

- ``transverse``: the paper's 2N-DOF model with non-ideal shared creases. It makes every half-cell
  fold angle a generalized coordinate (q = theta, 2N DOF) and adds the potential V_theta (Eq. 16).
  Off, all half-cells fold alike: one DOF q with theta_i = q (the rigid-folding limit
  lambda -> infinity, where V_theta vanishes identically).
- ``damping``: viscous crease damping (S1-S5), a Rayleigh dissipation function
  R = 1/2 sum_i C_ii theta_i'^2 giving Q = -dR/dq'; its power 2R is booked in E_dissipated.

Effect records say which parameters and inputs they bring; `lagrangian.build_model` composes them.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass, field

from .damping import damping_coefficient
from .energy import deviation_energy


@dataclass(frozen=True)
class Effect:
    name: str
    description: str
    parameters: tuple[str, ...] = ()
    inputs: tuple[str, ...] = ()
    requires: tuple[str, ...] = field(default=())

    # hooks, each returning an expression (0 when the effect adds nothing of that kind)
    def potential(self, m) -> object:  # noqa: D401 - m is the ModelContext
        return 0

    def rayleigh(self, m) -> object:
        return 0


class _Transverse(Effect):
    def potential(self, m):
        return deviation_energy(m.cells, m.p["k"], m.p["lambda"])


class _Damping(Effect):
    def rayleigh(self, m):
        R = 0
        for th, thd in zip(m.theta, m.theta_dot):
            R += 0.5 * damping_coefficient(th, m.geometry, m.p["c0"]) * thd * thd
        return R


EFFECTS: dict[str, Effect] = {
    e.name: e
    for e in (
        _Transverse("transverse", "2N-DOF model with non-ideal shared creases (V_theta, Eq. 16)",
                    parameters=("lambda",)),
        _Damping("damping", "viscous crease damping (S1-S5)", parameters=("c0",)),
    )
}

#: parameters of every model (T, V_b, V_S)
BASE_PARAMETERS = ("k", "mu", "rho", "theta0", "a_A", "b", "gamma_A", "gamma_B")

#: the effects of the paper's model
PAPER_EFFECTS = ("transverse", "damping")


def normalize_effects(effects) -> tuple[str, ...]:
    """Validate effect names and return them in canonical order."""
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
    return tuple(n for n in EFFECTS if n in names)
