"""The modelDescription.xml of the spacecraft bus FMU (``BusBody.fmu``), native and pythonfmu, from one set of rows.

The rows are the tables of the pythonfmu script `miura_fmu/fmu/bus.py` (PARAMETERS, INPUTS, OUTPUTS in
registration order: their value references); `raw_description` lays them out as pythonfmu's ``to_xml``
does, with the capabilities of the build, and `bus_model_description` adds units, UnitDefinitions and the
true ModelStructure. The two builds differ in needsExecutionTool, canGetAndSetFMUstate,
canSerializeFMUstate, canNotUseMemoryManagementFunctions, guid and generationTool only.
"""
from __future__ import annotations

from xml.etree import ElementTree as ET

from .model_description import LOG_CATEGORIES
from .units import unit_definitions

GENERATION_TOOL = "miura-fmu (native bus FMU)"
#: the bus's LogCategories (the tube's but logEvents: the bus has no events)
BUS_CATEGORIES = [name for name in LOG_CATEGORIES if name != "logEvents"]
#: the CoSimulation attributes, in pythonfmu's order: the native build's
OPTIONS = {"needsExecutionTool": "false", "canHandleVariableCommunicationStepSize": "true",
           "canInterpolateInputs": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
           "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"}
#: and the pythonfmu build's (the script keeps no FMU state)
PYTHONFMU_OPTIONS = {**OPTIONS, "needsExecutionTool": "true", "canGetAndSetFMUstate": "false",
                     "canSerializeFMUstate": "false"}


def raw_description(guid: str, native: bool) -> bytes:
    """The description of the bus from the rows of `miura_fmu/fmu/bus.py` (variables in registration
    order, start values as ``%.16g``, pythonfmu's layout), before units and structure: the native
    build's capabilities (the C bus saves, restores and serializes its state and uses the host's
    memory functions) or the pythonfmu build's."""
    from . import bus  # it imports pythonfmu: only when the bus is described

    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": bus.MODEL_IDENTIFIER, "guid": guid,
        "generationTool": GENERATION_TOOL if native else "PythonFMU 0.7.0",
        "variableNamingConvention": "structured",
        "description": "Rigid spacecraft bus in the plane: M_b v' = force + thrust", "author": "miura-fmu"})
    ET.SubElement(root, "CoSimulation", {**(OPTIONS if native else PYTHONFMU_OPTIONS), "modelIdentifier": bus.MODEL_IDENTIFIER,
                                         "canNotUseMemoryManagementFunctions": "false" if native else "true"})
    cats = ET.SubElement(root, "LogCategories")
    for name in BUS_CATEGORIES:
        ET.SubElement(cats, "Category", name=name, description=LOG_CATEGORIES[name])
    mv = ET.SubElement(root, "ModelVariables")
    rows = [(n, text, "parameter", "tunable", "exact", start) for n, (start, _, text) in bus.PARAMETERS.items()]
    rows += [(n, text, "input", "continuous", None, 0.0) for n, (_, text) in bus.INPUTS.items()]
    rows += [(n, text, "output", "continuous", None, None) for n, (_, text) in bus.OUTPUTS.items()]
    for vr, (name, text, causality, variability, initial, start) in enumerate(rows):
        attrs = {"name": name, "valueReference": str(vr), "description": text, "causality": causality,
                 "variability": variability, **({"initial": initial} if initial else {})}
        ET.SubElement(ET.SubElement(mv, "ScalarVariable", attrs), "Real",
                      {} if start is None else {"start": f"{start:.16g}"})
    ET.SubElement(root, "ModelStructure")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def bus_model_description(xml: bytes) -> bytes:
    """The bus's modelDescription (`raw_description`), with units, UnitDefinitions and a true ModelStructure:
    no output depends directly on an input (``acc_*`` is the acceleration of the last step), and the
    outputs start at 0 whatever the parameters (InitialUnknowns with ``dependencies=""``)."""
    from . import bus  # it imports pythonfmu: only when the bus is described

    units = {n: u for n, (_, u, _) in bus.PARAMETERS.items()}
    units.update({n: u for n, (u, _) in {**bus.INPUTS, **bus.OUTPUTS}.items()})
    root = ET.fromstring(xml)
    root.set("description", "Rigid spacecraft bus in the plane: M_b v' = force + thrust, inputs held over a step")
    ud = ET.Element("UnitDefinitions")
    for name, (base, displays) in unit_definitions(sorted(set(units.values()) - {None})).items():
        u = ET.SubElement(ud, "Unit", name=name)
        ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in base.items()})
        for dn, factor, offset in displays:
            ET.SubElement(u, "DisplayUnit", name=dn, factor=repr(factor), offset=repr(offset))
    root.insert(list(root).index(root.find("CoSimulation")) + 1, ud)
    outputs = []
    for i, sv in enumerate(root.find("ModelVariables").findall("ScalarVariable"), start=1):
        sv.find("Real").set("unit", units[sv.get("name")])
        if sv.get("causality") == "output":
            outputs.append(i)
    for old in root.findall("ModelStructure"):
        root.remove(old)
    ms = ET.SubElement(root, "ModelStructure")
    for tag in ("Outputs", "InitialUnknowns"):
        e = ET.SubElement(ms, tag)
        for i in outputs:
            ET.SubElement(e, "Unknown", index=str(i), dependencies="")
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


__all__ = ["BUS_CATEGORIES", "GENERATION_TOOL", "OPTIONS", "PYTHONFMU_OPTIONS", "bus_model_description", "raw_description"]
