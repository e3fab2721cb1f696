"""Scenes in lockstep (miura_fmu/lockstep.py, csrc/miura_cvode_lanes.h) and the sweeps' batches over them.

Tolerances:
- the four-lane right-hand side (``miura_rhs4``, mz_dynamics4) against one lane at a time: 1e-13 relative (libmvec's
  transcendentals against libm's; the arithmetic is the scalar code's), and bit for bit with MIURA_LANES=0;
- a lockstep run against the same scene alone (cvode, rtol 1e-8 of paper-nominal): the tip within 2e-8 m and, against
  a reference at rtol 1e-12, within 1e-8 m (measured: at most 3.7e-9 m, the scene alone 6.4e-9 m: the lanes' error
  weights hold each lane to its own tolerances, the shared steps are those of the hardest lane); the settling time
  within 1e-7 s (measured 1.3e-8 s);
- a run that falls back (a lane that fails, scenes that cannot share a run, ``lanes=1``): bit for bit the scenes
  alone;
- the contact scenes (physical-deployment, ground-test) in lockstep: the tip within 2e-8 m of each alone (measured
  4.4e-9 m), the same events, their times within 2 ms (contact events are resolved at the 1 ms output step).
"""
from __future__ import annotations

import ctypes
import dataclasses
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from miura_fmu.lockstep import LANES, can_share, lanes_available, simulate_many
from miura_fmu.runtime import CompiledModel
from miura_fmu.runtime.library import as_pointer
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import model_library, prepare, simulate
from miura_fmu.studies.sweep import INDEX_COLUMNS, sweep

POINTS = [{"k": 0.02, "mu": m} for m in (10.0, 11.0, 12.0, 13.0)]
NUMBER = r"-?\d+\.\d+"


@pytest.fixture(scope="module")
def nominal():
    return load_scene("paper-nominal")


@pytest.fixture(scope="module")
def model(nominal):
    m = CompiledModel.load(model_library(nominal.params.N, nominal.effects))
    if not lanes_available(m):
        pytest.skip("this machine runs no lanes code (x86-64 Linux, glibc >= 2.35 and AVX2)")
    return m


def _rhs4(model, X, P, L, count=None):
    """miura_rhs4 of L lanes (states X: L x n_state, parameters P: L x n_param), told `count` lanes (default L):
    (XD, status, bad lane)."""
    ws = [model.lib.miura_new() for _ in range(L)]
    try:
        XD = np.zeros_like(X)
        pp = (ctypes.POINTER(ctypes.c_double) * L)(*[as_pointer(P[k]) for k in range(L)])
        bad = ctypes.c_int(0)
        u = np.zeros(1)
        st = model.lib.miura_rhs4((ctypes.c_void_p * L)(*ws), L if count is None else count, pp, as_pointer(u),
                                  as_pointer(X), as_pointer(XD), ctypes.byref(bad))
        return XD, st, bad.value
    finally:
        for w in ws:
            model.lib.miura_free(ctypes.c_void_p(w))


def _states(model, nominal, n):
    rng = np.random.default_rng(7)
    p0 = np.array(nominal.params.values_for(model.param_names))
    P = np.array([p0 * (1 + 0.05 * rng.standard_normal(p0.size)) for _ in range(n)])
    X = np.zeros((n, model.n_state))
    X[:, :model.n_dof] = 1.2 + 0.2 * rng.random((n, model.n_dof))
    X[:, model.n_dof:2 * model.n_dof] = rng.standard_normal((n, model.n_dof))
    return X, P


@pytest.mark.parametrize("L", [1, 3, 4])
def test_four_lane_rhs_is_the_rhs_of_each_lane(model, nominal, L):
    X, P = _states(model, nominal, L)
    XD, st, bad = _rhs4(model, X, P, L)
    assert st == 0 and bad == -1
    inst = model.instance()
    try:
        for k in range(L):
            one = inst.rhs(X[k], P[k], np.zeros(model.n_input))
            assert np.max(np.abs(XD[k] - one)) <= 1e-13 * np.max(np.abs(one)), k
    finally:
        inst.close()


def test_four_lane_rhs_reports_the_lane_that_fails(model, nominal):
    X, P = _states(model, nominal, 4)
    X[2, 0] = np.nan
    _, st, bad = _rhs4(model, X, P, 4)
    assert st != 0 and bad == 2
    _, st, bad = _rhs4(model, X, P, 4, count=5)
    assert st == model.layout.statuses.index("bad_argument") and bad == -1


def test_the_scalar_code_in_place_of_the_lanes_code_is_bit_for_bit_the_scalar_rhs(model):
    """MIURA_LANES=0 (a machine without AVX2 runs the same path): miura_lanes says 0, miura_rhs4 evaluates one lane at
    a time, bit for bit miura_rhs, and the outputs after the integration come from the scalar functions."""
    code = f"""
import numpy as np, ctypes
from miura_fmu.runtime import CompiledModel
from miura_fmu.scenes import load_scene
import tests.test_lockstep as t
m = CompiledModel.load({str(model.folder)!r})
assert m.lib.miura_lanes() == 0
sc = load_scene("paper-nominal")
X, P = t._states(m, sc, 4)
XD, st, bad = t._rhs4(m, X, P, 4)
inst = m.instance()
assert st == 0 and all(np.array_equal(XD[k], inst.rhs(X[k], P[k], np.zeros(0))) for k in range(4))
"""
    env = {**os.environ, "MIURA_LANES": "0"}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                          cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert proc.returncode == 0, proc.stderr


def test_lockstep_runs_hold_each_scene_to_its_tolerance(model, nominal):
    scenes = [nominal.with_overrides(p) for p in POINTS]
    many = simulate_many(scenes)
    for s, b in zip(scenes, many):
        a = simulate(s)
        ref = simulate(s, options=dataclasses.replace(s.solver, method="cvode", rtol=1e-12, atol=1e-14))
        assert b.stats["lanes"] == LANES and b.success and b.method == "cvode"
        assert np.max(np.abs(b.tip_x - a.tip_x)) <= 2e-8 and np.max(np.abs(b.tip_y - a.tip_y)) <= 2e-8
        assert np.max(np.abs(b.tip_x - ref.tip_x)) <= 1e-8
        assert abs(b.indexes["settling_time_x"] - a.indexes["settling_time_x"]) <= 1e-7
        assert b.stats["steps"] >= a.stats["steps"]  # the shared steps: at least the hardest lane's
        assert np.all(np.isfinite(b.energy_residual)) and b.energy_residual[0] == 0.0
    assert len({b.stats["rhs_evaluations"] for b in many}) == 1  # every lane evaluated at every call
    assert len({b.indexes["settling_time_x"] for b in many}) == LANES


@pytest.mark.parametrize("name", ["physical-deployment", "ground-test"])
def test_scenes_with_contact_and_gravity_run_in_lockstep(model, name):
    """The contact effect's functions (fabs, fmax, if_else_zero, comparisons, log) have lanes forms too: such scenes
    share runs, within the tolerance of each alone, with the same events."""
    sc = load_scene(name)
    scenes = [sc.with_overrides({"k": k}) for k in (0.02, 0.021, 0.022, 0.023)]
    for s, b in zip(scenes, simulate_many(scenes)):
        a = simulate(s)
        assert b.stats["lanes"] == LANES and a.success and b.success
        assert np.max(np.abs(b.tip_x - a.tip_x)) <= 2e-8 and np.max(np.abs(b.tip_y - a.tip_y)) <= 2e-8
        assert [e["kind"] for e in b.events] == [e["kind"] for e in a.events]
        assert all(abs(eb["time"] - ea["time"]) <= 2e-3 for ea, eb in zip(a.events, b.events))


def test_a_group_with_a_failing_lane_runs_its_scenes_alone(model, nominal):
    """A lane that leaves the fold-angle domain (released at 2000 rad/s) stops the lockstep run: all four run alone,
    bit for bit as `simulate` runs them."""
    pts = [dict(p, t_end=0.5) for p in POINTS]
    pts[1]["theta_dot_init"] = 2000.0
    scenes = [nominal.with_overrides(p) for p in pts]
    many = simulate_many(scenes)
    for s, b in zip(scenes, many):
        a = simulate(s)
        assert b.stats["lanes"] == 1
        np.testing.assert_array_equal(a.tip_x, b.tip_x)
        assert (a.status, a.message) == (b.status, b.message)
    assert many[1].status == model.layout.statuses.index("domain") and many[0].success


def test_scenes_that_cannot_share_a_run_run_alone(model, nominal):
    a, b = (prepare(nominal.with_overrides({"k": 0.02, "t_end": t})) for t in (0.5, 0.6))
    assert not can_share(a, b) and can_share(a, a)
    rodas = prepare(nominal, options=dataclasses.replace(nominal.solver, method="rodas4"))
    assert not can_share(rodas, rodas)
    scenes = [nominal.with_overrides({"t_end": t}) for t in (0.5, 0.6, 0.7)]
    for s, r in zip(scenes, simulate_many(scenes)):
        assert r.stats["lanes"] == 1
        np.testing.assert_array_equal(simulate(s).tip_x, r.tip_x)


def test_one_lane_is_simulate(nominal):
    scenes = [nominal.with_overrides({**p, "t_end": 0.5}) for p in POINTS[:2]]
    for s, r in zip(scenes, simulate_many(scenes, lanes=1)):
        assert r.stats["lanes"] == 1
        np.testing.assert_array_equal(simulate(s).theta, r.theta)


def test_lockstep_runs_take_the_cvode_settings(model, nominal):
    """`cvode.settings` holds for the lanes as for a scene alone: max_order, and a difference-quotient Jacobian (which
    the lanes do not have) makes them run alone."""
    from miura_fmu import cvode

    scenes = [nominal.with_overrides({**p, "t_end": 1.0}) for p in POINTS]
    with cvode.settings(max_order=2):
        low = simulate_many(scenes)
        alone = simulate(scenes[0])
    ref = simulate(scenes[0], options=dataclasses.replace(scenes[0].solver, method="cvode", rtol=1e-12, atol=1e-14))
    assert low[0].stats["lanes"] == LANES and low[0].stats["order_last"] <= 2 and alone.stats["order_last"] <= 2
    # order 2 is less accurate at rtol 1e-8: the lockstep run within twice the error of the scene alone
    err_lock, err_alone = (np.max(np.abs(r.tip_x - ref.tip_x)) for r in (low[0], alone))
    assert err_lock <= max(2 * err_alone, 1e-8), (err_lock, err_alone)
    with cvode.settings(jacobian="dq"):
        dq = simulate_many(scenes)
        np.testing.assert_array_equal(dq[0].tip_x, simulate(scenes[0]).tip_x)
    assert all(r.stats["lanes"] == 1 for r in dq)


def test_a_batch_with_a_bad_point_records_it_and_runs_the_rest_in_lockstep(model, nominal):
    res = sweep(nominal, points=[{"k": 0.02}, {"k": -1.0}, {"k": 0.03}, {"k": 0.04}], fixed={"t_end": 0.5},
                workers=1, progress=False)
    rows = {r["k"]: r for r in res.rows}
    assert (res.computed, res.failed) == (4, 1)
    assert rows[-1.0]["status"] == "error" and "k" in rows[-1.0]["message"]
    assert all(rows[k]["status"] == "success" for k in (0.02, 0.03, 0.04))
    assert len({rows[k]["rhs_evaluations"] for k in (0.02, 0.03, 0.04)}) == 1  # the three in one lockstep run


@pytest.mark.parametrize("lanes", [0, 5, 2.0, True])
def test_lanes_must_be_1_to_4(nominal, lanes):
    with pytest.raises(ValueError, match=r"`lanes` = .* is invalid: it must be a whole number from 1 to 4"):
        simulate_many([nominal], lanes=lanes)


def test_batched_sweep_rows_equal_the_scalar_sweep_within_its_tolerance(model, nominal):
    """The default sweep (batches of 4 in lockstep) against `batch=1` (each point alone): the same rows to the
    tolerance the points run at, except the work counts and times."""
    grid = {"k": [0.01, 0.02], "mu": [5.0, 6.0, 7.0, 8.0, 9.0]}
    fixed = {"t_end": 2.0}
    batched = sweep(nominal, grid, fixed=fixed, workers=1, progress=False)
    alone = sweep(nominal, grid, fixed=fixed, workers=1, progress=False, batch=1)
    key = lambda r: (r["k"], r["mu"])  # noqa: E731
    rows_b, rows_a = {key(r): r for r in batched.rows}, {key(r): r for r in alone.rows}
    assert set(rows_b) == set(rows_a) and len(rows_b) == 10 and batched.failed == alone.failed == 0
    for k, a in rows_a.items():
        b = rows_b[k]
        for c in INDEX_COLUMNS:
            if c in ("rhs_evaluations", "steps", "wall_time", "point_time"):
                continue
            if isinstance(a[c], float) and not (c == "max_theta" or math.isnan(a[c])):
                assert abs(b[c] - a[c]) <= 1e-6 * max(1.0, abs(a[c])), (k, c, a[c], b[c])
            elif c == "max_theta":
                assert abs(b[c] - a[c]) <= 1e-8, (k, c)
            elif c == "warnings":  # the same text; the time of max |theta| is sampled at the steps' ends
                assert re.sub(NUMBER, "#", b[c]) == re.sub(NUMBER, "#", a[c]), (k, a[c], b[c])
                na, nb = (np.array(re.findall(NUMBER, v), dtype=float) for v in (a[c], b[c]))
                assert np.max(np.abs(na - nb), initial=0.0) <= 2e-3, (k, a[c], b[c])
            else:
                assert b[c] == a[c], (k, c, a[c], b[c])
    # 10 points in batches of 4, 4 and 2 (the last two in lockstep as well)
    assert len({rows_b[k]["rhs_evaluations"] for k in rows_b}) == 3
