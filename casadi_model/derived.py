"""The start state and the outputs derived from the state and the start (docs/model.md, Sec. "Outputs").

    x(0) = x0(s) = (theta_init, theta_dot_init, E = 0)        the start state; s = (theta_init[1..2N],
                                                              theta_dot_init[1..2N]); the rigid-folding
                                                              model (one DOF) takes the first of each
    r = (x_i(0), y_i(0), T(0) + V(0)),  i = 1..2N             the start reference, r = ref(x(0), p)
    dx_i = x_i - x_i(0),  dy_i = y_i - y_i(0)                 displacements of the vertices (i,1)
    tip = (x_2N, y_2N),  length = x_2N                        the free end
    energy_residual = T + V - (T + V)(0) + sum_a sign_a E_a   the energy balance over the accounts E_a
                                                              (0 up to solver error)

These are generated functions like the rest of the model (``mz_start``, ``mz_reference``,
``mz_derived``), so CasADi knows what each output depends on: `initial_dependencies` composes the
start state with the outputs, and the start reference with the derived outputs (by substitution, so
that dx = x - x(0) is structurally 0 at the start), giving the parameters and start values each
output's start value depends on (the FMU's InitialUnknowns).
"""
from __future__ import annotations

import casadi as ca

from miura_fmu.runtime.declaration import Output

#: the start values, each given per half-cell (the model's start vector s holds their 2N values each)
START_PARAMETERS = ("theta_init", "theta_dot_init")
#: the outputs derived from the state and the start reference, in the order of ``mz_derived`` after the
#: energy accounts (which lead it: each account is its quadrature state)
DERIVED_OUTPUTS = (
    Output("energy_residual", "J", "energy balance T + V + the energy accounts with their signs - (T + V)(start) "
                                   "(0 up to solver error; not meaningful after tuning a physical parameter)"),
    Output("dx", "m", "x displacement of vertex ({i},1) since the start", per_half_cell=True),
    Output("dy", "m", "y displacement of vertex ({i},1) since the start", per_half_cell=True),
    Output("tip_x", "m", "x position of the free end, vertex (2N,1)"),
    Output("tip_y", "m", "y position of the free end, vertex (2N,1)"),
    Output("length", "m", "tube length x[2N]"),
)


def start_names(N: int) -> list[str]:
    """The names of the start vector s: theta_init[1..2N], then theta_dot_init[1..2N]."""
    return [f"{name}[{i}]" for name in START_PARAMETERS for i in range(1, 2 * N + 1)]


def build_derived(N: int, q, qd, psym, xs, ys, T, V, accounts, options: dict) -> dict:
    """The start state, start reference and derived outputs of a model (SX in its symbols).

    ``xs``, ``ys``: the positions x_i, y_i of the vertices (i,1), i = 1..2N; ``T``, ``V``: the
    energies; ``accounts``: [(name, sign)] of the quadrature states E, in state order; ``options``:
    those of every generated function (`lagrangian.CSE`). Returns the
    functions ``start`` (s, p) -> x0, ``reference`` (x, p) -> r and ``derived`` (x, p, r) -> d, the
    names of d and the expressions `initial_dependencies` needs.
    """
    n2, n = 2 * N, q.numel()
    E = ca.SX.sym("E", len(accounts))
    x = ca.vertcat(q, qd, E)
    s = ca.SX.sym("s", 2 * n2)
    x0 = ca.vertcat(s[:n], s[n2:n2 + n], ca.SX.zeros(len(accounts)))
    pos = ca.vertcat(*xs, *ys)
    TV = T + V
    ref = ca.densify(ca.vertcat(pos, TV))
    r = ca.SX.sym("r", ref.numel())
    balance = TV - r[-1]
    for k, (_, sign) in enumerate(accounts):
        balance = balance + sign * E[k]
    d = ca.densify(ca.vertcat(E, balance, pos - r[:2 * n2], xs[-1], ys[-1], xs[-1]))
    names = ([a for a, _ in accounts] + ["energy_residual"] + [f"dx[{i}]" for i in range(1, n2 + 1)]
             + [f"dy[{i}]" for i in range(1, n2 + 1)] + ["tip_x", "tip_y", "length"])
    # at the start r = ref(x0): substitute the reference first, then the start state
    d_start = ca.substitute(ca.substitute(d, r, ref), x, x0)
    return {
        "functions": {
            "start": ca.Function("mz_start", [s, psym], [ca.densify(x0)], ["s", "p"], ["x0"], options),
            "reference": ca.Function("mz_reference", [x, psym], [ref], ["x", "p"], ["r"], options),
            "derived": ca.Function("mz_derived", [x, psym, r], [d], ["x", "p", "r"], ["d"], options),
        },
        "names": names, "expressions": {"d": d, "d_start": d_start, "x": x, "s": s, "r": r, "ref": ref},
        "same_as": same_as(names, d, xs, ys),
    }


def same_as(names, d, xs, ys) -> dict[str, str]:
    """The derived outputs that are the very expression of a position output x[i] or y[i] (the same
    node of CasADi's graph): {derived name: output name}. The FMU reads those at the kinematics level."""
    positions = {f"{c}[{i}]": e for c, es in (("x", xs), ("y", ys)) for i, e in enumerate(es, start=1)}
    return {nm: on for k, nm in enumerate(names) for on, e in positions.items() if ca.is_equal(d[k], e, 0)}


def initial_dependencies(outputs: ca.Function, start: ca.Function, d_start, s, p, n_dof: int, n_input: int) -> tuple:
    """Structural sparsity of the outputs and the derived outputs at the start, against (s, p, u):
    ([d y0 / d s, d y0 / d p, d y0 / d u] of y0 = outputs(x0(s, p), p, u), [d d0 / d s, d d0 / d p])."""
    sm, pm, um = ca.MX.sym("s", s.numel()), ca.MX.sym("p", p.numel()), ca.MX.sym("u", n_input)
    x0 = start(sm, pm)
    y0 = ca.Function("y0", [sm, pm, um], [outputs(x0[:n_dof], x0[n_dof:2 * n_dof], pm, um)])
    f0 = ca.Function("d0", [s, p], [d_start])
    return [y0.jac_sparsity(0, i) for i in range(3)], [f0.jac_sparsity(0, i) for i in range(2)]


def post_function(outputs, outputs_fun: ca.Function, derived: dict, psym, usym, options: dict) -> ca.Function:
    """``mz_post(x, p, u, r) -> (y, d, r_x)``: the outputs and the derived outputs of a stored state against the start
    reference r, what a run computes after its integration, and the state's own start reference r_x (what
    ``mz_reference`` gives; the start state's, computed by the same code as its outputs, makes the derived outputs at
    the start exactly 0 however the code evaluates them). One SX function where the outputs are one (the kinematics
    and the energies they share computed once), else the functions called in turn."""
    e = derived["expressions"]
    names = (["x", "p", "u", "r"], ["y", "d", "r_x"])
    if outputs_fun.is_a("SXFunction"):
        return ca.Function("mz_post", [e["x"], psym, usym, e["r"]], [outputs, e["d"], e["ref"]], *names, options)
    n = outputs_fun.size1_in(0)
    x, r = ca.MX.sym("x", e["x"].numel()), ca.MX.sym("r", e["r"].numel())
    pm, um = ca.MX.sym("p", psym.numel()), ca.MX.sym("u", usym.numel())
    y = outputs_fun(x[:n], x[n:2 * n], pm, um)
    fns = derived["functions"]
    return ca.Function("mz_post", [x, pm, um, r], [y, fns["derived"](x, pm, r), fns["reference"](x, pm)], *names)
