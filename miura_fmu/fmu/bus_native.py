"""The native bus FMU: ``BusBody.fmu`` with no Python at run time (``build_fmu.py --ssp ... --native``).

`build_native_bus_fmu(output, platforms)` compiles ``engine/bus_native.c`` (the bus of
`miura_fmu/fmu/bus.py` in C: the same variables, value references, start values, units, rules and
messages) for each of `platforms` -- ``linux64`` with the system compiler, ``win64`` with mingw-w64,
linked statically -- and writes the FMU: ``binaries/<platform>/BusBody.so`` / ``.dll`` and the
modelDescription.xml of the pythonfmu bus after `miura_fmu.fmu.ssp.bus_model_description`, built
here from the script's tables the way pythonfmu writes it (`raw_description`), with what differs:
needsExecutionTool="false", canGetAndSetFMUstate and canSerializeFMUstate "true" (the C bus saves,
restores and serializes its state), canNotUseMemoryManagementFunctions="false" (it allocates with the
host's allocateMemory/freeMemory), generationTool naming miura-fmu, no generationDateAndTime, and a
GUID that is a hash of the source and the description (the same inputs give the same FMU).
"""
from __future__ import annotations

import hashlib
import subprocess
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from .model_description import LOG_CATEGORIES, FmuBuildError
from .native import ENGINE_DIR, PLATFORMS, SUFFIX, NativeBuildError, deterministic_guid, platform_compiler

SOURCE = ENGINE_DIR / "bus_native.c"
GENERATION_TOOL = "miura-fmu (native bus FMU)"
#: the CoSimulation attributes, in pythonfmu's order
OPTIONS = {"needsExecutionTool": "false", "canHandleVariableCommunicationStepSize": "true",
           "canInterpolateInputs": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
           "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"}
WARNINGS = ["-Wall", "-Wextra", "-Werror"]
#: no contraction into FMA: the steps are the same floating-point operations as bus.py's
FLOAT = ["-fno-fast-math", "-ffp-contract=off"]


def raw_description(guid: str) -> bytes:
    """The description of the bus as pythonfmu's ``to_xml`` writes it for `miura_fmu/fmu/bus.py`
    (variables in registration order, start values as ``%.16g``), before the post-processing."""
    from . import bus

    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": bus.MODEL_IDENTIFIER, "guid": guid, "generationTool": GENERATION_TOOL,
        "variableNamingConvention": "structured",
        "description": "Rigid spacecraft bus in the plane: M_b v' = force + thrust", "author": "miura-fmu"})
    ET.SubElement(root, "CoSimulation", {**OPTIONS, "modelIdentifier": bus.MODEL_IDENTIFIER,
                                         "canNotUseMemoryManagementFunctions": "false"})
    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        if name != "logEvents":  # the tube's: the bus has no events
            ET.SubElement(cats, "Category", name=name, description=text)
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


def native_bus_description() -> bytes:
    """The native bus's modelDescription.xml (its GUID from the C source and the description)."""
    from .ssp import bus_model_description

    guid = deterministic_guid("BusBody native", hashlib.sha256(SOURCE.read_bytes()).hexdigest(),
                              raw_description("").decode(), WARNINGS, FLOAT)
    return bus_model_description(raw_description(guid))


def compile_bus(platform: str, guid: str, out: Path) -> Path:
    """``bus_native.c`` compiled for `platform` into the shared library `out`, with `guid` compiled in."""
    cc = platform_compiler(platform)
    if not guid or not all(ch.isalnum() or ch == "-" for ch in guid):
        raise NativeBuildError(f"the bus FMU's GUID {guid!r} is not a UUID")
    cmd = [cc, "-shared", "-O2", *FLOAT, *WARNINGS, f'-DBUS_GUID="{guid}"']
    cmd += ["-fPIC", "-fvisibility=hidden"] if platform == "linux64" else []
    cmd += ["-o", str(out), str(SOURCE), "-lm"]
    cmd += ["-static", "-static-libgcc"] if platform != "linux64" else []
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise NativeBuildError(f"compiling the native bus FMU failed ({' '.join(cmd)}):\n{proc.stderr[-3000:]}")
    return out


def build_native_bus_fmu(output: str | Path, platforms: tuple[str, ...] = ("linux64",)) -> Path:
    """Write the native ``BusBody.fmu`` (a binary for each of `platforms`) to `output`; return its path."""
    from . import bus

    output = Path(output)
    if output.suffix != ".fmu":
        raise FmuBuildError(f"output file {output} must end in .fmu")
    platforms = tuple(dict.fromkeys(platforms))
    if not platforms or any(p not in PLATFORMS for p in platforms):
        raise FmuBuildError(f"platforms {', '.join(platforms) or '(none)'} are invalid: give one or more of "
                            f"{', '.join(PLATFORMS)}")
    for p in platforms:
        platform_compiler(p)  # say what is missing before the work
    md = native_bus_description()
    guid = ET.fromstring(md).get("guid")
    with tempfile.TemporaryDirectory(prefix="miura_bus_native_") as tmp:
        binaries = {f"binaries/{p}/{bus.MODEL_IDENTIFIER}{SUFFIX[p]}": compile_bus(p, guid, Path(tmp) / f"{p}{SUFFIX[p]}")
                    for p in platforms}
        output.parent.mkdir(parents=True, exist_ok=True)
        part = output.with_suffix(".fmu.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", md)
            for name, path in binaries.items():
                z.write(path, name)
        part.replace(output)
    return output


__all__ = ["build_native_bus_fmu", "compile_bus", "native_bus_description", "raw_description"]
