"""The compiled integrators' dense output and options, and the work-precision smoke test.

Tolerances are stated in units of the solver tolerance (tip scale 0.3 m) or as convergence slopes.
"""
from __future__ import annotations

import csv
import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from miura_fmu.runtime import CompiledModel, SolverOptions
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import initial_state, model_library, simulate

ROOT = Path(__file__).resolve().parent.parent
TIP = 0.3  # m, the scale of the tip position


@pytest.fixture(scope="module")
def short_scene():
    return load_scene("paper-nominal").with_overrides({"t_end": 1.0})


@pytest.mark.parametrize("method, rtol", [("dopri5", 1e-8), ("dopri5", 1e-6), ("rodas4", 1e-6)])
def test_dense_output_agrees_with_stopping_at_every_output(short_scene, method, rtol):
    """Both are solutions to the tolerance: they differ by a small multiple of rtol * tip scale."""
    o = dict(method=method, rtol=rtol, atol=rtol / 100)
    d = simulate(short_scene, options=SolverOptions(**o, dense=True))
    s = simulate(short_scene, options=SolverOptions(**o, dense=False))
    assert d.success and s.success
    assert np.max(np.abs(d.tip_x - s.tip_x)) < 10 * rtol * TIP
    assert np.max(np.abs(d.tip_y - s.tip_y)) < 10 * rtol * TIP
    assert abs(d.indexes["settling_time_y"] - s.indexes["settling_time_y"]) < 1e-5
    # the point of dense output: fewer steps than one per 1 ms output interval (over 1 s: 923 against
    # 1449 at rtol 1e-8; over the whole 6 s run 1783 against 6449)
    assert d.stats["steps"] < 0.7 * s.stats["steps"]
    # the monitors still run per accepted step: the fold-through of half-cell 1 is seen by both
    assert [e for e in d.events if e["kind"] == "fold_through"][0]["half_cell"] == 1
    assert abs(d.events[0]["time"] - s.events[0]["time"]) < 1e-3


def test_dense_default_work_is_capped(short_scene):
    """Regression guard on the default solver's work (measured: 923 steps, 5540 RHS evaluations)."""
    r = simulate(short_scene, options=SolverOptions())
    assert r.success and SolverOptions().dense is True
    assert r.stats["rhs_evaluations"] < 6500


def _one_step_midpoint_error(inst, model, x0, p, method, h):
    """Error of the dense output at t = h/2 inside ONE step of size h, against a tight reference."""
    u = np.zeros(max(model.n_input, 1))
    inst.reset()
    coarse = SolverOptions(method=method, rtol=1.0, atol=1.0, h_init=h, h_max=h, dense=True)
    X, _, st, _ = inst.simulate(np.array([0.0, h / 2, h]), x0, p, u, coarse)
    assert st == 0
    stats = inst.stats()
    assert stats["steps"] == 1 and stats["rejected_steps"] == 0, stats
    inst.reset()
    tight = SolverOptions(method="dopri5", rtol=1e-13, atol=1e-15, dense=False)
    R, _, st, _ = inst.simulate(np.array([0.0, h / 2]), x0, p, u, tight)
    assert st == 0
    n = model.n_dof
    return float(np.max(np.abs(X[1, :2 * n] - R[1, :2 * n])))


@pytest.mark.parametrize("method, order, effects, hs, slack", [
    # DOPRI5's continuous extension has order 4: mid-step error O(h^5) (measured slopes 5.3, 5.2)
    ("dopri5", 4, ("transverse", "damping"), (4e-4, 2e-4, 1e-4), 0.6),
    # RODAS4's has order 3: O(h^4) once h resolves the model's fast modes; on the nonstiff one-DOF
    # model the measured slopes are 3.67, 3.86 (on the 12-DOF model at h >= 1e-4 still about 3.1)
    ("rodas4", 3, ("damping",), (2e-3, 1e-3, 5e-4), 0.6),
])
def test_dense_output_interpolant_order(nominal_scene, method, order, effects, hs, slack):
    """The local error of an order-p continuous extension is O(h^(p+1)) at mid-step."""
    scene = dataclasses.replace(nominal_scene, effects=effects)
    model = CompiledModel.load(model_library(scene.params.N, scene.effects))
    inst = model.instance()
    p = np.array(scene.params.values_for(model.param_names))
    x0 = initial_state(scene, model)
    errs = [_one_step_midpoint_error(inst, model, x0, p, method, h) for h in hs]
    slopes = np.diff(np.log(errs)) / np.diff(np.log(hs))
    assert np.all(slopes > order + 1 - slack), (errs, slopes)


def _event_times(r, kind) -> dict:
    return {e["half_cell"]: (e["time"], e["count"]) for e in r.events if e["kind"] == kind}


@pytest.mark.parametrize("scene, kind, runs", [
    ("paper-nominal", "fold_through", (SolverOptions("dopri5", rtol=1e-8, atol=1e-10),
                                       SolverOptions("rodas4", rtol=1e-8, atol=1e-10), SolverOptions("rk4", h=1e-4))),
    ("bistable-snap", "snap_through", (SolverOptions("dopri5", rtol=1e-8, atol=1e-10),
                                       SolverOptions("rodas4", rtol=1e-8, atol=1e-10), SolverOptions("rk4", h=1e-5))),
])
def test_event_times_are_the_roots_of_the_continuous_extension(scene, kind, runs):
    """Every method finds the fold-through and snap-through times as the root of its continuous
    extension inside the step (DOPRI5's order-4 and RODAS4's order-3 dense output, RK4's cubic
    Hermite interpolant), so they agree with a tight reference to the run's own accuracy, where the
    former linear interpolation between the step's ends did not. Measured over t_end = 0.03 s against
    dopri5 at rtol 1e-13 (which agrees with dopri5 at 3e-14, cvode at 1e-12 and rk4 at h = 1e-6
    within 3e-15 s on the nominal scene and 9e-12 s on bistable-snap), |t - t_ref| in s, linear -> root:

        paper-nominal, fold-through of half-cell 1 at 0.01732182142474 s:
            dopri5 rtol 1e-8   1.98e-7 -> 5.4e-15
            rodas4 rtol 1e-8   2.9e-8  -> 1.2e-12
            rk4 h 1e-4         8.6e-9  -> 4.2e-12
        bistable-snap, snap-throughs of the 12 half-cells (the largest):
            dopri5 rtol 1e-8   5.7e-7  -> 6.8e-10 (half-cell 12, which crosses slowly at 0.021 s)
            rodas4 rtol 1e-8   7.0e-8  -> 4.3e-11
            rk4 h 1e-5         1.9e-8  -> 8.3e-11

    RK4 at its default h = 1e-4 on bistable-snap is 6.0e-7 s off (linear: 1.6e-6 s): its own global
    error, 1.1e-5 rad in theta at 0.0195 s where half-cell 12 moves at 15 rad/s, not the root finding.
    """
    sc = dataclasses.replace(load_scene(scene), t_end=0.03)
    ref = simulate(sc, options=SolverOptions("dopri5", rtol=1e-13, atol=1e-15))
    assert ref.success
    R = _event_times(ref, kind)
    assert len(R) == (1 if kind == "fold_through" else 2 * sc.params.N)
    for opts in runs:
        r = simulate(sc, options=opts)
        assert r.success, r.message
        T = _event_times(r, kind)
        assert T.keys() == R.keys() and all(T[k][1] == R[k][1] for k in R), (opts.method, T, R)
        err = max(abs(T[k][0] - R[k][0]) for k in R)
        assert err < 1e-9, (opts.method, err)


def test_dense_option_is_validated():
    with pytest.raises(TypeError, match="`dense`"):
        SolverOptions(dense=1)
    with pytest.raises(TypeError, match="`dense`"):
        SolverOptions(dense="yes")
    assert SolverOptions(dense=False).vector()[-1] == 0.0
    assert SolverOptions().vector().size == 7  # O_RTOL..O_DENSE


def test_compiled_solver_rejects_a_bad_dense_flag(nominal_scene):
    model = CompiledModel.load(model_library(nominal_scene.params.N, nominal_scene.effects))
    inst = model.instance()
    p = np.array(nominal_scene.params.values_for(model.param_names))
    x = initial_state(nominal_scene, model)
    opts = SolverOptions().vector()
    opts[-1] = 0.5
    assert inst.integrate(0.0, 1e-3, x, p, np.zeros(1), opts, model.methods["dopri5"]) == 5  # bad argument
    X, Y, st, reached = inst.simulate(np.array([0.0, 1e-3]), x, p, np.zeros(1), SolverOptions())
    assert st == 0 and reached == 1
    # a non-increasing grid is a bad argument in dense mode, not a silent wrong answer
    X, Y, st, reached = inst.simulate(np.array([0.0, 2e-3, 1e-3]), x, p, np.zeros(1), SolverOptions())
    assert st == 5


def test_work_precision_quick_smoke(tmp_path):
    """CI smoke test: `benchmarks/work_precision.py --quick` runs and writes a tidy CSV."""
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "work_precision.py"), "--quick",
                           "--out-dir", str(tmp_path)], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = list(csv.DictReader(open(tmp_path / "work_precision_quick.csv")))
    assert len(rows) >= 6
    assert {"status", "message", "wall_s", "rhs_evaluations", "tip_error_max", "err_Ts_x"} <= set(rows[0])
    assert all(r["status"] in ("success", "failure") for r in rows)
    assert sum(r["status"] == "success" for r in rows) >= 6
    assert (tmp_path / "work_precision_time_quick.png").stat().st_size > 10_000


def test_work_precision_build_csv_keeps_cold_build_rows(tmp_path, monkeypatch):
    """work_precision.py and benchmarks/cold_build.py share work_precision_build.csv: each replaces only its own rows."""
    from miura_fmu.tables import read_csv, replace_rows, write_csv

    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    from wp_build import write_build

    path = tmp_path / "work_precision_build.csv"
    write_csv(path, [("time_compile", 6, 9.0), ("cold build: model library, no Jacobian (in process)", 6, 2.5),
                     ("warm `miura simulate` (wall)", 6, 0.25)], ["item", "N", "seconds"])
    write_build(path, [{"item": "time_compile", "N": 6, "seconds": 1.5}, {"item": "model.c lines", "N": 6, "seconds": 60520}])
    assert [(r["item"], r["seconds"]) for r in read_csv(path)] == [
        ("time_compile", 1.5), ("model.c lines", 60520.0), ("cold build: model library, no Jacobian (in process)", 2.5),
        ("warm `miura simulate` (wall)", 0.25)]
    # cold_build's way: the rows of the same item and N are replaced, the others kept before the new rows
    replace_rows(path, [{"item": "warm `miura simulate` (wall)", "N": 6, "seconds": 0.5}], ["item", "N", "seconds"],
                 replaces=lambda r: (r["item"], r["N"]) == ("warm `miura simulate` (wall)", "6"))
    assert [r["seconds"] for r in read_csv(path)] == [1.5, 60520.0, 2.5, 0.5]


@pytest.mark.parametrize("method", ["dopri5", "rodas4", "cvode"])
@pytest.mark.parametrize("theta_init", [0.0, 3.6e-17, 1e-12, 1e-8])
def test_a_start_at_the_noise_level_of_atol_takes_steps(method, theta_init):
    """Found by the rigid-folding property test: started at theta = 3.6e-17 rad with an acceleration of
    2.5e3 rad/s^2, the initial-step formula 0.01 d0/d1 gave 1e-22 s and the adaptive methods stopped at
    t = 0 below their step-size floor; the first step now starts at 1e-12 s at the least."""
    from miura_fmu.runtime.params import TubeParameters
    from miura_fmu.scenes import Scene

    P = TubeParameters(N=2, a_A=0.0625, b=0.0625, gamma_A=1.0, gamma_B=1.25, k=0.03125, mu=1.0, c0=0.005, rho=1.0,
                       theta0=1.0, theta_init=theta_init)
    ref = simulate(Scene(name="rigid", params=P.replace(theta_init=0.0), effects=("damping",), t_end=0.3,
                         solver=SolverOptions("rk4", h=1e-5)))
    r = simulate(Scene(name="rigid", params=P, effects=("damping",), t_end=0.3,
                       solver=SolverOptions(method, rtol=1e-10, atol=1e-12)))
    assert r.success, r.message
    assert np.max(np.abs(r.tip_x - ref.tip_x)) < 1e-7
