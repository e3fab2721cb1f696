"""The FMU's variables as one table, from the compiled model's meta.json and the scene's configuration.

Both FMUs are made from it: the modelDescription.xml (`miura_fmu.fmu.model_description`) and the C
header of the tube model (`miura_fmu.fmu.native`, ``model_config.h``: value references, levels, start
values, ranges and their rules). Value references follow the table's order: the Real outputs (the
model's outputs, then the derived ones), the parameters (the model's, then theta_init), the inputs,
the solver's Real settings; then the Integers fold_through, solver_method and max_steps.

Units and descriptions come from `miura_fmu.runtime.variables`; the ranges from the parameters'
rules (`miura_fmu.runtime.params.CORE_RANGES`, the effects' declared ranges) and the solver options'
(`miura_fmu.runtime.solver_options.OPTION_RULES`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..runtime.declaration import Parameter
from ..runtime.params import CORE_RANGES, EFFECT_PARAMETERS, TubeParameters, split_index
from ..runtime.variables import SOLVER_INFO, STATE_PARAMETERS, declare_model, is_tunable, variable_info

INT_MAX = 2**31 - 1  # the largest FMI Integer
#: the FMU's solver variables and the `SolverOptions` fields they are: the one place their names differ
SOLVER_OPTION_OF = {"tolerance": "rtol", "abs_tolerance": "atol", "max_step": "h_max", "rk4_step": "h",
                    "solver_method": "method", "max_steps": "max_steps"}
#: the lazily evaluated output levels: kinematics (theta, omega, x[i], y[i]), every model output, derived
KINEMATICS, OUTPUTS, DERIVED, RATES = 1, 2, 3, 4
#: the solver options' ranges, as min (and whether open) for the modelDescription
OPTION_MIN = {"rtol": (1e-14, False), "atol": (0.0, True), "h_max": (0.0, False), "h": (0.0, True)}


@dataclass(frozen=True)
class Variable:
    """One FMU variable. `kind`: output, param, input, solver, fold, method, max_steps, rate (a state's
    derivative); `index`: its position among its kind (the parameter table, the inputs, the options
    vector, the state); `slot`: the value table entry it reads (an output equal to another reads that
    one's); `level`: the lazy output level."""

    name: str
    vr: int
    type: str
    causality: str
    variability: str
    description: str
    kind: str
    index: int = 0
    level: int = 0
    slot: int = 0
    start: Any = None
    unit: str | None = None
    min: float | None = None
    max: float | None = None
    range: Parameter | None = None
    state: int | None = None  # a derivative's state variable (its value reference)

    @property
    def initial(self) -> str | None:
        return "exact" if self.causality == "parameter" else None


def parameter_range(name: str) -> Parameter | None:
    """The rule a parameter's value must keep (c0[i] that of c0), or None (any finite number)."""
    base, _ = split_index(name)
    return CORE_RANGES.get(base) or EFFECT_PARAMETERS.get(base)


def variable_table(model, cfg: dict) -> list[Variable]:
    """The FMU's variables in value-reference order for `model` (a loaded
    `miura_fmu.runtime.CompiledModel`) and the scene's configuration `cfg`
    (`miura_fmu.fmu.builder.scene_config`)."""
    meta = model.meta
    declare_model(meta)
    n2 = 2 * meta["N"]
    out_names, derived = list(meta["output_names"]), list(meta["derived_names"])
    n_out, n_kin = model.n_out, model.n_kin
    col = {nm: j for j, nm in enumerate(out_names)}
    alias = {o["name"]: col[o["same_as"]] for o in meta["derived"] if "same_as" in o}
    params = TubeParameters.from_mapping(cfg["parameters"])
    table: list[Variable] = []

    def add(name, typ, causality, variability, description, kind, **kw):
        table.append(Variable(name, len(table), typ, causality, variability, description, kind, **kw))

    for j, nm in enumerate(out_names + derived):
        desc = variable_info(nm)[1].replace("(2N,1)", f"({n2},1)").replace("x[2N]", f"x[{n2}]")
        level = KINEMATICS if j < n_kin else OUTPUTS if j < n_out else DERIVED
        slot = alias.get(nm, j)
        if slot != j:
            level = KINEMATICS if slot < n_kin else OUTPUTS
        add(nm, "Real", "output", "continuous", desc, "output", level=level, slot=slot, unit=variable_info(nm)[0])
    pnames = list(meta["param_names"]) + [n for n in STATE_PARAMETERS if n not in meta["param_names"]]
    for k, nm in enumerate(pnames):
        v = params.get(nm)
        rng = parameter_range(nm)
        add(nm, "Real", "parameter", "tunable" if is_tunable(nm) else "fixed", variable_info(nm)[1], "param", index=k,
            slot=len(table), start=float(v[0] if isinstance(v, tuple) else v), unit=variable_info(nm)[0], range=rng,
            min=None if rng is None else rng.lower, max=None if rng is None else rng.upper)
    u0 = cfg.get("inputs", {})
    for k, nm in enumerate(meta["input_names"]):
        unit, d = variable_info(nm)
        add(nm, "Real", "input", "continuous", d.replace("(2N,1)", f"({n2},1)") + " (held constant over each "
            "communication step)", "input", index=k, slot=len(table), start=float(u0.get(nm, 0.0)), unit=unit or "1")
    solver = cfg["solver"]
    options = list(model.layout.options)
    for nm in SOLVER_INFO:
        field = SOLVER_OPTION_OF[nm]
        lo, _ = OPTION_MIN[field]
        add(nm, "Real", "parameter", "tunable", SOLVER_INFO[nm][1], "solver", index=options.index(field), slot=len(table),
            start=float(solver[field]), unit=variable_info(nm)[0], min=lo)
    contact = "contact" in meta["effects"]
    add("fold_through", "Integer", "output", "discrete",
        "number of half-cells with |theta| > pi/2 (folded through the flat-folded state: facets pass through each other"
        + ("; with contact on, 0 unless contact is too soft)" if contact else ")"), "fold", level=KINEMATICS)
    methods = list(model.layout.methods)
    add("solver_method", "Integer", "parameter", "fixed", "integrator, by its code: " + ", ".join(
        f"{code} {name}" for code, name in enumerate(methods)), "method", start=methods.index(solver["method"]),
        min=0, max=len(methods) - 1)
    add("max_steps", "Integer", "parameter", "tunable", "largest number of solver steps in one communication step",
        "max_steps", index=options.index("max_steps"), start=min(int(solver.get("max_steps", 10_000_000)), INT_MAX),
        min=1, max=INT_MAX)
    # the derivatives of the continuous states x = (theta, omega, the energy accounts), in the Real slots
    # after the other Reals: Model Exchange's derivatives (and readable in co-simulation)
    n_real = sum(v.type == "Real" for v in table)
    by_name = {v.name: v for v in table}
    for k, state in enumerate(state_variables(meta)):
        unit = derivative_unit(by_name[state].unit)
        add(f"der({state})", "Real", "local", "continuous", f"time derivative of {state}", "rate", index=k, level=RATES,
            slot=n_real + k, unit=unit, state=by_name[state].vr)
    return table


def state_variables(meta: dict) -> list[str]:
    """The FMU variables that are the integrated state x = (theta, omega, the energy accounts), in x's order."""
    names = []
    for nm in meta["state_names"]:
        rate = nm.startswith("d/dt(") and nm.endswith(")")
        nm = nm[5:-1] if rate else nm
        if nm == "q":  # the rigid-folding model: one angle for every half-cell, theta[1] = ... = theta[2N]
            nm = "theta[1]"
        names.append("omega" + nm[len("theta"):] if rate else nm)
    derived = {o["name"] for o in meta["derived"]}
    missing = [nm for nm in meta["quad_names"] if nm not in derived]
    if missing:
        raise ValueError(f"the energy accounts {missing} are integrated states but not FMU outputs")
    return names


#: the continuous states' nominal values (Model Exchange): theta (rad), omega (rad/s), the energy accounts (J)
NOMINALS = {"theta": 1.0, "omega": 10.0, "account": 0.1}


def state_nominals(table) -> list[float]:
    """The nominal of each continuous state, in x's order."""
    by_vr = {v.vr: v for v in table}
    out = []
    for v in (v for v in table if v.kind == "rate"):
        name = by_vr[v.state].name
        out.append(NOMINALS["theta" if name.startswith("theta[") else "omega" if name.startswith("omega[") else "account"])
    return out


def event_indicators(table) -> int:
    """The number of Model Exchange's event indicators: fold- and snap-through of each half-cell (its angle
    a state), and first contact where the model has contact."""
    n_dof = sum(v.kind == "rate" and table[v.state].name.startswith("theta[") for v in table)
    contact = any(v.name == "contact_angle" for v in table)
    return (3 if contact else 2) * n_dof


def derivative_unit(unit: str | None) -> str | None:
    """The unit of the time derivative of a variable in `unit` (None: dimensionless): rad -> rad/s, rad/s -> rad/s2,
    J -> W."""
    if unit is None:
        return "1/s"
    if unit == "J":
        return "W"
    if unit.endswith("/s"):
        return unit + "2"
    return unit + "/s" if "/" not in unit else unit + ".s"


__all__ = ["DERIVED", "INT_MAX", "KINEMATICS", "OUTPUTS", "RATES", "SOLVER_OPTION_OF", "Variable", "derivative_unit",
           "event_indicators", "parameter_range", "state_nominals", "state_variables", "variable_table", "NOMINALS"]
