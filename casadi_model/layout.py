"""The layout of a generated model's outputs, as `codegen` writes it into ``meta.json``.

Two generated functions give outputs: ``outputs`` (theta, omega, x, y, T, V and the effects'
outputs) and ``derived`` (the energy accounts, the energy residual, dx, dy, the tip; see `derived`).
Every output is listed with its name, offset, size, unit and meaning and what it depends on, all
from CasADi's structural sparsity (`Function.jac_sparsity`), never by probing:

    state       "q", "qd", "E": through the coordinates, the rates, the energy accounts
    parameters  the model parameters it depends on (``param_names``)
    inputs      the inputs it depends on directly (direct feedthrough)
    initial     what its start value depends on: parameters, inputs and start values
                (``start_names``: theta_init[i], theta_dot_init[i]), through the start state
    same_as     (derived outputs) the position output x[i] or y[i] whose very node in CasADi's graph it is

The FMU's variables, units and ModelStructure, `simulate` and the slave read these lists.
"""
from __future__ import annotations

import casadi as ca

from .derived import DERIVED_OUTPUTS, initial_dependencies, start_names
from .effects import EFFECTS, accounts, normalize_effects
from .lagrangian import CORE_OUTPUTS, SymbolicModel


def output_units(effects) -> dict[str, tuple[str, str]]:
    """(unit, meaning) of the outputs by base name: the core and derived ones, those the effects
    declare and their energy accounts."""
    out = {o.name: (o.unit, o.description) for o in CORE_OUTPUTS + DERIVED_OUTPUTS}
    for e in normalize_effects(effects):
        for o in EFFECTS[e].declaration.outputs:
            out[o.name] = (o.unit, o.description)
    for a in accounts(effects):
        out[a.name] = (a.unit, a.description)
    return out


def _rows(sp: ca.Sparsity, n_rows: int, names) -> list[list[str]]:
    """For each row of a Jacobian sparsity, the names of its nonzero columns (in column order)."""
    out: list[list[str]] = [[] for _ in range(n_rows)]
    for r, c in sorted(zip(*sp.get_triplet()), key=lambda rc: rc[1]):
        out[r].append(names[c])
    return out


def _entries(model: SymbolicModel, names, f: ca.Function, state_parts, p_arg: int, u_arg: int | None,
             initial) -> list[dict]:
    """The layout entries of function `f`'s first output, whose rows are `names`. ``state_parts``:
    [(label, input index, first, last + 1)], the parts of the state among `f`'s inputs."""
    units = output_units(model.effects)
    n = len(names)
    state: list[list[str]] = [[] for _ in names]
    for label, arg, lo, hi in state_parts:
        for k, cols in enumerate(_rows(f.jac_sparsity(0, arg), n, range(f.size1_in(arg)))):
            if any(lo <= c < hi for c in cols):
                state[k].append(label)
    params = _rows(f.jac_sparsity(0, p_arg), n, model.param_names)
    inputs = _rows(f.jac_sparsity(0, u_arg), n, model.input_names) if u_arg is not None else [[] for _ in names]
    out = []
    for k, name in enumerate(names):
        unit, desc = units.get(name.partition("[")[0], ("1", ""))
        index = name.partition("[")[2].rstrip("]")
        entry = {"name": name, "offset": k, "size": 1, "unit": unit, "description": desc.replace("{i}", index),
                 "state": state[k], "parameters": params[k], "inputs": inputs[k], "initial": initial[k]}
        if name in model.same_as:
            entry["same_as"] = model.same_as[name]
        out.append(entry)
    return out


def output_layout(model: SymbolicModel) -> dict:
    """meta.json's ``outputs`` (of the generated ``outputs``) and ``derived`` (of ``derived``) lists,
    and ``start_names``, the start vector of the generated ``start``."""
    F, e, n = model.functions, model.expr["derived"], model.n_dof
    s_names = start_names(model.N)
    y0, d0 = initial_dependencies(F["outputs"], F["start"], e["d_start"], e["s"], model.expr["p"], n,
                                  len(model.input_names))
    knowns = (s_names, list(model.param_names), list(model.input_names))

    def initial(sparsities):  # per row: the names of the knowns its start value depends on (s, p, u)
        per_known = [_rows(sp, sp.size1(), names) for sp, names in zip(sparsities, knowns)]
        return [sum((rows[k] for rows in per_known), []) for k in range(sparsities[0].size1())]

    outputs = _entries(model, model.output_names, F["outputs"], (("q", 0, 0, n), ("qd", 1, 0, n)), 2, 3, initial(y0))
    derived = _entries(model, model.derived_names, F["derived"],
                       (("q", 0, 0, n), ("qd", 0, n, 2 * n), ("E", 0, 2 * n, model.n_state)), 1, None, initial(d0))
    return {"outputs": outputs, "derived": derived, "start_names": s_names}
