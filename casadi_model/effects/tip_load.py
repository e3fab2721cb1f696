"""Effect ``tip_load``: a force F = (tip_force_x, tip_force_y) on the free-end vertex (2N,1).

    Q = (d r_tip/dq)^T F,   power F . r_tip' booked in W_external (work done on the tube)
"""
from miura_fmu.runtime.declaration import Account, EffectDeclaration, Input

W_EXTERNAL = Account("W_external", "work done on the tube by the inputs (tip load, base motion) since the start", sign=-1.0)

DECLARATION = EffectDeclaration(
    name="tip_load", order=50, description="external force on the free-end vertex (2N,1)",
    inputs=(Input("tip_force_x", "N", "external force on the free-end vertex (2N,1), x component", option="force_x"),
            Input("tip_force_y", "N", "external force on the free-end vertex (2N,1), y component", option="force_y")),
    accounts=(W_EXTERNAL,),
)


def applied(m):
    """{account: (generalized force Q, its power)} and the external force on the tube (x, y, z)."""
    import casadi as ca

    F = ca.vertcat(m.u["tip_force_x"], m.u["tip_force_y"])
    J = ca.jacobian(ca.vertcat(m.xs[-1], m.ys[-1]), m.q)
    Q = ca.mtimes(J.T, F)
    return {"W_external": (Q, ca.dot(Q, m.qd))}, (m.u["tip_force_x"], m.u["tip_force_y"], 0)
