"""Build the FMI 2.0 co-simulation FMU of a scene (the library behind `build_fmu.py`).

`build_fmu(scene, overrides, output)`:

1. compiles the model (`casadi_model.codegen.build_library(N, effects)`, cached) and stages, for
   pythonfmu's ``resources/``: the slave script (`miura_fmu/fmu/script.py` as ``miura_tube_slave.py``), the
   casadi-free run-time package as it is (``miura_fmu/runtime/``, with ``miura_fmu/__init__.py``),
   ``model/libmiura.so`` + ``meta.json`` and ``miura_fmu.json`` (the
   scene: N, effects, parameter start values, input start values = the schedules at t = 0, the
   schedules themselves for the record, solver options);
2. writes the documentation: ``index.html``, ``model.png`` (initial and final shapes) and the
   reference result ``MiuraTube_ref.csv`` / ``MiuraTube_ref.opt`` (cross-check format) from the
   in-process `miura_fmu.simulate.simulate`;
3. runs pythonfmu's builder and post-processes the zip: a true ModelStructure (Outputs list the
   inputs they depend on directly, from the structural sparsity of the generated outputs in the
   model's meta.json (`output_dependencies`), e.g. ``base_force_*``; every other
   output has ``dependencies=""``; InitialUnknowns with their parameters),
   UnitDefinitions and units, DefaultExperiment, and the status shim (`miura_fmu/fmu/shim.c`) as the FMU
   binary in front of pythonfmu's library (so errors are fmi2Error and visible without debug logging).

At run time the FMU needs Python with numpy (and pythonfmu's library, which is inside the FMU):
no casadi, no compiler. Linux x86-64 only (the model library is compiled for the build machine).
"""
from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import replace
from pathlib import Path
from xml.etree import ElementTree as ET


from .. import runtime
from ..runtime.library import CompiledModel
from ..runtime.methods import FMU_METHODS
from ..runtime.params import EFFECT_PARAMETERS
from ..scenes import Scene, load_scene
from ..simulate import initial_state, simulate
from . import native as engine
from .documentation import MODEL_IDENTIFIER, REF_FOLDER, draw_model_png, ls_ref_manifest, write_index_html, write_reference
from .fmi3_description import fmi3_model_description
from .model_description import FmuBuildError, fix_model_description, model_description, output_dependencies, variable_unit
from .native import fmi_headers
from .sources import build_description, fmu_sources, with_source_files
from .variable_table import variable_table
from casadi_model.effects import EFFECTS

HERE = Path(__file__).resolve().parent
PACKAGE = HERE.parent
ROOT = PACKAGE.parent
SLAVE_MODULE = "miura_tube_slave"

def schedule_value(schedule, t: float) -> float:
    """The value of a piecewise-constant input schedule ((t0, v0), (t1, v1), ...) at time t (0 before t0)."""
    v = 0.0
    for tb, vb in schedule:
        if tb <= t:
            v = float(vb)
    return v


# -- staging -----------------------------------------------------------------------------------
def scene_config(scene: Scene) -> dict:
    P = scene.params
    if len(set(P.theta_init)) != 1:
        raise FmuBuildError("the FMU has one parameter `theta_init` for all half-cells, but the scene gives "
                            f"per-half-cell values {list(P.theta_init)}: use a uniform theta_init")
    # the model's parameters and those of the effects built in (the FMU knows only their declarations)
    built = {n for e in scene.effects for n in EFFECTS[e].parameters}
    params = {k: v for k, v in P.as_dict().items()
              if k not in ("a_B", "theta_dot_init") and (k not in EFFECT_PARAMETERS or k in built)}

    inputs = [n for e in scene.effects for n in EFFECTS[e].inputs]
    s = scene.solver
    return {
        "scene": scene.name, "scene_path": str(scene.path) if scene.path else None,
        "description": scene.description, "N": P.N, "effects": list(scene.effects),
        "parameters": params, "theta_dot_init": list(P.theta_dot_init),
        "t_end": scene.t_end, "dt_out": scene.dt_out,
        # inputs start at the schedule's value at t = 0; the master drives them afterwards
        "inputs": {n: schedule_value(scene.input_schedule(n), 0.0) for n in inputs},
        "input_schedules": {n: [list(e) for e in scene.input_schedule(n)] for n in inputs},
        "solver": {"method": s.method, "rtol": s.rtol, "atol": s.atol, "h": s.h, "h_max": s.h_max,
                   "max_steps": s.max_steps},
    }


def stage_resources(scene: Scene, library: Path, folder: Path) -> list[Path]:
    """Write the slave script and its project files into `folder`; return the project files: the
    run-time package as it is (``miura_fmu/`` with only its ``__init__`` and ``runtime/``), the model
    and the scene's configuration."""
    shutil.copy2(HERE / "script.py", folder / f"{SLAVE_MODULE}.py")
    pkg = folder / "miura_fmu"
    pkg.mkdir()
    shutil.copy2(PACKAGE / "__init__.py", pkg / "__init__.py")
    shutil.copytree(runtime.PACKAGE_DIR, pkg / "runtime", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    (folder / "model").mkdir()  # the FMU engine's library goes here (`engine_binary`, once the GUID is known)
    cfg = folder / "miura_fmu.json"
    cfg.write_text(json.dumps({**scene_config(scene), "runtime_digest": runtime.digest()}, indent=1))
    return [pkg, folder / "model", cfg]


# -- shim ----------------------------------------------------------------------------------------
def compile_shim(out: Path, model_description: bytes) -> None:
    """The FMU's binary: the status shim (`shim.c`) for the build that this modelDescription.xml
    describes (its GUID and LogCategories are compiled in)."""
    from casadi_model.codegen import compiler  # it imports casadi: only when the shim is compiled

    root = ET.fromstring(model_description)
    guid = root.get("guid") or ""
    categories = [c.get("name") for c in root.iter("Category")]
    if not all(ch.isalnum() or ch in "-{}" for ch in guid) or not 0 < len(guid) < 64:
        raise FmuBuildError(f"the FMU's GUID {guid!r} is not a UUID")
    if not all(c and c.replace("_", "").isalnum() for c in categories):
        raise FmuBuildError(f"the FMU's log categories {categories} are not plain names")
    cs = root.find("CoSimulation")
    flags = {f"MIURA_{k}": int(cs is not None and cs.get(a) == "true")
             for k, a in (("CAN_GET_AND_SET_STATE", "canGetAndSetFMUstate"), ("CAN_SERIALIZE_STATE", "canSerializeFMUstate"))}
    cmd = [compiler(), "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra", "-Werror", f'-DMIURA_GUID="{guid}"',
           *([f'-DMIURA_LOG_CATEGORIES="{",".join(categories)}"'] if categories else []),
           *(f"-D{k}={v}" for k, v in flags.items()),
           f'-DPY_NEEDED="Python {sys.version_info.major}.{sys.version_info.minor}, with numpy, as the build used"',
           f"-I{HERE / 'engine'}", f"-I{fmi_headers()}", "-o", str(out), str(HERE / "shim.c"), "-ldl"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise FmuBuildError(f"compiling the FMU status shim failed ({' '.join(cmd)}):\n{proc.stderr[-3000:]}")


#: the envelope the shim puts around a serialized FMU state (shim.c): magic, version, co-simulation
#: state, payload length, checksum, GUID
STATE_MAGIC, STATE_HEADER_BYTES = b"MIURAFS1", 96


def state_payload(data: bytes) -> bytes:
    """The slave's own bytes (the state as JSON) inside a serialized FMU state of these FMUs."""
    data = bytes(data)
    if data[:8] != STATE_MAGIC or len(data) < STATE_HEADER_BYTES:
        raise ValueError(f"not a serialized FMU state of this project's FMUs (no {STATE_MAGIC.decode()} header)")
    return data[STATE_HEADER_BYTES:]


#: the FMI layers' serialized state (engine/fmu_core.c): magic, then the same header as the shim's; the
#: payload is the model's snapshot followed by the layer's (t, t0, t_stop as doubles; the FMI state, the
#: interface type, the FMI version and a pad as 32-bit integers)
ENGINE_STATE_MAGIC = b"MIURAFS2"
LAYER_STATE_BYTES = 40


def state_contents(data: bytes) -> dict:
    """The integrator's carry (work counts first: `SolverLayout.carry`), the state x and the time t in a serialized
    FMU state of the tube FMU, native (the engine's bytes) or pythonfmu (the shim's envelope around them)."""
    data = bytes(data)
    if data[:8] == STATE_MAGIC:
        data = state_payload(data)
    if data[:8] != ENGINE_STATE_MAGIC or len(data) < STATE_HEADER_BYTES + 8:
        raise ValueError(f"not a serialized state of the tube FMU (no {ENGINE_STATE_MAGIC.decode()} header)")
    n_carry, n_x = struct.unpack_from("<II", data, STATE_HEADER_BYTES)
    values = struct.unpack_from(f"<{n_carry + n_x}d", data, STATE_HEADER_BYTES + 8)
    t = struct.unpack_from("<d", data, len(data) - LAYER_STATE_BYTES)[0]
    return {"carry": list(values[:n_carry]), "x": list(values[n_carry:]), "t": t}


def pythonfmu_library() -> Path:
    import pythonfmu  # pythonfmu: only the pythonfmu FMU needs it

    lib = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
    if not lib.exists():
        raise FmuBuildError(f"pythonfmu's Linux library {lib} is missing (reinstall pythonfmu==0.7.0)")
    return lib


# -- entry point ---------------------------------------------------------------------------------
def run_pythonfmu(script: Path, dest: Path, forget: tuple[str, ...] = (), **options) -> Path:
    """pythonfmu's builder on the slave `script` (options as `FmuBuilder.build_FMU` takes them); return
    the FMU. The builder imports the script (and what it imports) and puts its folder on sys.path: the
    modules it imported under the script's name or a prefix in `forget`, and the folders it added, are
    forgotten again, so that the next build (or instance) imports its own copies."""
    from pythonfmu.builder import FmuBuilder  # pythonfmu: only the pythonfmu FMU needs it

    script = Path(script)
    saved_modules, saved_path = set(sys.modules), list(sys.path)
    building = os.environ.get("MIURA_FMU_BUILDING")
    os.environ["MIURA_FMU_BUILDING"] = "1"
    try:
        return Path(FmuBuilder.build_FMU(script, dest=dest, **options))
    finally:
        if building is None:
            os.environ.pop("MIURA_FMU_BUILDING", None)
        else:
            os.environ["MIURA_FMU_BUILDING"] = building
        for name in set(sys.modules) - saved_modules:
            if name == script.stem or name.startswith(forget or (script.stem,)):
                del sys.modules[name]
        sys.path[:] = [d for d in sys.path if d in saved_path]


def build_fmu(scene: Scene | str = "paper-nominal", overrides: dict | None = None,
              output: str | Path | None = None, *, quiet: bool = True, native: bool = False,
              platforms: tuple[str, ...] = ("linux64",), sanitize: bool = False, fmi: int = 2,
              sources: bool = False) -> Path:
    """Build the FMU; return its path (default ``MiuraTube.fmu`` in the working directory).

    `native`: the native FMU (the FMI layer in C over the model, no Python at run time) for each of
    `platforms` (linux64, win64, aarch64-linux); else the pythonfmu FMU (linux64 only). `sanitize` (native, linux64):
    the binary built with AddressSanitizer and UndefinedBehaviorSanitizer, for tests (a host loads it
    with the sanitizers' run time preloaded). `fmi`: 2, or 3 for the native FMU's FMI 3.0 version (co-simulation
    and Model Exchange, array variables; `platforms` may then be given as FMI 3.0 tuples, x86_64-linux ...).
    `sources` (native): the FMU also carries the C its binaries are built from (`miura_fmu.fmu.sources`), for a host
    to build a binary for its own platform."""
    if sys.platform != "linux":
        raise FmuBuildError(f"building the FMU is supported on Linux only (this is {sys.platform})")
    from casadi_model.codegen import build_library  # it imports casadi: only when an FMU is built

    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    if overrides:
        scene = scene.with_overrides(overrides)
    output = Path(output) if output else Path.cwd() / f"{MODEL_IDENTIFIER}.fmu"
    if output.suffix != ".fmu":
        raise FmuBuildError(f"output file {output} must end in .fmu")
    if fmi not in (2, 3) or (fmi == 3 and not native):
        raise FmuBuildError(f"fmi = {fmi!r} is invalid: give 2, or 3 with native=True (pythonfmu has FMI 2.0 only)")
    if sources and not native:
        raise FmuBuildError("sources = True is for the native FMU (native=True): the pythonfmu FMU runs Python, not C")
    names = tuple(dict.fromkeys(engine.PLATFORMS + (tuple(engine.FMI3_PLATFORM.values()) if fmi == 3 else ())))
    if not platforms or any(p not in names for p in platforms):
        raise FmuBuildError(f"platforms {', '.join(platforms) or '(none)'} are invalid: give one or more of {', '.join(names)}")
    platforms = tuple(dict.fromkeys({v: k for k, v in engine.FMI3_PLATFORM.items()}.get(p, p) for p in platforms))
    if not native and platforms != ("linux64",):
        raise FmuBuildError(f"the pythonfmu FMU runs on linux64 only, not {', '.join(platforms)}: build the native FMU "
                            "(--native) for other platforms")
    if scene.fmu_solver.method not in FMU_METHODS:
        raise FmuBuildError(f"solver method {scene.solver.method!r} of scene {scene.name} runs in process only; "
                            f"the FMU runs {', '.join(FMU_METHODS)} (set the scene's `solver.fmu_method` to one of them)")
    # the FMU runs its own method (`solver.fmu_method`); its reference result and config follow it
    scene = replace(scene, solver=scene.fmu_solver, fmu_method=None)
    # the FMU cannot compile at run time and its solver_method can change at instantiation: the
    # Jacobian is linked into its library
    library = build_library(scene.params.N, scene.effects, per_half_cell=scene.params.per_half_cell, jacobian=True)
    for p in platforms if native else ():
        engine.platform_compiler(p)  # say what is missing before the work
    cfg = scene_config(scene)
    model = CompiledModel.load(library)
    dependencies = output_dependencies(model.meta)
    table = variable_table(model, cfg)  # declares the model's variables (units, meanings)
    result = simulate(scene, library=library)
    if not result.success:
        raise FmuBuildError(f"the reference simulation of scene {scene.name} failed: {result.message}")

    with tempfile.TemporaryDirectory(prefix="miura_fmu_build_") as tmp:
        tmp = Path(tmp)
        stage, doc = tmp / "stage", tmp / "doc"
        stage.mkdir()
        doc.mkdir()
        n = result.t.size
        x_final = initial_state(scene, model)
        x_final[:model.n_dof] = result.theta[n - 1] if model.n_dof > 1 else result.theta[n - 1, 0]
        x_final[model.n_dof:2 * model.n_dof] = (result.theta_dot[n - 1] if model.n_dof > 1
                                                 else result.theta_dot[n - 1, 0])
        draw_model_png(library, scene, x_final, doc / "model.png")
        ref_cols = write_reference(result, doc)
        binaries: dict[str, Path] = {}
        members: dict[str, bytes] = {}
        if native:
            guid = engine.deterministic_guid("native" if fmi == 2 else "native-fmi3", model.meta["key"], cfg)
            for p in platforms:
                folder = p if fmi == 2 else engine.FMI3_PLATFORM[p]
                binaries[f"binaries/{folder}/{MODEL_IDENTIFIER}{engine.SUFFIX[p]}"] = engine.engine_binary(
                    model, library, table, cfg, guid, p, tmp / f"{p}{engine.SUFFIX[p]}", sanitize=sanitize and p == "linux64",
                    fmi=fmi)
            members["resources/miura_fmu.json"] = json.dumps(cfg, indent=1).encode()
            if sources:
                files, compiled = fmu_sources(model, library, table, cfg, guid, fmi)
                members.update({f"sources/{name}": data for name, data in files.items()})
                if fmi == 3:
                    members["sources/buildDescription.xml"] = build_description(compiled)
        else:
            project = stage_resources(scene, library, stage)
            raw = tmp / "raw.fmu"
            run_pythonfmu(stage / f"{SLAVE_MODULE}.py", raw, project_files=project,
                          documentation_folder=None, canGetAndSetFMUstate=True, canSerializeFMUstate=True)
            with zipfile.ZipFile(raw) as zin:
                guid = ET.fromstring(zin.read("modelDescription.xml")).get("guid")
                for info in zin.infolist():
                    nm = info.filename
                    if not (nm == "modelDescription.xml" or nm.startswith("binaries/") or "__pycache__" in nm
                            or info.is_dir()):
                        members[nm] = zin.read(nm)
            # the slave instantiates the engine with the FMU's GUID (a host need not extract modelDescription.xml)
            staged = json.loads(members["resources/miura_fmu.json"])
            members["resources/miura_fmu.json"] = json.dumps({**staged, "guid": guid}, indent=1).encode()
        xml, variables = model_description(table, cfg, guid, native, dependencies)
        if sources and fmi == 2:
            xml = with_source_files(xml, compiled)
        if fmi == 3:
            xml = fmi3_model_description(xml, table, guid)
        if not native:  # the engine, as the library the slave calls (its own GUID: the shim checks the host's)
            lib = engine.engine_binary(model, library, table, cfg, guid, "linux64", tmp / "libmiura_fmu.so")
            binaries["resources/model/libmiura_fmu.so"] = lib
            compile_shim(tmp / f"{MODEL_IDENTIFIER}.so", xml)
            binaries[f"binaries/linux64/{MODEL_IDENTIFIER}.so"] = tmp / f"{MODEL_IDENTIFIER}.so"
            binaries["binaries/linux64/pythonfmu-export.so"] = pythonfmu_library()
        ref_folder = REF_FOLDER + "/" if fmi == 3 else ""
        write_index_html(doc, cfg, variables, result, ref_cols, {o: d['inputs'] for o, d in dependencies.items() if d['inputs']},
                         ref_folder)
        if fmi == 3:  # FMI 3.0: the reference result where the layered standard puts it (FMI-LS-REF)
            for name in (f"{MODEL_IDENTIFIER}_ref.csv", f"{MODEL_IDENTIFIER}_ref.opt"):
                members[ref_folder + name] = (doc / name).read_bytes()
                (doc / name).unlink()
            members[ref_folder + "fmi-ls-manifest.xml"] = ls_ref_manifest(scene)
        output.parent.mkdir(parents=True, exist_ok=True)
        part = output.with_suffix(".fmu.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zout:
            zout.writestr("modelDescription.xml", xml)
            for nm, data in members.items():
                zout.writestr(nm, data)
            for nm, path in binaries.items():
                zout.write(path, nm)
            for f in sorted(doc.iterdir()):
                zout.write(f, f"documentation/{f.name}")
            # the icon: FMI 2.0 at the archive root, FMI 3.0 in terminalsAndIcons
            zout.write(doc / "model.png", "model.png" if fmi == 2 else "terminalsAndIcons/icon.png")
        part.replace(output)
    return output


__all__ = ["build_fmu", "FmuBuildError", "MODEL_IDENTIFIER", "fix_model_description", "state_contents", "state_payload",
           "variable_unit"]
