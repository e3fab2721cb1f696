"""Optimal damping design (casadi_model.design, `miura optimize-damping`).

- identity: the per-half-cell dynamics with every c0_i = c0 equal build_model(N).ode() (relative 1e-12);
- a small problem (N = 1, 1 s horizon) solves with IPOPT status Solve_Succeeded, and its optimum is
  checked by simulation (compiled model): Ts,x at the optimum <= at the start, and within one grid
  spacing of the brute-force Ts,x minimum over a c0 grid, or the objective explains the difference;
- the CLI prints `c0 = ... N s/rad` (and per half-cell lines), and bad input exits 2 with a message.
"""
from __future__ import annotations

import numpy as np
import pytest

from casadi_model.design import DesignSettings, build_design_model, optimize_damping, simulate_design
from casadi_model.lagrangian import build_model
from miura_fmu.cli import main
from miura_fmu.design_cli import brute_force_sweep
from miura_fmu.scenes import load_scene
from miura_fmu.simulate import simulate

SMALL = {"N": 1}
SMALL_SETTINGS = dict(horizon=1.0, intervals=100, xhat_max=1e-4)


@pytest.fixture(scope="module")
def small_scene():
    return load_scene("paper-nominal").with_overrides(SMALL)


@pytest.fixture(scope="module")
def small_result(small_scene):
    return optimize_damping(small_scene, DesignSettings(**SMALL_SETTINGS))


@pytest.mark.parametrize("N, effects", [(1, ("transverse", "damping")), (2, ("transverse", "damping")),
                                        (6, ("transverse", "damping")), (2, ("damping",)),
                                        (2, ("transverse", "damping", "contact", "gravity"))])
def test_uniform_per_half_cell_damping_equals_build_model(N, effects):
    ref = build_model(N, effects)
    des = build_design_model(N, effects)
    assert des.param_names == ref.param_names and des.quad_names == ref.quad_names
    scene = load_scene("paper-nominal").with_overrides({"N": N})
    p = np.array(scene.params.values_for(ref.param_names))
    c0 = p[ref.param_names.index("c0")]
    rng = np.random.default_rng(N)
    ode = ref.ode()
    n = ref.n_dof
    for _ in range(5):
        x = np.concatenate([rng.uniform(-1.5, 1.5, n), rng.normal(0.0, 5.0, n), rng.normal(0.0, 1.0, len(ref.quad_names))])
        a = np.array(ode(x, p, np.zeros(len(ref.input_names)))).ravel()
        b = np.array(des.functions["ode_full"](x, p, np.full(2 * N, c0))).ravel()
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a))


def test_per_half_cell_damping_is_local():
    """c0_i acts on half-cell i only: d(theta_j'')/d(c0_i) at rest-but-moving-only-in-i is zero for the
    damping force of the other cells (the generalized force -C_ii theta_i' is diagonal)."""
    N = 2
    des = build_design_model(N)
    scene = load_scene("paper-nominal").with_overrides({"N": N})
    p = np.array(scene.params.values_for(des.param_names))
    q = np.full(4, 1.2)
    qd = np.array([0.0, 3.0, 0.0, 0.0])  # only half-cell 2 moves
    f0 = np.array(des.functions["force"](q, qd, p, np.zeros(4))).ravel()
    for i in range(4):
        c = np.zeros(4)
        c[i] = 0.01
        df = np.array(des.functions["force"](q, qd, p, c)).ravel() - f0
        if i == 1:
            assert df[1] < 0 and np.allclose(np.delete(df, 1), 0.0, atol=1e-15)
        else:
            assert np.allclose(df, 0.0, atol=1e-15)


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
    from casadi_model.design import objective_curve

    r = small_result
    s = DesignSettings(**SMALL_SETTINGS)
    cs = r.c0 * np.array([0.9, 0.97, 1.0, 1.03, 1.1])
    curve = objective_curve(small_scene, cs, s)
    J = [row["objective"] for row in curve]
    feasible = [row["overshoot_x"] <= 1e-4 + 1e-7 for row in curve]
    assert all(J[2] <= j + 1e-9 * abs(j) for j, ok in zip(J, feasible) if ok)


@pytest.mark.slow
def test_per_half_cell_small_problem(small_scene):
    s = DesignSettings(**SMALL_SETTINGS, per_half_cell=True, budget=0.004)
    r = optimize_damping(small_scene, s)
    assert r.status == "Solve_Succeeded"
    assert r.c.shape == (2,) and np.all(r.c >= s.c_min - 1e-12) and np.all(r.c <= s.c_max + 1e-12)
    assert r.c.sum() <= 2 * 0.004 * (1 + 1e-6)
    assert r.objective <= r.objective_start + 1e-9
    # verification of a non-uniform optimum by an independent integration of the design model
    t, x, y = simulate_design(small_scene, r.c, t_end=2.0)
    k = np.round(r.t[1:] / 1e-3).astype(int)
    assert np.max(np.abs(x[k] - r.tip_x[1:])) < 1e-6


def test_cli_prints_c0(capsys):
    rc = main(["optimize-damping", "--set", "N=1", "--horizon", "1", "--intervals", "100", "--set", "t_end=2"])
    out = capsys.readouterr().out
    assert rc == 0
    lines = [ln for ln in out.splitlines() if ln.startswith("c0 = ")]
    assert len(lines) == 1 and lines[0].endswith(" N s/rad")
    assert float(lines[0].split()[2]) > 0
    assert "Solve_Succeeded" in out and "Ts,x" in out


@pytest.mark.slow
def test_cli_per_half_cell_json(capsys):
    import json

    rc = main(["optimize-damping", "--per-half-cell", "--set", "N=1", "--set", "t_end=2", "--horizon", "1",
               "--intervals", "50", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["status"] == "Solve_Succeeded" and len(doc["c"]) == 2
    assert doc["settling_after"]["how"] == "cvodes-design-model"


@pytest.mark.parametrize("argv, needle", [
    (["--xhat-max", "-0.001"], "xhat_max"),
    (["--c-max", "-1"], "c_max"),
    (["--budget", "0.01"], "per_half_cell"),
    (["--horizon", "0"], "horizon"),
    (["--xhat-max", "abc"], "--xhat-max"),
    (["--sweep", "1:2"], "--sweep"),
    (["no-such-scene"], "no scene `no-such-scene`"),
    (["--set", "c9=1"], "cannot set `c9`"),
])
def test_cli_bad_input_exits_2(capsys, argv, needle):
    rc = main(["optimize-damping", *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert "miura: error:" in err and needle in err


def test_design_rejects_effects_with_inputs():
    with pytest.raises(ValueError, match="inputs"):
        build_design_model(1, ("transverse", "damping", "tip_load"))
    with pytest.raises(ValueError, match="no `damping`"):
        build_design_model(1, ("transverse",))
    with pytest.raises(ValueError, match="unknown design setting"):
        DesignSettings.from_mapping({"horizn": 1.0})
