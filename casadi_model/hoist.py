"""Parameter-only terms out of a generated function: f(z, p) = g(z, c(p)), c computed once per parameter set.

A right-hand side evaluated thousands of times per run with the same parameters recomputes, at every call,
what depends on the parameters alone (the sheets' masses, sin and cos of the sector angles, a_B, the stress-
free angles and their trigonometry: few operations, but about a tenth of the libm calls of one evaluation).
`hoist_parameters` walks the algorithm of an SX function (CasADi's instruction list, in its order) and splits
it where a value that depends on the parameters only (not on a constant alone) is first used by an operation
that depends on anything else, or is an output: those values are c = pre(p), and g takes c where f took p::

    pre(p) -> c              the parameter-only values g needs (its own generated function)
    g(..., c, ...) -> f(..., p, ...)      operation for operation the same results

Every operation is rebuilt as it was (`casadi.SX.unary`, `casadi.SX.binary` of the same operands), so the
values are bit for bit those of f. A callee (OP_CALL) in the algorithm is refused: the model's functions have
none.
"""
from __future__ import annotations

import casadi as ca

_INPUT, _OUTPUT, _CONST = ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST


def hoist_parameters(f: ca.Function, param: int, pre_name: str, opts: dict | None = None
                     ) -> tuple[ca.Function, ca.Function]:
    """Split the SX function ``f`` at its input number ``param`` (the parameters) into (pre, g):
    ``pre(p) -> c`` and ``g`` with the inputs and outputs of f, input ``param`` replaced by c (named ``c``).
    ``opts`` are the options of both new functions (common-subexpression elimination, say)."""
    if not f.is_a("SXFunction"):
        raise TypeError(f"hoist_parameters needs an SX function, got {f.class_name()} {f.name()!r}")
    if not 0 <= param < f.n_in():
        raise ValueError(f"`param` = {param} is not an input of {f.name()!r} (it has {f.n_in()})")
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    outs = [ca.SX(f.sparsity_out(i)) for i in range(f.n_out())]
    # per work slot: ("const", value), ("param", expression in p) or ("main", expression in the other inputs
    # and c); a param slot's c symbol once it has one (reset when the slot is written again)
    kind: dict[int, str] = {}
    value: dict[int, object] = {}
    csym: dict[int, ca.SX] = {}
    c_expr: list = []
    c_sym: list = []

    def as_main(slot: int):
        k = kind[slot]
        if k != "param":
            return value[slot]
        if slot not in csym:
            s = ca.SX.sym(f"c_{len(c_sym)}")
            csym[slot] = s
            c_sym.append(s)
            c_expr.append(value[slot])
        return csym[slot]

    def store(slot: int, k: str, v) -> None:
        kind[slot], value[slot] = k, v
        csym.pop(slot, None)

    for i in range(f.n_instructions()):
        op, arg, res = f.instruction_id(i), f.instruction_input(i), f.instruction_output(i)
        if op == _INPUT:
            store(res[0], "param" if arg[0] == param else "main", ins[arg[0]].nz[arg[1]])
        elif op == _CONST:
            store(res[0], "const", ca.SX(f.instruction_constant(i)))
        elif op == _OUTPUT:
            outs[res[0]].nz[res[1]] = as_main(arg[0])
        elif op == ca.OP_CALL or len(res) != 1 or not 1 <= len(arg) <= 2:
            raise ValueError(f"hoist_parameters: operation {op} of {f.name()!r} is not a unary or binary one")
        else:
            kinds = {kind[a] for a in arg}
            if "main" in kinds:
                operands = [as_main(a) for a in arg]
                k = "main"
            else:
                operands = [value[a] for a in arg]
                k = "param" if "param" in kinds else "const"
            v = ca.SX.unary(op, operands[0]) if len(arg) == 1 else ca.SX.binary(op, operands[0], operands[1])
            store(res[0], k, v)
    c = ca.vertcat(*c_sym) if c_sym else ca.SX(0, 1)
    opts = dict(opts or {})
    pre = ca.Function(pre_name, [ins[param]], [ca.vertcat(*c_expr) if c_expr else ca.SX(0, 1)],
                      [f.name_in(param)], ["c"], opts)
    g_ins = [c if i == param else s for i, s in enumerate(ins)]
    names = ["c" if i == param else f.name_in(i) for i in range(f.n_in())]
    g = ca.Function(f.name(), g_ins, outs, names, f.name_out(), opts)
    return pre, g
