"""Build the FMI 2.0 co-simulation FMU of a scene (the library behind `build_fmu.py`).

`build_fmu(scene, overrides, output)`:

1. compiles the model (`casadi_model.codegen.build_library(N, effects)`, cached) and stages, for
   pythonfmu's ``resources/``: the slave script (`miura_fmu/fmu/script.py` as ``miura_tube_slave.py``), the
   numpy-only runtime (``miura_fmu_rt/``: copies of `miura_fmu/fmu/` slave.py, fmi2.py, fmi2_values.py, variables.py,
   `miura_fmu/` stepper.py, runtime.py and `casadi_model/params.py`), ``model/libmiura.so`` + ``meta.json`` and ``miura_fmu.json`` (the
   scene: N, effects, parameter start values, input start values = the schedules at t = 0, the
   schedules themselves for the record, solver options);
2. writes the documentation: ``index.html``, ``model.png`` (initial and final shapes) and the
   reference result ``MiuraTube_ref.csv`` / ``MiuraTube_ref.opt`` (cross-check format) from the
   in-process `miura_fmu.simulate.simulate`;
3. runs pythonfmu's builder and post-processes the zip: a true ModelStructure (Outputs list the
   inputs they depend on directly, found by `output_feedthrough`, e.g. ``base_force_*``; every other
   output has ``dependencies=""``; InitialUnknowns with their parameters),
   UnitDefinitions and units, DefaultExperiment, and the status shim (`miura_fmu/fmu/shim.c`) as the FMU
   binary in front of pythonfmu's library (so errors are fmi2Error and visible without debug logging).

At run time the FMU needs Python with numpy (and pythonfmu's library, which is inside the FMU):
no casadi, no compiler. Linux x86-64 only (the model library is compiled for the build machine).
"""
from __future__ import annotations

import html
import json
import math
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from ..scenes import Scene, load_scene
from .variables import QUAD_INFO

MODEL_IDENTIFIER = "MiuraTube"
HERE = Path(__file__).resolve().parent
PACKAGE = HERE.parent
ROOT = PACKAGE.parent
SLAVE_MODULE = "miura_tube_slave"

#: unit name -> (base-unit exponents, [(displayUnit, factor, offset)])
UNITS = {
    "m": ({"m": 1}, [("mm", 1000.0, 0.0)]),
    "rad": ({"rad": 1}, [("deg", 180.0 / math.pi, 0.0)]),
    "rad/s": ({"rad": 1, "s": -1}, [("deg/s", 180.0 / math.pi, 0.0)]),
    "J": ({"kg": 1, "m": 2, "s": -2}, [("mJ", 1000.0, 0.0)]),
    "s": ({"s": 1}, [("ms", 1000.0, 0.0)]),
    "N/rad": ({"kg": 1, "m": 1, "s": -2, "rad": -1}, [("mN/rad", 1000.0, 0.0)]),
    "N.s/rad": ({"kg": 1, "m": 1, "s": -1, "rad": -1}, []),
    "kg/m2": ({"kg": 1, "m": -2}, [("g/m2", 1000.0, 0.0)]),
    "N": ({"kg": 1, "m": 1, "s": -2}, [("mN", 1000.0, 0.0)]),
    "N.s": ({"kg": 1, "m": 1, "s": -1}, [("mN.s", 1000.0, 0.0)]),
    "m/s2": ({"m": 1, "s": -2}, []),
    "N.m/rad3": ({"kg": 1, "m": 2, "s": -2, "rad": -3}, []),
    "N.m.s/rad3": ({"kg": 1, "m": 2, "s": -1, "rad": -3}, []),
}
DISPLAY = {"m": "mm", "rad": "deg", "rad/s": "deg/s"}


class FmuBuildError(RuntimeError):
    """The FMU could not be built (the message says why and what to do)."""


def variable_unit(name: str) -> str | None:
    """The SI unit of an FMU variable by name (None: dimensionless), from the slave's tables and
    `casadi_model.params.PARAMETER_INFO`."""
    from .variables import variable_info

    unit = variable_info(name)[0]
    if unit is not None and unit not in UNITS:
        raise FmuBuildError(f"variable `{name}` has unit {unit!r}, which miura_fmu.fmu.builder.UNITS does not define: add it")
    return unit


def schedule_value(schedule, t: float) -> float:
    """The value of a piecewise-constant input schedule ((t0, v0), (t1, v1), ...) at time t (0 before t0)."""
    v = 0.0
    for tb, vb in schedule:
        if tb <= t:
            v = float(vb)
    return v


def output_feedthrough(library: Path, scene: Scene, samples: int = 3) -> dict[str, list[str]]:
    """Which model outputs depend directly on which inputs: {output: [inputs]}, found by evaluating
    the compiled outputs at a few random states with each input perturbed (an output that is a
    function of the state alone does not move)."""
    from ..runtime import CompiledModel

    model = CompiledModel.load(library)
    if not model.n_input:
        return {}
    inst = model.instance()
    p = np.array(scene.params.values_for(model.param_names))
    rng = np.random.default_rng(20240611)
    deps: dict[str, set] = {}
    try:
        for _ in range(samples):
            x = np.zeros(model.n_state)
            x[:model.n_dof] = rng.uniform(0.5, 1.4, model.n_dof)
            x[model.n_dof:2 * model.n_dof] = rng.uniform(-5.0, 5.0, model.n_dof)
            u = rng.uniform(-1.0, 1.0, model.n_input)
            y0 = inst.outputs(x, p, u)
            for j, name in enumerate(model.input_names):
                du = u.copy()
                du[j] += 1.0
                y1 = inst.outputs(x, p, du)
                for k in np.nonzero(np.abs(y1 - y0) > 1e-12 * (1.0 + np.abs(y0)))[0]:
                    deps.setdefault(model.output_names[k], set()).add(name)
    finally:
        inst.close()
    return {o: [n for n in model.input_names if n in d] for o, d in deps.items()}


# -- staging -----------------------------------------------------------------------------------
def scene_config(scene: Scene) -> dict:
    P = scene.params
    if len(set(P.theta_init)) != 1:
        raise FmuBuildError("the FMU has one parameter `theta_init` for all half-cells, but the scene gives "
                            f"per-half-cell values {list(P.theta_init)}: use a uniform theta_init")
    params = {k: v for k, v in P.as_dict().items() if k not in ("a_B", "theta_dot_init")}
    from casadi_model.effects import EFFECTS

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
    """Write the slave script and its project files into `folder`; return the project files."""
    shutil.copy2(HERE / "script.py", folder / f"{SLAVE_MODULE}.py")
    rt = folder / "miura_fmu_rt"
    rt.mkdir()
    (rt / "__init__.py").write_text('"""numpy-only runtime of the Miura tube FMU (copied at build time)."""\n')
    for src in (HERE / "slave.py", HERE / "fmi2.py", HERE / "fmi2_values.py", HERE / "variables.py",
                PACKAGE / "stepper.py", PACKAGE / "runtime.py"):
        shutil.copy2(src, rt / src.name)
    shutil.copy2(ROOT / "casadi_model" / "params.py", rt / "params.py")
    mdir = folder / "model"
    mdir.mkdir()
    meta = json.loads((library / "meta.json").read_text())
    for name in ("meta.json", meta["library"]):
        shutil.copy2(library / name, mdir / name)
    cfg = folder / "miura_fmu.json"
    cfg.write_text(json.dumps(scene_config(scene), indent=1))
    return [rt, mdir, cfg]


# -- documentation -----------------------------------------------------------------------------
def draw_model_png(library: Path, scene: Scene, x_final: np.ndarray, path: Path) -> None:
    """The tube at the start and at the end of the scene (vertices from Instance.vertices)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plots import draw_tube
    from ..runtime import CompiledModel
    from ..simulate import initial_state

    model = CompiledModel.load(library)
    inst = model.instance()
    p = np.array(scene.params.values_for(model.param_names))
    x0 = initial_state(scene, model)
    fig = plt.figure(figsize=(8, 4.2), dpi=110)
    for k, (x, title) in enumerate(((x0, "initial, t = 0"), (x_final, f"final, t = {scene.t_end:g} s"))):
        V = inst.vertices(x, p) * 1e3  # (4, 2N+1, 3) in mm
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        draw_tube(ax, V)  # sheet A blue, sheet B orange and see-through (A nests inside it)
        ax.set_title(f"{title}\nlength {V[0, -1, 0]:.1f} mm (blue: sheet A, orange: sheet B)", fontsize=9)
    fig.suptitle(f"Miura-ori tube, N = {scene.params.N} ({scene.name})")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    inst.close()


def write_reference(result, folder: Path) -> list[str]:
    """<model>_ref.csv / _ref.opt in the FMI cross-check form; returns the columns."""
    n2 = result.theta.shape[1]
    cols = ["tip_x", "tip_y", "theta[1]", f"theta[{n2}]", "T", "V", "E_dissipated"]
    data = [result.tip_x, result.tip_y, result.theta[:, 0], result.theta[:, -1], result.T, result.V,
            result.E_dissipated]
    with open(folder / f"{MODEL_IDENTIFIER}_ref.csv", "w", newline="") as fh:
        fh.write(",".join(f'"{c}"' for c in ["time"] + cols) + "\n")
        for k in range(result.t.size):
            fh.write(",".join(f"{v:.12g}" for v in [result.t[k]] + [d[k] for d in data]) + "\n")
    sc = result.scene
    (folder / f"{MODEL_IDENTIFIER}_ref.opt").write_text(
        f"StartTime, 0.0\nStopTime, {sc.t_end!r}\nStepSize, {sc.dt_out!r}\nRelTol, {sc.solver.rtol!r}\n")
    return cols


def write_index_html(folder: Path, cfg: dict, variables: list[dict], result, ref_cols: list[str],
                     feedthrough: dict | None = None) -> None:
    feedthrough = feedthrough or {}
    rows = "\n".join(
        f"<tr><td><code>{html.escape(v['name'])}</code></td><td>{v['causality']}</td><td>{v['variability']}</td>"
        f"<td>{html.escape(v.get('unit') or '1')}</td><td>{html.escape(str(v.get('start', '')))}</td>"
        f"<td>{html.escape(v.get('description') or '')}</td></tr>" for v in variables)
    s = result.summary()
    from .variables import is_tunable

    names = [v["name"] for v in variables]
    tunable = ", ".join(n for n in names if is_tunable(n))
    fixed_extra = "".join(f", {n}" for n in names if n.startswith("contact_angle"))
    ins = [v["name"] for v in variables if v["causality"] == "input"]
    if ins:
        sched = "; ".join(f"<code>{html.escape(n)}</code>: {html.escape(str(cfg['input_schedules'].get(n)))}"
                          for n in ins)
        inputs_text = (f"Inputs {', '.join(ins)} start at the scene schedule's value at t = 0 and are held constant "
                       "over each communication step; the master drives them afterwards (the scene's schedules, "
                       f"which the reference result follows, are: {sched}). "
                       + ("<code>" + ", ".join(sorted(feedthrough)) + "</code> depend directly on the inputs "
                          "(ModelStructure dependencies); all other outputs depend on the state only."
                          if feedthrough else "No output depends directly on an input."))
    else:
        inputs_text = "There are no inputs, so no output depends on an input."
    pars = "".join(f"<li><code>{html.escape(k)}</code> = {v!r}</li>" for k, v in cfg["parameters"].items())
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{MODEL_IDENTIFIER}: Miura-origami tube</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:auto}} td,th{{padding:2px 8px;border-bottom:1px solid #ddd}}</style>
</head><body>
<h1>{MODEL_IDENTIFIER}: transient deployment of a Miura-origami tube</h1>
<p>FMI 2.0 co-simulation FMU of the free deployment of a Miura-ori tube of N = {cfg['N']} cells (2N = {2 * cfg['N']}
half-cells), after Wu, Fang, Chen, Xu, <i>Transient Dynamics of a Miura-Origami Tube during Free Deployment</i>.
The generalized coordinates are the fold angles theta_i of the half-cells; the equations of motion come from the
Lagrangian (kinetic energy of the facets, crease energies) and are integrated in compiled code
(method {html.escape(cfg['solver']['method'])}, error controlled). The integrator steps across communication
points and interpolates (dense output) until an input, a tunable parameter or a solver option gets a new value;
then it restarts there (rk4 stops at every communication point).
Effects built in: {', '.join(cfg['effects']) or 'none'}. N and the effects are fixed at build time.</p>
<img src="model.png" alt="the tube at the start and at the end of the scene" style="max-width:100%">
<h2>Built from</h2>
<p>Scene <code>{html.escape(cfg['scene'])}</code>: {html.escape(cfg['description'])}.
t_end = {cfg['t_end']} s (the default stop time), dt_out = {cfg['dt_out']} s (the default step size).</p>
<ul>{pars}</ul>
<h2>Variables (SI units; display units mm, deg)</h2>
<p>Physical coefficients ({html.escape(tunable)}) and the solver settings are tunable (a value set between
steps acts from the next step); geometry, rho, theta0, theta_init{html.escape(fixed_extra)} and solver_method are fixed
(set them before fmi2ExitInitializationMode). Invalid values are refused with fmi2Error and a message naming the
variable, the value and the valid range. {inputs_text} <code>fold_through</code> counts
the half-cells past |theta| = 90 deg (the flat-folded state beyond which the facets pass through each other
unless the effect contact is built in).</p>
<table><tr><th>name</th><th>causality</th><th>variability</th><th>unit</th><th>start</th><th>description</th></tr>
{rows}</table>
<h2>State</h2>
<p>canGetAndSetFMUstate and canSerializeFMUstate: the state holds the time, the ODE state, all parameter
values, everything the integrator carries (its lead point, step size, dense-output coefficients, counters and
event monitors), the start energies and positions.</p>
<h2>Reference result</h2>
<p><code>{MODEL_IDENTIFIER}_ref.csv</code> (columns time, {', '.join(ref_cols)}) and
<code>{MODEL_IDENTIFIER}_ref.opt</code>: the in-process simulation of the scene with the same solver
(final tip x = {s['x_tip_final']:.6f} m, settling times {s['settling_time_x']:.4f} s in x and
{s['settling_time_y']:.4f} s in y, {s['steps']} solver steps).</p>
<h2>Runtime dependencies</h2>
<p>Linux x86-64, Python 3 with numpy (found as pythonfmu finds Python: the interpreter the host runs in, or
libpython). Everything else is inside the FMU: pythonfmu's library, the compiled model
<code>resources/model/libmiura.so</code> and its numpy/ctypes loader. No casadi, no compiler.</p>
</body></html>
"""
    (folder / "index.html").write_text(doc)


# -- modelDescription post-processing ----------------------------------------------------------
def _initial_dependencies(name: str, index_of: dict, params: list[str], inputs: list[str]) -> str | None:
    """The knowns an output depends on at the start (indexes), or None: all of them (an unknown output)."""
    geom = ["a_A", "b", "gamma_A", "gamma_B", "theta_init"]
    base = name.split("[")[0]
    if base in ("theta", "fold_through"):
        deps = ["theta_init"]
    elif base == "contact_penetration":
        deps = ["theta_init", "contact_angle"]
    elif base in ("x", "y", "tip_x", "tip_y", "length"):
        deps = geom
    elif base in ("T", "momentum_x", "momentum_y"):  # theta_dot_init (the scene's) is no variable
        deps = geom + ["rho"]
    elif base == "V":  # creases, contact and gravity potentials
        deps = geom + [n for n in params if n.partition("[")[0] not in ("c0", "contact_damping")]
    elif base.startswith("base_force_"):  # through the accelerations: everything, and the inputs
        deps = geom + params + inputs
    elif base in ("omega", "dx", "dy", "energy_residual") or base in QUAD_INFO:
        deps = []  # theta_dot_init is fixed in the scene; the rest are 0 at the start
    else:
        return None
    return " ".join(str(index_of[d]) for d in dict.fromkeys(deps) if d in index_of)


def fix_model_description(xml: bytes, cfg: dict, feedthrough: dict[str, list[str]] | None = None
                          ) -> tuple[bytes, list[dict]]:
    """Units, UnitDefinitions, DefaultExperiment and a true ModelStructure: an output lists the inputs
    it depends on directly (`feedthrough`, from `output_feedthrough`), every other output has
    ``dependencies=""`` (a function of the state only: no direct dependence on the inputs)."""
    feedthrough = feedthrough or {}
    root = ET.fromstring(xml)
    root.set("description", f"Miura-origami tube, N = {cfg['N']}, effects {', '.join(cfg['effects'])}, "
                            f"built from scene {cfg['scene']}")
    cs = root.find("CoSimulation")
    children = list(root)
    # UnitDefinitions right after CoSimulation
    ud = ET.Element("UnitDefinitions")
    for name, (base, displays) in UNITS.items():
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
            if unit in DISPLAY:
                typ.set("displayUnit", DISPLAY[unit])
        variables.append({"name": name, "index": i, "causality": sv.get("causality"),
                          "variability": sv.get("variability"), "unit": unit, "start": typ.get("start"),
                          "description": sv.get("description")})
    inputs = [v["name"] for v in variables if v["causality"] == "input"]
    params = [v["name"] for v in variables if v["causality"] == "parameter"
              and v["name"] not in ("tolerance", "abs_tolerance", "max_step", "rk4_step", "solver_method", "max_steps")]
    for old in root.findall("ModelStructure"):
        root.remove(old)
    ms = ET.SubElement(root, "ModelStructure")
    outs = [v for v in variables if v["causality"] == "output"]
    o = ET.SubElement(ms, "Outputs")
    for v in outs:
        deps = [index_of[n] for n in feedthrough.get(v["name"], [])]
        if any(n not in inputs for n in feedthrough.get(v["name"], [])):
            raise FmuBuildError(f"output `{v['name']}` is said to depend on {feedthrough[v['name']]}, not all inputs")
        ET.SubElement(o, "Unknown", index=str(v["index"]), dependencies=" ".join(map(str, deps)))
    iu = ET.SubElement(ms, "InitialUnknowns")
    for v in outs:
        deps = _initial_dependencies(v["name"], index_of, params, inputs)
        ET.SubElement(iu, "Unknown", index=str(v["index"]), **({} if deps is None else {"dependencies": deps}))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True), variables


# -- shim ----------------------------------------------------------------------------------------
def compile_shim(out: Path) -> None:
    from casadi_model.codegen import compiler

    cmd = [compiler(), "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-o", str(out), str(HERE / "shim.c"),
           "-ldl"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise FmuBuildError(f"compiling the FMU status shim failed ({' '.join(cmd)}):\n{proc.stderr[-3000:]}")


def pythonfmu_library() -> Path:
    import pythonfmu

    lib = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
    if not lib.exists():
        raise FmuBuildError(f"pythonfmu's Linux library {lib} is missing (reinstall pythonfmu==0.7.0)")
    return lib


# -- entry point ---------------------------------------------------------------------------------
def build_fmu(scene: Scene | str = "paper-nominal", overrides: dict | None = None,
              output: str | Path | None = None, *, quiet: bool = True) -> Path:
    """Build the FMU; return its path (default ``MiuraTube.fmu`` in the working directory)."""
    if sys.platform != "linux":
        raise FmuBuildError(f"building the FMU is supported on Linux only (this is {sys.platform})")
    from pythonfmu.builder import FmuBuilder

    from casadi_model.codegen import build_library
    from ..simulate import simulate

    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    if overrides:
        scene = scene.with_overrides(overrides)
    output = Path(output) if output else Path.cwd() / f"{MODEL_IDENTIFIER}.fmu"
    if output.suffix != ".fmu":
        raise FmuBuildError(f"output file {output} must end in .fmu")
    # the FMU cannot compile at run time and its solver_method can change at instantiation: the
    # Jacobian is linked into its library
    library = build_library(scene.params.N, scene.effects, per_half_cell=scene.params.per_half_cell, jacobian=True)
    cfg = scene_config(scene)
    feedthrough = output_feedthrough(library, scene)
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
        from ..runtime import CompiledModel
        from ..simulate import initial_state

        model = CompiledModel.load(library)
        x_final = initial_state(scene, model)
        x_final[:model.n_dof] = result.theta[n - 1] if model.n_dof > 1 else result.theta[n - 1, 0]
        x_final[model.n_dof:2 * model.n_dof] = (result.theta_dot[n - 1] if model.n_dof > 1
                                                 else result.theta_dot[n - 1, 0])
        draw_model_png(library, scene, x_final, doc / "model.png")
        ref_cols = write_reference(result, doc)
        raw = tmp / "raw.fmu"
        saved_modules = set(sys.modules)
        try:
            FmuBuilder.build_FMU(stage / f"{SLAVE_MODULE}.py", dest=raw, project_files=project,
                                 documentation_folder=None, canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        finally:  # the builder imports the staged slave; forget it (its folder is about to go)
            for name in set(sys.modules) - saved_modules:
                if name == SLAVE_MODULE or name.startswith("miura_fmu_rt"):
                    del sys.modules[name]
            while str(stage) in sys.path:
                sys.path.remove(str(stage))
        shim = tmp / f"{MODEL_IDENTIFIER}.so"
        compile_shim(shim)
        with zipfile.ZipFile(raw) as zin:
            xml, variables = fix_model_description(zin.read("modelDescription.xml"), cfg, feedthrough)
            write_index_html(doc, cfg, variables, result, ref_cols, feedthrough)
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


__all__ = ["build_fmu", "FmuBuildError", "MODEL_IDENTIFIER", "fix_model_description", "variable_unit"]
