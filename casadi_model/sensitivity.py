"""The FMU's directional derivatives (Model Exchange, FMI 3.0) of the model's right-hand side and outputs, from
the same expression graph as them (`lagrangian.build_model` builds them with it)."""
from __future__ import annotations

import casadi as ca

#: common-subexpression elimination (as `lagrangian.CSE`)
CSE = {"cse": True}


def fmu_sensitivity(q, qd, qdd, psym, usym, f, P, outputs, derived_fun: ca.Function, n_quad: int,
                    n_ref: int) -> ca.Function:
    """The FMU's directional derivatives (Model Exchange) in one SX function of (x, a, p, u, r), a = qdd:

        Hu = df/du, Pu = dP/du          (the inputs' part of x' = (qd, M^-1 f, P); M^-1 is applied in C)
        Gx = dg/dx, Ga = dg/da, Gu = dg/du   (the outputs y = g(q, qd, a, p, u) of mz_outputs; C adds the
                                         accelerations' part, Ga da/dx and Ga da/du, from the Jacobian)
        Dx = dd/dx                      (the derived outputs d of mz_derived: accounts, balance, displacements)

    from the same graph as the right-hand side and the outputs (CasADi's AD), dense."""
    n, nu = q.numel(), usym.numel()
    E = ca.SX.sym("E", n_quad)
    x = ca.vertcat(q, qd, E)
    r = ca.SX.sym("r", n_ref)
    zero = lambda rows, cols: ca.SX(rows, cols)  # noqa: E731
    hu = ca.jacobian(f, usym) if nu else zero(n, 0)
    pu = ca.jacobian(P, usym) if nu and n_quad else zero(n_quad, nu)
    gx = ca.jacobian(outputs, x)
    ga = ca.jacobian(outputs, qdd)
    gu = ca.jacobian(outputs, usym) if nu else zero(outputs.numel(), 0)
    d = derived_fun(x, psym, r)
    dx = ca.jacobian(d, x)
    return ca.Function("mz_sensitivity", [x, qdd, psym, usym, r], [ca.densify(o) for o in (hu, pu, gx, ga, gu, dx)],
                       ["x", "a", "p", "u", "r"], ["Hu", "Pu", "Gx", "Ga", "Gu", "Dx"], CSE)
