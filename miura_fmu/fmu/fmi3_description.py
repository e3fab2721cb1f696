"""The FMI 3.0 modelDescription.xml of the native FMU, from the same variable table as the FMI 2.0 one.

The variables are those of `miura_fmu.fmu.variable_table`, with arrays where FMI 2.0 has scalars named
by convention: a run ``theta[1]`` .. ``theta[n]`` of consecutive value references (and equal type,
causality, variability and unit) is one Float64 array ``theta`` of dimension n whose value reference is
that of ``theta[1]``, so element i of the FMI 3.0 ``theta`` is the FMI 2.0 ``theta[i]`` with value
reference vr(theta) + i - 1; ``der(theta[i])`` become ``der(theta)``. A scalar keeps its name and value
reference. A continuous state is a whole variable in FMI 3.0: where only part of an array is a state
(the rigid-folding model, whose one state is theta[1] of 2N equal angles) its elements stay scalars.

Beyond the FMI 2.0 variables, FMI 3.0 has the independent variable ``time`` and the event indicators as
variables (``<EventIndicator>``): ``fold_indicator`` (|theta_i| - pi/2), ``snap_indicator`` (theta_i)
and, with contact, ``contact_indicator`` (|theta_i| - contact_angle), after the FMI 2.0 value
references, then ``time``.

`fmi3_model_description(xml2, table, guid)` turns the finished FMI 2.0 description (units, display units,
start values, ranges, the ModelStructure's dependencies) into the FMI 3.0 one; `fmi3_variables(table)`
is the grouping, which the C layer's table (``model_config.h``) is generated from as well.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from xml.etree import ElementTree as ET

from .documentation import MODEL_IDENTIFIER
from .model_description import AUTHOR, LOG_CATEGORIES
from .variable_table import event_indicators

ELEMENT = re.compile(r"^(der\()?([A-Za-z_]\w*)\[(\d+)\](\))?$")
TYPE3 = {"Real": "Float64", "Integer": "Int32"}
#: what each event indicator is, per half-cell (its number from 1)
INDICATORS = (("fold_indicator", "fold-through event indicator |theta[i]| - pi/2 (> 0 beyond the flat-folded state)"),
              ("snap_indicator", "snap-through event indicator theta[i] (changes sign through the flat state)"),
              ("contact_indicator", "contact event indicator |theta[i]| - contact_angle (> 0 while in contact)"))


@dataclass
class Var3:
    """One FMI 3.0 variable: `elements` are the FMI 2.0 variables it is made of (empty for time and the
    event indicators); `size` is None for a scalar, else the array's dimension."""

    name: str
    vr: int
    type: str
    causality: str
    variability: str
    description: str
    size: int | None = None
    elements: list = field(default_factory=list)
    kind: str = "variable"  # variable, indicator, time

    @property
    def count(self) -> int:
        return self.size or 1


def _base(v) -> tuple[str, int] | None:
    m = ELEMENT.match(v.name)
    if not m or bool(m.group(1)) != bool(m.group(4)):
        return None
    return (f"der({m.group(2)})" if m.group(1) else m.group(2)), int(m.group(3))


def _runs(table) -> list[list]:
    """The table cut into runs: an array's elements, or one scalar."""
    runs: list[list] = []
    for v in table:
        b = _base(v)
        last = runs[-1] if runs else None
        if b and last and _base(last[-1]) and _base(last[-1])[0] == b[0] and _base(last[-1])[1] + 1 == b[1] \
                and last[-1].vr + 1 == v.vr and all(getattr(last[-1], a) == getattr(v, a) for a in
                                                   ("type", "causality", "variability", "unit")):
            last.append(v)
        else:
            runs.append([v])
    return runs


def _array_description(run) -> str:
    """An array's description from its elements': the numbers that differ between the first two become i."""
    first, second = (re.split(r"(\d+)", v.description) for v in run[:2])
    if len(first) != len(second):
        return f"{first and run[0].description} (element 1; elements i = 1 .. {len(run)})"
    text = "".join("i" if a != b and a.isdigit() else a for a, b in zip(first, second))
    return f"{text} (element i, i = 1 .. {len(run)})"


def fmi3_variables(table) -> list[Var3]:
    """The FMI 3.0 variables of the FMU whose FMI 2.0 variables are `table`, in value-reference order."""
    runs = _runs(table)
    run_of = {v.vr: k for k, r in enumerate(runs) for v in r}
    arrays = {k for k, r in enumerate(runs) if len(r) > 1 and _base(r[0]) and _base(r[0])[1] == 1}
    for k, r in enumerate(runs):  # a state array and its derivatives' array match element for element, or both split
        if r[0].kind != "rate":
            continue
        states = runs[run_of[r[0].state]]
        matched = [v.state for v in r] == [v.vr for v in states]
        if not (matched and k in arrays and run_of[r[0].state] in arrays):
            arrays -= {k, *{run_of[v.state] for v in r}}
    out: list[Var3] = []
    for k, run in enumerate(runs):
        v = run[0]
        if k in arrays:
            name = _base(v)[0]
            out.append(Var3(name, v.vr, TYPE3[v.type], v.causality, v.variability, _array_description(run), len(run), run))
        else:
            out.extend(Var3(e.name, e.vr, TYPE3[e.type], e.causality, e.variability, e.description, None, [e]) for e in run)
    vr = len(table)
    n_dof = event_indicators(table) // (3 if any(v.name == "contact_angle" for v in table) else 2)
    for name, description in INDICATORS[:event_indicators(table) // n_dof if n_dof else 0]:
        out.append(Var3(name, vr, "Float64", "local", "continuous", description, n_dof, kind="indicator"))
        vr += n_dof
    out.append(Var3("time", vr, "Float64", "independent", "continuous", "simulation time", kind="time"))
    return out


def fmi3_config(table) -> list[str]:
    """The FMI 3.0 layer's table in ``model_config.h``: each FMI 3.0 variable's value reference, its first element
    (the model's scalar value reference, or the first event indicator's index), its size, type and kind: v a
    variable that can be set, o an output, d a state's derivative, z event indicators, t time."""
    variables = fmi3_variables(table)
    rows = []
    for v in variables:
        first = v.elements[0].vr if v.elements else v.vr - len(table) if v.kind == "indicator" else 0
        kind = {"variable": "v", "indicator": "z", "time": "t"}[v.kind]
        if v.kind == "variable" and v.causality not in ("parameter", "input"):
            kind = "o" if v.causality == "output" else "d"  # read only: an output, or a state's derivative
        rows.append(f'  {{{v.vr}u, {first}u, {v.count}u, \'{"R" if v.type == "Float64" else "I"}\', \'{kind}\', "{v.name}"}},')
    return ["typedef struct { unsigned vr, first, size; char type, kind; const char *name; } model3_var_t;",
            f"#define MODEL3_N_VARS {len(variables)}", f"#define MODEL3_MAX_SIZE {max(v.count for v in variables)}",
            "static const model3_var_t MODEL3_VARS[MODEL3_N_VARS] = {", *rows, "};"]


def _attrs(sv: ET.Element) -> dict:
    return dict(next(iter(sv)).attrib)


def fmi3_model_description(xml2: bytes, table, guid: str) -> bytes:
    """The FMI 3.0 modelDescription.xml from the FMI 2.0 one `xml2` (built from `table`) and the build's GUID
    (FMI 3.0's instantiationToken)."""
    root2 = ET.fromstring(xml2)
    svs = root2.find("ModelVariables").findall("ScalarVariable")
    sv_of = {int(sv.get("valueReference")): sv for sv in svs}
    index_vr = {i: int(sv.get("valueReference")) for i, sv in enumerate(svs, start=1)}
    variables = fmi3_variables(table)
    var_of = {e.vr: v for v in variables for e in v.elements}  # an FMI 2.0 vr -> its FMI 3.0 variable

    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": MODEL_IDENTIFIER, "instantiationToken": guid,
        "description": root2.get("description", ""), "author": AUTHOR,
        "generationTool": "miura-fmu (native FMU engine, FMI 3.0 layer)", "variableNamingConvention": "structured"})
    me2 = root2.find("ModelExchange")
    if me2 is not None:
        ET.SubElement(root, "ModelExchange", {
            "modelIdentifier": MODEL_IDENTIFIER, "needsExecutionTool": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
            "canGetAndSetFMUState": "true", "canSerializeFMUState": "true", "providesDirectionalDerivatives": "true",
            "providesAdjointDerivatives": "true", "needsCompletedIntegratorStep": "false"})
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": MODEL_IDENTIFIER, "needsExecutionTool": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true", "canSerializeFMUState": "true", "canHandleVariableCommunicationStepSize": "true",
        "hasEventMode": "false", "mightReturnEarlyFromDoStep": "true", "canReturnEarlyAfterIntermediateUpdate": "false",
        "providesIntermediateUpdate": "true", "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false"})
    root.append(root2.find("UnitDefinitions"))
    cats = ET.SubElement(root, "LogCategories")
    for name, description in LOG_CATEGORIES.items():
        ET.SubElement(cats, "Category", name=name, description=description.replace("fmi2", "fmi3"))
    root.append(root2.find("DefaultExperiment"))

    mv = ET.SubElement(root, "ModelVariables")
    for v in variables:
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description, "causality": v.causality,
                 "variability": v.variability}
        if v.kind == "variable":
            sv = sv_of[v.elements[0].vr]
            if sv.get("initial"):
                attrs["initial"] = sv.get("initial")
            typed = _attrs(sv)
            for key in ("unit", "displayUnit", "min", "max", "nominal"):
                if key in typed:
                    attrs[key] = typed[key]
            if "start" in typed:
                attrs["start"] = " ".join(_attrs(sv_of[e.vr])["start"] for e in v.elements)
            if v.causality == "output" and v.type == "Float64":  # readable in the intermediate-update callback
                attrs["intermediateUpdate"] = "true"
            if "derivative" in typed:
                state_vr = index_vr[int(typed["derivative"])]
                attrs["derivative"] = str(var_of[state_vr].vr)
        elif v.kind == "indicator":
            attrs["unit"] = "rad"
        el = ET.SubElement(mv, v.type, attrs)
        if v.size:
            ET.SubElement(el, "Dimension", start=str(v.size))

    ms = ET.SubElement(root, "ModelStructure")
    structure = root2.find("ModelStructure")

    def deps(unknowns: list[ET.Element]) -> dict:  # the union of the elements' (none: all knowns)
        found: set[int] = set()
        for u in unknowns:
            d = u.get("dependencies")
            if d is None:
                return {}
            found |= {var_of[index_vr[int(i)]].vr for i in d.split()}
        return {"dependencies": " ".join(str(x) for x in sorted(found))}

    def grouped(section: str) -> list[tuple[Var3, dict]]:
        el = structure.find(section)
        unknowns = {index_vr[int(u.get("index"))]: u for u in (list(el) if el is not None else [])}
        rows = []
        for v in variables:
            mine = [unknowns[e.vr] for e in v.elements if e.vr in unknowns]
            if mine:
                rows.append((v, deps(mine)))
        return rows

    for v, d in grouped("Outputs"):
        ET.SubElement(ms, "Output", valueReference=str(v.vr), **d)
    if structure.find("Derivatives") is not None:
        for v, d in grouped("Derivatives"):
            ET.SubElement(ms, "ContinuousStateDerivative", valueReference=str(v.vr), **d)
    for v, d in grouped("InitialUnknowns"):
        ET.SubElement(ms, "InitialUnknown", valueReference=str(v.vr), **d)
    if me2 is not None:
        for v in variables:
            if v.kind == "indicator":
                ET.SubElement(ms, "EventIndicator", valueReference=str(v.vr))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


__all__ = ["INDICATORS", "Var3", "fmi3_config", "fmi3_model_description", "fmi3_variables"]
