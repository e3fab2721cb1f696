"""Effect ``damping``: viscous crease damping (supplementary S1-S5).

A Rayleigh function quadratic in the fold rates::

    R = 1/2 sum_i C_ii(theta_i) theta_i'^2,   Q = -dR/dq',   power 2R booked in E_dissipated

C_ii is proportional to c0 (`casadi_model.damping.damping_coefficient`, S5): one c0 for all
half-cells, or (a per-half-cell build, parameters c0[1..2N]) c0_i for half-cell i.
"""
from miura_fmu.runtime import effect_declarations

#: what the effect declares (data the runtime reads too: `miura_fmu.runtime.effect_declarations`)
DECLARATION = effect_declarations.DAMPING


def dissipation(m) -> dict:
    """{account: (Rayleigh function R, dissipated power)}."""
    from ..damping import damping_coefficient  # it imports casadi: only when a model is built

    R = 0
    for i, (th, thd) in enumerate(zip(m.theta, m.theta_dot)):
        R += 0.5 * damping_coefficient(th, m.geometry, m.cell_param("c0", i)) * thd * thd
    return {"E_dissipated": (R, 2 * R)}
