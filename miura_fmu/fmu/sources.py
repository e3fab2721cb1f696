"""The source FMU: the C a native FMU's binary is built from, carried in ``sources/`` so that a host on
any platform builds the binary itself (FMPy: ``fmpy compile``, or ``fmpy.build.build_platform_binary`` on an
extracted FMU).

The files are exactly those of `native.engine_binary`: the FMI layer of the FMU's version and the core it
shares with the other, the tube model and its ``model_config.h`` (the scene's start values, the GUID), the
model's generated units and ``glue.c`` with the integrators it includes, and the standard's headers that
these include. The set is found by the compiler itself (``cc -MM`` of every file that is compiled), so a
header added to the engine cannot be missed; every include is by bare name from the same folder, so the
files build with nothing but a C99 compiler and its standard headers:

    cc -std=c99 -O2 -shared -fPIC -o MiuraTube.so <the compiled files> -lm

with no -D and no include path. The FMI 2.0 description lists the compiled files in ``<SourceFiles>`` of
``<ModelExchange>`` and ``<CoSimulation>``; FMI 3.0 in ``sources/buildDescription.xml``.

Built by a host, the library exports the model's internal functions too (the binaries this project links
export the fmi functions only, through a version script); loaded as hosts load FMUs (``dlopen`` with
RTLD_LOCAL, ``LoadLibrary``) they do not meet another library's functions of the same names.
"""
from __future__ import annotations

import shlex
import subprocess
import tempfile
from pathlib import Path
from xml.etree import ElementTree as ET

from .documentation import MODEL_IDENTIFIER
from .native import ENGINE_DIR, NativeBuildError, engine_header, fmi_headers, layer_sources, platform_compiler


def compiled_files(library: Path, fmi: int) -> list[Path]:
    """The C files the FMU's binary compiles (in the order of the link): the layer, the core, the tube model,
    the model's glue (the integrators) and its generated units."""
    return [*layer_sources(fmi), ENGINE_DIR / "tube_model.c", library / "glue.c", *sorted(library.glob("unit_*.c"))]


def _includes(cc: str, source: Path, dirs: list[Path]) -> list[Path]:
    """The files `source` includes besides the system headers (``cc -MM``), itself first."""
    cmd = [cc, "-MM", *(f"-I{d}" for d in dirs), str(source)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise NativeBuildError(f"listing the includes of {source.name} failed ({' '.join(cmd)}):\n{proc.stderr[-2000:]}")
    words = shlex.split(proc.stdout.replace("\\\n", " "))
    return [Path(w) for w in words[1:]]


def fmu_sources(model, library: Path, table, cfg: dict, guid: str, fmi: int) -> tuple[dict[str, bytes], list[str]]:
    """The files of ``sources/`` ({name: content}) and the names of those a host compiles."""
    cc = platform_compiler("linux64")
    files: dict[str, bytes] = {}
    origin: dict[str, Path] = {}
    with tempfile.TemporaryDirectory(prefix="miura_sources_") as tmp:
        config = Path(tmp) / "model_config.h"
        config.write_text(engine_header(model, table, cfg, guid, fmi))
        dirs = [Path(tmp), ENGINE_DIR, fmi_headers(), library]
        compiled = compiled_files(library, fmi)
        for source in compiled:
            for path in _includes(cc, source, dirs):
                name = path.name
                if name in origin and origin[name].resolve() != path.resolve():
                    raise NativeBuildError(f"two files named {name} go into the FMU's sources: {origin[name]} and {path}")
                origin[name] = path
                files[name] = path.read_bytes()
    return dict(sorted(files.items())), [p.name for p in compiled]


def with_source_files(xml: bytes, names: list[str]) -> bytes:
    """The FMI 2.0 description `xml` with ``<SourceFiles>`` (the files a host compiles) in each interface type."""
    root = ET.fromstring(xml)
    for tag in ("ModelExchange", "CoSimulation"):
        el = root.find(tag)
        if el is None:
            continue
        files = ET.Element("SourceFiles")
        for name in names:
            ET.SubElement(files, "File", name=name)
        el.insert(0, files)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def build_description(names: list[str]) -> bytes:
    """FMI 3.0's ``sources/buildDescription.xml``: one build configuration, the files a host compiles, C99."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    config = ET.SubElement(root, "BuildConfiguration", modelIdentifier=MODEL_IDENTIFIER,
                           description="every file is included by name from sources/; no definitions are needed")
    files = ET.SubElement(config, "SourceFileSet", language="C99")
    for name in names:
        ET.SubElement(files, "SourceFile", name=name)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


__all__ = ["build_description", "compiled_files", "fmu_sources", "with_source_files"]
