"""Settings and result of the damping design (casadi-free: SI units, validated when made).

`DesignSettings` holds every option of `miura_fmu.studies.design.optimize.optimize_damping` (and of
`miura optimize-damping`); `DesignResult` the optimum, how it was found and what it cost.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field, fields

import numpy as np

#: what `--vary` may name: the damping, and the crease coefficients of co-design
VARIABLES = ("c0", "k", "mu", "lambda")
#: default bounds of the design variables (SI); c0 per half-cell uses the same bounds for each
DEFAULT_BOUNDS = {"c0": (1e-4, 0.1), "k": (0.005, 0.08), "mu": (2.0, 40.0), "lambda": (2e3, 2e6)}
HESSIANS = ("exact", "limited-memory")
#: how the trajectory and its gradients are computed (see DesignSettings)
SOLVERS = ("auto", "cvodes", "casadi", "dopri5")
#: how several scenarios make one objective
ROBUST = ("worst", "mean")


# ---------------------------------------------------------------------------------------------
# settings and result
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DesignSettings:
    """Options of `optimize_damping` (SI units). Unknown names and bad values are errors.

    horizon        t_h (s) of the objective and constraints
    intervals      K: the overshoot limit holds at t_k = k horizon / K, k = 1..K (aggregated by KS)
    ks_resolution  s (m) of the KS aggregate: conservative by at most s ln K
    rtol, atol     integration tolerances (states; the adjoint uses the same)
    solver         how the trajectory and its gradients are computed: "cvodes", CVODES (BDF) in compiled C
                   with its adjoint module (design_cvodes.c; needs Debian's libsundials-dev); "casadi",
                   CVODES through CasADi with adjoint sensitivities; "dopri5", the compiled Dormand-Prince
                   run and its discrete adjoint (design_adjoint.c); "auto" (default): "cvodes" where it
                   builds, else "casadi" (said on stderr). Measured in docs/damping-design.md
    per_half_cell  one c0 per half-cell (2N variables) instead of one c0
    vary           design variables, from VARIABLES (c0 always designed: listed or not)
    bounds         {name: (lo, hi)} for the variables (default DEFAULT_BOUNDS; c_min/c_max for c0)
    scenarios      parameter sets ({name: value} overrides of the scene, e.g. lambda = 2e3, 2e4, 2e5)
    robust         "worst" (minimise the largest J over the scenarios) or "mean"
    workers        processes the scenarios run in (this one and workers - 1 forked ones, a scenario each in
                   turn); None (default): one per scenario up to the cores; 1: all in this process
    xhat_max       overshoot limit x_tip(t_k) - x_f <= xhat_max (m), or None (no limit)
    base_force_max limit of the peak force on the base |F(t_k)| <= F (N), t_k = 0..horizon (KS, resolution
                   `force_resolution` N), or None; F = applied forces - m r_cm'' (the base_motion output)
    frequency_min  limit f_1 >= F (Hz) of the lowest natural frequency at the rest state, or None
    c_min, c_max   bounds of every c0 (N s/rad)
    budget         mean damping bound: sum_i c0_i <= 2N budget (N s/rad), or None; per half-cell only
    c0_start       start value of c0 (uniform), or None: the best of a coarse sweep `start_grid`
    start_grid     c0 values (N s/rad) of the coarse sweep of J that picks the start
    hessian        "exact" or "limited-memory" (IPOPT's hessian_approximation)
    tol, max_iter  IPOPT tolerance and iteration limit;  print_level  IPOPT's (0 = silent)
    """

    horizon: float = 3.0
    intervals: int = 300
    ks_resolution: float = 2e-6
    rtol: float = 1e-7
    atol: float = 1e-9
    solver: str = "auto"
    per_half_cell: bool = False
    vary: tuple = ("c0",)
    bounds: tuple = ()
    scenarios: tuple = ()
    robust: str = "worst"
    workers: int | None = None
    xhat_max: float | None = None
    base_force_max: float | None = None
    force_resolution: float = 1e-3
    frequency_min: float | None = None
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

        for name in ("horizon", "c_max", "tol", "rtol", "atol", "ks_resolution", "force_resolution"):
            positive(name)
        for name in ("base_force_max", "frequency_min"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0):
                raise ValueError(f"`{name}` = {v!r} is invalid: the limit must be a finite number > 0 (or None)")
        for name in ("intervals", "max_iter"):
            positive(name, integer=True)
        if self.workers is not None:
            positive("workers", integer=True)
        if self.solver not in SOLVERS:
            raise ValueError(f"`solver` = {self.solver!r} is invalid: it must be one of {', '.join(SOLVERS)}")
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
        vary = tuple(self.vary)
        for v in vary:
            if v not in VARIABLES:
                hint = difflib.get_close_matches(str(v), VARIABLES, n=1)
                extra = f" (did you mean `{hint[0]}`?)" if hint else ""
                raise ValueError(f"--vary `{v}` is unknown{extra}: the design variables are {', '.join(VARIABLES)}")
        if len(set(vary)) != len(vary):
            raise ValueError(f"--vary names a variable twice: {list(vary)}")
        object.__setattr__(self, "vary", tuple(v for v in VARIABLES if v in vary or v == "c0"))
        bounds = dict(self.bounds)
        for name, lohi in bounds.items():
            if name not in VARIABLES:
                raise ValueError(f"--bounds `{name}` is unknown: bounds are for {', '.join(VARIABLES)}")
            if name not in self.vary:
                raise ValueError(f"--bounds {name}: `{name}` is not a design variable; add --vary {name}")
            lo, hi = lohi
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"--bounds {name}={lo!r}:{hi!r} is invalid: it needs finite lo < hi")
            if lo <= 0:
                raise ValueError(f"--bounds {name}={lo!r}:{hi!r} is invalid: `{name}` must stay > 0 (lo > 0)"
                                 if name != "c0" else f"--bounds c0={lo!r}:{hi!r} is invalid: it needs lo > 0")
        object.__setattr__(self, "bounds", tuple(sorted(bounds.items())))
        if self.robust not in ROBUST:
            raise ValueError(f"`robust` = {self.robust!r} is invalid: use one of {', '.join(ROBUST)}")
        scen = []
        for sc in self.scenarios:
            items = tuple(sorted(dict(sc).items()))
            if not items:
                raise ValueError("a scenario must set at least one parameter")
            scen.append(items)
        object.__setattr__(self, "scenarios", tuple(scen))

    def bounds_of(self, name: str) -> tuple[float, float]:
        b = dict(self.bounds)
        if name in b:
            return tuple(b[name])
        if name == "c0":
            return (self.c_min, self.c_max)
        return DEFAULT_BOUNDS[name]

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
    setup_time: float             # s, loading the model, building the NLP, equilibrium, start sweep
    x_final: float                # x_f, y_f of the tip at the optimum (m)
    y_final: float
    overshoot_x: float            # max_k x_tip(t_k) - x_f at the optimum, on the NLP grid (m)
    settings: DesignSettings
    start_sweep: list = field(default_factory=list)   # [(c0, J, overshoot)] of the coarse sweep
    stats: dict = field(default_factory=dict)         # n_variables, n_constraints, evaluations
    t: np.ndarray | None = None   # NLP grid and the tip on it at the optimum
    tip_x: np.ndarray | None = None
    tip_y: np.ndarray | None = None
    values: dict = field(default_factory=dict)        # optimum of the other design variables (k, mu, lambda)
    active: list = field(default_factory=list)        # bounds and limits active at the optimum

    @property
    def c0(self) -> float:
        """The scalar optimum (the mean of c when per half-cell)."""
        return float(np.mean(self.c))

    def overrides(self) -> dict:
        """The `Scene.with_overrides` values that run the optimum (c0 as a list when per half-cell)."""
        out = {k: float(v) for k, v in self.values.items()}
        out["c0"] = [float(v) for v in self.c] if self.settings.per_half_cell else self.c0
        return out

    def summary(self) -> dict:
        s = self.settings
        out = {
            "c0": self.c0,
            "per_half_cell": s.per_half_cell,
            "vary": list(s.vary),
            "values": dict(self.values),
            "active": list(self.active),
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


__all__ = ["DesignSettings", "DesignResult", "VARIABLES", "DEFAULT_BOUNDS", "HESSIANS", "ROBUST"]
