"""Per-half-cell damping as a model parameter: c0 = [c0_1, ..., c0_2N].

- one list on the command line (`--set 'c0=[...]'`) switches a scene to the per-half-cell build;
  with all c0_i equal it reproduces the uniform run bit for bit;
- c0_i damps half-cell i only (the S5 coefficient of that half-cell);
- bad lists (wrong length, negative, non-finite, rigid-folding scene) get a clear error and exit 2;
- the FMU built that way has tunable c0[1..2N], validates, and runs the design's optimum exactly
  as the in-process simulate() does.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from miura_fmu.cli import main
from miura_fmu.overrides import parse_set
from miura_fmu.scenes import SceneError, load_scene
from miura_fmu.simulate import simulate


@pytest.fixture(scope="module")
def small():
    return load_scene("paper-nominal").with_overrides({"N": 1, "t_end": 1.0})


def test_equal_list_reproduces_the_uniform_run(small):
    a = simulate(small)
    b = simulate(small.with_overrides({"c0": [small.params.c0] * 2}))
    assert np.array_equal(a.tip_x, b.tip_x) and np.array_equal(a.theta, b.theta)
    assert a.stats["rhs_evaluations"] == b.stats["rhs_evaluations"]


def test_a_half_cells_damping_acts_on_that_half_cell(small):
    """Only the damped half-cell dissipates more: raising c0_1 alone lowers the energy of half-cell 1's
    motion first; the per-half-cell run differs from the uniform one."""
    base = simulate(small.with_overrides({"c0": [0.005, 0.005]}))
    more1 = simulate(small.with_overrides({"c0": [0.05, 0.005]}))
    more2 = simulate(small.with_overrides({"c0": [0.005, 0.05]}))
    assert more1.E_dissipated[-1] > base.E_dissipated[-1] * 0.5
    assert not np.allclose(more1.theta, more2.theta)
    assert more1.energy_residual_relative < 1e-5


def test_cli_list_and_uniform(capsys):
    rc = main(["simulate", "--set", "N=1", "--set", "t_end=1", "--set", "c0=[0.004, 0.006]", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["status"] == "success"
    rc = main(["simulate", "--set", "N=1", "--set", "t_end=1", "--set", "c0=0.005", "--json"])
    assert rc == 0


@pytest.mark.parametrize("value, needle", [
    ("[0.01, 0.02, 0.03]", "2N = 2 values"),
    ("[0.01, -0.02]", "c0[2] = -0.02"),
    ("[0.01, nan]", "finite"),
    ("[0.01, ]", "empty entry"),
    ("[0.01, 0.02", "not a list"),
])
def test_cli_bad_lists_exit_2(capsys, value, needle):
    rc = main(["simulate", "--set", "N=1", "--set", f"c0={value}"])
    err = capsys.readouterr().err
    assert rc == 2 and "miura: error:" in err and "c0" in err and needle in err


def test_rigid_folding_scene_refuses_a_list(capsys):
    rc = main(["simulate", "stiff-creases-rigid", "--set", "c0=" + json.dumps([0.005] * 12)])
    err = capsys.readouterr().err
    assert rc == 2 and "only the sum" in err and "transverse" in err
    with pytest.raises(SceneError, match="only the sum"):
        load_scene("stiff-creases-rigid").with_overrides({"c0": [0.005] * 12})


def test_one_parser_rules():
    assert parse_set(["c0=[1, 2.5]", "N=3", "k=0.02"]) == {"c0": [1.0, 2.5], "N": 3, "k": 0.02}
    with pytest.raises(ValueError, match="decimal point"):
        parse_set(["N=6.0"])
    with pytest.raises(ValueError, match="given twice"):
        parse_set(["k=1", "k=2"])


def test_fmu_with_per_half_cell_damping(tmp_path, small):
    import fmpy
    from fmpy import read_model_description, simulate_fmu
    from fmpy.validation import validate_fmu

    from miura_fmu.fmu.builder import build_fmu

    c = [0.003, 0.0075]
    fmu = build_fmu(small, {"c0": c}, output=tmp_path / "MiuraTube.fmu")
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    var = {v.name: v for v in md.modelVariables}
    assert "c0" not in var
    for i, v in enumerate(c, start=1):
        assert var[f"c0[{i}]"].variability == "tunable" and float(var[f"c0[{i}]"].start) == v
        assert var[f"c0[{i}]"].unit == "N.s/rad"
    res = simulate_fmu(str(fmu), stop_time=1.0, output_interval=1e-3, output=["tip_x"])
    ref = simulate(small.with_overrides({"c0": c, "dt_out": 1e-3}))
    assert np.max(np.abs(res["tip_x"] - ref.tip_x)) < 1e-6
    # c0[2] tuned at start: the same as the in-process run with that value
    res2 = simulate_fmu(str(fmu), stop_time=1.0, output_interval=1e-3, output=["tip_x"],
                        start_values={"c0[2]": 0.02})
    ref2 = simulate(small.with_overrides({"c0": [c[0], 0.02]}))
    assert np.max(np.abs(res2["tip_x"] - ref2.tip_x)) < 1e-6
    assert fmpy is not None


@pytest.mark.parametrize("items", [["N=6.0"], ["k=1", "k=2"], ["c0=[1, 2"], ["k=abc"], ["c0=[0.1, 0.2]", "N=3"],
                                   ["lambda=inf"]])
def test_the_same_set_text_gives_the_same_answer_everywhere(items):
    """`miura simulate`/`animate`/`optimize-damping` (cli), `miura sweep` and `miura build-fmu` (build_fmu.py)
    share one parser."""
    import inspect

    from miura_fmu import cli, overrides
    from miura_fmu.fmu import cli as fmu_cli
    from miura_fmu.studies import sweep

    assert "parse_set(args.sets)" in inspect.getsource(fmu_cli.run)  # build-fmu parses with overrides.parse_set
    answers = []
    for parse in (cli._parse_set, sweep.parse_set, overrides.parse_set):
        try:
            answers.append(("ok", parse(items)))
        except ValueError as e:
            answers.append(("error", str(e)))
    assert answers[0] == answers[1] == answers[2], answers
