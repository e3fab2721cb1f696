"""Effect ``base_motion``: the fixed end rides on a body with acceleration a_b = (base_acc_x, base_acc_y).

In the base frame every mass feels -m_c a_b::

    Q = -sum_c m_c (d r_c/dq)^T a_b,   power Q . q' booked in W_external

Outputs: the force the tube exerts on the base, F = F_ext - m (a_b + r_cm'') with F_ext the
external forces of the other effects (tip load, gravity), and the tube's momentum relative to the
base, m r_cm'.
"""
from miura_fmu.runtime import effect_declarations

#: what the effect declares (data the runtime reads too: `miura_fmu.runtime.effect_declarations`)
DECLARATION = effect_declarations.BASE_MOTION


def applied(m):
    import casadi as ca  # casadi only when a model is built

    a = ca.vertcat(m.u["base_acc_x"], m.u["base_acc_y"], 0)
    J = ca.jacobian(m.r_cm, m.q)
    Q = -m.total_mass * ca.mtimes(J.T, a)
    return {"W_external": (Q, ca.dot(Q, m.qd))}, None


def outputs(m) -> list:
    import casadi as ca  # casadi only when a model is built

    rdot = ca.jtimes(m.r_cm, m.q, m.qd)
    rddot = ca.jtimes(rdot, ca.vertcat(m.q, m.qd), ca.vertcat(m.qd, m.qdd))
    a = (m.u["base_acc_x"], m.u["base_acc_y"], 0)
    F = []
    for c in range(3):
        ext = sum(f[c] for f in m.external_forces)
        F.append(ext - m.total_mass * (a[c] + rddot[c]))
    return [("base_force_x", F[0]), ("base_force_y", F[1]), ("base_force_z", F[2]),
            ("momentum_x", m.total_mass * rdot[0]), ("momentum_y", m.total_mass * rdot[1])]
