"""Physical effects: separate terms from which a model is assembled.

A model always has the kinetic energy T (Eq. 8-12) and the crease energy V_b + V_S (Eq. 14-15).
Each effect adds its own terms, and nothing of a disabled effect is built or generated. How each
enters the Lagrangian (q: generalized coordinates, r_c: centroids of the sheets of mass m_c,
r_tip: vertex (2N,1), R: a Rayleigh dissipation function, Q: a generalized force):

- ``transverse`` (coordinates + potential): the paper's 2N-DOF model with non-ideal shared creases.
  Every half-cell fold angle is a coordinate (q = theta) and V_theta (Eq. 16) is added. Off, all
  half-cells fold alike, theta_i = q (one DOF): the rigid-folding limit lambda -> infinity, where
  V_theta vanishes identically.
- ``damping`` (Rayleigh function): the crease damping of S1-S5, R = 1/2 sum_i C_ii theta_i'^2,
  Q = -dR/dq'; its power 2R is booked in E_dissipated. C_ii is proportional to c0: one c0 for
  all half-cells, or (a per-half-cell build, parameters c0[1..2N]) c0_i for half-cell i.
- ``contact`` (potential + Rayleigh function): facet contact at the flat-folded state. With the
  penetration d_i = max(0, |theta_i| - contact_angle) of half-cell i, d_max = pi/2 - contact_angle
  and s = d / d_max, the contact moment is k_c d^2 / (1 - s): it grows from zero at first touch
  (like k_c d^2 for small s) and diverges at the flat state |theta| = 90 deg, which therefore no
  load can pass. Its potential is V_c = sum_i k_c d_max^3 (-s - s^2/2 - ln(1 - s)) (= k_c d^3/3 +
  ... for small s). Damping R_c = 1/2 sum_i d_c d_i^2 theta_i'^2 (Hunt-Crossley-like: only while in
  contact, growing with the penetration). The law is continuous and unilateral (it only pushes
  back). Its dissipated power 2 R_c is booked in E_contact; V_c is part of V.
- ``gravity`` (potential): V_g = -sum_c m_c g . r_c with g = (gravity_x, gravity_y, gravity_z).
- ``tip_load`` (generalized force from inputs): a force F = (tip_force_x, tip_force_y) on
  vertex (2N,1): Q = (d r_tip/dq)^T F; its power F . r_tip' is booked in W_external.
- ``base_motion`` (generalized force from inputs): the fixed end rides on a body with acceleration
  a_b = (base_acc_x, base_acc_y). In the base frame every mass feels -m_c a_b:
  Q = -sum_c m_c (d r_c/dq)^T a_b, its power booked in W_external. Outputs: the force the tube
  exerts on the base, F = F_tip + m g - m (a_b + r_cm''), and the tube's momentum relative to the
  base, m r_cm'.

The energy balance T + V + E_dissipated + E_contact - W_external = const holds for any combination.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass, field

import casadi as ca

from .damping import damping_coefficient
from .energy import deviation_energy


@dataclass(frozen=True)
class Effect:
    name: str
    description: str
    parameters: tuple[str, ...] = ()
    inputs: tuple[str, ...] = ()
    requires: tuple[str, ...] = field(default=())

    # hooks; m is the lagrangian.ModelContext
    def potential(self, m):
        """A term of V."""
        return 0

    def dissipation(self, m) -> dict:
        """Rayleigh functions by the energy account their power is booked in."""
        return {}

    def applied(self, m):
        """(generalized force Q, external force on the tube (x, y, z) or None) from inputs."""
        return None

    def outputs(self, m) -> list:
        """[(name, expression)]; expressions may use m.qdd (the accelerations)."""
        return []


class _Transverse(Effect):
    def potential(self, m):
        return deviation_energy(m.cells, m.p["k"], m.p["lambda"])


class _Damping(Effect):
    def dissipation(self, m):
        R = 0
        for i, (th, thd) in enumerate(zip(m.theta, m.theta_dot)):
            R += 0.5 * damping_coefficient(th, m.geometry, m.cell_param("c0", i)) * thd * thd
        return {"E_dissipated": R}


def _penetration(m):
    return [ca.fmax(0, ca.fabs(th) - m.p["contact_angle"]) for th in m.theta]


def _barrier(s):
    """-s - s^2/2 - ln(1 - s) for 0 <= s < 1, by its series where the closed form cancels."""
    series = s ** 3 / 3 + s ** 4 / 4 + s ** 5 / 5 + s ** 6 / 6 + s ** 7 / 7
    return ca.if_else(s < 1e-2, series, -s - s * s / 2 - ca.log(1 - s))


class _Contact(Effect):
    def potential(self, m):
        dmax = ca.pi / 2 - m.p["contact_angle"]
        return sum(m.p["contact_stiffness"] * dmax ** 3 * _barrier(d / dmax) for d in _penetration(m))

    def dissipation(self, m):
        R = 0
        for d, thd in zip(_penetration(m), m.theta_dot):
            R += 0.5 * m.p["contact_damping"] * d * d * thd * thd
        return {"E_contact": R}

    def outputs(self, m):
        return [(f"contact_penetration[{i}]", d) for i, d in enumerate(_penetration(m), start=1)]


class _Gravity(Effect):
    def potential(self, m):
        g = (m.p["gravity_x"], m.p["gravity_y"], m.p["gravity_z"])
        return -sum(mc * (g[0] * r[0] + g[1] * r[1] + g[2] * r[2]) for mc, r in m.mass_points)

    def external_force(self, m):
        return tuple(m.total_mass * m.p[f"gravity_{c}"] for c in "xyz")


class _TipLoad(Effect):
    def applied(self, m):
        F = ca.vertcat(m.u["tip_force_x"], m.u["tip_force_y"])
        J = ca.jacobian(ca.vertcat(m.xs[-1], m.ys[-1]), m.q)
        return ca.mtimes(J.T, F), (m.u["tip_force_x"], m.u["tip_force_y"], 0)


class _BaseMotion(Effect):
    def applied(self, m):
        a = ca.vertcat(m.u["base_acc_x"], m.u["base_acc_y"], 0)
        J = ca.jacobian(m.r_cm, m.q)
        return -m.total_mass * ca.mtimes(J.T, a), None

    def outputs(self, m):
        rdot = ca.jtimes(m.r_cm, m.q, m.qd)
        rddot = ca.jtimes(rdot, ca.vertcat(m.q, m.qd), ca.vertcat(m.qd, m.qdd))
        a = (m.u["base_acc_x"], m.u["base_acc_y"], 0)
        F = []
        for c in range(3):
            ext = sum(f[c] for f in m.external_forces)
            F.append(ext - m.total_mass * (a[c] + rddot[c]))
        return [("base_force_x", F[0]), ("base_force_y", F[1]), ("base_force_z", F[2]),
                ("momentum_x", m.total_mass * rdot[0]), ("momentum_y", m.total_mass * rdot[1])]


EFFECTS: dict[str, Effect] = {
    e.name: e
    for e in (
        _Transverse("transverse", "2N-DOF model with non-ideal shared creases (V_theta, Eq. 16)",
                    parameters=("lambda",)),
        _Damping("damping", "viscous crease damping (S1-S5)", parameters=("c0",)),
        _Contact("contact", "facet contact at the flat-folded state (unilateral, dissipative)",
                 parameters=("contact_angle", "contact_stiffness", "contact_damping")),
        _Gravity("gravity", "uniform gravity", parameters=("gravity_x", "gravity_y", "gravity_z")),
        _TipLoad("tip_load", "external force on the free-end vertex (2N,1)", inputs=("tip_force_x", "tip_force_y")),
        _BaseMotion("base_motion", "fixed end on an accelerating body; reaction force on it",
                    inputs=("base_acc_x", "base_acc_y")),
    )
}

#: parameters of every model (T, V_b, V_S)
BASE_PARAMETERS = ("k", "mu", "rho", "theta0", "a_A", "b", "gamma_A", "gamma_B")

#: the effects of the paper's model
PAPER_EFFECTS = ("transverse", "damping")

#: energy accounts (quadratures), in state order
QUADRATURES = ("E_dissipated", "E_contact", "W_external")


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
