"""Optimal damping design (miura_fmu.studies.design.optimize, `miura optimize-damping`).

- identity: the per-half-cell dynamics with every c0_i = c0 equal build_model(N).ode() (relative 1e-12);
- a small problem (N = 1, 1 s horizon) solves with IPOPT status Solve_Succeeded, and its optimum is
  checked by simulation (compiled model): Ts,x at the optimum <= at the start, and within one grid
  spacing of the brute-force Ts,x minimum over a c0 grid, or the objective explains the difference;
- the CLI prints `c0 = ... N s/rad` (and per half-cell lines), and bad input exits 2 with a message.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

from dataclasses import replace

from miura_fmu.studies.design.optimize import DesignSettings, design_model, ks_max, optimize_damping, problem_for_scene
from miura_fmu.reference import BAND_X, BAND_Y
from miura_fmu.cli import main
from miura_fmu.studies.design.cli import brute_force_sweep
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import simulate

SMALL = {"N": 1}


def need(solver: str, model) -> None:
    """The compiled CVODES path needs SUNDIALS with CVODES (Debian's libsundials-dev, which .ci/run installs):
    missing, its tests fail under CI and are skipped elsewhere, naming the package."""
    import os

    from miura_fmu.studies.design.trajectory import resolved_solver

    if solver == "cvodes" and resolved_solver(model, "auto") != "cvodes":
        message = "the compiled CVODES adjoint needs SUNDIALS with CVODES: install Debian's libsundials-dev"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)
SMALL_SETTINGS = dict(horizon=1.0, intervals=100, xhat_max=1e-4)


@pytest.fixture(scope="module")
def small_scene():
    return load_scene("paper-nominal").with_overrides(SMALL)


@pytest.fixture(scope="module")
def small_result(small_scene):
    return optimize_damping(small_scene, DesignSettings(**SMALL_SETTINGS))


@pytest.mark.parametrize("solver", ["cvodes", "casadi", "dopri5"])
def test_design_integrates_the_models_own_equations(small_scene, solver):
    """The design's CVODES run is the equations of motion of build_model (per-half-cell damping build):
    its tip history equals simulate() of the same scene with `--set c0=[...]` (compiled model, dopri5)."""
    s = DesignSettings(horizon=1.0, intervals=100, rtol=1e-10, atol=1e-12, per_half_cell=True, solver=solver)
    need(solver, design_model(small_scene.params.N, small_scene.effects))
    prob = problem_for_scene(small_scene, s)
    c = np.array([0.003, 0.0015])
    ev = prob.evaluate(c)
    sim = simulate(small_scene.with_overrides({"c0": list(c), "t_end": 1.0}))
    k = np.round(prob.t[1:] / small_scene.dt_out).astype(int)
    assert np.max(np.abs(ev["tip_x"][1:] - sim.tip_x[k])) < 1e-8
    assert np.max(np.abs(ev["tip_y"][1:] - sim.tip_y[k])) < 1e-8


@pytest.mark.parametrize("solver", ["cvodes", "casadi", "dopri5"])
def test_objective_equals_the_quadrature_of_the_compiled_run(small_scene, solver):
    """J of the NLP equals int t e(t) dt over simulate()'s tip history (Simpson, 0.1 ms) to 1e-6 relative."""
    s = DesignSettings(horizon=1.0, intervals=100, rtol=1e-10, atol=1e-12, per_half_cell=True, solver=solver)
    need(solver, design_model(small_scene.params.N, small_scene.effects))
    prob = problem_for_scene(small_scene, s)
    c = [0.004, 0.002]
    J = prob.evaluate(c)["objective"]
    sc = small_scene.with_overrides({"c0": c, "t_end": 1.0, "dt_out": 1e-4})
    sim = simulate(replace(sc, solver=replace(sc.solver, rtol=1e-11, atol=1e-13)))
    e = (sim.tip_x - prob.evaluate(c)["x_final"]) ** 2 / BAND_X ** 2 + (sim.tip_y - prob.evaluate(c)["y_final"]) ** 2 / BAND_Y ** 2
    f = sim.t * e
    h = sim.t[1] - sim.t[0]
    J_sim = h / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum())
    assert abs(J - J_sim) <= 1e-6 * abs(J_sim)


@pytest.mark.parametrize("solver", ["cvodes", "casadi", "dopri5"])
def test_gradients_match_central_differences(small_scene, solver):
    """Adjoint gradients of J and of the KS overshoot aggregate against central differences (1e-4 relative).
    At rtol 1e-12: at 1e-10 the central difference of J itself is off by about 1e-7 on the smallest
    component (measured: -1.05010e-3 and -1.05079e-3 with two step sizes, against -1.04997e-3 from
    the adjoint and from the differences at 1e-12), the size of the tolerance there."""
    s = DesignSettings(horizon=1.0, intervals=100, rtol=1e-12, atol=1e-14, per_half_cell=True, xhat_max=1e-4,
                       vary=("c0", "k"), solver=solver)
    need(solver, design_model(small_scene.params.N, small_scene.effects))
    prob = problem_for_scene(small_scene, s)
    rng = np.random.default_rng(3)
    for _ in range(2):
        w = prob.w_of(rng.uniform(0.002, 0.006, 2), {"k": rng.uniform(0.015, 0.03)})
        g = prob.gradient(w)
        for i in range(w.size):
            eps = 1e-4 * max(abs(w[i]), 1.0)
            wp, wm = w.copy(), w.copy()
            wp[i] += eps
            wm[i] -= eps
            (Jp, kp), (Jm, km) = ([float(v) for v in prob.fg(x)] for x in (wp, wm))
            assert abs((Jp - Jm) / (2 * eps) - g["dJ"][i]) <= 1e-4 * max(abs(g["dJ"][i]), 1e-3 * np.abs(g["dJ"]).max())
            assert abs((kp - km) / (2 * eps) - g["dks"][i]) <= 1e-4 * max(abs(g["dks"][i]), 1e-3 * np.abs(g["dks"]).max())


def test_checkpoint_interval_follows_the_last_run(small_scene):
    """CVODES's interval between checkpoints is twice the last run's steps (at least CHECKPOINTS[1]); a run
    longer than one interval is counted, and its backward pass, which computes the run again interval by
    interval, gives the gradient of the one-interval run to the integration's accuracy."""
    from miura_fmu.studies.design.trajectory import CHECKPOINTS

    s = DesignSettings(**SMALL_SETTINGS, per_half_cell=True)
    need("cvodes", design_model(small_scene.params.N, small_scene.effects))
    prob = problem_for_scene(small_scene, s)
    traj, w = prob.integrator, prob.w_of(0.004)
    assert traj.checkpoint_steps == CHECKPOINTS[0]
    one = prob.gradient(w)
    steps = traj.work["steps"]
    assert traj.checkpoint_steps == max(CHECKPOINTS[1], 2 * steps) and traj.work["runs_over_one_interval"] == 0
    traj.checkpoint_steps = steps // 4
    many = prob.gradient(w * (1 + 1e-12))
    assert traj.work["runs_over_one_interval"] == 1
    for k in ("dJ", "dks"):
        assert np.allclose(many[k], one[k], rtol=1e-4, atol=1e-4 * np.abs(one[k]).max())


def test_two_models_in_one_process_each_run_their_own_compiled_library(small_scene):
    """Every model's derivative library has the same file name; the compiled adjoint of each is linked to
    its own by path, so a second model in the process runs its own functions (by name it would get the
    first one's: the N = 12 design after the N = 6 one failed at its first right-hand side)."""
    s = DesignSettings(**SMALL_SETTINGS, per_half_cell=True)
    other = small_scene.with_overrides({"N": 2})
    need("cvodes", design_model(2, other.effects))
    first = problem_for_scene(small_scene, s)
    second = problem_for_scene(other, s)
    J = {sc.params.N: problem_for_scene(sc, replace(s, solver="casadi")).evaluate(0.004)["objective"]
         for sc in (small_scene, other)}
    assert first.solver == second.solver == "cvodes"
    assert abs(first.evaluate(0.004)["objective"] - J[1]) <= 1e-5 * J[1]
    assert abs(second.evaluate(0.004)["objective"] - J[2]) <= 1e-5 * J[2]


def test_ks_aggregate_bounds_the_grid_maximum():
    import casadi as ca

    g = np.array([-3e-4, 1e-4, 0.9e-4, -1e-5])
    ks = float(ks_max(ca.DM(g), 2e-6))
    assert g.max() <= ks <= g.max() + 2e-6 * np.log(g.size)


def test_ks_aggregate_with_a_limit_skips_entries_that_cannot_reach_it():
    """Below the floor (KS_FLOOR s under the limit) an entry has derivative 0 (no adjoint jump at its
    grid time); the aggregate still bounds the maximum, and with every entry below the floor it
    stays below the limit."""
    import casadi as ca

    from miura_fmu.studies.design.problem import KS_FLOOR

    s, limit = 2e-6, 1e-4
    g = ca.MX.sym("g", 4)
    ks = ks_max(g, s, limit)
    f = ca.Function("ks", [g], [ks, ca.gradient(ks, g)])
    near = np.array([-3e-4, 0.99e-4, 0.97e-4, limit - 1.01 * KS_FLOOR * s])
    value, grad = (np.array(v).ravel() for v in f(near))
    assert near.max() <= value[0] <= near.max() + s * np.log(near.size)
    assert abs(value[0] - float(ks_max(ca.DM(near), s))) < 1e-15  # the floor changes nothing here
    assert grad[0] == 0.0 and grad[3] == 0.0 and grad[1] > 0 and grad[2] > 0
    settled = np.array([-1e-3, 0.0, 1e-12, -1e-12])
    value, grad = (np.array(v).ravel() for v in f(settled))
    assert settled.max() <= value[0] < limit and not grad.any()


def test_small_problem_solves_and_is_confirmed_by_simulation(small_scene, small_result):
    r = small_result
    assert r.status == "Solve_Succeeded" and r.success
    assert 0 < r.iterations < 50
    assert r.objective < r.objective_start
    assert r.overshoot_x <= 1e-4 + 1e-7  # IPOPT constr_viol_tol is 1e-8 (unscaled)
    # the equilibrium does not depend on c0: the simulated final tip is x_f
    sim_opt = simulate(small_scene.with_overrides({"c0": r.c0}))
    sim_start = simulate(small_scene.with_overrides({"c0": float(r.c_start[0])}))
    assert abs(sim_opt.tip_x[-1] - r.x_final) < 1e-9
    ts_opt, ts_start = sim_opt.indexes["settling_time_x"], sim_start.indexes["settling_time_x"]
    assert ts_opt <= ts_start
    # the NLP's tip on its grid agrees with the compiled simulation (different solvers: 1e-6 m)
    k = np.round(r.t[1:] / small_scene.dt_out).astype(int)
    assert np.max(np.abs(r.tip_x[1:] - sim_opt.tip_x[k])) < 1e-6
    # brute force: Ts,x over a c0 grid; its minimum lies within one grid spacing of the optimum, or the
    # optimum's Ts,x is within 0.01 s of it (Ts,x jumps where an oscillation leaves the band: it is not
    # the objective J, which is smooth in c0)
    grid = np.linspace(0.001, 0.006, 11)
    rows = brute_force_sweep(small_scene, grid)
    best = min(rows, key=lambda row: row["settling_time_x"])
    spacing = grid[1] - grid[0]
    assert abs(best["c0"] - r.c0) <= 1.5 * spacing or ts_opt - best["settling_time_x"] <= 0.01


def test_objective_minimum_matches_a_grid_of_objective_values(small_scene, small_result):
    """The optimum has the lowest J among feasible uniform c0 near it (same discretization; here the
    overshoot limit is active, so the lower c0 values are infeasible)."""
    from miura_fmu.studies.design.optimize import objective_curve

    r = small_result
    s = DesignSettings(**SMALL_SETTINGS)
    cs = r.c0 * np.array([0.9, 0.97, 1.0, 1.03, 1.1])
    curve = objective_curve(small_scene, cs, s)
    J = [row["objective"] for row in curve]
    feasible = [row["overshoot_x"] <= 1e-4 + 1e-7 for row in curve]
    assert all(J[2] <= j + 1e-9 * abs(j) for j, ok in zip(J, feasible) if ok)


def test_per_half_cell_small_problem(small_scene, monkeypatch):
    from miura_fmu.studies.design import optimize as design

    s = DesignSettings(**SMALL_SETTINGS, per_half_cell=True, budget=0.004)
    r = optimize_damping(small_scene, s)
    assert r.success and r.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    # IPOPT's acceptable stop (design.IPOPT_OPTIONS) costs less than 1e-4 of J against running on to `tol`
    monkeypatch.setitem(design.IPOPT_OPTIONS, "acceptable_iter", 10 ** 6)
    full = optimize_damping(small_scene, s)
    assert full.status == "Solve_Succeeded"
    assert full.objective <= r.objective <= full.objective * (1 + 1e-4)
    assert r.c.shape == (2,) and np.all(r.c >= s.c_min - 1e-12) and np.all(r.c <= s.c_max + 1e-12)
    assert r.c.sum() <= 2 * 0.004 * (1 + 1e-6)
    assert r.objective <= r.objective_start + 1e-9
    # verification by the product: simulate() runs the optimum as c0 = [c0_1, c0_2]
    sim = simulate(small_scene.with_overrides({"c0": list(r.c)}))
    k = np.round(r.t[1:] / small_scene.dt_out).astype(int)
    assert np.max(np.abs(sim.tip_x[k] - r.tip_x[1:])) < 1e-6
    # with the same budget, the best uniform c0 is no better on the objective
    uni = optimize_damping(small_scene, DesignSettings(**SMALL_SETTINGS, c_max=0.004, start_grid=(0.001, 0.002, 0.003, 0.004)))
    assert r.objective <= uni.objective * (1 + 1e-6)


def test_cli_prints_c0(capsys):
    rc = main(["optimize-damping", "--set", "N=1", "--horizon", "1", "--intervals", "100", "--set", "t_end=2"])
    out = capsys.readouterr().out
    assert rc == 0
    lines = [ln for ln in out.splitlines() if ln.startswith("c0 = ")]
    assert len(lines) == 1 and lines[0].endswith(" N s/rad")
    assert float(lines[0].split()[2]) > 0
    assert "Solve_Succeeded" in out and "Ts,x" in out


def test_cli_shows_its_iterations_on_stderr_unless_told_not_to(capsys):
    import json

    argv = ["optimize-damping", "--set", "N=1", "--horizon", "1", "--intervals", "50", "--set", "t_end=2", "--json"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)  # stdout stays one JSON object
    lines = [ln for ln in cap.err.splitlines() if ln.startswith("design: iteration")]
    assert len(lines) == doc["iterations"] + 1  # IPOPT's iterations 0 .. n
    assert "objective" in lines[-1] and "constraint violation" in lines[-1] and "step" in lines[-1]
    assert abs(float(lines[-1].split("objective")[1].split()[0]) - doc["objective"]) <= 1e-5 * abs(doc["objective"])
    assert main(argv + ["--no-progress"]) == 0
    cap = capsys.readouterr()
    assert "design: iteration" not in cap.err and json.loads(cap.out)["status"] == doc["status"]


def test_cli_per_half_cell_json(capsys):
    import json

    rc = main(["optimize-damping", "--per-half-cell", "--set", "N=1", "--set", "t_end=2", "--horizon", "1",
               "--intervals", "50", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["status"] == "Solve_Succeeded" and len(doc["c"]) == 2
    assert doc["settling_after"]["how"] == "simulate (per-half-cell build)"
    # `c` feeds `miura simulate --set c0=[...]` directly
    rc = main(["simulate", "--set", "N=1", "--set", "t_end=2", "--set", "c0=[" + ", ".join(map(repr, doc["c"])) + "]",
               "--json"])
    sim = json.loads(capsys.readouterr().out)
    assert rc == 0 and abs(sim["settling_time_x"] - doc["settling_after"]["settling_time_x"]) < 1e-12


@pytest.mark.parametrize("argv, needle", [
    (["--xhat-max", "-0.001"], "xhat_max"),
    (["--c-max", "-1"], "c_max"),
    (["--budget", "0.01"], "per_half_cell"),
    (["--horizon", "0"], "horizon"),
    (["--xhat-max", "abc"], "--xhat-max"),
    (["--sweep", "1:2"], "--sweep"),
    (["no-such-scene"], "no scene `no-such-scene`"),
    (["--set", "c9=1"], "cannot set `c9`"),
    (["--vary", "kk"], "did you mean `k`"),
    (["--vary", "k", "--bounds", "k=0.05:0.01"], "lo < hi"),
    (["--bounds", "mu=2:20"], "add --vary mu"),
    (["--bounds", "k=abc"], "NAME=LO:HI"),
    (["--vary", "k", "--bounds", "k=0.01:0.05", "--bounds", "k=0.02:0.04"], "`k` is given twice"),
])
def test_cli_bad_input_exits_2(capsys, argv, needle):
    rc = main(["optimize-damping", *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert "miura: error:" in err and needle in err


def test_design_rejects_effects_with_inputs():
    with pytest.raises(ValueError, match="inputs"):
        design_model(1, ("transverse", "damping", "tip_load"))
    with pytest.raises(ValueError, match="no `damping`"):
        design_model(1, ("transverse",))
    with pytest.raises(ValueError, match="unknown design setting"):
        DesignSettings.from_mapping({"horizn": 1.0})


# -- co-design and robust design (N = 1, 1 s horizon) ------------------------------------------------

CO = dict(horizon=1.0, intervals=100, xhat_max=1e-4)


@pytest.fixture(scope="module")
def co_scene():
    return load_scene("paper-nominal").with_overrides({"N": 1, "t_end": 2.0})


def test_codesign_without_limits_takes_the_stiffest_creases(co_scene):
    r = optimize_damping(co_scene, DesignSettings(**CO, vary=("c0", "k", "mu")))
    assert r.success
    assert "k at its upper bound" in r.active and "mu at its upper bound" in r.active


def test_codesign_with_an_active_base_force_limit(co_scene):
    """The boom designer's case: k, mu and c0 with a base-force limit below the nominal peak; the
    limit is active at the optimum, and simulate() of the optimum confirms the peak force."""
    from miura_fmu.studies.design.optimize import problem_for_scene

    prob = problem_for_scene(co_scene, DesignSettings(**CO, base_force_max=10.0))
    peak = prob.evaluate(0.003)["base_force_peak"]
    s = DesignSettings(**CO, vary=("c0", "k", "mu"), base_force_max=0.8 * peak)
    r = optimize_damping(co_scene, s)
    assert r.success, r.status
    assert "base force limit" in r.active
    assert r.stats["limits"]["base force"] <= 0.8 * peak * (1 + 1e-5)
    assert r.values["k"] < 0.08 and r.objective < 1.0


def test_codesign_frequency_limit(co_scene):
    from miura_fmu.studies.design.optimize import problem_for_scene

    prob = problem_for_scene(co_scene, DesignSettings(**CO, frequency_min=1.0))
    f1 = prob._frequency.value(prob.p)
    assert 1.0 < f1 < 100.0
    r = optimize_damping(co_scene, DesignSettings(**CO, vary=("c0", "k"), bounds=(("k", (0.005, 0.02)),),
                                                  frequency_min=0.95 * f1 * np.sqrt(0.015 / 0.02)))
    assert r.success
    assert r.stats["limits"]["frequency"] >= 0.95 * f1 * np.sqrt(0.015 / 0.02) * (1 - 1e-6)


def test_robust_design_over_three_scenarios(co_scene, capsys):
    s = DesignSettings(**CO, per_half_cell=True, scenarios=({"lambda": 2e3}, {"lambda": 2e4}, {"lambda": 2e5}))
    r = optimize_damping(co_scene, s, progress=True)
    assert r.success, r.status
    Js = r.stats["scenario_objectives"]
    assert len(Js) == 3 and abs(r.objective - max(Js)) <= 1e-9 * max(Js)
    # IPOPT's objective is in J's units, as a single design's (J_ref tau, not tau): its last iterate's is the worst J
    last = float(re.findall(r"objective (\S+)", capsys.readouterr().err)[-1])
    assert abs(last - r.objective) <= 1e-3 * r.objective, (last, r.objective)
    assert max(r.stats["scenario_ks_overshoot"]) <= 1e-4 * (1 + 1e-6)
    mean = optimize_damping(co_scene, DesignSettings(**CO, per_half_cell=True, robust="mean",
                                                     scenarios=s.scenarios))
    assert mean.success and mean.objective <= r.objective * (1 + 1e-6)
    # the scenarios ran in two processes (this one and a forked worker); in one they give the same design
    assert r.stats["workers"] == 2
    one = optimize_damping(co_scene, replace(s, workers=1))
    assert one.stats["workers"] == 1
    assert one.iterations == r.iterations and np.array_equal(one.c, r.c) and one.objective == r.objective
    if "work" in r.stats:  # every scenario's runs counted, wherever they ran
        assert one.stats["work"]["forward_runs"] == r.stats["work"]["forward_runs"] > 0


@pytest.mark.parametrize("argv, needle, code", [
    (["--scenario", "lamda=2e3"], "did you mean `lambda`", 2),
    (["--scenario", "N=2"], "cannot change `N`", 2),
    (["--vary", "k", "--scenario", "k=0.03"], "is a design variable", 2),
    (["--base-force-max", "-1"], "base_force_max", 2),
    (["stiff-creases-rigid", "--vary", "lambda"], "needs the `transverse` effect", 2),
    (["--vary", "k", "--bounds", "k=0.07:0.08", "--base-force-max", "0.05"], "Infeasible", 1),
])
def test_cli_codesign_bad_input_and_infeasible_limits(capsys, argv, needle, code):
    rc = main(["optimize-damping", "--set", "N=1", "--set", "t_end=2", "--horizon", "1", "--intervals", "100", *argv])
    cap = capsys.readouterr()
    assert rc == code
    assert needle in (cap.err if code == 2 else cap.out)
    assert "Traceback" not in cap.err
