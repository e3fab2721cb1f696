"""Effect ``drag``: quadratic air drag on the facets.

Each sheet c of each half-cell (area A_c = m_c / rho, centroid r_c, velocity v_c = dr_c/dt) is
taken as a flat plate moving with its centroid against still air of density rho_air::

    F_c = -1/2 rho_air C_d A_c |v_c| v_c

which is the generalized force Q = -dR/dq' of the Rayleigh-like function

    R = sum_c 1/6 rho_air C_d A_c (|v_c|^2 + v_eps^2)^(3/2)

(|v| is smoothed as sqrt(|v|^2 + v_eps^2), v_eps = `SPEED_SMOOTHING`, so that the right-hand side and
its Jacobian stay smooth at rest). R is not quadratic in the rates, so the dissipated power is not
2R: it is -Q . q' = sum_c 1/2 rho_air C_d A_c sqrt(|v_c|^2 + v_eps^2) |v_c|^2 (3R in the limit
v_eps -> 0), booked in E_drag.

The coefficient is that of a flat plate normal to the flow, C_d = 1.17 for a square plate at
Reynolds numbers above about 1e4 (S. F. Hoerner, Fluid-Dynamic Drag, 1965, ch. 3, p. 3-16;
F. M. White, Fluid Mechanics, 7th ed., Table 7.3: 1.18). Applying it to the whole centroid velocity
treats every facet as if it moved face-on: an upper bound of the drag (a plate moving edgewise
feels much less). The air density default is that of dry air at 20 deg C and 101.325 kPa.
"""
from miura_fmu.runtime import effect_declarations

#: what the effect declares (data the runtime reads too: `miura_fmu.runtime.effect_declarations`)
DECLARATION = effect_declarations.DRAG

#: m/s: the speed below which |v| is smoothed (the drag then tends to a tiny linear one)
SPEED_SMOOTHING = 1e-6


def dissipation(m) -> dict:
    """{account: (R, dissipated power -Q . q')}."""
    import casadi as ca  # casadi only when a model is built

    k = 0.5 * m.p["air_density"] * m.p["drag_coefficient"] / m.p["rho"]  # 1/2 rho_air C_d / rho; A_c = m_c / rho
    R, power = 0, 0
    for mc, r in m.mass_points:
        v = ca.jtimes(ca.vertcat(*r), m.q, m.qd)
        s = ca.dot(v, v) + SPEED_SMOOTHING ** 2
        R += k * mc * s ** 1.5 / 3
        power += k * mc * ca.sqrt(s) * (s - SPEED_SMOOTHING ** 2)
    return {"E_drag": (R, power)}
