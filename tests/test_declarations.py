"""The effects' declarations are data (`miura_fmu.runtime.effect_declarations`), not import side effects:
in fresh interpreters, whichever of the runtime's parameters, the scenes, the FMU builder or the effects is
imported first, TubeParameters, the scenes and the FMU's variable tables know the same names with the same
units, ranges and tunability, and the runtime does not import casadi."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import importlib, json, sys
importlib.import_module(sys.argv[1])
casadi_before = "casadi" in sys.modules
from miura_fmu.runtime import params, variables
from miura_fmu import scenes
p = params.TubeParameters(contact_angle=1.5, drag_coefficient=1.0, gravity_z=-1.0)
scene = scenes.load_scene("physical-deployment")
print(json.dumps({
    "casadi_before": casadi_before,
    "parameters": {n: repr(d) for n, d in params.EFFECT_PARAMETERS.items()},
    "info": params.PARAMETER_INFO, "tunable": sorted(variables.TUNABLE), "inputs": variables.INPUT_INFO,
    "outputs": variables.OUTPUT_INFO, "display": variables.DISPLAY_UNITS, "overrides": list(scenes.OVERRIDES),
    "scene_options": sorted(scenes.EFFECT_PARAMETERS), "params": repr(p), "scene": repr(scene.params),
}, sort_keys=True))
"""
FIRST = ("miura_fmu.runtime.params", "miura_fmu.scenes", "miura_fmu.fmu.builder", "casadi_model.effects")


def probe(first: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run([sys.executable, "-c", PROBE, first], capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, f"importing {first} first:\n{proc.stderr[-3000:]}"
    return json.loads(proc.stdout)


def test_the_same_names_whatever_is_imported_first():
    runs = {first: probe(first) for first in FIRST}
    assert not runs["miura_fmu.runtime.params"]["casadi_before"], "the runtime's parameters import casadi"
    assert not runs["miura_fmu.scenes"]["casadi_before"], "the scenes import casadi"
    for key in runs[FIRST[0]]:
        if key == "casadi_before":
            continue
        values = {first: json.dumps(r[key], sort_keys=True) for first, r in runs.items()}
        assert len(set(values.values())) == 1, f"{key} depends on what was imported first: {values}"
    base = runs[FIRST[0]]
    assert {"contact_angle", "contact_stiffness", "drag_coefficient", "air_density", "gravity_z", "lambda", "c0"} <= set(base["parameters"])
    assert {"tip_force_x", "base_acc_y"} <= set(base["inputs"]) and "air_density" not in base["tunable"]


def test_every_effect_takes_its_declaration_from_the_runtime():
    from casadi_model.effects import EFFECTS

    from miura_fmu.runtime.effect_declarations import DECLARATIONS

    assert [d.name for d in DECLARATIONS] == list(EFFECTS)
    assert all(EFFECTS[d.name].declaration is d for d in DECLARATIONS)


@pytest.mark.parametrize("name", ["contact_angle", "drag_coefficient"])
def test_a_bad_effect_parameter_names_itself_in_a_fresh_interpreter(name):
    code = (f"from miura_fmu.runtime.params import TubeParameters\ntry:\n    TubeParameters({name}=-1.0)\n"
            "except ValueError as e:\n    print(e)\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120).stdout
    assert name in out and "-1.0" in out, out
