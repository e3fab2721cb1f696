"""The FMU's variables: units, descriptions, tunability and energy-balance signs by name.

The model's own variables (fold angles, vertices, energies, solver options) are listed here; those
of the effects come from the effects' declarations (`miura_fmu.runtime.effect_declarations`), all of
them declared when this module is imported, whatever was imported before; a compiled model's
``meta.json`` declares those built in again (`declare_model`). No numpy, no casadi; the tube's FMU model
and the builder (units, ModelStructure) read these tables.
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

from .declaration import EffectDeclaration
from .effect_declarations import DECLARATIONS
from .params import PARAMETER_INFO, declare_parameters

#: parameters of every model that are tunable (act from the next step); an effect's parameter is
#: tunable as its declaration says; any other parameter (geometry, rho, theta0) is fixed
TUNABLE: set[str] = {"k", "mu"}
#: FMU parameters that are not in the model's p vector but set its initial state
STATE_PARAMETERS = ("theta_init",)
#: inputs of the effects: name -> (unit, description)
INPUT_INFO: dict[str, tuple[str, str]] = {}
#: outputs of the effects by base name (the part before "[i]"): name -> (unit, description; {i} is the index)
OUTPUT_INFO: dict[str, tuple[str, str]] = {}
SOLVER_INFO = {
    "tolerance": ("1", "relative tolerance rtol of the adaptive solver"),
    "abs_tolerance": ("1", "absolute tolerance atol of the adaptive solver"),
    "max_step": ("s", "largest solver step h_max (0: unlimited)"),
    "rk4_step": ("s", "step of the fixed-step RK4 method (solver_method = 0)"),
}
#: display units the effects declare for their parameters: unit -> [(name, factor, 0)]
DISPLAY_UNITS: dict[str, list[tuple[str, float, float]]] = {}


#: the generated outputs by full name: (unit, description), from meta.json's layout
MODEL_OUTPUTS: dict[str, tuple[str, str]] = {}


def declare_model(meta: Mapping[str, Any]) -> None:
    """Add the variables of a compiled model: its effects' declarations and the units and meanings of
    its generated outputs and derived outputs (meta.json's ``declarations``, ``outputs``, ``derived``)."""
    declare(meta.get("declarations", ()))
    for o in [*meta.get("outputs", ()), *meta.get("derived", ())]:
        MODEL_OUTPUTS[o["name"]] = (o["unit"], o["description"])


def declare(declarations: Iterable[EffectDeclaration | Mapping[str, Any]]) -> None:
    """Add the variables of these effects (declarations, or their ``as_dict()`` from meta.json)."""
    decls = [EffectDeclaration.from_dict(d) if isinstance(d, Mapping) else d for d in declarations]
    declare_parameters([p for d in decls for p in d.parameters])
    for d in decls:
        for p in d.parameters:
            (TUNABLE.add if p.tunable else TUNABLE.discard)(p.name)
            if p.display:
                shown = DISPLAY_UNITS.setdefault(p.unit, [])
                entry = (p.display[0], float(p.display[1]), 0.0)
                if entry not in shown:  # declaring again (each instance, each build) adds nothing
                    shown.append(entry)
        for i in d.inputs:
            INPUT_INFO[i.name] = (i.unit, i.description)
        for o in d.outputs:
            OUTPUT_INFO[o.name] = (o.unit, o.description)
        for a in d.accounts:
            OUTPUT_INFO[a.name] = (a.unit, a.description)



def is_tunable(name: str) -> bool:
    """Tunable parameters by name; ``c0[i]`` (per-half-cell damping) is tunable as c0 is."""
    base, _, rest = name.partition("[")
    return (base if rest.endswith("]") else name) in TUNABLE


def variable_info(name: str) -> tuple[str | None, str]:
    """(SI unit or None for dimensionless/unknown, description) of an FMU variable by name."""
    if name in MODEL_OUTPUTS:
        unit, desc = MODEL_OUTPUTS[name]
        return (None if unit == "1" else unit), desc
    base, _, rest = name.partition("[")
    i = rest.rstrip("]")
    for table in (OUTPUT_INFO, INPUT_INFO, SOLVER_INFO, PARAMETER_INFO):
        if base in table:
            unit, desc = table[base]
            return (None if unit == "1" else unit), desc.replace("{i}", i)
    return None, f"`{name}` of the model"


declare(DECLARATIONS)
