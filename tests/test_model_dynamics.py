"""Dynamics: stability threshold, energy conservation, the paper's nominal case, the rigid-folding
limit, and parity of the generated C with the symbolic model."""
import json
import math
import re
from dataclasses import replace

import numpy as np
import pytest

from casadi_model.codegen import build_library, model_key
from casadi_model.lagrangian import build_model
from miura_fmu.runtime.params import TubeParameters
from casadi_model.stability import critical_mu, energy_barrier, stationary_points
from miura_fmu.runtime import CompiledModel, SolverOptions
from miura_fmu.simulate import simulate

DEG = math.pi / 180


def test_bistability_threshold_n6():
    mu_c, th = critical_mu(TubeParameters(N=6))
    assert mu_c == pytest.approx(11.14, abs=0.01)
    assert -40 * DEG < th < -28 * DEG  # onset of the bulged-out well near -34 deg


def test_monostable_below_and_bistable_above_threshold():
    mins = lambda mu: [s for s in stationary_points(TubeParameters(mu=mu)) if s["kind"] == "min"]  # noqa: E731
    assert len(mins(11.0)) == 1
    assert len(mins(11.3)) == 2
    assert math.isnan(energy_barrier(TubeParameters(mu=5)))
    assert energy_barrier(TubeParameters(mu=40)) > 0


def test_energy_conserved_without_damping(nominal_scene):
    sc = replace(nominal_scene.with_overrides({"c0": 0.0, "t_end": 2.0}),
                 solver=SolverOptions("dopri5", rtol=1e-11, atol=1e-13))
    r = simulate(sc)
    assert r.success
    E = r.T + r.V
    rel = np.max(np.abs(E - E[0])) / abs(E[0])
    assert rel <= 1e-8, rel
    assert np.max(np.abs(r.E_dissipated)) == 0.0


def test_energy_balance_with_damping(nominal_result):
    assert nominal_result.energy_residual_relative < 1e-6
    assert nominal_result.E_dissipated[-1] > 0.9 * (nominal_result.V[0] - nominal_result.V[-1])


def test_paper_nominal(nominal_result):
    r = nominal_result
    assert r.success
    assert r.indexes["settling_time_x"] == pytest.approx(1.23, rel=0.02)
    assert r.indexes["settling_time_y"] == pytest.approx(0.75, rel=0.02)
    assert r.tip_x[-1] == pytest.approx(0.29931, abs=1e-5)
    folds = [e for e in r.events if e["kind"] == "fold_through"]
    assert [e["half_cell"] for e in folds] == [1]
    assert folds[0]["max_abs_theta"] == pytest.approx(106 * DEG, abs=1.5 * DEG)
    assert 0.07 < folds[0]["time_of_max"] < 0.11
    assert any("half-cell 1" in w and "fold-through" in w for w in r.warnings)


def test_rigid_folding_matches_stiff_creases(nominal_scene):
    stiff = replace(nominal_scene.with_overrides({"lambda": 2e8}), solver=SolverOptions("rodas4", rtol=1e-5, atol=1e-8))
    full = simulate(stiff)
    rigid = simulate(replace(nominal_scene, effects=("damping",)))
    assert full.success and rigid.success
    assert rigid.indexes["settling_time_x"] == pytest.approx(full.indexes["settling_time_x"], rel=0.01)
    assert rigid.indexes["settling_time_y"] == 0.0
    assert np.ptp(rigid.theta[-1]) == 0.0  # all half-cells alike
    assert full.stats["steps"] < 50_000


@pytest.mark.parametrize("N,effects", [(6, ("transverse", "damping")), (2, ("transverse",)), (3, ("damping",))])
def test_generated_c_agrees_with_symbolic_model(N, effects):
    model = build_model(N, effects)
    ode = model.ode()
    lib = CompiledModel.load(build_library(N, effects))
    inst = lib.instance()
    P = TubeParameters(N=N)
    p = np.array(P.values_for(lib.param_names))
    rng = np.random.default_rng(N)
    for _ in range(4):
        x = np.zeros(lib.n_state)
        x[:lib.n_dof] = rng.uniform(-85, 88, lib.n_dof) * DEG
        x[lib.n_dof:2 * lib.n_dof] = rng.normal(scale=3.0, size=lib.n_dof)
        ref = np.array(ode(x, p, [])).ravel()
        got = inst.rhs(x, p)
        assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref))
        import casadi as ca

        xs = ca.MX.sym("x", lib.n_state)
        Jf = ca.Function("J", [xs], [ca.jacobian(ode(xs, p, []), xs)])
        Jref = np.array(Jf(x))
        Jgot = inst.jacobian(x, p)
        assert np.max(np.abs(Jgot - Jref)) <= 1e-12 * np.max(np.abs(Jref))
        yref = np.array(model.functions["outputs"](x[:lib.n_dof], x[lib.n_dof:2 * lib.n_dof], p, [])).ravel()
        assert np.max(np.abs(inst.outputs(x, p) - yref)) <= 1e-12 * np.max(np.abs(yref))
        # the kinematic outputs alone (what the FMU evaluates when only they are read): the same bits
        assert np.array_equal(inst.kinematics(x, p), inst.outputs(x, p)[:lib.n_kin]) and lib.n_kin == 8 * N


def test_code_cache_by_content_hash(tmp_path, monkeypatch):
    monkeypatch.setenv("MIURA_CACHE_DIR", str(tmp_path))
    assert model_key(2, ("transverse",)) != model_key(3, ("transverse",))
    assert model_key(2, ("transverse",)) != model_key(2, ("transverse", "damping"))
    e1 = build_library(1, ("damping",))
    meta = json.loads((e1 / "meta.json").read_text())
    mtime = (e1 / "libmiura.so").stat().st_mtime_ns
    e2 = build_library(1, ("damping",))
    assert e2 == e1 and (e2 / "libmiura.so").stat().st_mtime_ns == mtime
    assert meta["key"] == e1.name and meta["N"] == 1 and meta["n_dof"] == 1


def test_cache_entry_compiles_wherever_it_is(tmp_path, monkeypatch):
    """A cache entry names no path of the checkout that built it: moved elsewhere (as a cache outlives a
    checkout), its glue.c still compiles with nothing but the entry on the include path."""
    import shutil
    import subprocess

    monkeypatch.setenv("MIURA_CACHE_DIR", str(tmp_path / "cache"))
    entry = build_library(1, ("damping",))
    moved = shutil.copytree(entry, tmp_path / "elsewhere")
    for f in list(moved.glob("*.c")) + list(moved.glob("*.h")):
        local = re.findall(r'^\s*#\s*include\s*"([^"]+)"', f.read_text(), re.M)
        assert all("/" not in name and (moved / name).exists() for name in local), (f, local)
    subprocess.run(["cc", "-fsyntax-only", "-Wall", "-Wextra", "-Werror", f"-I{moved}", str(moved / "glue.c")],
                   check=True, cwd=tmp_path)


def test_fmu_products_only_in_the_fmu_library(tmp_path, monkeypatch):
    """The in-process library leaves out the FMU's products (their stubs return 5); the FMU's has them compiled."""
    import ctypes

    from casadi_model.codegen import FMU_ONLY

    monkeypatch.setenv("MIURA_CACHE_DIR", str(tmp_path / "cache"))
    lazy, full = build_library(1, ("damping",)), build_library(1, ("damping",), jacobian=True)
    for key in FMU_ONLY:
        assert not (lazy / f"unit_{key}.c").exists() and (full / f"unit_{key}.c").exists(), key
        assert f"int mz_{key}(" in (lazy / "glue.c").read_text()
    fn = getattr(ctypes.CDLL(str(lazy / "libmiura.so")), "mz_jtimes", None)
    if fn is not None:  # (hidden where the library keeps its generated functions to itself)
        assert fn(None, None, None, None, 0) == 5


def test_generated_code_stays_lean():
    """Code size grows at most linearly in N for everything but the dense mass matrix."""
    s = {}
    for N in (2, 4, 8):
        m = build_model(N)
        s[N] = {k: m.functions[k].n_instructions() for k in ("force", "jac_column", "mass")}
    for k in ("force", "jac_column"):
        assert s[8][k] / s[4][k] < 2.3 and s[4][k] / s[2][k] < 2.3
    assert s[8]["mass"] / s[4]["mass"] < 4.6


@pytest.mark.parametrize("method,opts", [("rk4", {"h": 1e-4}), ("rodas4", {"rtol": 1e-7, "atol": 1e-9})])
def test_methods_agree_on_nominal(nominal_scene, nominal_result, method, opts):
    r = simulate(replace(nominal_scene, t_end=1.5), options=SolverOptions(method, **opts))
    k = r.t.size
    assert r.success
    assert np.max(np.abs(r.tip_x - nominal_result.tip_x[:k])) < 2e-6
    assert np.max(np.abs(r.tip_y - nominal_result.tip_y[:k])) < 2e-6
    assert r.stats["rhs_evaluations"] > 0 and r.stats["steps"] > 0


def test_rk4_converges_at_fourth_order(nominal_scene):
    """Slope of log(error) against log(h) for the paper's RK4, against a tight RODAS4 reference."""
    sc = replace(nominal_scene, t_end=0.2, dt_out=0.01)
    ref = simulate(sc, options=SolverOptions("dopri5", rtol=1e-13, atol=1e-15))
    hs = [8e-4, 4e-4, 2e-4]
    errs = []
    for h in hs:
        r = simulate(sc, options=SolverOptions("rk4", h=h))
        errs.append(np.max(np.abs(r.theta - ref.theta)))
    slopes = np.diff(np.log(errs)) / np.diff(np.log(hs))
    assert np.all(slopes > 3.6) and np.all(slopes < 4.6), (errs, slopes)


def test_adaptive_error_follows_tolerance(nominal_scene):
    """Tip error of DOPRI5 and RODAS4 shrinks with the tolerance (and stays within a few 1e3 tol)."""
    sc = replace(nominal_scene, t_end=0.5)
    ref = simulate(sc, options=SolverOptions("dopri5", rtol=1e-13, atol=1e-15))
    for method in ("dopri5", "rodas4"):
        e = []
        for tol in (1e-5, 1e-7, 1e-9):
            r = simulate(sc, options=SolverOptions(method, rtol=tol, atol=tol * 1e-2))
            e.append(np.max(np.abs(r.tip_x - ref.tip_x)))
            assert e[-1] < 3e3 * tol * 0.3, (method, tol, e[-1])
        assert e[0] > e[1] > e[2], (method, e)


def test_energy_conserved_through_bulged_out_fold_through():
    """The bulged-out tube folds half-cell 1 through -90 deg; without damping T + V is conserved."""
    from miura_fmu.scenes import load_scene

    sc = replace(load_scene("paper-bulged-out").with_overrides({"c0": 0.0, "t_end": 1.0}),
                 solver=SolverOptions("dopri5", rtol=1e-11, atol=1e-13))
    r = simulate(sc)
    assert r.success
    assert any(e["kind"] == "fold_through" and e["half_cell"] == 1 for e in r.events)
    assert r.theta[:, 0].min() < -95 * DEG
    E = r.T + r.V
    assert np.max(np.abs(E - E[0])) / abs(E[0]) <= 1e-8
