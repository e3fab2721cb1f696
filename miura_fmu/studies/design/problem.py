"""The compiled design problem: CVODES over the model's generated, compiled functions.

`design_model(N, effects)` loads the model's mass matrix, force and tip position, with their
generated Jacobians and forward derivatives, from `derivative_library.build_derivative_library` as CasADi
externals. `DampingProblem` integrates the equations of motion from the scene's initial state
with CVODES (BDF), J as a quadrature and the tip on the overshoot grid, and aggregates the grid
by a KS function; its `fg(w)` gives (J, KS) of the scaled design variables w, and its
derivatives are CVODES adjoint sensitivities. See `miura_fmu.studies.design.optimize` for the problem.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .derivative_library import build_derivative_library
from .settings import DesignSettings
from .trajectory import CompiledTrajectory, build_adjoint_library, resolved_solver
from casadi_model.effects import EFFECTS, normalize_effects
from ...reference import BAND_X, BAND_Y

#: the gradients are adjoint (reverse) sensitivities: one backward pass whatever the number of design
#: variables (measured at N = 6: the uniform design over the compiled ode in 1.6 s, against 2.8 s with
#: forward sensitivities through the mass and force, which need their second derivatives;
#: docs/damping-design.md)
AD_WEIGHT = 1.0


#: further CVODES options (measured choices; docs/damping-design.md)
INTEGRATOR_OPTIONS: dict = {}


# ---------------------------------------------------------------------------------------------
# the compiled model with its derivatives
# ---------------------------------------------------------------------------------------------
@dataclass
class DesignModel:
    """The tube's equations of motion with per-half-cell damping, as CasADi externals over compiled C.

    ``mass(q, p)``, ``force(q, qd, p)`` and ``tip(q, p)`` are the model's functions (parameter vector
    in the order of ``param_names``, with ``c0[1]`` .. ``c0[2N]``), each with its generated Jacobian
    and forward derivatives, loaded from `derivative_library.build_derivative_library`.
    """

    N: int
    effects: tuple[str, ...]
    param_names: tuple[str, ...]
    n_dof: int
    folder: Path
    functions: dict = field(default_factory=dict)
    library: str = ""

    @property
    def n_half_cells(self) -> int:
        return 2 * self.N

    def ode(self, x, p):
        """x' = (q', M(q)^-1 f(q, q', p)) as the compiled ``mz_ode``, whose derivatives are products
        with its compiled Jacobian ``jac_mz_ode`` (`derivative_library.ode_functions`)."""
        return self.functions["ode"](x, p)


def design_model(N: int, effects=("transverse", "damping")) -> DesignModel:
    """Load (building on first use) the compiled design model of an N-cell tube with these effects."""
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
    per_half_cell = ("c0",) if "transverse" in effects else ()
    folder = build_derivative_library(N, effects, per_half_cell=per_half_cell)
    meta = json.loads((folder / "meta.json").read_text())
    lib = str(folder / meta["library"])
    funcs = {k: ca.external(name, lib) for k, name in meta["functions"].items()}
    return DesignModel(N=N, effects=effects, param_names=tuple(meta["param_names"]), n_dof=int(meta["n_dof"]),
                       folder=folder, functions=funcs, library=meta["library"])


def equilibrium_function(model: DesignModel) -> ca.Function:
    """q_f(q_guess, p): the rest state near q_guess, a root of f(q, 0, p) = -dV/dq (Newton on the
    compiled force and its Jacobian); differentiable in p (implicit function theorem)."""
    n = model.n_dof
    q = ca.MX.sym("q", n)
    p = ca.MX.sym("p", len(model.param_names))
    G = ca.Function("rest_residual", [q, p], [model.functions["force"](q, ca.DM.zeros(n), p, ca.MX(0, 1))])
    return ca.rootfinder("equilibrium", "newton", G, {"abstol": 1e-13, "max_iter": 60, "error_on_fail": False})


def equilibrium(model: DesignModel, p, q_guess) -> np.ndarray:
    """A stationary point of V near ``q_guess``: the settled state."""
    q = np.array(equilibrium_function(model)(ca.DM(q_guess), ca.DM(p))).ravel()
    n = model.n_dof
    res = np.array(model.functions["force"](q, np.zeros(n), p, ca.DM(0, 1))).ravel()
    if not np.all(np.isfinite(q)) or np.max(np.abs(res)) > 1e-9:
        raise RuntimeError(f"the equilibrium search did not converge (|dV/dq| = {np.max(np.abs(res)):.3g} "
                           f"from {list(q_guess)})")
    return q


class ScalarOutputs(ca.Callback):
    """A CasADi function of one vector w (n entries) with m scalar outputs computed in Python:
    ``values(w)`` gives the m floats, ``gradients(w)`` their m gradients (n entries each), which
    CasADi uses as the function's Jacobian (no finite differences of its own)."""

    def __init__(self, name: str, n: int, m: int, values, gradients):
        ca.Callback.__init__(self)
        self.n, self.m, self._values, self._gradients = n, m, values, gradients
        self._jacobian = None
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return self.m

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1)

    def eval(self, args):
        return [ca.DM(v) for v in self._values(np.array(args[0]).ravel())]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jacobian = _ScalarOutputsJacobian(name, self)  # CasADi holds no Python reference: keep one
        return self._jacobian


class _ScalarOutputsJacobian(ca.Callback):
    def __init__(self, name: str, parent: ScalarOutputs):
        ca.Callback.__init__(self)
        self.parent = parent
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return 1 + self.parent.m

    def get_n_out(self):
        return self.parent.m

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.parent.n, 1) if i == 0 else ca.Sparsity.dense(1, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self.parent.n)

    def eval(self, args):
        n = self.parent.n
        return [ca.DM(np.asarray(g, dtype=float).reshape(1, n)) for g in self.parent._gradients(np.array(args[0]).ravel())]


class LowestFrequency:
    """f_1(p) (Hz): the lowest natural frequency of the tube linearised at its rest state,
    sqrt(lambda_min(K, M)) / (2 pi) with K = d2V/dq2 = -df/dq (q' = 0) and M the mass matrix at the
    rest state q_f(p). Called with an MX parameter vector it is a CasADi function whose gradient is
    by central differences over p (a few ms: each point is a Newton solve and one eigenproblem of
    the compiled functions)."""

    def __init__(self, name: str, model: DesignModel, q_guess):
        n = model.n_dof
        qs, ps = ca.MX.sym("q", n), ca.MX.sym("p", len(model.param_names))
        f0 = model.functions["force"](qs, ca.DM.zeros(n), ps, ca.MX(0, 1))
        self._KM = ca.Function("stiffness_mass", [qs, ps], [-ca.jacobian(f0, qs), model.functions["mass"](qs, ps)])
        self._eq = equilibrium_function(model)
        self._q_guess = np.asarray(q_guess, dtype=float)
        self.function = ScalarOutputs(name, len(model.param_names), 1, lambda p: [self.value(p)],
                                      lambda p: [self.gradient(p)])

    def __call__(self, p):
        return self.function(p)

    def value(self, p) -> float:
        p = np.asarray(p, dtype=float).ravel()
        q = np.array(self._eq(ca.DM(self._q_guess), ca.DM(p))).ravel()
        K, M = (np.array(v) for v in self._KM(q, p))
        L = np.linalg.cholesky(M)
        Li = np.linalg.inv(L)
        lam = np.linalg.eigvalsh(Li @ (0.5 * (K + K.T)) @ Li.T)[0]
        return float(np.sqrt(max(lam, 0.0)) / (2 * np.pi))

    def gradient(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=float).ravel()
        g = np.zeros(p.size)
        for i in range(p.size):
            h = 1e-6 * max(abs(p[i]), 1e-6)
            pp, pm = p.copy(), p.copy()
            pp[i] += h
            pm[i] -= h
            g[i] = (self.value(pp) - self.value(pm)) / (2 * h)
        return g


#: with a limit, entries more than KS_FLOOR * s below it are raised to that floor (see `ks_max`)
KS_FLOOR = 40.0


def ks_max(g, s: float, limit: float | None = None):
    """Smooth maximum m + s ln sum exp((g - m)/s) of the entries of g (max <= KS <= max + s ln len(g)).

    With the ``limit`` the aggregate is held to, entries more than KS_FLOOR s below it count as that
    floor: KS stays an upper bound of the maximum, and where the maximum is within KS_FLOOR s of the
    limit it changes by less than len(g) exp(-KS_FLOOR) s. If all entries are below the floor, KS is
    floor + s ln len(g) < limit (len(g) < exp(KS_FLOOR)): the limit is inactive, and rightly so. The
    entries below the floor get a derivative of exactly 0, so the adjoint sensitivities add no jump
    at their grid times, each of which would restart the backward integration (measured at N = 6,
    12 dampers, a point settled within s of the target: 0.94 s per gradient without the floor)."""
    if limit is not None:
        if g.numel() >= np.exp(KS_FLOOR):
            raise ValueError(f"a KS aggregate of {g.numel()} entries is too large for its floor")
        g = ca.fmax(g, limit - KS_FLOOR * s)
    m = ca.mmax(g)
    return m + s * ca.log(ca.sum1(ca.exp((g - m) / s)))


class DampingProblem:
    """The design problem of one tube and its initial state (see the module doc).

    ``p`` is the model parameter vector (``model.param_names``), ``x0`` = (q0, q0') the initial state.
    Design variables are scaled: w = c0_i / 0.01 N s/rad, and k, mu, lambda by the scene's values.
    """

    def __init__(self, model: DesignModel, p, x0, settings: DesignSettings, q_final_guess=None):
        self.model, self.settings = model, settings
        self.p = np.asarray(p, dtype=float)
        self.x0 = np.asarray(x0, dtype=float)
        s, n, names = settings, model.n_dof, list(model.param_names)
        K = s.intervals
        self.t = np.linspace(0.0, s.horizon, K + 1)
        self.q_guess = self.x0[:n] if q_final_guess is None else np.asarray(q_final_guess, dtype=float)
        # design variables -> parameter vector
        self.c_index = [names.index(nm) for nm in names if nm == "c0" or nm.startswith("c0[")]
        self.n_c = len(self.c_index) if s.per_half_cell else 1
        if s.per_half_cell and len(self.c_index) == 1:
            raise ValueError("without the `transverse` effect all half-cells fold alike and only the sum of the "
                             "c0_i matters: a per-half-cell design is meaningless here; design one c0")
        self.others = [v for v in s.vary if v != "c0"]
        for v in self.others:
            if v not in names:
                raise ValueError(f"--vary {v}: the model has no parameter `{v}` (effects {list(model.effects)}; "
                                 "lambda needs the `transverse` effect)")
        self.other_index = [names.index(v) for v in self.others]
        self.scale = np.concatenate([np.full(self.n_c, 0.01), [abs(self.p[i]) for i in self.other_index]])
        self.n_w = self.scale.size
        w = ca.MX.sym("w", self.n_w)
        self.w = w
        p_sym = self.params_of(w)
        # the rest state (depends on k, mu, lambda, not on c0), differentiable in the parameters
        eq = equilibrium_function(model)
        q_f = eq(ca.DM(self.q_guess), p_sym)
        tip_f = model.functions["tip"](q_f, p_sym)
        # the integrator: full parameter vector and the rest tip as parameters
        x = ca.MX.sym("x", 2 * n)
        pp = ca.MX.sym("p", len(names))
        tf = ca.MX.sym("tip_f", 2)
        t = ca.MX.sym("t")
        tip = model.functions["tip"](x[:n], pp)
        ex, ey = tip[0] - tf[0], tip[1] - tf[1]
        self.ad_weight = AD_WEIGHT
        self.solver = solver = resolved_solver(model, s.solver)
        if solver == "casadi":  # CVODES through CasADi, J a quadrature, adjoint sensitivities
            dae = {"x": x, "p": ca.vertcat(pp, tf), "t": t, "ode": model.ode(x, pp),
                   "quad": t * (ex ** 2 / BAND_X ** 2 + ey ** 2 / BAND_Y ** 2)}
            self.integrator = ca.integrator("tube", "cvodes", dae, 0.0, self.t[1:], {
                "reltol": s.rtol, "abstol": s.atol, "max_num_steps": 200000, **INTEGRATOR_OPTIONS})
            out = self.integrator(x0=ca.DM(self.x0), p=ca.vertcat(p_sym, tip_f))
            X, J = out["xf"], out["qf"][-1]
        else:  # the compiled forward run and its adjoint (trajectory.py): CVODES's, or Dormand-Prince's discrete one
            lib = build_adjoint_library(model.folder, n, len(names), solver)
            self.integrator = CompiledTrajectory("tube", str(lib), self.t, s.rtol, s.atol)
            X, J = self.integrator(ca.DM(self.x0), p_sym, tip_f)
        tips = model.functions["tip"].map(K)(X[:n, :], ca.repmat(p_sym, 1, K))
        exk = (tips[0, :] - tip_f[0]).T
        eyk = (tips[1, :] - tip_f[1]).T
        g_ks = ks_max(exk, s.ks_resolution, s.xhat_max)
        # the limits beyond the overshoot: (name, expression, upper bound); each a scalar output of fg
        self.limits = [("overshoot", g_ks, s.xhat_max)]
        extra = []
        if s.base_force_max is not None:
            Xa = ca.horzcat(ca.DM(self.x0), X)
            acc = ca.Function("acceleration", [x, pp], [model.ode(x, pp)[n:]]).map(K + 1)
            A = acc(Xa, ca.repmat(p_sym, 1, K + 1))
            F = model.functions["base_force"].map(K + 1)(Xa[:n, :], Xa[n:, :], A, ca.repmat(p_sym, 1, K + 1))
            self.base_force = ca.sqrt(ca.sum1(F ** 2)).T
            extra.append(("base force", ks_max(self.base_force, s.force_resolution, s.base_force_max),
                          s.base_force_max))
        else:
            self.base_force = ca.MX(0, 1)
        if s.frequency_min is not None:
            self._frequency = LowestFrequency("first_frequency", model, self.q_guess)
            extra.append(("frequency", -self._frequency(p_sym), -s.frequency_min))
        self.limits += extra
        # J and the limits in one function whose derivatives are adjoint (reverse) sensitivities
        self.fg = ca.Function("objective_and_limits", [w], [J] + [e for _, e, _ in self.limits],
                              {"ad_weight": self.ad_weight, "ad_weight_sp": self.ad_weight})
        self.trajectory = ca.Function("trajectory", [w], [J, exk, eyk, X, tip_f, self.base_force])

    # -- variables ------------------------------------------------------------------------------
    def params_of(self, w):
        """Scaled design variables -> the full parameter vector (MX)."""
        p = [ca.MX(v) for v in self.p]
        cs = w[:self.n_c] * 0.01
        for j, i in enumerate(self.c_index):
            p[i] = cs[j] if self.n_c > 1 else cs[0]
        for j, i in enumerate(self.other_index):
            p[i] = w[self.n_c + j] * self.scale[self.n_c + j]
        return ca.vertcat(*p)

    def w_of(self, c, others: dict | None = None) -> np.ndarray:
        c = np.broadcast_to(np.asarray(c, dtype=float), (len(self.c_index),))
        if self.n_c == 1 and np.ptp(c) > 0:
            raise ValueError("`c` must be uniform for a scalar design problem")
        wc = c[:1] / 0.01 if self.n_c == 1 else c / 0.01
        vals = [(others or {}).get(v, self.p[i]) for v, i in zip(self.others, self.other_index)]
        return np.concatenate([wc, np.array(vals, dtype=float) / self.scale[self.n_c:]])

    def c_of(self, w) -> np.ndarray:
        w = np.asarray(w, dtype=float).ravel()
        return np.broadcast_to(w[:self.n_c] * 0.01, (len(self.c_index),)).copy()

    def others_of(self, w) -> dict:
        w = np.asarray(w, dtype=float).ravel()
        return {v: float(w[self.n_c + j] * self.scale[self.n_c + j]) for j, v in enumerate(self.others)}

    # -- evaluation -----------------------------------------------------------------------------
    def evaluate(self, c, others: dict | None = None) -> dict:
        """J, the grid overshoot and the tip on the grid for damping ``c`` (scalar or 2N) and other values."""
        w = self.w_of(c, others)
        try:
            J, exk, eyk, X, tf, Fb = (np.array(v) for v in self.trajectory(w))
        except RuntimeError as e:
            return {"objective": float("inf"), "overshoot_x": float("inf"), "finite": False, "error": str(e)}
        exk, eyk, tf = exk.ravel(), eyk.ravel(), tf.ravel()
        return {"objective": float(J.ravel()[0]), "overshoot_x": float(max(exk.max(), 0.0)),
                "tip_x": np.concatenate([[np.nan], exk + tf[0]]), "tip_y": np.concatenate([[np.nan], eyk + tf[1]]),
                "x_final": float(tf[0]), "y_final": float(tf[1]),
                "base_force_peak": float(Fb.max()) if Fb.size else float("nan"),
                "finite": bool(np.isfinite(J).all() and np.all(np.isfinite(X)))}

    def gradient(self, w) -> dict:
        """J, KS and their gradients with respect to the scaled variables (one adjoint pass)."""
        jac = self.fg.jacobian()
        w = np.asarray(w, dtype=float)
        vals = self.fg(w)
        vals = list(vals) if isinstance(vals, (list, tuple)) else [vals]
        d = jac(w, *vals)
        d = list(d) if isinstance(d, (list, tuple)) else [d]
        return {"J": float(vals[0]), "ks": float(vals[1]), "dJ": np.array(d[0]).ravel(), "dks": np.array(d[1]).ravel(),
                "limits": [float(v) for v in vals[1:]], "dlimits": [np.array(v).ravel() for v in d[1:]]}


def problem_for_scene(scene, settings: DesignSettings, q_final_guess=None) -> DampingProblem:
    """The design problem of a scene (a miura_fmu Scene: ``params`` and ``effects``)."""
    P = scene.params
    if P.per_half_cell and "transverse" not in scene.effects:
        raise ValueError("a per-half-cell c0 needs the `transverse` effect")
    model = design_model(P.N, scene.effects)
    Pd = P if P.per_half_cell or "transverse" not in scene.effects else P.replace(c0=[P.c0] * (2 * P.N))
    p = np.array(Pd.values_for(model.param_names))
    x0 = np.array(model.functions["start"](P.start_values(model.n_dof), p)).ravel()[:2 * model.n_dof]  # (q, q')
    return DampingProblem(model, p, x0, settings, q_final_guess=q_final_guess)


__all__ = ["ScalarOutputs", "DesignModel", "design_model", "equilibrium", "equilibrium_function", "DampingProblem",
           "problem_for_scene", "ks_max", "INTEGRATOR_OPTIONS"]
