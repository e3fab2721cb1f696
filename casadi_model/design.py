"""Optimal crease damping by nonlinear programming (CasADi + IPOPT).

Problem. Released from the scene's initial state, the free end (vertex (2N,1)) should settle fast
in x without overshooting too much. With the final equilibrium (x_f, y_f) of the tip (it does not
depend on the damping: it is a minimum of V alone) and the paper's error bands e_x = 2.5 mm,
e_y = 0.5 mm, over a horizon [0, t_h]::

    minimize    J(c) = int_0^t_h  t [ (x_tip - x_f)^2 / e_x^2 + (y_tip - y_f)^2 / e_y^2 ] dt    (s^2)
    over        c = c0 (one number), or c = (c0_1, ..., c0_2N), one per half-cell
    subject to  M(q) q'' = f(q, q', c)                      (the model's equations of motion)
                x_tip(t_k) - x_f <= x_hat_max  at every grid time t_k      (optional overshoot limit)
                c_min <= c0_i <= c_max,  sum_i c0_i <= 2N c_budget          (optional budget)

The time weight t makes early transients cheap and late errors expensive: J is an integral version
of "settle soon". The damping enters through the Rayleigh function of S1-S5 with one coefficient per
half-cell::

    R = 1/2 sum_i c0_i C1(theta_i) theta_i'^2,   C1 = C_ii / c0       (damping.damping_coefficient)

With every c0_i = c0 this is exactly the `damping` effect; `tests/test_design.py` checks that these
dynamics equal `lagrangian.build_model(N).ode()` to 1e-12. T, V and the other effects' terms are
built from the same building blocks (kinematics, energy, effects) as `lagrangian.build_model`.

Transcription (see docs/damping-design.md): single shooting with CVODES. The decision variables are
c alone (1 or 2N numbers); one CVODES integration (BDF, rtol 1e-8) over the horizon returns the
states at the K grid times t_k = k t_h / K and J as a quadrature; IPOPT gets the derivatives by
CVODES forward sensitivities (one direction per variable), with a limited-memory Hessian. The
damping itself makes the model stiff (an eigenvalue near -4.9e3 1/s at c0 = 0.0225 N s/rad, -2.2e4
at 0.1), which rules out explicit fixed-step integrators, and with no controls and a damped,
stable system the robustness of multiple shooting or collocation buys nothing while their
state variables and Jacobians cost much (measured in the docs).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields, replace

import casadi as ca
import numpy as np

from .damping import damping_coefficient
from .effects import EFFECTS, QUADRATURES, normalize_effects
from .energy import crease_energy
from .lagrangian import assemble, parameter_names

#: error bands of the paper (m)
BAND_X = 2.5e-3
BAND_Y = 0.5e-3
#: c0 scale of the decision variables (N s/rad): the NLP works with c0 / C_SCALE
C_SCALE = 1e-2
HESSIANS = ("exact", "limited-memory")


# ---------------------------------------------------------------------------------------------
# dynamics with one damping coefficient per half-cell
# ---------------------------------------------------------------------------------------------
@dataclass
class DesignModel:
    """The equations of motion with per-half-cell damping c (2N values, N s/rad).

    Functions (SX, dense):
        ode(x, p, c)      -> x' with x = (q, q') (no energy quadratures)
        ode_full(x, p, c) -> x' with x = (q, q', E...) in the state order of build_model
        tip(q, p)         -> (x_tip, y_tip) (m)
        V(q, p)           -> potential energy (J);  gradV(q, p) -> dV/dq
    ``p`` is the parameter vector of `lagrangian.build_model(N, effects)` (its entry c0 is unused).
    """

    N: int
    effects: tuple[str, ...]
    param_names: tuple[str, ...]
    quad_names: tuple[str, ...]
    n_dof: int
    functions: dict = field(default_factory=dict)

    @property
    def n_half_cells(self) -> int:
        return 2 * self.N


def build_design_model(N: int, effects=("transverse", "damping")) -> DesignModel:
    """Assemble T, V, R as `lagrangian.build_model` does, with c0 replaced by c0_i per half-cell."""
    if isinstance(N, bool) or not isinstance(N, int) or N < 1:
        raise ValueError(f"`N` = {N!r} is invalid: it must be a whole number >= 1")
    effects = normalize_effects(effects)
    if "damping" not in effects:
        raise ValueError(f"effects {list(effects)} have no `damping`: there is no damping to design; "
                         "turn the `damping` effect on")
    with_inputs = [e for e in effects if EFFECTS[e].inputs]
    if with_inputs:
        raise ValueError(f"effect(s) {', '.join(f'`{e}`' for e in with_inputs)} take time-varying inputs, "
                         "which the damping design does not handle; turn them off")
    active = [EFFECTS[e] for e in effects]
    pnames = parameter_names(effects)
    n2 = 2 * N
    ctx, psym, _, T = assemble(N, effects, pnames, [])
    q, qd, p, g, cells, xs, ys = ctx.q, ctx.qd, ctx.p, ctx.geometry, ctx.cells, ctx.xs, ctx.ys
    theta, theta_dot = ctx.theta, ctx.theta_dot
    n = q.numel()
    csym = ca.SX.sym("c", n2)
    V = crease_energy(cells, g, p["k"], p["mu"], p["theta0"])
    rayleigh: dict = {}
    for e in active:
        V = V + e.potential(ctx)
        if e.name == "damping":
            # the damping effect with c0 -> c0_i: R = 1/2 sum_i c0_i C1(theta_i) theta_i'^2
            Re = 0
            for i, (th, thd) in enumerate(zip(theta, theta_dot)):
                Re += 0.5 * csym[i] * damping_coefficient(th, g, 1.0) * thd * thd
            parts = {"E_dissipated": Re}
        else:
            parts = e.dissipation(ctx)
        for account, Re in parts.items():
            rayleigh[account] = rayleigh.get(account, 0) + Re
    V = ca.SX(V)
    R = ca.SX(sum(rayleigh.values()))
    dTdqd = ca.gradient(T, qd)
    M = ca.densify(ca.jacobian(dTdqd, qd))
    f = ca.densify(ca.gradient(T, q) - ca.jtimes(dTdqd, q, qd) - ca.gradient(V, q) - ca.gradient(R, qd))
    a = ca.solve(M, f)  # symbolic (SX) solve: n <= 2N is small, and it keeps the RHS one SX graph
    quad_names = [acc for acc in QUADRATURES if acc in rayleigh]
    P = ca.vertcat(*[2 * rayleigh[acc] for acc in quad_names])
    x = ca.vertcat(q, qd)
    xe = ca.SX.sym("E", len(quad_names))
    F = {
        "mass": ca.Function("design_mass", [q, psym], [M], ["q", "p"], ["M"]),
        "force": ca.Function("design_force", [q, qd, psym, csym], [f], ["q", "qd", "p", "c"], ["f"]),
        "ode": ca.Function("design_ode", [x, psym, csym], [ca.vertcat(qd, a)], ["x", "p", "c"], ["xdot"]),
        "ode_full": ca.Function("design_ode_full", [ca.vertcat(x, xe), psym, csym],
                                [ca.densify(ca.vertcat(qd, a, P))], ["x", "p", "c"], ["xdot"]),
        "tip": ca.Function("design_tip", [q, psym], [ca.vertcat(xs[-1], ys[-1])], ["q", "p"], ["tip"]),
        "V": ca.Function("design_V", [q, psym], [V], ["q", "p"], ["V"]),
        "gradV": ca.Function("design_gradV", [q, psym], [ca.densify(ca.gradient(V, q))], ["q", "p"], ["g"]),
    }
    return DesignModel(N=N, effects=effects, param_names=tuple(pnames), quad_names=tuple(quad_names),
                       n_dof=n, functions=F)


def equilibrium(model: DesignModel, p, q_guess) -> np.ndarray:
    """A stationary point of V near ``q_guess`` (Newton on dV/dq = 0); the settled state."""
    qs = ca.SX.sym("q", model.n_dof)
    gV = model.functions["gradV"](qs, ca.DM(p))
    rf = ca.rootfinder("equilibrium", "newton", ca.Function("gV", [qs], [gV]),
                       {"abstol": 1e-13, "max_iter": 50, "error_on_fail": False})
    q = np.array(rf(ca.DM(q_guess))).ravel()
    res = float(ca.norm_inf(model.functions["gradV"](q, p)))
    if not np.all(np.isfinite(q)) or res > 1e-9:
        raise RuntimeError(f"the equilibrium search did not converge (|dV/dq| = {res:.3g} from {list(q_guess)})")
    return q


# ---------------------------------------------------------------------------------------------
# settings and result
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DesignSettings:
    """Options of `optimize_damping` (SI units). Unknown names and bad values are errors.

    horizon        t_h (s) of the objective and constraints
    intervals      K: the overshoot limit holds at t_k = k horizon / K, k = 1..K
    rtol, atol     CVODES tolerances (states and sensitivities)
    per_half_cell  one c0 per half-cell (2N variables) instead of one c0
    xhat_max       overshoot limit x_tip(t_k) - x_f <= xhat_max (m), or None (no limit)
    c_min, c_max   bounds of every c0 (N s/rad)
    budget         mean damping bound: sum_i c0_i <= 2N budget (N s/rad), or None; per half-cell only
    c0_start       start value of c0 (uniform), or None: the best of a coarse sweep `start_grid`
    start_grid     c0 values (N s/rad) of the coarse sweep of J that picks the start
    hessian        "exact" or "limited-memory" (IPOPT's hessian_approximation)
    tol, max_iter  IPOPT tolerance and iteration limit;  print_level  IPOPT's (0 = silent)
    """

    horizon: float = 3.0
    intervals: int = 300
    rtol: float = 1e-8
    atol: float = 1e-10
    per_half_cell: bool = False
    xhat_max: float | None = None
    c_min: float = 1e-4
    c_max: float = 0.1
    budget: float | None = None
    c0_start: float | None = None
    start_grid: tuple = (0.005, 0.01, 0.015, 0.02, 0.025, 0.03, 0.04)
    hessian: str = "limited-memory"
    tol: float = 1e-6
    max_iter: int = 100
    print_level: int = 0

    def __post_init__(self):
        def positive(name, integer=False):
            v = getattr(self, name)
            ok = isinstance(v, int) if integer else isinstance(v, (int, float))
            if isinstance(v, bool) or not ok:
                kind = "a whole number" if integer else "a number"
                raise TypeError(f"`{name}` must be {kind}, got {type(v).__name__} {v!r}")
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"`{name}` = {v!r} is invalid: it must be a finite number > 0")

        for name in ("horizon", "c_max", "tol", "rtol", "atol"):
            positive(name)
        for name in ("intervals", "max_iter"):
            positive(name, integer=True)
        if not (isinstance(self.c_min, (int, float)) and math.isfinite(self.c_min) and 0 <= self.c_min < self.c_max):
            raise ValueError(f"`c_min` = {self.c_min!r} is invalid: it must satisfy 0 <= c_min < c_max = {self.c_max!r}")
        if self.xhat_max is not None:
            if not (isinstance(self.xhat_max, (int, float)) and math.isfinite(self.xhat_max) and self.xhat_max >= 0):
                raise ValueError(f"`xhat_max` = {self.xhat_max!r} is invalid: the overshoot bound must be a "
                                 "finite number of metres >= 0 (or None for no bound)")
        if self.budget is not None:
            if not (isinstance(self.budget, (int, float)) and math.isfinite(self.budget) and self.budget > self.c_min):
                raise ValueError(f"`budget` = {self.budget!r} is invalid: the mean damping bound must be a finite "
                                 f"number > c_min = {self.c_min!r} N s/rad (or None for no budget)")
            if not self.per_half_cell:
                raise ValueError("`budget` bounds the sum of per-half-cell coefficients: use it with `per_half_cell`")
        if self.c0_start is not None and not (isinstance(self.c0_start, (int, float))
                                              and self.c_min <= self.c0_start <= self.c_max):
            raise ValueError(f"`c0_start` = {self.c0_start!r} is invalid: it must lie in "
                             f"[c_min, c_max] = [{self.c_min!r}, {self.c_max!r}] N s/rad")
        if not self.start_grid or any(not (isinstance(v, (int, float)) and v > 0) for v in self.start_grid):
            raise ValueError(f"`start_grid` = {self.start_grid!r} is invalid: it must be c0 values > 0")
        if self.hessian not in HESSIANS:
            raise ValueError(f"`hessian` = {self.hessian!r} is invalid: use one of {', '.join(HESSIANS)}")

    @classmethod
    def from_mapping(cls, values: dict) -> "DesignSettings":
        known = [f.name for f in fields(cls)]
        for k in values:
            if k not in known:
                raise ValueError(f"unknown design setting `{k}`; known settings: {', '.join(known)}")
        return cls(**values)


@dataclass
class DesignResult:
    """The optimum and how it was found (SI units; c in N s/rad, one per half-cell)."""

    c: np.ndarray                 # (2N,) optimal c0_i (all equal unless per_half_cell)
    c_start: np.ndarray           # (2N,) start
    objective: float              # J at the optimum (s^2)
    objective_start: float        # J at the start
    status: str                   # IPOPT's return_status
    success: bool
    iterations: int
    wall_time: float              # s, IPOPT (function evaluations included)
    setup_time: float             # s, building the model and the NLP, equilibrium, start sweep
    x_final: float                # x_f, y_f of the tip (m)
    y_final: float
    overshoot_x: float            # max_k x_tip(t_k) - x_f at the optimum, on the NLP grid (m)
    settings: DesignSettings
    start_sweep: list = field(default_factory=list)   # [(c0, J, overshoot)] of the coarse sweep
    stats: dict = field(default_factory=dict)         # n_variables, n_constraints, evaluations
    t: np.ndarray | None = None   # NLP grid and the tip on it at the optimum
    tip_x: np.ndarray | None = None
    tip_y: np.ndarray | None = None

    @property
    def c0(self) -> float:
        """The scalar optimum (the mean of c when per half-cell)."""
        return float(np.mean(self.c))

    def summary(self) -> dict:
        s = self.settings
        out = {
            "c0": self.c0,
            "per_half_cell": s.per_half_cell,
            "status": self.status,
            "success": self.success,
            "iterations": self.iterations,
            "wall_time": self.wall_time,
            "setup_time": self.setup_time,
            "objective": self.objective,
            "objective_start": self.objective_start,
            "c0_start": float(np.mean(self.c_start)),
            "x_final": self.x_final,
            "y_final": self.y_final,
            "overshoot_x_grid": self.overshoot_x,
            "settings": {f.name: getattr(s, f.name) for f in fields(s)},
            "start_sweep": [{"c0": a, "objective": b, "overshoot_x": o} for a, b, o in self.start_sweep],
            "stats": self.stats,
        }
        if s.per_half_cell:
            out["c"] = [float(v) for v in self.c]
            out["c_start"] = [float(v) for v in self.c_start]
        return out


# ---------------------------------------------------------------------------------------------
# the NLP
# ---------------------------------------------------------------------------------------------
class DampingProblem:
    """The design problem of one tube and its initial state (see the module doc).

    ``p`` is the model parameter vector, ``x0`` = (q0, q0') the initial state.
    """

    def __init__(self, model: DesignModel, p, x0, settings: DesignSettings, q_final_guess=None):
        self.model, self.settings = model, settings
        self.p = np.asarray(p, dtype=float)
        self.x0 = np.asarray(x0, dtype=float)
        K, n = settings.intervals, model.n_dof
        self.t = np.linspace(0.0, settings.horizon, K + 1)
        qg = self.x0[:n] if q_final_guess is None else np.asarray(q_final_guess, dtype=float)
        self.q_final = equilibrium(model, self.p, qg)
        xf = np.array(model.functions["tip"](self.q_final, self.p)).ravel()
        self.x_final, self.y_final = float(xf[0]), float(xf[1])
        x = ca.SX.sym("x", 2 * n)
        c = ca.SX.sym("c", model.n_half_cells)
        t = ca.SX.sym("t")
        tip = model.functions["tip"](x[:n], ca.DM(self.p))
        ex, ey = tip[0] - self.x_final, tip[1] - self.y_final
        e = ex ** 2 / BAND_X ** 2 + ey ** 2 / BAND_Y ** 2
        self.node = ca.Function("node", [x], [ex, ey])
        dae = {"x": x, "p": c, "t": t, "ode": model.functions["ode"](x, ca.DM(self.p), c), "quad": t * e}
        self.integrator = ca.integrator(
            "tube", "cvodes", dae, 0.0, self.t[1:],
            {"reltol": settings.rtol, "abstol": settings.atol, "max_num_steps": 500000,
             "fsens_err_con": True})
        self.n_c = model.n_half_cells if settings.per_half_cell else 1
        z = ca.MX.sym("z", self.n_c)
        out = self.integrator(x0=ca.DM(self.x0), p=self.expand_c(z))
        exk, eyk = self.node.map(K)(out["xf"])
        self.J_expr, self.ex_expr, self.z = out["qf"][-1], exk, z
        self.trajectory = ca.Function("trajectory", [z], [out["qf"][-1], exk, eyk, out["xf"]])

    def expand_c(self, z):
        """Decision variables (scaled) -> c (2N, N s/rad)."""
        if self.n_c == 1:
            return ca.repmat(z * C_SCALE, self.model.n_half_cells, 1)
        return z * C_SCALE

    def evaluate(self, c) -> dict:
        """Objective J, the grid overshoot and the tip on the grid for damping ``c`` (scalar or 2N)."""
        c = np.broadcast_to(np.asarray(c, dtype=float), (self.model.n_half_cells,))
        z = c[:1] / C_SCALE if self.n_c == 1 else c / C_SCALE
        if self.n_c == 1 and np.ptp(c) > 0:
            raise ValueError("`c` must be uniform for a scalar design problem")
        J, exk, eyk, X = (np.array(v) for v in self.trajectory(z))
        exk, eyk = exk.ravel(), eyk.ravel()
        return {"objective": float(J.ravel()[0]), "overshoot_x": float(max(exk.max(), 0.0)),
                "tip_x": np.concatenate([[np.nan], exk + self.x_final]),
                "tip_y": np.concatenate([[np.nan], eyk + self.y_final]),
                "finite": bool(np.isfinite(J) and np.all(np.isfinite(X)))}

    def build(self):
        """(nlp dict, lbx, ubx, lbg, ubg) with x = c / C_SCALE."""
        s, m = self.settings, self.model
        g, lbg, ubg = [], [], []
        if s.xhat_max is not None:
            g.append(ca.vec(self.ex_expr))
            lbg += [-np.inf] * s.intervals
            ubg += [s.xhat_max] * s.intervals
        if s.budget is not None:
            g.append(ca.sum1(self.expand_c(self.z)))
            lbg.append(-np.inf)
            ubg.append(m.n_half_cells * s.budget)
        nlp = {"x": self.z, "f": self.J_expr, "g": ca.vertcat(*g) if g else ca.MX(0, 1)}
        lbx = np.full(self.n_c, s.c_min / C_SCALE)
        ubx = np.full(self.n_c, s.c_max / C_SCALE)
        return nlp, lbx, ubx, np.array(lbg, float), np.array(ubg, float)


def _problem_for_scene(scene, settings: DesignSettings):
    P = scene.params
    model = build_design_model(P.N, scene.effects)
    p = np.array(P.values_for(model.param_names))
    n = model.n_dof
    th, thd = np.array(P.theta_init), np.array(P.theta_dot_init)
    if n == 1:
        if np.ptp(th) > 0 or np.ptp(thd) > 0:
            raise ValueError("without the `transverse` effect `theta_init` and `theta_dot_init` must be uniform")
        x0 = np.array([th[0], thd[0]])
    else:
        x0 = np.concatenate([th, thd])
    return model, p, x0


def optimize_damping(scene, settings: DesignSettings | None = None, q_final_guess=None) -> DesignResult:
    """Solve the damping design problem of ``scene`` (a miura_fmu Scene-like object with
    ``params`` (TubeParameters) and ``effects``) with IPOPT.

    ``q_final_guess``: where to look for the settled state (default: the initial angles); a
    simulation's final theta is the safe choice when several equilibria exist.
    """
    s = settings or DesignSettings()
    t0 = time.perf_counter()
    model, p, x0 = _problem_for_scene(scene, s)
    prob = DampingProblem(model, p, x0, s, q_final_guess=q_final_guess)
    # start: a coarse sweep of J over uniform c0 (feasible points first), unless given
    sweep = []
    if s.c0_start is None:
        for c0 in s.start_grid:
            if not s.c_min <= c0 <= s.c_max:
                continue
            ev = prob.evaluate(c0)
            sweep.append((float(c0), ev["objective"] if ev["finite"] else float("inf"), ev["overshoot_x"]))
        if not sweep:
            raise ValueError(f"no value of `start_grid` lies in [c_min, c_max] = [{s.c_min}, {s.c_max}]")
        feas = [r for r in sweep if s.xhat_max is None or r[2] <= s.xhat_max]
        c0s = min(feas or sweep, key=lambda r: r[1])[0]
    else:
        c0s = float(s.c0_start)
    if s.budget is not None and c0s > s.budget:
        c0s = float(s.budget)
    c_start = np.full(model.n_half_cells, c0s)
    ev0 = prob.evaluate(c_start)
    nlp, lbx, ubx, lbg, ubg = prob.build()
    opts = {"ipopt": {"print_level": s.print_level, "tol": s.tol, "max_iter": s.max_iter,
                      "hessian_approximation": s.hessian, "sb": "yes"},
            "print_time": False}
    solver = ca.nlpsol("damping_design", "ipopt", nlp, opts)
    setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    w0 = c_start[:prob.n_c] / C_SCALE
    sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    wall = time.perf_counter() - t1
    st = solver.stats()
    z = np.array(sol["x"]).ravel()
    c = np.array(prob.expand_c(ca.DM(z))).ravel()
    ev = prob.evaluate(c)
    stats = {"n_variables": int(w0.size), "n_constraints": int(lbg.size),
             "n_eval_f": int(st.get("n_call_nlp_f", 0)), "n_eval_grad_f": int(st.get("n_call_nlp_grad_f", 0)),
             "n_eval_hess": int(st.get("n_call_nlp_hess_l", 0)),
             "n_eval_jac_g": int(st.get("n_call_nlp_jac_g", 0)),
             "intervals": s.intervals, "transcription": "single shooting (CVODES, forward sensitivities)",
             "hessian": s.hessian}
    return DesignResult(
        c=c, c_start=c_start, objective=ev["objective"], objective_start=ev0["objective"],
        status=str(st.get("return_status", "unknown")), success=bool(st.get("success", False)),
        iterations=int(st.get("iter_count", -1)), wall_time=wall, setup_time=setup,
        x_final=prob.x_final, y_final=prob.y_final, overshoot_x=ev["overshoot_x"], settings=s,
        start_sweep=sweep, stats=stats, t=prob.t, tip_x=ev["tip_x"], tip_y=ev["tip_y"])


def simulate_design(scene, c, t_end: float | None = None, dt: float = 1e-3, rtol: float = 1e-9,
                    atol: float = 1e-11):
    """(t, tip_x, tip_y) of ``scene`` with damping ``c`` (scalar or 2N, N s/rad), integrated by CVODES
    on the design model: the check of a per-half-cell optimum, which the compiled model cannot run."""
    model, p, x0 = _problem_for_scene(scene, DesignSettings())
    t_end = float(scene.t_end if t_end is None else t_end)
    c = np.broadcast_to(np.asarray(c, dtype=float), (model.n_half_cells,))
    x = ca.SX.sym("x", 2 * model.n_dof)
    cs = ca.SX.sym("c", model.n_half_cells)
    t = np.linspace(0.0, t_end, int(round(t_end / dt)) + 1)
    F = ca.integrator("check", "cvodes", {"x": x, "p": cs, "ode": model.functions["ode"](x, ca.DM(p), cs)},
                      0.0, t[1:], {"reltol": rtol, "abstol": atol, "max_num_steps": 1000000})
    X = np.hstack([x0[:, None], np.array(F(x0=x0, p=c)["xf"])])
    tip = np.array(model.functions["tip"].map(t.size)(X[: model.n_dof], p))
    return t, tip[0], tip[1]


def objective_curve(scene, c0_values, settings: DesignSettings | None = None, q_final_guess=None) -> list[dict]:
    """J and the grid overshoot for uniform c0 values (the NLP's own discretization)."""
    s = settings or DesignSettings()
    model, p, x0 = _problem_for_scene(scene, s)
    prob = DampingProblem(model, p, x0, replace(s, per_half_cell=False, budget=None), q_final_guess=q_final_guess)
    out = []
    for c0 in c0_values:
        ev = prob.evaluate(float(c0))
        out.append({"c0": float(c0), "objective": ev["objective"], "overshoot_x": ev["overshoot_x"]})
    return out


__all__ = ["build_design_model", "equilibrium", "DesignSettings", "DesignResult",
           "DampingProblem", "optimize_damping", "objective_curve", "simulate_design", "BAND_X", "BAND_Y"]
