"""Effect ``tip_load``: a force F = (tip_force_x, tip_force_y) on the free-end vertex (2N,1).

    Q = (d r_tip/dq)^T F,   power F . r_tip' booked in W_external (work done on the tube)
"""
from miura_fmu.runtime import effect_declarations

#: what the effect declares (data the runtime reads too: `miura_fmu.runtime.effect_declarations`)
DECLARATION = effect_declarations.TIP_LOAD


def applied(m):
    """{account: (generalized force Q, its power)} and the external force on the tube (x, y, z)."""
    import casadi as ca  # casadi only when a model is built

    F = ca.vertcat(m.u["tip_force_x"], m.u["tip_force_y"])
    J = ca.jacobian(ca.vertcat(m.xs[-1], m.ys[-1]), m.q)
    Q = ca.mtimes(J.T, F)
    return {"W_external": (Q, ca.dot(Q, m.qd))}, (m.u["tip_force_x"], m.u["tip_force_y"], 0)
