"""Effect ``contact``: facet contact at the flat-folded state (unilateral, dissipative).

With the penetration d_i = max(0, |theta_i| - contact_angle) of half-cell i, d_max = pi/2 -
contact_angle and s = d / d_max, the contact moment is k_c d^2 / (1 - s): it grows from zero at
first touch (like k_c d^2 for small s) and diverges at the flat state |theta| = 90 deg, which
therefore no load can pass. Its potential and damping::

    V_c = sum_i k_c d_max^3 (-s - s^2/2 - ln(1 - s))     (= k_c d^3/3 + ... for small s)
    R_c = 1/2 sum_i d_c d_i^2 theta_i'^2                  (Hunt-Crossley-like: only while in contact)

The law is continuous and only pushes back. The dissipated power 2 R_c is booked in E_contact.
"""
from miura_fmu.runtime import effect_declarations

#: what the effect declares (data the runtime reads too: `miura_fmu.runtime.effect_declarations`)
DECLARATION = effect_declarations.CONTACT


def _penetration(m):
    import casadi as ca  # casadi only when a model is built

    return [ca.fmax(0, ca.fabs(th) - m.p["contact_angle"]) for th in m.theta]


def _barrier(s):
    """-s - s^2/2 - ln(1 - s) for 0 <= s < 1, by its series where the closed form cancels."""
    import casadi as ca  # casadi only when a model is built

    series = s ** 3 / 3 + s ** 4 / 4 + s ** 5 / 5 + s ** 6 / 6 + s ** 7 / 7
    return ca.if_else(s < 1e-2, series, -s - s * s / 2 - ca.log(1 - s))


def potential(m):
    import casadi as ca  # casadi only when a model is built

    dmax = ca.pi / 2 - m.p["contact_angle"]
    return sum(m.p["contact_stiffness"] * dmax ** 3 * _barrier(d / dmax) for d in _penetration(m))


def dissipation(m) -> dict:
    R = 0
    for d, thd in zip(_penetration(m), m.theta_dot):
        R += 0.5 * m.p["contact_damping"] * d * d * thd * thd
    return {"E_contact": (R, 2 * R)}


def outputs(m) -> list:
    return [(f"contact_penetration[{i}]", d) for i, d in enumerate(_penetration(m), start=1)]
