"""The stiff end of lambda (docs/hard-cases.md, "The stiff end of lambda"; benchmarks/lambda_limit.py measures it):
at LAMBDA_MAX = 1e15 the tube still converges to its rigid-folding limit (the shipped twin stiff-creases-rigid, the
effects without `transverse`), and beyond it TubeParameters, scenes, the CLI and sweeps refuse lambda with a
message that names the limit and points to the rigid-folding scene (the FMUs: tests/test_fmu_robustness.py's
bad-input matrix)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from miura_fmu import cli
from miura_fmu.runtime import SolverOptions, TubeParameters
from miura_fmu.runtime.params import LAMBDA_MAX
from miura_fmu.scenes import load_scene, scene_from_dict
from miura_fmu.simulate import simulate
from miura_fmu.studies.sweep import sweep

BEYOND = (2 * LAMBDA_MAX, 1e20, 1e100, 1e308)


def refused(message: str, value: float) -> bool:
    return all(s in message for s in ("`lambda`", repr(float(value)), "1e+15", "stiff-creases-rigid"))


def test_the_limit_is_what_the_measurement_found():
    assert LAMBDA_MAX == 1e15  # benchmarks/lambda_limit.py; change it with docs/hard-cases.md's table


@pytest.mark.parametrize("value", BEYOND, ids=lambda v: f"{v:g}")
def test_tube_parameters_refuse_lambda_beyond_the_limit(value):
    with pytest.raises(ValueError) as e:
        TubeParameters(lambda_=value)
    assert refused(str(e.value), value), str(e.value)


def test_the_limit_itself_is_valid():
    assert TubeParameters(lambda_=LAMBDA_MAX).lambda_ == LAMBDA_MAX


def test_scenes_refuse_lambda_beyond_the_limit():
    with pytest.raises(ValueError) as e:
        load_scene("stiff-creases").with_overrides({"lambda": 1e16})
    assert refused(str(e.value), 1e16)
    data = {"name": "too-stiff", "tube": {"N": 2}, "parameters": {"lambda": 1e16}}
    with pytest.raises(ValueError) as e:
        scene_from_dict(data)
    assert refused(str(e.value), 1e16), str(e.value)


def test_cli_refuses_lambda_beyond_the_limit(capsys):
    rc = cli.main(["simulate", "stiff-creases", "--set", "lambda=1e16", "--set", "t_end=0.01"])
    captured = capsys.readouterr()
    assert rc != 0
    assert refused(captured.err + captured.out, 1e16), captured.err + captured.out


def test_a_sweep_records_lambda_beyond_the_limit_as_a_failed_point(tmp_path):
    sc = replace(load_scene("stiff-creases"), t_end=0.01)
    res = sweep(sc, points=[{"lambda": 1e16}], out=tmp_path / "s.csv", workers=1, progress=False)
    (row,) = res.rows
    assert (res.failed, row["status"]) == (1, "error")
    assert refused(row["message"], 1e16), row["message"]


def test_at_the_limit_the_tube_converges_to_its_rigid_folding_limit():
    """0.5 s of the nominal release at lambda = 1e15 by RODAS4 (rtol 1e-6), against the rigid-folding model: the
    half-cells fold alike (the transverse deformation ~ 1/lambda) and the tip follows the rigid tube to the
    integration error (6 s: 3.8e-8 m, docs/hard-cases.md)."""
    b = replace(load_scene("paper-nominal"), t_end=0.5)
    opts = SolverOptions("rodas4", rtol=1e-6, atol=1e-8, max_steps=1_000_000)
    stiff = simulate(b.with_overrides({"lambda": LAMBDA_MAX}), options=opts)
    rigid = simulate(replace(b, effects=("damping",)), options=replace(opts, rtol=1e-10, atol=1e-12))
    assert stiff.success and rigid.success, (stiff.message, rigid.message)
    assert np.all(np.isfinite(stiff.theta))
    assert np.max(np.abs(stiff.theta - stiff.theta.mean(axis=1, keepdims=True))) < 1e-8
    assert np.max(np.abs(stiff.tip_x - rigid.tip_x)) < 1e-6
    assert np.max(np.abs(stiff.tip_y - rigid.tip_y)) < 1e-6
