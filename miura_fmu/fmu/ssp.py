"""The boom on a spacecraft bus as an SSP 1.0 system (the library behind ``build_fmu.py --ssp``).

`build_ssp(scene, output_dir)` writes ``DIR/<scene>.ssp``, a zip of

- ``SystemStructure.ssd``: the system, with two components, ``tube`` (the scene's FMU) and ``bus``
  (a rigid bus in the plane), their connectors (the connected inputs and every scalar output, with units),
  the connections ``tube.base_force_x/_y -> bus.force_x/_y`` and ``bus.acc_x/_y ->
  tube.base_acc_x/_y``, the units, and a DefaultExperiment (0 to the scene's t_end) whose base step
  size (default: the scene's dt_out) is the annotation libcosim reads (SSP itself has none):
  ``ssc:Annotation type="com.opensimulationplatform"`` / ``osp:Algorithm`` /
  ``osp:FixedStepAlgorithm baseStepSize``; `ssp_step_size` reads it back for other masters;
- ``resources/MiuraTube.fmu`` (`builder.build_fmu` of the scene) and ``resources/BusBody.fmu``
  (`build_bus_fmu`, from the pythonfmu script `miura_fmu/fmu/bus.py`); with ``native=True`` both
  are native FMUs, with no Python at run time, for each of `platforms` (linux64, win64): the FMI
  layer over the tube model, and over the bus model (``engine/bus_model.c``, `miura_fmu.fmu.bus_native`:
  the same variables,
  value references, rules and messages, and the same modelDescription but for needsExecutionTool,
  the FMU-state capabilities, the memory functions and the generation tool);
- ``resources/tube.ssv`` and ``resources/bus.ssv``: the parameter values, bound to their
  components, both named `PARAMETER_SET` (libcosim applies a component's first set by default;
  ecos applies the set it is given by name): every parameter of the tube FMU at the scene's value,
  and the bus's mass and thrust pulse.

The element and attribute prefixes are the SSP ones (``ssd:``, ``ssc:``, ``ssv:``) and ``osp:`` for
the annotation, since libcosim and ecos match the prefixed names. `validate_ssp` checks the .ssd
and the .ssv files against the SSP 1.0 schemas (the copies FMPy ships), and the build runs it.
"""
from __future__ import annotations

import ctypes
import math
import shutil
import tempfile
import zipfile
from pathlib import Path
from types import ModuleType
from xml.etree import ElementTree as ET

from ..scenes import Scene, load_scene
from .builder import FmuBuildError, build_fmu, compile_shim, pythonfmu_library, run_pythonfmu
from .bus_description import bus_model_description, raw_description
from .bus_native import build_native_bus_fmu
from .units import unit_definitions

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

HERE = Path(__file__).resolve().parent
TUBE, BUS = "tube", "bus"
SOURCES = {TUBE: "resources/MiuraTube.fmu", BUS: "resources/BusBody.fmu"}
SSV = {TUBE: "resources/tube.ssv", BUS: "resources/bus.ssv"}
PARAMETER_SET = "initialValues"
OSP_TYPE = "com.opensimulationplatform"
#: (start element, start connector, end element, end connector)
CONNECTIONS = tuple((TUBE, f"base_force_{c}", BUS, f"force_{c}") for c in "xy") + \
    tuple((BUS, f"acc_{c}", TUBE, f"base_acc_{c}") for c in "xy")
BUS_SCRIPT = "miura_bus_body"


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


# -- the bus FMU ---------------------------------------------------------------------------------
def build_bus_fmu(output: str | Path, native: bool = False, platforms: tuple[str, ...] = ("linux64",)) -> Path:
    """Build ``BusBody.fmu`` from `miura_fmu/fmu/bus.py` (pythonfmu, post-processed modelDescription,
    the status shim as its binary; linux64 only), or with `native` the C bus for each of `platforms`
    (`miura_fmu.fmu.bus_native`); return its path."""
    from . import bus  # it imports pythonfmu: only when the bus is used

    if native:
        return build_native_bus_fmu(output, platforms)
    output = Path(output)
    if output.suffix != ".fmu":
        raise FmuBuildError(f"output file {output} must end in .fmu")
    if tuple(platforms) != ("linux64",):
        raise FmuBuildError(f"the pythonfmu bus FMU runs on linux64 only, not {', '.join(platforms)}: build the native "
                            "FMUs (--native) for other platforms")
    with tempfile.TemporaryDirectory(prefix="miura_bus_build_") as tmp:
        tmp = Path(tmp)
        script = tmp / f"{BUS_SCRIPT}.py"
        shutil.copy2(HERE / "bus.py", script)
        raw = run_pythonfmu(script, tmp / "raw.fmu", documentation_folder=None)
        shim = tmp / f"{bus.MODEL_IDENTIFIER}.so"
        output.parent.mkdir(parents=True, exist_ok=True)
        part = output.with_suffix(".fmu.part")
        with zipfile.ZipFile(raw) as zin, zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zout:
            guid = ET.fromstring(zin.read("modelDescription.xml")).get("guid")  # pythonfmu's, which its library checks
            md = bus_model_description(raw_description(guid, False))
            compile_shim(shim, md)
            zout.writestr("modelDescription.xml", md)
            for info in zin.infolist():
                if info.filename != "modelDescription.xml" and not info.filename.startswith("binaries/") \
                        and "__pycache__" not in info.filename:
                    zout.writestr(info.filename, zin.read(info.filename))
            zout.write(shim, f"binaries/linux64/{bus.MODEL_IDENTIFIER}.so")
            zout.write(pythonfmu_library(), "binaries/linux64/pythonfmu-export.so")
        part.replace(output)
    return output


# -- reading FMUs and writing the SSD / SSV --------------------------------------------------------
def fmu_variables(fmu: str | Path) -> list[dict]:
    """The scalar variables of an FMU: name, causality, type (Real, Integer, ...), unit, start, description."""
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    out = []
    for sv in root.find("ModelVariables").findall("ScalarVariable"):
        typ = next(iter(sv))
        out.append({"name": sv.get("name"), "causality": sv.get("causality"), "type": typ.tag,
                    "unit": typ.get("unit"), "start": typ.get("start"), "description": sv.get("description")})
    return out


def connectors(element: str, variables: list[dict]) -> list[dict]:
    """The connectors of a component: the inputs the system connects and every scalar output. The other
    inputs (the tube's ``tip_force_*``) and the indexed outputs (``theta[i]``, ...) stay reachable by name
    in the FMU; fmpy.ssp would take an input connector left unconnected for a connection."""
    ends = {ec for _, _, ee, ec in CONNECTIONS if ee == element}
    return [v for v in variables if (v["causality"] == "input" and v["name"] in ends)
            or (v["causality"] == "output" and "[" not in v["name"])]


def _units_element(parent: ET.Element, prefix: str, names) -> None:
    table = unit_definitions(sorted(set(names) - {None}))
    if not table:
        return
    units = ET.SubElement(parent, _q(prefix, "Units"))
    for name, (base, _) in table.items():
        ET.SubElement(ET.SubElement(units, _q("ssc", "Unit"), name=name), _q("ssc", "BaseUnit"),
                      {k: str(v) for k, v in base.items()})


def _xml(root: ET.Element) -> bytes:
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def parameter_values(parameters: list[dict], name: str = PARAMETER_SET) -> bytes:
    """An ``ssv:ParameterSet`` of `parameters` (dicts with name, type, start, unit)."""
    root = ET.Element(_q("ssv", "ParameterSet"), version="1.0", name=name)
    ps = ET.SubElement(root, _q("ssv", "Parameters"))
    for p in parameters:
        if p["type"] not in ("Real", "Integer", "Boolean", "String"):
            raise FmuBuildError(f"parameter `{p['name']}` has type {p['type']}, which the parameter set cannot hold")
        attrs = {"value": str(p["start"])}
        if p["type"] == "Real" and p.get("unit"):
            attrs["unit"] = p["unit"]
        ET.SubElement(ET.SubElement(ps, _q("ssv", "Parameter"), name=p["name"]), _q("ssv", p["type"]), attrs)
    _units_element(root, "ssv", [p.get("unit") for p in parameters if p["type"] == "Real"])
    return _xml(root)


def system_description(name: str, description: str, components: dict[str, list[dict]], stop_time: float,
                       step_size: float) -> bytes:
    """The ``SystemStructure.ssd`` of `components` ({element name: connectors}, sources and parameter
    values from `SOURCES` and `SSV`), connected by `CONNECTIONS`."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=name, generationTool="miura-fmu")
    system = ET.SubElement(root, _q("ssd", "System"), name=name, description=description)
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    for element, conns in components.items():
        comp = ET.SubElement(elements, _q("ssd", "Component"), name=element, source=SOURCES[element],
                             type="application/x-fmu-sharedlibrary")
        ce = ET.SubElement(comp, _q("ssd", "Connectors"))
        for c in conns:
            ct = ET.SubElement(ce, _q("ssd", "Connector"), name=c["name"], kind=c["causality"],
                               **({"description": c["description"]} if c.get("description") else {}))
            ET.SubElement(ct, _q("ssc", c["type"]), **({"unit": c["unit"]} if c.get("unit") else {}))
        binding = ET.SubElement(ET.SubElement(comp, _q("ssd", "ParameterBindings")), _q("ssd", "ParameterBinding"),
                                source=SSV[element])
        binding.set("type", "application/x-ssp-parameter-set")
    links = ET.SubElement(system, _q("ssd", "Connections"))
    for se, sc, ee, ec in CONNECTIONS:
        for element, conn in ((se, sc), (ee, ec)):
            if not any(c["name"] == conn for c in components[element]):
                raise FmuBuildError(f"the system connects `{element}.{conn}`, which component `{element}` does not have")
        ET.SubElement(links, _q("ssd", "Connection"), startElement=se, startConnector=sc, endElement=ee, endConnector=ec)
    _units_element(root, "ssd", [c.get("unit") for conns in components.values() for c in conns])
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0", stopTime=repr(float(stop_time)))
    note = ET.SubElement(ET.SubElement(de, _q("ssd", "Annotations")), _q("ssc", "Annotation"), type=OSP_TYPE)
    ET.SubElement(ET.SubElement(note, _q("osp", "Algorithm")), _q("osp", "FixedStepAlgorithm"),
                  baseStepSize=repr(float(step_size)))
    return _xml(root)


def ssp_step_size(ssp: str | Path) -> float:
    """The base step size of an .ssp, from its OSP annotation (what libcosim reads)."""
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    for note in root.findall("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation", NS):
        if note.get("type") == OSP_TYPE:
            algo = note.find("osp:Algorithm/osp:FixedStepAlgorithm", NS)
            if algo is not None:
                return float(algo.get("baseStepSize"))
    raise ValueError(f"{ssp}: the SystemStructure.ssd has no osp:FixedStepAlgorithm baseStepSize annotation")


def validate_ssp(ssp: str | Path) -> list[str]:
    """The problems of an .ssp against the SSP 1.0 schemas (SystemStructure.ssd and every .ssv in it);
    [] if it is valid. The schemas are the copies FMPy ships (``fmpy/ssp/schema``)."""
    # fmpy and lxml only to validate
    import fmpy.ssp
    from lxml import etree

    folder = Path(fmpy.ssp.__file__).parent / "schema"
    schemas = {".ssd": etree.XMLSchema(file=str(folder / "SystemStructureDescription.xsd")),
               ".ssv": etree.XMLSchema(file=str(folder / "SystemStructureParameterValues.xsd"))}
    problems = []
    with zipfile.ZipFile(ssp) as z:
        names = z.namelist()
        if "SystemStructure.ssd" not in names:
            return [f"{ssp}: no SystemStructure.ssd"]
        for name in names:
            schema = schemas.get(Path(name).suffix)
            if schema is None:
                continue
            if not schema.validate(etree.fromstring(z.read(name))):
                problems += [f"{name}:{e.line}: {e.message}" for e in schema.error_log]
    return problems


def import_ecospy() -> ModuleType:
    """The ``ecospy`` module (ecos), with the ``libtbb.so.12`` that its library needs loaded first: the
    ``tbb`` wheel installs it under the environment's ``lib/``, where the loader does not look."""
    import importlib.metadata  # lazy: costs ~35 ms, only for ecospy

    try:
        lib = next(f for f in importlib.metadata.files("tbb") or () if f.name == "libtbb.so.12")
    except (importlib.metadata.PackageNotFoundError, StopIteration):
        raise ImportError("ecospy needs libtbb.so.12 from the `tbb` wheel: pip install tbb ecospy") from None
    ctypes.CDLL(str(lib.locate()), mode=ctypes.RTLD_GLOBAL)
    import ecospy  # optional, and only after libtbb is loaded

    return ecospy


# -- entry point ---------------------------------------------------------------------------------
def _scene_value(scene: Scene, p: dict) -> str:
    """The value of tube FMU parameter `p` as the FMU starts with it: the scene's (exact) for a physical
    parameter, the start attribute for a solver setting."""
    try:
        v = scene.params.get(p["name"])
    except ValueError:  # tolerance, max_steps, ...: not a scene parameter
        return p["start"]
    v = float(v[0] if isinstance(v, tuple) else v)
    if abs(float(p["start"]) - v) > 1e-14 * max(1.0, abs(v)):
        raise FmuBuildError(f"tube parameter `{p['name']}`: the FMU starts at {p['start']}, the scene has {v!r}")
    return repr(v)


def bus_parameters(values: dict) -> dict[str, float]:
    """The bus's parameter values: the script's start values with `values` ({name: value}) applied."""
    from . import bus  # it imports pythonfmu: only when the bus is used

    out = {n: start for n, (start, _, _) in bus.PARAMETERS.items()}
    for name, v in values.items():
        if name not in out:
            raise ValueError(f"`bus.{name}` = {v!r}: the bus has no parameter `{name}`; "
                             f"it has {', '.join('bus.' + n for n in out)}")
        if isinstance(v, (list, tuple)) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"`bus.{name}` = {v!r} is invalid: it must be one finite number ({bus.PARAMETERS[name][1]})")
        out[name] = float(v)
    if out["M_b"] <= 0:
        raise ValueError(f"`bus.M_b` = {out['M_b']!r} is invalid: the mass of the bus must be > 0 (kg)")
    return out


def build_ssp(scene: Scene | str = "boom-on-spacecraft", output_dir: str | Path | None = None,
              overrides: dict | None = None, *, step_size: float | None = None, quiet: bool = True,
              native: bool = False, platforms: tuple[str, ...] = ("linux64",)) -> Path:
    """Write ``output_dir/<scene name>.ssp`` (default: the working directory) and return its path.

    `overrides` holds `Scene.with_overrides` names for the tube and ``bus.NAME`` for the bus
    (``bus.M_b``, ``bus.thrust_x``, ...); `step_size` is the base step size (default: dt_out);
    `native`: both FMUs native (no Python at run time) for each of `platforms`."""
    overrides = dict(overrides or {})
    bus_values = {k[4:]: overrides.pop(k) for k in list(overrides) if k.startswith("bus.")}
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    if overrides:
        scene = scene.with_overrides(overrides)
    if "base_motion" not in scene.effects:
        raise ValueError(f"scene `{scene.name}` has no base_motion effect (it has {', '.join(scene.effects) or 'none'}): "
                         "the system couples the tube's base_force_x/_y and base_acc_x/_y to the bus; use a scene with "
                         "[effects.base_motion], e.g. boom-on-spacecraft")
    bus = bus_parameters(bus_values)
    h = scene.dt_out if step_size is None else step_size
    if isinstance(h, bool) or not isinstance(h, (int, float)) or not math.isfinite(h) or not 0 < h <= scene.t_end:
        raise ValueError(f"step size = {h!r} is invalid: it must be a number > 0 and <= t_end = {scene.t_end!r} s")
    folder = Path(output_dir) if output_dir is not None else Path.cwd()
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"output folder {str(folder)!r} is a file: give a folder for {scene.name}.ssp")
    output = folder / f"{scene.name}.ssp"

    with tempfile.TemporaryDirectory(prefix="miura_ssp_build_") as tmp:
        tmp = Path(tmp)
        fmus = {TUBE: build_fmu(scene, output=tmp / "MiuraTube.fmu", quiet=quiet, native=native, platforms=platforms),
                BUS: build_bus_fmu(tmp / "BusBody.fmu", native=native, platforms=platforms)}
        variables = {k: fmu_variables(p) for k, p in fmus.items()}
        params = {k: [v for v in vs if v["causality"] == "parameter"] for k, vs in variables.items()}
        for p in params[BUS]:
            p["start"] = repr(bus[p["name"]])
        for p in params[TUBE]:  # the scene's values (the FMU's start attributes are rounded to 16 digits)
            p["start"] = _scene_value(scene, p)
        ssd = system_description(scene.name, f"{scene.description}; the tube's base rides on a rigid bus of "
                                 f"M_b = {bus['M_b']!r} kg", {k: connectors(k, vs) for k, vs in variables.items()},
                                 scene.t_end, h)
        folder.mkdir(parents=True, exist_ok=True)
        part = output.with_suffix(".ssp.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ssd)
            for k in (TUBE, BUS):
                z.write(fmus[k], SOURCES[k])
                z.writestr(SSV[k], parameter_values(params[k]))
        problems = validate_ssp(part)
        if problems:
            part.unlink()
            raise FmuBuildError("the system description does not validate against SSP 1.0:\n" + "\n".join(problems))
        part.replace(output)
    return output


__all__ = ["build_ssp", "build_bus_fmu", "ssp_step_size", "validate_ssp", "fmu_variables", "import_ecospy", "PARAMETER_SET"]
