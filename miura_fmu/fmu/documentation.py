"""The FMU's documentation folder: ``index.html`` (from the template ``index.html.in``), ``model.png``
(the tube at the start and at the end of the scene) and the reference result ``<model>_ref.csv`` /
``_ref.opt`` in the form of the FMI cross-check, from the in-process simulation of the scene."""
from __future__ import annotations

import html
from pathlib import Path
from string import Template
from xml.etree import ElementTree as ET

import numpy as np

from ..plots import draw_tube, pyplot
from ..runtime import CompiledModel
from ..runtime.variables import is_tunable
from ..scenes import Scene
from ..simulate import initial_state

MODEL_IDENTIFIER = "MiuraTube"
TEMPLATE = Path(__file__).resolve().parent / "index.html.in"


def draw_model_png(library: Path, scene: Scene, x_final: np.ndarray, path: Path) -> None:
    """The tube at the start and at the end of the scene (vertices from Instance.vertices)."""
    plt = pyplot()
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
    """<model>_ref.csv / _ref.opt in the FMI cross-check form: the tip, the end half-cells' fold
    angles, the energies, every energy account and the effects' outputs; returns the columns."""
    n2 = result.theta.shape[1]
    columns = {"tip_x": result.tip_x, "tip_y": result.tip_y, "theta[1]": result.theta[:, 0],
               f"theta[{n2}]": result.theta[:, -1], "T": result.T, "V": result.V}
    columns.update({name: v for name, (v, _) in result.accounts.items()})
    columns.update(result.outputs)
    cols = list(columns)
    with open(folder / f"{MODEL_IDENTIFIER}_ref.csv", "w", newline="") as fh:
        fh.write(",".join(f'"{c}"' for c in ["time"] + cols) + "\n")
        for k in range(result.t.size):
            fh.write(",".join(f"{v:.12g}" for v in [result.t[k]] + [columns[c][k] for c in cols]) + "\n")
    sc = result.scene
    (folder / f"{MODEL_IDENTIFIER}_ref.opt").write_text(
        f"StartTime, 0.0\nStopTime, {sc.t_end!r}\nStepSize, {sc.dt_out!r}\nRelTol, {sc.solver.rtol!r}\n")
    return cols


#: where an FMI 3.0 FMU carries its reference result: the layered standard for reference results
#: (FMI-LS-REF, draft 1.0.0-alpha.1), as the Reference-FMUs do
REF_FOLDER = "extra/org.fmi-standard.fmi-ls-ref"


def ls_ref_manifest(scene) -> bytes:
    """``fmi-ls-manifest.xml`` of `REF_FOLDER`: the reference result and the experiment it was run with."""
    ns = "http://fmi-standard.org/fmi-ls-manifest"
    ET.register_namespace("fmi-ls", ns)
    root = ET.Element("fmiReferences", {f"{{{ns}}}fmi-ls-name": "org.fmi-standard.fmi-ls-ref",
                                        f"{{{ns}}}fmi-ls-version": "1.0.0-alpha.1",
                                        f"{{{ns}}}fmi-ls-description": "reference results and the experiments they were run with"})
    s = scene.solver
    ET.SubElement(root, "Related", type="text/csv", source=f"{MODEL_IDENTIFIER}_ref.csv", role="result",
                  description=f"scene {scene.name} from 0 to {scene.t_end!r} s, output every {scene.dt_out!r} s, the FMU's "
                              f"method {s.method} at rtol {s.rtol!r}, in process; the same experiment in the FMI cross-check "
                              f"form beside it: {MODEL_IDENTIFIER}_ref.opt (StartTime, StopTime, StepSize, RelTol)")
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def write_index_html(folder: Path, cfg: dict, variables: list[dict], result, ref_cols: list[str],
                     feedthrough: dict | None = None, ref_folder: str = "") -> None:
    """index.html: what the FMU is, what it was built from, its variables, state and reference (the reference
    result's files in `ref_folder` of the FMU: "" beside index.html, or `REF_FOLDER` + "/")."""
    feedthrough = feedthrough or {}
    esc = html.escape
    rows = "\n".join(
        f"<tr><td><code>{esc(v['name'])}</code></td><td>{v['causality']}</td><td>{v['variability']}</td>"
        f"<td>{esc(v.get('unit') or '1')}</td><td>{esc(str(v.get('start', '')))}</td>"
        f"<td>{esc(v.get('description') or '')}</td></tr>" for v in variables)
    s = result.summary()
    params = [v["name"] for v in variables if v["causality"] == "parameter"]
    tunable = ", ".join(n for n in params if is_tunable(n))
    core_fixed = ("a_A", "b", "gamma_A", "gamma_B", "rho", "theta0", "theta_init")
    fixed_extra = "".join(f", {n}" for n in params if v_fixed(n, variables) and n not in core_fixed
                          and n not in ("solver_method", "max_steps"))
    ins = [v["name"] for v in variables if v["causality"] == "input"]
    if ins:
        sched = "; ".join(f"<code>{esc(n)}</code>: {esc(str(cfg['input_schedules'].get(n)))}" for n in ins)
        inputs_text = (f"Inputs {', '.join(ins)} start at the scene schedule's value at t = 0 and are held constant "
                       "over each communication step; the master drives them afterwards (the scene's schedules, "
                       f"which the reference result follows, are: {sched}). "
                       + ("<code>" + ", ".join(sorted(feedthrough)) + "</code> depend directly on the inputs "
                          "(ModelStructure dependencies); all other outputs depend on the state only."
                          if feedthrough else "No output depends directly on an input."))
    else:
        inputs_text = "There are no inputs, so no output depends on an input."
    values = {
        "model": MODEL_IDENTIFIER, "N": cfg["N"], "n_half_cells": 2 * cfg["N"], "method": esc(cfg["solver"]["method"]),
        "effects": ", ".join(cfg["effects"]) or "none", "scene": esc(cfg["scene"]), "description": esc(cfg["description"]),
        "t_end": cfg["t_end"], "dt_out": cfg["dt_out"],
        "parameters": "".join(f"<li><code>{esc(k)}</code> = {v!r}</li>" for k, v in cfg["parameters"].items()),
        "tunable": esc(tunable), "fixed_extra": esc(fixed_extra), "inputs_text": inputs_text, "rows": rows,
        "ref_columns": ", ".join(ref_cols), "ref_folder": esc(ref_folder), "x_tip_final": f"{s['x_tip_final']:.6f}",
        "ts_x": f"{s['settling_time_x']:.4f}", "ts_y": f"{s['settling_time_y']:.4f}", "steps": s["steps"],
    }
    (folder / "index.html").write_text(Template(TEMPLATE.read_text()).substitute(values))


def v_fixed(name: str, variables: list[dict]) -> bool:
    """Whether the variable `name` has variability fixed."""
    return any(v["name"] == name and v["variability"] == "fixed" for v in variables)
