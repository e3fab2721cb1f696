"""The hard-case matrix (Python API), over the first 0.5 s (releases, folds, snaps and loads all act
within 0.1 s): stiff and soft creases, no and heavy damping, the stability
threshold, long and short tubes, near-flat / near-zero / bulged-out / non-uniform starts, the edges
of the paper's geometry, snap-through and fold-through with contact off and on, large tip loads and
base accelerations.

Every case runs with DOPRI5 (rtol 1e-8), RODAS4 (rtol 1e-6) and CVODE's BDF (rtol 1e-7) and must give:
- no NaN or Inf anywhere in what it returns as valid;
- a status that is success, or the expected, clearly reported failure;
- an energy-balance residual within 50 rtol (relative to the run's energy scale: the global error
  of a 0.5-1 s run with fold-through accumulates to at most ~20 rtol in the matrix; 50 leaves room);
- the same trajectory with dense output on a 1 ms grid and stopping at every point of a 10 ms grid:
  the tip differs by at most max(2e3 rtol m, 10 e_tol), where e_tol is the run's own global error
  estimated against the same method at tol/100 (undamped fold-through cases are sensitive: two
  valid step sequences drift apart by ~1e-5 m over 1 s at rtol 1e-8, as the tolerance change shows);
- fold-through and snap-through events, with time and half-cell, for every half-cell that shows one.
"""
import math
from dataclasses import replace

import numpy as np
import pytest

from miura_fmu.runtime import SolverOptions
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import simulate

DEG = math.pi / 180
METHODS = {"dopri5": SolverOptions("dopri5", rtol=1e-8, atol=1e-10, max_steps=3_000_000),
           "rodas4": SolverOptions("rodas4", rtol=1e-6, atol=1e-9, max_steps=3_000_000),
           "cvode": SolverOptions("cvode", rtol=1e-7, atol=1e-10, max_steps=3_000_000)}
C = ("transverse", "damping", "contact")


def base(t_end=0.5):
    return replace(load_scene("paper-nominal"), t_end=t_end)


def with_load(sc, effects, **inputs):
    return replace(sc, effects=effects, inputs={k: tuple(v) for k, v in inputs.items()})


def cases():
    b = base()
    snap = replace(load_scene("bistable-snap"), t_end=0.5)
    out = {}
    for lam in (2.0, 2e4, 2e7, 2e8):
        out[f"lambda={lam:g}"] = b.with_overrides({"lambda": lam})
    out["rigid-folding"] = replace(b, effects=("damping",))
    for c0 in (0.0, 0.001, 0.1):
        out[f"c0={c0:g}"] = b.with_overrides({"c0": c0})
    for mu in (1.0, 11.13, 11.15, 50.0):
        out[f"mu={mu:g}"] = b.with_overrides({"mu": mu})
    for N in (1, 2, 8):
        out[f"N={N}"] = b.with_overrides({"N": N})
    out["near-flat 89.9 deg"] = b.with_overrides({"theta_init": 89.9 * DEG})
    out["near-zero 0.1 deg"] = b.with_overrides({"theta_init": 0.1 * DEG})
    out["bulged-out"] = b.with_overrides({"theta_init": -86.4 * DEG, "theta0": -60 * DEG})
    out["non-uniform"] = b.with_overrides({"theta_init": list(np.linspace(50, 88, 12) * DEG),
                                           "theta_dot_init": list(np.linspace(-5, 5, 12))})
    out["a_A/b=0.5"] = b.with_overrides({"a_A": 0.5 * 0.0381})
    out["a_A/b=2"] = b.with_overrides({"a_A": 2 * 0.0381})
    out["gamma_A=45"] = b.with_overrides({"gamma_A": 45 * DEG})
    out["gamma_A=74.5 (0.5 deg from gamma_B)"] = b.with_overrides({"gamma_A": 74.5 * DEG})
    out["snap-through"] = snap
    out["snap-through+contact"] = replace(snap, effects=C)
    out["fold-through c0=0"] = b.with_overrides({"c0": 0.0})
    out["lambda=2e7 +contact"] = replace(b.with_overrides({"lambda": 2e7}), effects=C)
    TL, TLC = ("transverse", "damping", "tip_load"), ("transverse", "damping", "contact", "tip_load")
    out["tip pull 10 N"] = with_load(b, TL, tip_force_x=[(0.0, 10.0)])
    out["tip push 10 N +contact"] = with_load(b, TLC, tip_force_x=[(0.0, -10.0)])
    out["tip push 100 N +contact"] = with_load(b, TLC, tip_force_x=[(0.0, -100.0)])
    out["tip side 10 N"] = with_load(b, TL, tip_force_y=[(0.0, 10.0)])
    BM, BMC = ("transverse", "damping", "base_motion"), ("transverse", "damping", "contact", "base_motion")
    out["base 100 m/s2 x"] = with_load(b, BM, base_acc_x=[(0.0, 100.0), (0.1, 0.0)])
    out["base -100 m/s2 x"] = with_load(b, BM, base_acc_x=[(0.0, -100.0), (0.1, 0.0)])
    out["base 1000 m/s2 y +contact"] = with_load(b, BMC, base_acc_y=[(0.0, 1000.0), (0.1, 0.0)])
    return out


#: cases that must end in the reported failure "folded over itself" (|theta| reaches 180 deg)
FOLDS_OVER = {"tip push 10 N": with_load(base(), ("transverse", "damping", "tip_load"), tip_force_x=[(0.0, -10.0)]),
              "base 1000 m/s2 x": with_load(base(), ("transverse", "damping", "base_motion"),
                                            base_acc_x=[(0.0, 1000.0), (0.1, 0.0)])}

CASES = cases()
#: the long tier's cases: rodas4 runs that compile a Jacobian library no other test of the fast tier needs (N = 8's,
#: 14 s from an empty model cache; contact with a tip load, 9-14 s for the first of the two pushes; contact with base
#: motion, 9-10 s); their dopri5 and cvode runs stay in the fast tier
LONG = {("N=8", "rodas4"), ("tip push 10 N +contact", "rodas4"), ("tip push 100 N +contact", "rodas4"),
        ("base 1000 m/s2 y +contact", "rodas4")}


def check_events(r):
    th = r.theta
    folded = {i + 1 for i in range(th.shape[1]) if np.nanmax(np.abs(th[:, i])) > 90 * DEG}
    reported = {e["half_cell"] for e in r.events if e["kind"] == "fold_through"}
    assert folded <= reported, (folded, reported)
    for e in r.events:
        assert e["half_cell"] >= 1 and 0 <= e["time"] <= r.t[-1]
    flipped = {i + 1 for i in range(th.shape[1]) if np.nanmin(th[:, i]) < 0 < np.nanmax(th[:, i])}
    assert flipped <= {e["half_cell"] for e in r.events if e["kind"] == "snap_through"}


@pytest.mark.parametrize(("name", "method"), [pytest.param(n, m, id=f"{n}-{m}", marks=[pytest.mark.long] if (n, m) in LONG else [])
                                               for n in CASES for m in METHODS])
def test_hard_case(name, method):
    sc = CASES[name]
    opts = METHODS[method]
    r = simulate(sc, options=opts)
    assert r.success, r.message
    for arr in (r.theta, r.theta_dot, r.x, r.y, r.T, r.V, r.E_dissipated, r.E_contact, r.W_external):
        assert np.all(np.isfinite(arr))
    assert r.energy_residual_relative <= 50 * opts.rtol, r.energy_residual_relative
    check_events(r)
    if "contact" in sc.effects:
        assert np.max(np.abs(r.theta)) < 90 * DEG
    # independent of the output grid and of dense output, within the run's own global error
    coarse = simulate(replace(sc, dt_out=0.01), options=replace(opts, dense=False))
    assert coarse.success
    k = np.searchsorted(r.t, coarse.t - 1e-12)
    tight = None
    for a in ("tip_x", "tip_y"):
        diff = np.max(np.abs(getattr(r, a)[k] - getattr(coarse, a)))
        if diff <= 2e3 * opts.rtol:
            continue
        if tight is None:  # the run's own global error, against the same method at tol/100
            tight = simulate(sc, options=replace(opts, rtol=opts.rtol / 100, atol=opts.atol / 100))
            assert tight.success
        e_tol = np.max(np.abs(getattr(r, a) - getattr(tight, a)))
        assert diff <= 10 * e_tol, (a, diff, e_tol)


@pytest.mark.long
def test_long_tube_n20():
    r = simulate(base(0.5).with_overrides({"N": 20}), options=METHODS["rodas4"])
    assert r.success and np.all(np.isfinite(r.theta))
    assert r.energy_residual_relative <= 50 * METHODS["rodas4"].rtol
    check_events(r)


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("name", list(FOLDS_OVER))
def test_folding_over_itself_is_a_reported_failure(name, method):
    r = simulate(FOLDS_OVER[name], options=METHODS[method])
    assert not r.success and r.status == 6
    assert "folded over itself" in r.message and "180 deg" in r.message and "integration failed at t =" in r.message
    assert any("folded over itself" in w for w in r.warnings)
    valid = np.isfinite(r.theta[:, 0])
    assert valid[0] and not valid[-1]                      # nothing after the failure is passed off as data
    assert np.max(np.abs(r.theta[valid])) < math.pi        # and what is there is inside the model's domain
    assert r.summary()["status"] == "failure"


def test_too_few_steps_is_a_reported_failure():
    r = simulate(base(0.5), options=SolverOptions("dopri5", max_steps=50))
    assert r.status == 1 and "maximum number of steps" in r.message
    assert not r.indexes["settled"] or r.t[np.isfinite(r.tip_x)][-1] < 0.5


def test_undamped_impacts_are_chaotic_but_converge():
    """Without crease damping, contact impacts make the tube chaotic: runs at different tolerances
    agree to 1e-7 m up to about 0.3 s, then an impact near 0.35 s amplifies their difference by
    ~1e4 within 0.1 s (measured: 9e-8 m at 0.3 s, 2e-4 m at 0.4 s for rtol 1e-8 against 1e-12).
    Past that predictability horizon no trajectory-level agreement exists at any tolerance, so the
    checks are: agreement before the horizon, the energy balance converging with the tolerance, no
    fold-through and nothing non-finite."""
    sc = replace(base().with_overrides({"c0": 0.0}), effects=C)
    runs = {tol: simulate(sc, options=SolverOptions("dopri5", rtol=tol, atol=tol * 1e-2, max_steps=5_000_000))
            for tol in (1e-8, 1e-10)}
    coarse = simulate(replace(sc, dt_out=0.01), options=SolverOptions("dopri5", rtol=1e-8, atol=1e-10, dense=False))
    for r in (*runs.values(), coarse):
        assert r.success and np.all(np.isfinite(r.theta)) and np.max(np.abs(r.theta)) < 90 * DEG
    r8, r10 = runs[1e-8], runs[1e-10]
    before = r8.t <= 0.3
    assert np.max(np.abs(r8.tip_x[before] - r10.tip_x[before])) < 2e3 * 1e-8
    k = np.searchsorted(r8.t, coarse.t[coarse.t <= 0.3] - 1e-12)
    assert np.max(np.abs(r8.tip_x[k] - coarse.tip_x[coarse.t <= 0.3])) < 2e3 * 1e-8
    # the energy balance converges with the tolerance (contact onsets cost DOPRI5 some order)
    assert r8.energy_residual_relative < 300 * 1e-8
    assert r10.energy_residual_relative < r8.energy_residual_relative / 20
