"""Optimal crease damping and co-design by nonlinear programming (CasADi + IPOPT over compiled code).

Problem. Released from the scene's initial state, the free end (vertex (2N,1)) should settle fast
in x without overshooting too much. With the final equilibrium (x_f, y_f) of the tip (a minimum of
V: it does not depend on the damping, but it does on k, mu and lambda) and the paper's error bands
e_x = 2.5 mm, e_y = 0.5 mm (`reference.BAND_X`, `BAND_Y`), over a horizon [0, t_h]::

    minimize    J(d) = int_0^t_h  t [ (x_tip - x_f)^2 / e_x^2 + (y_tip - y_f)^2 / e_y^2 ] dt    (s^2)
    over        d: c0 (one number, or c0_1 .. c0_2N, one per half-cell), and optionally k, mu, lambda
    subject to  M(q) q'' = f(q, q', p(d))                 (lagrangian.build_model, per-half-cell damping)
                KS_k( x_tip(t_k) - x_f ) <= x_hat_max     (optional overshoot limit, t_k = k t_h / K)
                lo <= d <= hi,  sum_i c0_i <= 2N c_budget (optional budget)

The time weight t makes early transients cheap and late errors expensive: J is an integral version
of "settle soon". The damping is the `damping` effect of the model itself, built with one c0 per
half-cell (``build_model(N, effects, per_half_cell=("c0",))``): the same equations of motion that
`simulate` and the FMU run with ``c0 = [c0_1, ..., c0_2N]``, so every optimum is checked by them.

The K overshoot rows are aggregated into one smooth maximum (Kreisselmeier-Steinhauser)::

    KS(g) = m + s ln sum_k exp((g_k - m) / s),   m = max_k g_k,   s = `ks_resolution` (m)

with max_k g_k <= KS <= max_k g_k + s ln K: a conservative limit (by at most s ln K, 11 um at the
defaults), and one constraint row instead of K, whatever the number of design variables. Entries
more than 40 s below the limit count as that floor (`design_problem.ks_max`): they cannot reach it,
and their zero derivative spares the adjoint a restart at their grid times.

Transcription: single shooting. By default (`DesignSettings.solver` "auto" -> "cvodes") CVODES (BDF)
integrates the model's equations of motion in compiled C over the generated functions
(`trajectory.CompiledTrajectory`, ``csrc/design_cvodes.c``): dense Newton matrices from the compiled
Jacobian, J a quadrature, the states on the overshoot grid; IPOPT gets gradients from CVODES's adjoint
module in the same C (one backward problem per output of J and the limits, the products with the
right-hand side's generated reverse derivative), and CasADi chains them through the rest of the problem
(the rest state, the tip on the grid, KS). "casadi" runs CVODES through CasADi instead (the former path,
about 5x slower per design), "dopri5" an explicit Dormand-Prince run with its discrete adjoint. The
Hessian is IPOPT's limited-memory approximation. The scenarios of a robust design run on separate cores
(`scenarios.Scenarios`, `DesignSettings.workers`). Measured alternatives are in docs/damping-design.md.
"""
from __future__ import annotations

import sys
import time
from dataclasses import replace

import casadi as ca
import numpy as np

from .scenarios import Scenarios, default_workers
from .problem import DampingProblem, ScalarOutputs, design_model, equilibrium, ks_max, problem_for_scene
from .settings import DEFAULT_BOUNDS, VARIABLES, DesignResult, DesignSettings
from ...reference import BAND_X, BAND_Y

#: further IPOPT options: the constraint (mm) is met to 1e-6 mm; a simulation-based J is noisy at the level of
#: the integration tolerance, so IPOPT also stops ("acceptable") once J changes by < 1e-4 relative (the accuracy the
#: design's J is checked to) over 3 iterations, with the limit rows met to their resolution (`acceptable_violation`)
#: and the scaled error below 3; a limited-memory history of 30 pairs, more than N = 12's 24 variables. Near an
#: optimum IPOPT's iterates jump over the sharp KS aggregate by about 1e-3 mm, and 5 acceptable iterations in a row
#: came seldom. The path moves chaotically with these options; the measured alternatives are in
#: docs/damping-design.md.
IPOPT_OPTIONS: dict = {"constr_viol_tol": 1e-6, "acceptable_tol": 3.0, "acceptable_iter": 3,
                       "acceptable_obj_change_tol": 1e-4, "limited_memory_max_history": 30}


def acceptable_violation(s: DesignSettings) -> float:
    """IPOPT's acceptable constraint violation: the resolution of the limit rows, in their units (the overshoot's
    KS aggregate resolves the grid maximum to `ks_resolution`, its rows are in mm; the base force's to
    `force_resolution`, in N); 1e-4 without either."""
    res = ([s.ks_resolution * 1e3] if s.xhat_max is not None else []) + \
        ([s.force_resolution] if s.base_force_max is not None else [])
    return min(res) if res else 1e-4


#: how each `DesignSettings.solver` integrates and differentiates (the result's stats say it)
TRANSCRIPTION = {
    "cvodes": "CVODES in compiled C over the generated functions, its adjoint module for the gradients",
    "casadi": "CVODES through CasADi over the compiled ode and its Jacobian, adjoint sensitivities",
    "dopri5": "compiled Dormand-Prince over the generated functions, its discrete adjoint for the gradients",
}


class _Cached:
    """The problem's scalar outputs (J_i and the limits of every scenario) for IPOPT with a one-point
    cache: IPOPT asks for f and g, and for grad f and jac g, at the same point; each pair then costs
    one integration per scenario (a forward pass; a forward and an adjoint pass for the derivatives),
    by `scenarios.Scenarios` (spread over worker processes when it has them). Calling it with the MX
    variables gives those outputs as a CasADi function (`ScalarOutputs`)."""

    def __init__(self, name: str, n: int, evaluator: Scenarios, counts: dict):
        self.evaluator, self.counts = evaluator, counts
        self._x = self._y = self._jx = self._j = None
        m = evaluator.S * (1 + evaluator.L)
        self.function = ScalarOutputs(name, n, m, self.values, self.jacobian_at)

    def __call__(self, w):
        return self.function(w)

    def values(self, w):
        w = np.array(w).ravel()
        if self._x is None or not np.array_equal(w, self._x):
            t0 = time.perf_counter()
            self._y, self._x = self.evaluator.values(w), w.copy()
            self.counts["integrations"] += 1
            self.counts["integration_seconds"] += time.perf_counter() - t0
        return self._y

    def jacobian_at(self, w):
        w = np.array(w).ravel()
        if self._jx is None or not np.array_equal(w, self._jx):
            self.values(w)
            t0 = time.perf_counter()
            self._j, self._jx = self.evaluator.jacobian(w), w.copy()
            self.counts["gradients"] += 1
            self.counts["gradient_seconds"] += time.perf_counter() - t0
        return self._j


def scenario_scenes(scene, settings: DesignSettings) -> list:
    """The scene of every scenario (`settings.scenarios`, overrides of the scene), or [scene]."""
    if not settings.scenarios:
        return [scene]
    out = []
    for sc in settings.scenarios:
        values = dict(sc)
        if "N" in values:
            raise ValueError(f"--scenario {sc!r}: a scenario cannot change `N` (the design variables are per half-cell)")
        for name in values:
            if name in settings.vary:
                raise ValueError(f"--scenario {sc!r}: `{name}` is a design variable (--vary {name}); "
                                 "a scenario varies what the design does not choose")
        out.append(scene.with_overrides(values))
    return out


class DesignNLP:
    """The NLP over the scaled design variables w (and the epigraph variable tau of a worst case)."""

    def __init__(self, probs: list[DampingProblem], s: DesignSettings, workers: int = 1):
        self.probs, self.s = probs, s
        #: the worst case's unit of tau (the start's worst J; an NLP parameter): IPOPT's absolute tolerances
        #: on tau and on the rows J_i / J_ref - tau are then relative ones
        self.J_ref = ca.MX.sym("J_ref")
        first = probs[0]
        w = first.w
        self.counts = {"integrations": 0, "gradients": 0, "integration_seconds": 0.0, "gradient_seconds": 0.0}
        #: one problem per scenario, the same w layout; the scenarios on `workers` cores
        self.scenarios = Scenarios(probs, workers)
        self.callback = _Cached("design_fg", w.numel(), self.scenarios, self.counts)
        S, L = len(probs), len(first.limits)
        vals = self.callback(w)
        vals = list(vals) if isinstance(vals, (list, tuple)) else [vals]
        Js = vals[:S]
        g, lbg, ubg = [], [], []
        x = w
        if S == 1:
            f = Js[0]
        elif s.robust == "mean":
            f = sum(Js) / S
        else:  # worst case: min tau s.t. J_i <= tau, tau in units of the start's worst J (a parameter J_ref)
            tau = ca.MX.sym("tau")
            x = ca.vertcat(w, tau)
            # the objective in J's units (s^2), as a single design's and the mean's: IPOPT's barrier term, filter
            # and dual tolerances then weigh it against the limit rows as they do there. With tau alone, J_ref
            # (about 55) times smaller, the robust design over lambda = 2e3, 2e5 took 56 iterations, 34 with it
            # (docs/damping-design.md)
            f = self.J_ref * tau
            for J in Js:
                g.append(J / self.J_ref - tau)
                lbg.append(-np.inf)
                ubg.append(0.0)
        # limits per scenario; the overshoot in mm (IPOPT's absolute constraint tolerances are 1e-4 or larger)
        self.limit_rows = []
        for i in range(S):
            for j, (name, _, ub) in enumerate(first.limits):
                if ub is None:
                    continue
                scale = 1e3 if name == "overshoot" else 1.0
                g.append(vals[S + i * L + j] * scale)
                lbg.append(-np.inf)
                ubg.append(ub * scale)
                self.limit_rows.append((i, name))
        if s.budget is not None:
            g.append(ca.sum1(w[:first.n_c] * 0.01))
            lbg.append(-np.inf)
            ubg.append(first.model.n_half_cells * s.budget)
        self.epigraph = S > 1 and s.robust == "worst"
        self.nlp = {"x": x, "f": f, "g": ca.vertcat(*g) if g else ca.MX(0, 1), "p": self.J_ref}
        lo_c, hi_c = s.bounds_of("c0")
        sc = first.scale[first.n_c:]
        self.lbx = np.array([lo_c / 0.01] * first.n_c + [s.bounds_of(v)[0] / k for v, k in zip(first.others, sc)]
                            + ([-np.inf] if self.epigraph else []))
        self.ubx = np.array([hi_c / 0.01] * first.n_c + [s.bounds_of(v)[1] / k for v, k in zip(first.others, sc)]
                            + ([np.inf] if self.epigraph else []))
        self.lbg, self.ubg = np.array(lbg, float), np.array(ubg, float)

    def objective(self, w) -> tuple[float, list[float], list[float]]:
        """(combined objective, J_i, overshoot KS_i) at w."""
        vals = self.callback.values(w)
        S, L = len(self.probs), len(self.probs[0].limits)
        Js = vals[:S]
        ks = [vals[S + i * L] for i in range(S)]
        comb = float(np.mean(Js)) if self.s.robust == "mean" else float(np.max(Js))
        return comb, list(Js), ks

    def limit_values(self, w) -> dict:
        """{limit name: its worst value over the scenarios} at w (frequency as f_1, Hz)."""
        vals = self.callback.values(w)
        S, L = len(self.probs), len(self.probs[0].limits)
        out = {}
        for j, (name, _, _) in enumerate(self.probs[0].limits):
            v = [vals[S + i * L + j] for i in range(S)]
            out[name] = -max(v) if name == "frequency" else max(v)
        return out


def _active(prob: DampingProblem, w, lbx, ubx, limits: dict, s: DesignSettings, rtol: float = 1e-4) -> list[str]:
    names = ([f"c0[{i}]" for i in range(1, prob.n_c + 1)] if prob.n_c > 1 else ["c0"]) + prob.others
    act = []
    for nm, v, lo, hi in zip(names, w, lbx, ubx):
        if abs(v - lo) <= rtol * max(abs(lo), 1e-12):
            act.append(f"{nm} at its lower bound")
        elif abs(v - hi) <= rtol * max(abs(hi), 1e-12):
            act.append(f"{nm} at its upper bound")
    if s.xhat_max is not None and limits["overshoot"] >= s.xhat_max - max(1e-3 * s.xhat_max, 1e-8):
        act.append("overshoot limit")
    if s.base_force_max is not None and limits["base force"] >= s.base_force_max * (1 - 1e-3):
        act.append("base force limit")
    if s.frequency_min is not None and limits["frequency"] <= s.frequency_min * (1 + 1e-3):
        act.append("frequency limit")
    if s.budget is not None and np.sum(prob.c_of(w)) >= 2 * prob.model.N * s.budget * (1 - 1e-5):
        act.append("budget")
    return act


class IterationLog(ca.Callback):
    """IPOPT's iterations on stderr, one line each: the objective, the constraint violation (the largest
    excess over the bounds of g and x) and the step (the largest change of a variable), with the time;
    IPOPT calls it through nlpsol's ``iteration_callback``."""

    def __init__(self, name: str, nx: int, ng: int, bounds, stream=None):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.bounds = nx, ng, bounds
        self.stream = stream or sys.stderr
        self.k, self.t0, self.x = 0, time.perf_counter(), None
        self.construct(name, {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        size = {"x": self.nx, "lam_x": self.nx, "g": self.ng, "lam_g": self.ng, "f": 1}.get(n, 0)
        return ca.Sparsity.dense(size, 1)

    def eval(self, args):
        x, f, g = (np.array(args[ca.nlpsol_out().index(n)], dtype=float).ravel() for n in ("x", "f", "g"))
        lbx, ubx, lbg, ubg = self.bounds
        viol = max([0.0, *(lbg - g), *(g - ubg), *(lbx - x), *(x - ubx)]) if g.size or x.size else 0.0
        step = float(np.max(np.abs(x - self.x))) if self.x is not None else 0.0
        self.x = x
        print(f"design: iteration {self.k:3d}  objective {float(f[0]):.6g}  constraint violation "
              f"{viol:.2e}  step {step:.2e}  ({time.perf_counter() - self.t0:.1f} s)", file=self.stream, flush=True)
        self.k += 1
        return [ca.DM(0)]


def optimize_damping(scene, settings: DesignSettings | None = None, q_final_guess=None,
                     progress: bool = False) -> DesignResult:
    """Solve the design problem of ``scene`` with IPOPT (see the module doc).

    ``q_final_guess``: where to look for the settled state (default: the initial angles); a
    simulation's final theta is the safe choice when several equilibria exist. With
    ``settings.scenarios`` the objective is the worst case (or mean) over the scenarios, and the
    overshoot limit holds in each. ``progress``: each IPOPT iteration on stderr (`IterationLog`).
    """
    s = settings or DesignSettings()
    t0 = time.perf_counter()
    probs = [problem_for_scene(sc, s, q_final_guess) for sc in scenario_scenes(scene, s)]
    workers = s.workers if s.workers is not None else default_workers(len(probs))
    nlp = DesignNLP(probs, s, workers)
    try:
        return _solve(nlp, s, t0, progress)
    finally:
        nlp.scenarios.close()


def _solve(nlp: DesignNLP, s: DesignSettings, t0: float, progress: bool) -> DesignResult:
    """`optimize_damping` on its NLP: the start, IPOPT, the result."""
    probs = nlp.probs
    prob = probs[0]
    # start: a coarse sweep of the objective over uniform c0 (feasible points first), unless given
    sweep = []
    lo_c, hi_c = s.bounds_of("c0")
    if s.c0_start is None:
        for c0 in s.start_grid:
            if not lo_c <= c0 <= hi_c:
                continue
            try:
                comb, _, ks = nlp.objective(prob.w_of(c0))
            except RuntimeError:
                comb, ks = float("inf"), [float("inf")]
            sweep.append((float(c0), comb, max(ks)))
        if not sweep:
            raise ValueError(f"no value of `start_grid` lies in the bounds of c0 [{lo_c}, {hi_c}]")
        feas = [r for r in sweep if s.xhat_max is None or r[2] <= s.xhat_max]
        c0s = min(feas or sweep, key=lambda r: r[1])[0]
    else:
        c0s = float(s.c0_start)
    if s.budget is not None and c0s > s.budget:
        c0s = float(s.budget)
    w0 = prob.w_of(c0s)
    try:
        comb0, J0s, _ = nlp.objective(w0)
    except RuntimeError as e:
        raise ValueError(f"the start c0 = {c0s:g} N s/rad does not simulate: {e}") from None
    if not np.isfinite(comb0):
        raise ValueError(f"the start c0 = {c0s:g} N s/rad does not simulate (non-finite objective)")
    x0 = np.concatenate([w0, [1.001]]) if nlp.epigraph else w0  # tau in units of comb0 (nlp.J_ref)
    opts = {"ipopt": {"print_level": s.print_level, "tol": s.tol, "max_iter": s.max_iter,
                      "hessian_approximation": s.hessian, "sb": "yes", **IPOPT_OPTIONS,
                      "acceptable_constr_viol_tol": acceptable_violation(s)},
            "print_time": False}
    log = None
    if progress:
        log = IterationLog("iterations", x0.size, nlp.lbg.size, (nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg))
        opts["iteration_callback"] = log
    solver = ca.nlpsol("damping_design", "ipopt", nlp.nlp, opts)
    setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    sol = solver(x0=x0, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg, p=comb0)
    wall = time.perf_counter() - t1
    st = solver.stats()
    w = np.array(sol["x"]).ravel()[:w0.size]
    c, others = prob.c_of(w), prob.others_of(w)
    comb, Js, ks = nlp.objective(w)
    ev = prob.evaluate(c, others)
    work = nlp.scenarios.work()  # each scenario's compiled runs' counts, from the process that ran it
    stats = {"n_variables": int(w0.size), "n_constraints": int(nlp.lbg.size),
             "n_eval_f": int(st.get("n_call_nlp_f", 0)), "n_eval_grad_f": int(st.get("n_call_nlp_grad_f", 0)),
             "n_eval_jac_g": int(st.get("n_call_nlp_jac_g", 0)),
             **{k: nlp.counts[k] for k in ("integrations", "gradients", "integration_seconds", "gradient_seconds")},
             "intervals": s.intervals, "ks_overshoot": max(ks), "scenarios": len(probs),
             "limits": nlp.limit_values(w), "base_force_peak_grid": ev["base_force_peak"],
             "scenario_objectives": Js, "scenario_ks_overshoot": ks,
             "transcription": "single shooting (" + TRANSCRIPTION[prob.solver] + ")", "solver": prob.solver,
             **({"work": {k: sum(wk[k] for wk in work) for k in work[0]}} if work[0] else {}),
             "workers": nlp.scenarios.workers,
             "hessian": s.hessian}
    return DesignResult(
        c=c, c_start=prob.c_of(w0), objective=comb, objective_start=comb0,
        status=str(st.get("return_status", "unknown")), success=bool(st.get("success", False)),
        iterations=int(st.get("iter_count", -1)), wall_time=wall, setup_time=setup,
        x_final=ev["x_final"], y_final=ev["y_final"], overshoot_x=ev["overshoot_x"], settings=s,
        start_sweep=sweep, stats=stats, t=prob.t, tip_x=ev["tip_x"], tip_y=ev["tip_y"], values=others,
        active=_active(prob, w, nlp.lbx, nlp.ubx, nlp.limit_values(w), s))


def objective_curve(scene, c0_values, settings: DesignSettings | None = None, q_final_guess=None) -> list[dict]:
    """J and the grid overshoot for uniform c0 values (the NLP's own discretization)."""
    s = settings or DesignSettings()
    prob = problem_for_scene(scene, replace(s, per_half_cell=False, budget=None, vary=("c0",), bounds=(),
                                            scenarios=()), q_final_guess)
    out = []
    for c0 in c0_values:
        ev = prob.evaluate(float(c0))
        out.append({"c0": float(c0), "objective": ev["objective"], "overshoot_x": ev["overshoot_x"]})
    return out


__all__ = ["design_model", "equilibrium", "DesignSettings", "DesignResult", "DampingProblem", "problem_for_scene",
           "optimize_damping", "objective_curve", "ks_max", "VARIABLES", "DEFAULT_BOUNDS", "BAND_X", "BAND_Y"]
