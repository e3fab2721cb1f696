"""The modelDescription.xml of both FMUs (native and pythonfmu), from one variable table.

`model_description(table, cfg, guid, native, dependencies)` writes the FMI 2.0 description of the
variables of `miura_fmu.fmu.variable_table` (with their start values, exact, and the min/max of the
rules the engine enforces), the co-simulation capabilities, the LogCategories the engine logs under,
and then, through `fix_model_description`, the units, UnitDefinitions, DefaultExperiment and the true
ModelStructure (Outputs, the state Derivatives, InitialUnknowns). The two FMUs' files differ only in
needsExecutionTool, guid, generationTool and canNotUseMemoryManagementFunctions (the native FMU uses the
host's memory functions; the pythonfmu FMU lives in Python's heap), and in the native FMU's
`<ModelExchange>` element and numberOfEventIndicators (pythonfmu has no Model Exchange).
"""
from __future__ import annotations

from xml.etree import ElementTree as ET

from ..runtime.variables import DISPLAY_UNITS, STATE_PARAMETERS, variable_info
from .documentation import MODEL_IDENTIFIER
from .units import DEFAULT_DISPLAY, base_exponents, unit_definitions
from .variable_table import derivative_unit, event_indicators, state_nominals, state_variables

AUTHOR = "miura-fmu"


class FmuBuildError(RuntimeError):
    """The FMU could not be built (the message says why and what to do)."""

#: the log categories of both FMUs: the engine logs its events and errors under these
LOG_CATEGORIES = {
    "logEvents": "fold-through and snap-through of a half-cell, with the step in which it happened",
    "logStatusWarning": "Log messages with fmi2Warning status.",
    "logStatusDiscard": "Log messages with fmi2Discard status.",
    "logStatusError": "Log messages with fmi2Error status.",
    "logStatusFatal": "Log messages with fmi2Fatal status.",
    "logAll": "Log all messages.",
}


def variable_unit(name: str) -> str | None:
    """The SI unit of an FMU variable by name (None: dimensionless), from the variable tables (the
    model's and the effects' declarations); a unit string that does not parse is an error."""
    if name.startswith("der(") and name.endswith(")"):
        unit = derivative_unit(variable_unit(name[4:-1]))
        return unit
    unit = variable_info(name)[0]
    if unit is not None:
        try:
            base_exponents(unit)
        except ValueError as e:
            raise FmuBuildError(f"variable `{name}`: {e}") from None
    return unit


def output_dependencies(meta: dict) -> dict[str, dict]:
    """What each FMU output depends on, from the generated functions' structural sparsity in the
    model's ``meta.json`` (``outputs`` and ``derived``): {output: {"inputs": [...] (direct
    feedthrough), "initial": [...] (the parameters and inputs its start value depends on, through
    the generated start state)}}. Of the start values, theta_init[i] is the FMU's parameter
    theta_init; theta_dot_init is fixed at build time (not a variable). fold_through, the FMU's one
    output not generated (an Integer count of |theta[i]| > pi/2), depends on what the theta do."""
    start = set(meta["start_names"])

    def fmu_names(names):  # a start value is its FMU parameter (STATE_PARAMETERS) or none
        out: list[str] = []
        for nm in names:
            base = nm.partition("[")[0]
            nm = base if nm in start and base in STATE_PARAMETERS else None if nm in start else nm
            if nm is not None and nm not in out:
                out.append(nm)
        return out

    out = {o["name"]: {"inputs": list(o["inputs"]), "initial": fmu_names(o["initial"])}
           for o in [*meta["outputs"], *meta["derived"]]}
    thetas = [o for o in meta["outputs"] if o["name"].startswith("theta[")]
    out["fold_through"] = {"inputs": sorted({d for o in thetas for d in o["inputs"]}),
                           "initial": fmu_names([d for o in thetas for d in o["initial"]])}
    # the state derivatives (ModelStructure/Derivatives), from the generated model's structural sparsity
    # (meta.json's rate_dependencies: the states' and inputs' names of the model, in x's order)
    states = state_variables(meta)
    fmu_name = dict(zip(meta["state_names"], states))
    inputs = set(meta["input_names"])
    # at the start they depend on the model's parameters, theta_init (the start state) and the inputs
    at_start = [*meta["param_names"], *(n for n in STATE_PARAMETERS if n not in meta["param_names"]), *meta["input_names"]]
    for name, deps in zip(states, meta["rate_dependencies"]):
        out[f"der({name})"] = {"inputs": [d for d in deps if d in inputs],
                               "states": list(dict.fromkeys(fmu_name[d] for d in deps if d not in inputs)),
                               "initial": at_start}
    return out


def fix_model_description(xml: bytes, cfg: dict, dependencies: dict[str, dict] | None = None
                          ) -> tuple[bytes, list[dict]]:
    """Units, UnitDefinitions, DefaultExperiment and a true ModelStructure from `dependencies`
    (`output_dependencies`): an output lists the inputs it depends on directly (``dependencies=""``:
    a function of the state only), and its InitialUnknown the parameters and inputs its start value
    depends on (an output not in `dependencies` depends on all knowns)."""
    dependencies = dependencies or {}
    root = ET.fromstring(xml)
    root.set("description", f"Miura-origami tube, N = {cfg['N']}, effects {', '.join(cfg['effects'])}, "
                            f"built from scene {cfg['scene']}")
    cs = root.find("CoSimulation")
    children = list(root)
    # UnitDefinitions right after CoSimulation
    used = [variable_unit(sv.get("name")) for sv in root.find("ModelVariables").findall("ScalarVariable")
            if next(iter(sv)).tag == "Real"]
    ud = ET.Element("UnitDefinitions")
    for name, (base, displays) in unit_definitions(used, DISPLAY_UNITS).items():
        u = ET.SubElement(ud, "Unit", name=name)
        ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in base.items()})
        for dn, factor, offset in displays:
            ET.SubElement(u, "DisplayUnit", name=dn, factor=repr(factor), offset=repr(offset))
    root.insert(children.index(cs) + 1, ud)
    # DefaultExperiment after LogCategories (or after UnitDefinitions)
    for old in root.findall("DefaultExperiment"):
        root.remove(old)
    de = ET.Element("DefaultExperiment", startTime="0.0", stopTime=repr(cfg["t_end"]),
                    stepSize=repr(cfg["dt_out"]), tolerance=repr(cfg["solver"]["rtol"]))
    children = list(root)
    anchor = root.find("LogCategories")
    root.insert(children.index(anchor if anchor is not None else ud) + 1, de)

    mv = root.find("ModelVariables")
    variables, index_of = [], {}
    for i, sv in enumerate(mv.findall("ScalarVariable"), start=1):
        name = sv.get("name")
        index_of[name] = i
        typ = next(iter(sv))
        unit = variable_unit(name) if typ.tag == "Real" else None
        if unit:
            typ.set("unit", unit)
            if unit in DEFAULT_DISPLAY:
                typ.set("displayUnit", DEFAULT_DISPLAY[unit])
        variables.append({"name": name, "index": i, "causality": sv.get("causality"),
                          "variability": sv.get("variability"), "unit": unit, "start": typ.get("start"),
                          "description": sv.get("description"), "derivative": typ.get("derivative")})
    inputs = [v["name"] for v in variables if v["causality"] == "input"]
    for old in root.findall("ModelStructure"):
        root.remove(old)
    ms = ET.SubElement(root, "ModelStructure")
    outs = [v for v in variables if v["causality"] == "output"]
    o = ET.SubElement(ms, "Outputs")
    for v in outs:
        dep = dependencies.get(v["name"])
        names = dep["inputs"] if dep else inputs
        if any(n not in inputs for n in names):
            raise FmuBuildError(f"output `{v['name']}` is said to depend on {names}, not all inputs")
        ET.SubElement(o, "Unknown", index=str(v["index"]), dependencies=" ".join(str(index_of[n]) for n in names))
    ders = [v for v in variables if v["derivative"]]
    if ders:
        d = ET.SubElement(ms, "Derivatives")
        for v in ders:
            dep = dependencies.get(v["name"])
            attrs = {} if dep is None else {"dependencies": " ".join(str(index_of[n]) for n in [*dep["states"], *dep["inputs"]])}
            ET.SubElement(d, "Unknown", index=str(v["index"]), **attrs)
    iu = ET.SubElement(ms, "InitialUnknowns")
    for v in sorted(outs + ders, key=lambda v: v["index"]):
        dep = dependencies.get(v["name"])
        attrs = {}
        if dep is not None and dep.get("initial") is not None:
            attrs["dependencies"] = " ".join(str(index_of[n]) for n in dict.fromkeys(dep["initial"]) if n in index_of)
        ET.SubElement(iu, "Unknown", index=str(v["index"]), **attrs)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True), variables


def _number(v) -> str:
    return str(v) if isinstance(v, int) else repr(float(v))


def skeleton(table, cfg: dict, guid: str, native: bool) -> bytes:
    """The description before units and structure (what `fix_model_description` completes)."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": MODEL_IDENTIFIER, "guid": guid,
        "generationTool": "miura-fmu (native FMU engine)" if native else "PythonFMU 0.7.0",
        "variableNamingConvention": "structured", "description": "", "author": AUTHOR})
    if native:  # Model Exchange: the host's solver integrates the continuous states (the native FMU only)
        ET.SubElement(root, "ModelExchange", {
            "modelIdentifier": MODEL_IDENTIFIER, "needsExecutionTool": "false",
            "completedIntegratorStepNotNeeded": "true", "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "false", "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
            "providesDirectionalDerivative": "true"})
        root.set("numberOfEventIndicators", str(event_indicators(table)))
    ET.SubElement(root, "CoSimulation", {
        "needsExecutionTool": "false" if native else "true", "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true", "modelIdentifier": MODEL_IDENTIFIER,
        "canNotUseMemoryManagementFunctions": "false" if native else "true"})
    cats = ET.SubElement(root, "LogCategories")
    for name, description in LOG_CATEGORIES.items():
        ET.SubElement(cats, "Category", name=name, description=description)
    mv = ET.SubElement(root, "ModelVariables")
    rates = [v for v in table if v.kind == "rate"]
    nominals = {v.state: x for v, x in zip(rates, state_nominals(table)) if x != 1.0}
    if any(v.vr != k for k, v in enumerate(table)):
        raise FmuBuildError("the variable table is not in value-reference order")
    for v in table:
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description, "causality": v.causality,
                 "variability": v.variability}
        if v.initial:
            attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        typ = {}
        if v.start is not None and (v.causality in ("parameter", "input")):
            typ["start"] = _number(v.start)
        if v.min is not None:
            typ["min"] = _number(v.min)
        if v.max is not None:
            typ["max"] = _number(v.max)
        if v.kind == "rate":  # index of its state: state variables come first in value-reference order
            typ["derivative"] = str(v.state + 1)
        if v.vr in nominals:
            typ["nominal"] = _number(nominals[v.vr])
        ET.SubElement(sv, v.type, typ)
    ET.SubElement(root, "ModelStructure")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def model_description(table, cfg: dict, guid: str, native: bool, dependencies: dict) -> tuple[bytes, list[dict]]:
    """The complete modelDescription.xml and the variables as `fix_model_description` lists them."""
    return fix_model_description(skeleton(table, cfg, guid, native), cfg, dependencies)


__all__ = ["AUTHOR", "FmuBuildError", "LOG_CATEGORIES", "fix_model_description", "model_description", "output_dependencies", "skeleton",
           "variable_unit"]
