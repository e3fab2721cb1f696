"""Every invalid input gets an error naming the parameter, the value and what is valid; the CLI."""
import json
import math
import subprocess
import sys

import pytest

from casadi_model.effects import normalize_effects
from miura_fmu.runtime.params import TubeParameters
from miura_fmu.runtime import SolverOptions
from miura_fmu.scenes import SceneError, load_scene, scene_from_dict

DEG = math.pi / 180


@pytest.mark.parametrize("kw,exc,words", [
    ({"N": 0}, ValueError, ["`N`", "0", ">= 1"]),
    ({"N": 2.5}, TypeError, ["`N`", "2.5", "whole number"]),
    ({"N": True}, TypeError, ["`N`", "whole number"]),
    ({"a_A": 0.0}, ValueError, ["`a_A`", "0.0", "> 0"]),
    ({"b": -1.0}, ValueError, ["`b`", "-1.0", "> 0"]),
    ({"k": 0}, ValueError, ["`k`", "> 0"]),
    ({"rho": -2}, ValueError, ["`rho`", "> 0"]),
    ({"mu": 0}, ValueError, ["`mu`", "> 0"]),
    ({"lambda_": -5}, ValueError, ["`lambda`", "-5", "> 0"]),
    ({"c0": -0.1}, ValueError, ["`c0`", "-0.1", ">= 0"]),
    ({"gamma_A": 0.0}, ValueError, ["`gamma_A`", "(0, 90) deg"]),
    ({"gamma_B": 1.6}, ValueError, ["`gamma_B`", "1.6", "(0, 90) deg"]),
    ({"gamma_A": 80 * DEG, "gamma_B": 70 * DEG}, ValueError, ["`gamma_A`", "`gamma_B`", "gamma_A < gamma_B"]),
    ({"gamma_A": 70 * DEG, "gamma_B": 70 * DEG}, ValueError, ["gamma_A < gamma_B"]),
    ({"theta0": 91 * DEG}, ValueError, ["`theta0`", "(-90, 90) deg"]),
    ({"theta0": -math.pi / 2}, ValueError, ["`theta0`", "strictly inside"]),
    ({"theta_init": 1.58}, ValueError, ["`theta_init`", "1.58", "(-90, 90) deg"]),
    ({"theta_init": [1.0] * 11 + [2.0]}, ValueError, ["`theta_init[12]`", "2.0"]),
    ({"theta_init": [1.0] * 5}, ValueError, ["`theta_init`", "5 values", "2N = 12"]),
    ({"k": float("nan")}, ValueError, ["`k`", "nan", "finite"]),
    ({"rho": float("inf")}, ValueError, ["`rho`", "inf", "finite"]),
    ({"c0": "x"}, TypeError, ["`c0`", "real number", "str"]),
    ({"theta_dot_init": float("nan")}, ValueError, ["`theta_dot_init`", "finite"]),
    ({"a_B": 0.05}, ValueError, ["`a_B`", "0.05", "Eq. (1)"]),
])
def test_invalid_parameters(kw, exc, words):
    with pytest.raises(exc) as e:
        TubeParameters(**kw)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_unknown_parameter_lists_known():
    with pytest.raises(ValueError) as e:
        TubeParameters.from_mapping({"lamda": 3})
    msg = str(e.value)
    assert "`lamda`" in msg and "did you mean `lambda`" in msg and "known parameters" in msg and "gamma_B" in msg


def test_valid_defaults_are_table_values():
    P = TubeParameters()
    assert P.a_B == pytest.approx(73.6e-3, abs=1e-4)
    assert P.theta_init == (86.4 * DEG,) * 12
    assert TubeParameters.from_mapping({"lambda": 7.0}).lambda_ == 7.0
    with pytest.raises(Exception):
        P.k = 3  # frozen


@pytest.mark.parametrize("effects,words", [
    (["transvers"], ["unknown effect `transvers`", "did you mean `transverse`"]),
    ("damping", ["list of effect names"]),
    (["damping", "damping"], ["twice"]),
])
def test_invalid_effects(effects, words):
    with pytest.raises((ValueError, TypeError)) as e:
        normalize_effects(effects)
    for w in words:
        assert w in str(e.value)


@pytest.mark.parametrize("kw,words", [
    ({"method": "euler"}, ["`method`", "'euler'", "rk4, dopri5, rodas4"]),
    ({"rtol": 0}, ["`rtol`", "> 0"]),
    ({"atol": float("nan")}, ["`atol`", "finite"]),
    ({"rtol": 1e-16}, ["`rtol`", ">= 1e-14"]),
    ({"max_steps": 0}, ["`max_steps`", ">= 1"]),
    ({"h": -1e-3}, ["`h`", "> 0"]),
])
def test_invalid_solver_options(kw, words):
    with pytest.raises(ValueError) as e:
        SolverOptions(**kw)
    for w in words:
        assert w in str(e.value)


@pytest.mark.parametrize("data,words", [
    ({"name": "s", "tube": {"NN": 3}}, ["[tube]", "unknown key `NN`", "did you mean `N`"]),
    ({"name": "s", "paramters": {}}, ["unknown key `paramters`", "did you mean `parameters`"]),
    ({"name": "s", "parameters": {"k": "soft"}}, ["`parameters.k`", "wrong type", "str"]),
    ({"name": "s", "parameters": {"k": -1.0}}, ["`k`", "> 0"]),
    ({"name": "s", "simulation": {"t_end": -1.0}}, ["`t_end`", "> 0"]),
    ({"name": "s", "simulation": {"t_end": 1.0, "dt_out": 2.0}}, ["`dt_out`", "must not exceed"]),
    ({"name": "s", "effects": {"dampng": True}}, ["unknown key `dampng`", "did you mean `damping`"]),
    ({"name": "s", "effects": {"damping": 3}}, ["`effects.damping`", "true, false"]),
    ({"name": "s", "solver": {"method": "euler"}}, ["`method`", "euler"]),
    ({"tube": {}}, ["`name`"]),
    ({"name": "s", "tube": {"gamma_A": 1.4, "gamma_B": 1.2}}, ["gamma_A < gamma_B"]),
    ({"name": "s", "parameters": {"theta0": float("nan")}}, ["`theta0`", "finite"]),
    ({"name": "s", "solver": {"dense": 1}}, ["`solver.dense`", "true or false"]),
    ({"name": "s", "solver": {"max_steps": 2.5}}, ["`solver.max_steps`", "whole number"]),
])
def test_invalid_scenes(data, words):
    with pytest.raises(SceneError) as e:
        scene_from_dict(data, "bad.toml")
    msg = str(e.value)
    assert "bad.toml" in msg
    for w in words:
        assert w in msg, (w, msg)


def test_malformed_toml(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text("name = 'x'\n[tube\nN = 3\n")
    with pytest.raises(SceneError) as e:
        load_scene(f)
    assert "broken.toml" in str(e.value) and "malformed TOML" in str(e.value)


def test_unknown_scene_name():
    with pytest.raises(SceneError) as e:
        load_scene("paper-nominl")
    assert "did you mean `paper-nominal`" in str(e.value)


def test_override_rejects_unknown_name(nominal_scene):
    with pytest.raises(SceneError) as e:
        nominal_scene.with_overrides({"lamda": 1.0})
    assert "did you mean `lambda`" in str(e.value)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "miura_fmu.cli", *args], capture_output=True, text=True, timeout=600)


def test_cli_json_and_csv(tmp_path):
    csv = tmp_path / "out.csv"
    png = tmp_path / "tip.png"
    p = run_cli("simulate", "--json", "--csv", str(csv), "--plot", str(png), "--set", "t_end=1.5")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    for key in ("settling_time_x", "settling_time_y", "overshoot_x", "overshoot_y_plus", "overshoot_y_minus",
                "x_tip_final", "y_tip_final", "max_theta", "status", "rhs_evaluations", "wall_time", "warnings"):
        assert key in s
    assert s["status"] == "success" and s["rhs_evaluations"] > 1000 and s["max_theta"] > math.pi / 2
    lines = csv.read_text().splitlines()
    assert lines[0] == "time,tip_x,tip_y," + ",".join(f"theta[{i}]" for i in range(1, 13))
    assert len(lines) == 1 + 1501
    row = [float(v) for v in lines[-1].split(",")]
    assert row[0] == pytest.approx(1.5) and len(row) == 15
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000


def test_cli_default_prints_summary():
    p = run_cli("simulate", "--set", "t_end=0.5")
    assert p.returncode == 0, p.stderr
    assert "Ts,x" in p.stdout and "fold-through: half-cell 1" in p.stdout


@pytest.mark.parametrize("args,words", [
    (("simulate", "--set", "k=-1"), ["`k`", "-1.0", "> 0"]),
    (("simulate", "--set", "k"), ["NAME=VALUE"]),
    (("simulate", "--set", "k=soft"), ["not a number"]),
    (("simulate", "--set", "foo=1"), ["cannot set `foo`"]),
    (("simulate", "no-such-scene"), ["no scene `no-such-scene`"]),
    (("simulate", "--rtol", "0"), ["`rtol`"]),
])
def test_cli_bad_input_exit_2(args, words):
    p = run_cli(*args)
    assert p.returncode == 2, (p.returncode, p.stderr)
    for w in words:
        assert w in p.stderr


def test_cli_scenes_lists_default():
    p = run_cli("scenes")
    assert p.returncode == 0 and "paper-nominal" in p.stdout


def test_a_reader_that_leaves_early_is_no_error():
    """`miura scenes | grep -q NAME`: the reader closes the pipe after the first match; the command
    exits 0 without a traceback (under `set -o pipefail` a BrokenPipeError failed the pipeline)."""
    import subprocess
    import sys

    proc = subprocess.run(f"{sys.executable} -m miura_fmu.cli scenes | head -c 1", shell=True, capture_output=True,
                          text=True, timeout=60, executable="/bin/bash")
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    proc = subprocess.run(["bash", "-o", "pipefail", "-c", f"{sys.executable} -m miura_fmu.cli scenes | grep -q paper-nominal"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
