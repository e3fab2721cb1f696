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
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import replace
from pathlib import Path
from xml.etree import ElementTree as ET


from .. import runtime
from ..scenes import Scene, load_scene
from .documentation import MODEL_IDENTIFIER, draw_model_png, write_index_html, write_reference
from ..runtime.variables import STATE_PARAMETERS

HERE = Path(__file__).resolve().parent
PACKAGE = HERE.parent
ROOT = PACKAGE.parent
SLAVE_MODULE = "miura_tube_slave"

class FmuBuildError(RuntimeError):
    """The FMU could not be built (the message says why and what to do)."""


def variable_unit(name: str) -> str | None:
    """The SI unit of an FMU variable by name (None: dimensionless), from the variable tables (the
    model's and the effects' declarations); a unit string that does not parse is an error."""
    from .units import base_exponents
    from ..runtime.variables import variable_info

    unit = variable_info(name)[0]
    if unit is not None:
        try:
            base_exponents(unit)
        except ValueError as e:
            raise FmuBuildError(f"variable `{name}`: {e}") from None
    return unit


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
    from casadi_model.effects import EFFECTS
    from miura_fmu.runtime.params import EFFECT_PARAMETERS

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
    mdir = folder / "model"
    mdir.mkdir()
    meta = json.loads((library / "meta.json").read_text())
    for name in ("meta.json", meta["library"]):
        shutil.copy2(library / name, mdir / name)
    cfg = folder / "miura_fmu.json"
    cfg.write_text(json.dumps({**scene_config(scene), "runtime_digest": runtime.digest()}, indent=1))
    return [pkg, mdir, cfg]


# -- modelDescription post-processing ----------------------------------------------------------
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
    return out


def fix_model_description(xml: bytes, cfg: dict, dependencies: dict[str, dict] | None = None
                          ) -> tuple[bytes, list[dict]]:
    """Units, UnitDefinitions, DefaultExperiment and a true ModelStructure from `dependencies`
    (`output_dependencies`): an output lists the inputs it depends on directly (``dependencies=""``:
    a function of the state only), and its InitialUnknown the parameters and inputs its start value
    depends on (an output not in `dependencies` depends on all knowns)."""
    from .units import DEFAULT_DISPLAY, unit_definitions
    from ..runtime.variables import DISPLAY_UNITS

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
                          "description": sv.get("description")})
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
    iu = ET.SubElement(ms, "InitialUnknowns")
    for v in outs:
        dep = dependencies.get(v["name"])
        attrs = {}
        if dep is not None:
            attrs["dependencies"] = " ".join(str(index_of[n]) for n in dict.fromkeys(dep["initial"]) if n in index_of)
        ET.SubElement(iu, "Unknown", index=str(v["index"]), **attrs)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True), variables


# -- shim ----------------------------------------------------------------------------------------
def compile_shim(out: Path, model_description: bytes) -> None:
    """The FMU's binary: the status shim (`shim.c`) for the build that this modelDescription.xml
    describes (its GUID and LogCategories are compiled in)."""
    from casadi_model.codegen import compiler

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
    cmd = [compiler(), "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Werror", f'-DMIURA_GUID="{guid}"',
           *([f'-DMIURA_LOG_CATEGORIES="{",".join(categories)}"'] if categories else []),
           *(f"-D{k}={v}" for k, v in flags.items()),
           "-o", str(out), str(HERE / "shim.c"), "-ldl"]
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


def pythonfmu_library() -> Path:
    import pythonfmu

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
    from pythonfmu.builder import FmuBuilder

    script = Path(script)
    saved_modules, saved_path = set(sys.modules), list(sys.path)
    try:
        return Path(FmuBuilder.build_FMU(script, dest=dest, **options))
    finally:
        for name in set(sys.modules) - saved_modules:
            if name == script.stem or name.startswith(forget or (script.stem,)):
                del sys.modules[name]
        sys.path[:] = [d for d in sys.path if d in saved_path]


def build_fmu(scene: Scene | str = "paper-nominal", overrides: dict | None = None,
              output: str | Path | None = None, *, quiet: bool = True) -> Path:
    """Build the FMU; return its path (default ``MiuraTube.fmu`` in the working directory)."""
    if sys.platform != "linux":
        raise FmuBuildError(f"building the FMU is supported on Linux only (this is {sys.platform})")
    from casadi_model.codegen import build_library
    from ..simulate import simulate

    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    if overrides:
        scene = scene.with_overrides(overrides)
    output = Path(output) if output else Path.cwd() / f"{MODEL_IDENTIFIER}.fmu"
    if output.suffix != ".fmu":
        raise FmuBuildError(f"output file {output} must end in .fmu")
    from ..runtime.methods import FMU_METHODS

    if scene.fmu_solver.method not in FMU_METHODS:
        raise FmuBuildError(f"solver method {scene.solver.method!r} of scene {scene.name} runs in process only; "
                            f"the FMU runs {', '.join(FMU_METHODS)} (set the scene's `solver.fmu_method` to one of them)")
    # the FMU runs its own method (`solver.fmu_method`); its reference result and config follow it
    scene = replace(scene, solver=scene.fmu_solver, fmu_method=None)
    # the FMU cannot compile at run time and its solver_method can change at instantiation: the
    # Jacobian is linked into its library
    library = build_library(scene.params.N, scene.effects, per_half_cell=scene.params.per_half_cell, jacobian=True)
    cfg = scene_config(scene)
    meta = json.loads((library / "meta.json").read_text())
    dependencies = output_dependencies(meta)
    from ..runtime.variables import declare_model

    declare_model(meta)  # the units and meanings of its outputs
    result = simulate(scene, library=library)
    if not result.success:
        raise FmuBuildError(f"the reference simulation of scene {scene.name} failed: {result.message}")

    with tempfile.TemporaryDirectory(prefix="miura_fmu_build_") as tmp:
        tmp = Path(tmp)
        stage, doc = tmp / "stage", tmp / "doc"
        stage.mkdir()
        doc.mkdir()
        project = stage_resources(scene, library, stage)
        n = result.t.size
        from ..runtime.library import CompiledModel
        from ..simulate import initial_state

        model = CompiledModel.load(library)
        x_final = initial_state(scene, model)
        x_final[:model.n_dof] = result.theta[n - 1] if model.n_dof > 1 else result.theta[n - 1, 0]
        x_final[model.n_dof:2 * model.n_dof] = (result.theta_dot[n - 1] if model.n_dof > 1
                                                 else result.theta_dot[n - 1, 0])
        draw_model_png(library, scene, x_final, doc / "model.png")
        ref_cols = write_reference(result, doc)
        raw = tmp / "raw.fmu"
        run_pythonfmu(stage / f"{SLAVE_MODULE}.py", raw, project_files=project,
                      documentation_folder=None, canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        shim = tmp / f"{MODEL_IDENTIFIER}.so"
        with zipfile.ZipFile(raw) as zin:
            xml, variables = fix_model_description(zin.read("modelDescription.xml"), cfg, dependencies)
            compile_shim(shim, xml if isinstance(xml, bytes) else xml.encode())
            write_index_html(doc, cfg, variables, result, ref_cols, {o: d['inputs'] for o, d in dependencies.items() if d['inputs']})
            output.parent.mkdir(parents=True, exist_ok=True)
            part = output.with_suffix(".fmu.part")
            with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zout:
                zout.writestr("modelDescription.xml", xml)
                for info in zin.infolist():
                    nm = info.filename
                    if nm == "modelDescription.xml" or nm.startswith("binaries/") or "__pycache__" in nm:
                        continue
                    zout.writestr(nm, zin.read(nm))
                zout.write(shim, f"binaries/linux64/{MODEL_IDENTIFIER}.so")
                zout.write(pythonfmu_library(), "binaries/linux64/pythonfmu-export.so")
                for f in sorted(doc.iterdir()):
                    zout.write(f, f"documentation/{f.name}")
                zout.write(doc / "model.png", "model.png")  # FMI 2.0: the icon at the archive root
            part.replace(output)
    return output


__all__ = ["build_fmu", "FmuBuildError", "MODEL_IDENTIFIER", "fix_model_description", "state_payload", "variable_unit"]
