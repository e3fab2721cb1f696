"""Hard cases of tests/test_hard_cases.py through the FMU (part 3 of tests/test_fmu_robustness.py).

Communication steps 1e-5 s (over 0.02 s) to 1 s: finite outputs, status ok, tip_x independent of the
communication step within max(2e3 tol m, 10 e_tol) (e_tol: the run's own global error against
tol/100), energy_residual within 50 tol of the energy scale, fold_through = count(|theta| > 90 deg).
A step whose solver fails (max_steps tiny; a half-cell folding over itself) is fmi2Error with the
solver's message.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_helpers import LogCapture, close, open_slave

DEG = math.pi / 180
ERROR = r"failed with status 3 \(error\)"


# -- 3. hard cases through the FMU ---------------------------------------------------------------------
OUT = ["tip_x", "tip_y", "T", "V", "energy_residual"]


def drive(path, h, t_end, real=None, integer=None, inputs=None, tol=None):
    """Run one instance with communication step h to t_end; returns (times, outputs, thetas, fold_through)."""
    real = dict(real or {})
    if tol is not None:
        real["tolerance"], real["abs_tolerance"] = tol
    s, vr = open_slave(path, "hard", real=real, integer=integer)
    if inputs:
        s.setReal([vr[k] for k in inputs], list(inputs.values()))
    n2 = sum(1 for k in vr if k.startswith("theta["))
    th_vr = [vr[f"theta[{i}]"] for i in range(1, n2 + 1)]
    n = int(round(t_end / h))
    T, Y, TH, F = [0.0], [s.getReal([vr[o] for o in OUT])], [s.getReal(th_vr)], [s.getInteger([vr["fold_through"]])[0]]
    for k in range(n):
        s.doStep(k * h, h)
        T.append((k + 1) * h)
        Y.append(s.getReal([vr[o] for o in OUT]))
        TH.append(s.getReal(th_vr))
        F.append(s.getInteger([vr["fold_through"]])[0])
    tol_used = s.getReal([vr["tolerance"]])[0]
    close(s)
    return np.array(T), np.array(Y), np.array(TH), np.array(F), tol_used


HARD = {  # name -> (fmu, real, integer, inputs, (rtol, atol), long run t_end)
    "lambda=2e8 rodas4": ("nominal", {"lambda": 2e8}, {"solver_method": 2}, None, (1e-6, 1e-9), 1.0),
    "c0=0 (fold-through)": ("nominal", {"c0": 0.0}, None, None, (1e-8, 1e-10), 1.0),
    "mu=50": ("nominal", {"mu": 50.0}, None, None, (1e-8, 1e-10), 1.0),
    "near-flat 89.9 deg": ("nominal", {"theta_init": 89.9 * DEG}, None, None, (1e-8, 1e-10), 1.0),
    "contact (physical-deployment)": ("contact", {}, None, None, (1e-8, 1e-10), 1.0),
    "boom, base 100 / 1000 m/s2": ("boom", {}, None, {"base_acc_x": 100.0, "base_acc_y": 1000.0}, (1e-8, 1e-10), 1.0),
}
@pytest.mark.parametrize("name", list(HARD))
def test_hard_case_through_the_fmu(short_fmus, name):
    key, real, integer, inputs, tol, t_end = HARD[name]
    path = short_fmus[key]
    runs = {h: drive(path, h, t_end, real, integer, inputs, tol) for h in (1e-3, 0.1, 1.0)}
    runs[1e-5] = drive(path, 1e-5, 0.02, real, integer, inputs, tol)
    tight = drive(path, 1e-3, t_end, real, integer, inputs, (tol[0] / 100, tol[1] / 100))
    rtol = tol[0]
    base_t, base_y, _, _, tol_used = runs[1e-3]
    assert tol_used == rtol
    scale = float(np.max(np.abs(base_y[:, 2]) + np.abs(base_y[:, 3])))  # max of |T| + |V|
    for h, (t, y, th, ft, _) in runs.items():
        assert np.all(np.isfinite(y)) and np.all(np.isfinite(th)), h
        assert np.max(np.abs(y[:, 4])) <= 50 * rtol * scale, (h, np.max(np.abs(y[:, 4])) / scale)
        assert np.array_equal(ft, np.count_nonzero(np.abs(th) > math.pi / 2, axis=1)), h
        if key == "contact" or key == "boom":
            assert np.max(np.abs(th)) < math.pi / 2  # contact keeps every half-cell below flat
    e_tol = float(np.max(np.abs(tight[1][:, 0] - base_y[:, 0])))
    bound = max(2e3 * rtol, 10 * e_tol)
    diffs = {}
    for h, (t, y, *_rest) in runs.items():
        on_grid = np.abs(t / 1e-3 - np.round(t / 1e-3)) < 1e-6  # the times common with the 1 ms run
        idx = np.round(t[on_grid] / 1e-3).astype(int)
        assert np.allclose(base_t[idx], t[on_grid], atol=1e-9)
        diffs[h] = float(np.max(np.abs(y[on_grid, 0] - base_y[idx, 0])))
    print(f"{name}: |tip_x(h) - tip_x(1 ms)| = {diffs} m, e_tol = {e_tol:.2e} m, bound {bound:.2e} m")
    assert max(diffs.values()) <= bound, (diffs, bound)


def test_failed_step_too_few_steps_is_an_error_with_the_solver_message(short_fmus):
    log = LogCapture()
    s, vr = open_slave(short_fmus["nominal"], "few", log, integer={"max_steps": 5})
    before = s.getReal([vr["tip_x"]])
    with pytest.raises(Exception, match=ERROR):
        s.doStep(0.0, 1.0)
    assert "max_steps = 5" in log.errors()[-1] and "t = 0 s" in log.errors()[-1]
    assert s.getReal([vr["tip_x"]]) == before
    close(s)


def test_half_cell_folding_over_itself_is_an_error_with_the_solver_message(short_fmus):
    """A 10 N push on the tip without contact folds a half-cell past 180 deg (tests/test_hard_cases.py
    FOLDS_OVER "tip push 10 N"): the step is fmi2Error with status 6's message, the state stays at the
    step's start (finite, inside the model's domain), and the same step fails again (nothing clamped)."""
    log = LogCapture()
    s, vr = open_slave(short_fmus["tip_load"], "fold", log)
    s.setReal([vr["tip_force_x"]], [-10.0])
    h, t, failed = 1e-3, 0.0, None
    for _ in range(500):
        try:
            s.doStep(t, h)
        except Exception as e:  # noqa: BLE001
            failed = e
            break
        t += h
    assert failed is not None and "status 3 (error)" in str(failed), "the half-cell never folded over"
    msg = log.errors()[-1]
    assert "folded over itself" in msg and "180 deg" in msg and f"from t = {t:.9g} s" in msg, msg
    assert 0.05 < t < 0.2  # observed 0.105 s, as simulate() reports
    th = s.getReal([vr[f"theta[{i}]"] for i in range(1, 13)])
    assert all(math.isfinite(x) and abs(x) < math.pi for x in th)
    with pytest.raises(Exception, match=ERROR):
        s.doStep(t, h)
    assert "folded over itself" in log.errors()[-1]
    close(s)
