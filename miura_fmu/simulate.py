"""Simulate a scene: build (or reuse) the compiled model, integrate in compiled code, reduce.

`simulate(scene)` returns a `SimulationResult` holding the time grid, theta(t), theta'(t), the
positions of vertices (i,1), the tip, the energies and their balance, the paper's indexes, the
solver's status and work counts, and warnings such as fold-through (a half-cell passing
|theta| = 90 deg, the flat-folded state beyond which facets pass through each other).
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import tables
from .indexes import transient_indexes
from .runtime.library import CompiledModel, monitor_columns
from .runtime.methods import Method
from .runtime.solver_options import SolverOptions
from .scenes import Scene, load_scene
from .stiffness import auto_method
from casadi_model.effects import EFFECTS, EffectSet

HALF_PI = math.pi / 2
#: every energy account any effect declares (a result has each: zeros where its effect is not built in)
ACCOUNT_NAMES = tuple(a.name for a in EffectSet(EFFECTS).accounts)


def model_library(N: int, effects, per_half_cell=()) -> Path:
    """The cache folder of the compiled model (generated and compiled on first use).

    ``per_half_cell``: the parameters given per half-cell (``scene.params.per_half_cell``).
    """
    from casadi_model.codegen import build_library  # needs casadi and a C compiler on first use

    return build_library(N, effects, per_half_cell=tuple(per_half_cell))


def instance_for(method: Method, model: CompiledModel):
    """The instance that runs `method` on `model` (`Method.runs_in`): the model library's own, or
    SUNDIALS CVODE over it (in process only)."""
    if method.runs_in == "sundials":
        from .cvode import CvodeInstance  # lazy: its importlib.metadata costs ~35 ms

        return CvodeInstance(model)
    return model.instance()


def initial_state(scene: Scene, model: CompiledModel) -> np.ndarray:
    """x(0) of the scene for this compiled model: the generated start state of the scene's start
    values (`TubeParameters.start_values`) and parameters."""
    inst = model.instance()
    try:
        return inst.start_state(scene.params.start_values(model.n_dof), scene.params.values_for(model.param_names))
    finally:
        inst.close()


@dataclass
class SimulationResult:
    scene: Scene
    t: np.ndarray
    theta: np.ndarray          # (nt, 2N) rad
    theta_dot: np.ndarray      # (nt, 2N) rad/s
    x: np.ndarray              # (nt, 2N+1) m, vertex (i,1), i = 0..2N
    y: np.ndarray              # (nt, 2N+1) m
    T: np.ndarray              # J
    V: np.ndarray              # J
    status: int
    message: str
    stats: dict
    wall_time: float           # s: the integration and the outputs (outputs_wall_time of it the outputs)
    indexes: dict
    events: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    outputs: dict = field(default_factory=dict)  # further outputs of the effects by name
    #: the energy accounts of the model: name -> (E(t), sign in the balance T + V + sum(sign E) = const)
    accounts: dict = field(default_factory=dict)
    #: the generated derived outputs by name (meta.json's ``derived``): the accounts, energy_residual,
    #: dx[i], dy[i] (since the start), tip_x, tip_y, length
    derived: dict = field(default_factory=dict)
    #: the method that ran: the options', or what ``auto`` chose for this scene (`miura_fmu.stiffness`)
    method: str = ""
    #: s: the part of wall_time spent computing the outputs from the stored states, after the integration
    outputs_wall_time: float = 0.0

    def __getattr__(self, name: str) -> np.ndarray:
        """Every declared energy account reads as an attribute, J over t (`r.E_dissipated`, `r.E_contact`,
        `r.E_drag`, `r.W_external`): the model's own, or zeros for an account of an effect not built in."""
        accounts = self.__dict__.get("accounts")
        if accounts is not None:
            if name in accounts:
                return accounts[name][0]
            if name in ACCOUNT_NAMES:
                return np.zeros_like(self.__dict__["T"])
        raise AttributeError(f"{type(self).__name__} has no attribute `{name}`")

    @property
    def success(self) -> bool:
        return self.status == 0

    @property
    def tip_x(self) -> np.ndarray:
        return self.x[:, -1]

    @property
    def tip_y(self) -> np.ndarray:
        return self.y[:, -1]

    @property
    def energy_residual(self) -> np.ndarray:
        """(T + V + sum(sign E))(t) - (T + V)(0), J, over the model's energy accounts E with their
        signs (E_dissipated, E_contact: +1; W_external: -1): the generated output."""
        return self.derived["energy_residual"]

    @property
    def energy_scale(self) -> float:
        """The energy the balance is measured against (J): the largest of |T + V| at the start,
        the kinetic energy, the work of the inputs and the energy dissipated."""
        work = sum((np.abs(v) for v, sign in self.accounts.values() if sign < 0), np.zeros_like(self.T))
        lost = sum((v for v, sign in self.accounts.values() if sign > 0), np.zeros_like(self.T))
        parts = [np.abs(self.T[0] + self.V[0]), self.T, work, lost]
        return float(max(np.nanmax(np.atleast_1d(v)) for v in parts))

    @property
    def energy_residual_relative(self) -> float:
        """max |energy_residual| / energy_scale."""
        r = self.energy_residual
        r = r[np.isfinite(r)]
        scale = self.energy_scale
        return float(np.max(np.abs(r)) / scale) if r.size and scale > 0 else float("nan")

    def summary(self) -> dict:
        """The JSON summary (SI units: m, s, rad, J)."""
        s = {
            "scene": self.scene.name,
            "N": self.scene.params.N,
            "effects": list(self.scene.effects),
            **{k: self.indexes[k] for k in ("settling_time_x", "settling_time_y", "overshoot_x",
                                             "overshoot_y_plus", "overshoot_y_minus", "settled")},
            "x_tip_final": float(self.tip_x[-1]),
            "y_tip_final": float(self.tip_y[-1]),
            "max_theta": float(np.nanmax(self.theta)),
            "min_theta": float(np.nanmin(self.theta)),
            "energy_residual_relative": self.energy_residual_relative,
            **{f"{name}_final": float(getattr(self, name)[-1]) for name in ACCOUNT_NAMES},
            "status": "success" if self.success else "failure",
            "status_code": self.status,
            "message": self.message,
            "method": self.method or self.scene.solver.method,
            "rtol": self.scene.solver.rtol,
            "atol": self.scene.solver.atol,
            "rhs_evaluations": self.stats["rhs_evaluations"],
            "jacobian_evaluations": self.stats["jacobian_evaluations"],
            "steps": self.stats["steps"],
            "rejected_steps": self.stats["rejected_steps"],
            "wall_time": self.wall_time,
            "events": self.events,
            "warnings": self.warnings,
        }
        return s

    def write_csv(self, path: str | Path) -> None:
        n2 = self.theta.shape[1]
        columns = ["time", "tip_x", "tip_y"] + [f"theta[{i}]" for i in range(1, n2 + 1)]
        tables.write_csv(path, np.column_stack([self.t, self.tip_x, self.tip_y, self.theta]), columns)


def _events(scene: Scene, model: CompiledModel, mon: dict, theta: np.ndarray):
    """Fold-through and snap-through events per half-cell from the integrator's monitors, by name
    ({monitor name: one value per DOF}, `monitor_columns`)."""
    n2 = 2 * scene.params.N
    dof = (lambda i: i) if model.n_dof == n2 else (lambda i: 0)
    events, warnings = [], []
    for i in range(n2):
        m = {name: float(v[dof(i)]) for name, v in mon.items()}
        t_fold, q_max, t_max = m["fold_first_time"], m["max_abs_q"], m["max_abs_q_time"]
        if t_fold >= 0:
            ev = {"kind": "fold_through", "half_cell": i + 1, "time": t_fold, "count": int(m["fold_count"]),
                  "max_abs_theta": q_max, "time_of_max": t_max, "final_theta": float(theta[-1, i])}
            events.append(ev)
            warnings.append(
                f"fold-through: half-cell {i + 1} passes |theta| = 90 deg (the flat-folded state; facets "
                f"pass through each other) at t = {t_fold:.4f} s, reaching {math.degrees(q_max):.1f} deg at "
                f"t = {t_max:.4f} s" + ("" if abs(theta[-1, i]) < HALF_PI else
                                        f", and ends folded through at {math.degrees(theta[-1, i]):.1f} deg"))
        if m["zero_first_time"] >= 0:
            events.append({"kind": "snap_through", "half_cell": i + 1, "time": m["zero_first_time"],
                           "count": int(m["zero_count"])})
    return events, warnings


def _output_events(model: CompiledModel, t: np.ndarray, extra: dict) -> list:
    """The events the effects declare on their outputs (`Output.event`: the kind of event while the
    output is > 0, e.g. contact while a half-cell's penetration is), per half-cell, resolved at the
    output step."""
    events = []
    for d in model.meta["declarations"]:
        for o in d["outputs"]:
            if not o.get("event"):
                continue
            kind, measure = o["event"]
            names = [f"{o['name']}[{i}]" for i in range(1, 2 * model.N + 1)] if o["per_half_cell"] else [o["name"]]
            for i, nm in enumerate(names):
                v = extra[nm]
                on = v > 0
                if not on.any():
                    continue
                starts = np.nonzero(on & ~np.concatenate([[False], on[:-1]]))[0]
                k = int(np.argmax(v))
                events.append({"kind": kind, **({"half_cell": i + 1} if o["per_half_cell"] else {}),
                               "time": float(t[starts[0]]), "count": int(starts.size), f"max_{measure}": float(v[k]),
                               "time_of_max": float(t[k]), "duration": float(np.count_nonzero(on) * (t[1] - t[0]))})
    return events


def _segments(scene: Scene, model: CompiledModel, t: np.ndarray):
    """Split the output grid where an input changes: [(grid indexes, u), ...]; breakpoints are added."""
    names = model.input_names
    times = sorted({tb for n in names for tb, _ in scene.input_schedule(n) if 0 < tb < t[-1]})
    tt = np.union1d(t, times) if times else t
    bounds = [0.0, *times, tt[-1]]
    segs = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        u = np.zeros(model.n_input)
        for j, n in enumerate(names):
            for tb, v in scene.input_schedule(n):
                if tb <= a:
                    u[j] = v
        idx = np.nonzero((tt >= a) & (tt <= b))[0]
        segs.append((idx, u))
    return tt, segs


@dataclass
class Prepared:
    """A scene ready to integrate: its compiled model, parameters p, start state x0, output grid t, the grid with the
    inputs' breakpoints tt and its segments [(grid indexes, u), ...], and the options with ``auto`` resolved."""
    scene: Scene
    model: CompiledModel
    p: np.ndarray
    x0: np.ndarray
    t: np.ndarray
    tt: np.ndarray
    segs: list
    opts: SolverOptions


def prepare(scene: Scene | str | None = None, options: SolverOptions | None = None,
            library: str | Path | None = None) -> Prepared:
    """What `simulate` integrates (`Prepared`), from the same arguments."""
    if scene is None or isinstance(scene, (str, Path)):
        scene = load_scene(scene or "paper-nominal")
    if not isinstance(scene, Scene):
        raise TypeError(f"`scene` must be a Scene, a scene name or a path, got {type(scene).__name__}")
    opts = options or scene.solver
    folder = Path(library) if library else model_library(scene.params.N, scene.effects, scene.params.per_half_cell)
    model = CompiledModel.load(folder)
    if model.N != scene.params.N or tuple(model.effects) != tuple(scene.effects):
        raise ValueError(f"the model library in {folder} is for N={model.N}, effects={model.effects}, "
                         f"not the scene's N={scene.params.N}, effects={scene.effects}")
    p = np.array(scene.params.values_for(model.param_names))
    x0 = initial_state(scene, model)
    nt = scene.grid_size
    t = np.linspace(0.0, scene.dt_out * (nt - 1), nt)
    t[-1] = min(t[-1], scene.t_end) if abs(t[-1] - scene.t_end) < 1e-9 * scene.t_end else t[-1]
    tt, segs = _segments(scene, model, t)
    if opts.method_info.runs_in == "auto":  # cvode or rodas4, from the stiffness at the start
        opts = dataclasses.replace(opts, method=_auto_method(model, x0, p, segs[0][1]))
    return Prepared(scene, model, p, x0, t, tt, segs, opts)


def simulate(scene: Scene | str | None = None, *, options: SolverOptions | None = None,
             library: str | Path | None = None) -> SimulationResult:
    """Simulate a scene (a Scene, a scene name or path; default paper-nominal)."""
    return run(prepare(scene, options, library))


def run(pr: Prepared) -> SimulationResult:
    """The integration and the result of a prepared scene (`prepare`): what `simulate` does after preparing."""
    model, p, x0, t, tt, segs, opts = pr.model, pr.p, pr.x0, pr.t, pr.tt, pr.segs, pr.opts
    if opts.method_info.needs_jacobian:
        model.ensure_jacobian()  # a second cached library, built on first use (not timed as integration)
    inst = instance_for(opts.method_info, model)
    ev = model.instance()  # the outputs after the integration, from the stored states (generated, one call a segment)
    ref = ev.reference(x0, p)  # the start reference of the derived outputs
    single = len(segs) == 1 and tt is t  # one segment over the grid itself: its arrays are the result's
    if not single:
        X = np.full((tt.size, model.n_state), np.nan)
        Y = np.full((tt.size, model.n_out), np.nan)
        D = np.full((tt.size, model.n_derived), np.nan)
    xs0 = x0
    wall, wall_outputs, st, reached = 0.0, 0.0, 0, 0
    for idx, u in segs:
        t0 = time.perf_counter()
        Xs, _, st, r = inst.simulate(tt[idx], xs0, p, u, opts, outputs=False)
        t1 = time.perf_counter()
        Ys, Ds, post_status, bad = ev.post(Xs[: r + 1], p, u, ref)
        wall += time.perf_counter() - t0
        wall_outputs += time.perf_counter() - t1
        if post_status:  # an output that is not finite ends the run at the state before it
            st, r = post_status, max(bad - 1, 0)
        if single:
            X, Y, D = Xs, _rows(Ys[: r + 1], tt.size), _rows(Ds[: r + 1], tt.size)
            X[r + 1:] = np.nan
        else:
            X[idx[: r + 1]], Y[idx[: r + 1]], D[idx[: r + 1]] = Xs[: r + 1], Ys[: r + 1], Ds[: r + 1]
        reached = int(idx[r])
        if st:
            break
        xs0 = Xs[-1]
    ev.close()
    if tt is not t:  # the breakpoints of the inputs are not output times
        keep = np.isin(tt, t)
        X, Y, D = X[keep], Y[keep], D[keep]
        reached = int(np.count_nonzero(keep[: reached + 1])) - 1
    stats = inst.stats()
    mon = monitor_columns(inst.monitors(), inst.monitor_names)
    detail = getattr(inst, "detail", "") if st else ""
    inst.close()
    return result(pr, Y, D, st, reached, stats, mon, detail, wall, wall_outputs)


def result(pr: Prepared, Y: np.ndarray, D: np.ndarray, st: int, reached: int, stats: dict, mon: dict, detail: str,
           wall: float, wall_outputs: float) -> SimulationResult:
    """The `SimulationResult` of an integration of `pr`: its outputs Y and derived outputs D on the grid (rows past
    `reached` NaN), status, work counts, monitors by name (`monitor_columns`), the integrator's detail on a failure,
    and the wall times of the integration with the outputs and of the outputs."""
    scene, model, t, opts = pr.scene, pr.model, pr.t, pr.opts
    nt = t.size
    n2 = 2 * model.N
    col = {nm: k for k, nm in enumerate(model.output_names)}
    per_cell = lambda base: Y[:, [col[f"{base}[{i}]"] for i in range(1, n2 + 1)]]  # noqa: E731
    theta, omega = per_cell("theta"), per_cell("omega")
    xs = np.hstack([np.zeros((nt, 1)), per_cell("x")])
    ys = np.hstack([np.zeros((nt, 1)), per_cell("y")])
    Tk, Vp = Y[:, col["T"]], Y[:, col["V"]]
    derived = {nm: D[:, k] for k, nm in enumerate(model.derived_names)}
    accounts = {a["name"]: (derived[a["name"]], float(a["sign"])) for a in model.meta["accounts"]}
    core = ("theta", "omega", "x", "y", "T", "V")
    extra = {nm: Y[:, k] for nm, k in col.items() if nm.partition("[")[0] not in core}
    message = model.layout.status_message(st)
    if st:
        message = f"integration failed at t = {t[reached]:.6g} s: {message}" + (f" ({detail})" if detail else "")
    ok = slice(0, reached + 1)
    idx = transient_indexes(t[ok], xs[ok, -1], ys[ok, -1]) if reached >= 1 else {
        k: float("nan") for k in ("settling_time_x", "settling_time_y", "overshoot_x", "overshoot_y_plus",
                                  "overshoot_y_minus")} | {"settled": False}
    events, warnings = _events(scene, model, mon, theta[ok])
    events += _output_events(model, t[ok], {nm: v[ok] for nm, v in extra.items()})
    if st == 0 and not idx["settled"]:
        warnings.append(f"not settled: the tip is still outside its error band at t_end = {scene.t_end} s; "
                        "the indexes use the last value as the final one (raise t_end)")
    if st:
        warnings.append(message)
    return SimulationResult(scene=scene, t=t, theta=theta, theta_dot=omega, x=xs, y=ys, T=Tk, V=Vp, status=st,
                            message=message, stats=stats, wall_time=wall, indexes=idx, events=events,
                            warnings=warnings, outputs=extra, accounts=accounts, derived=derived, method=opts.method,
                            outputs_wall_time=wall_outputs)


def _rows(A: np.ndarray, n: int) -> np.ndarray:
    """A with NaN rows appended up to n rows (a run that stopped early has no outputs past its last state)."""
    return A if A.shape[0] == n else np.vstack([A, np.full((n - A.shape[0], A.shape[1]), np.nan)])


def _auto_method(model: CompiledModel, x0: np.ndarray, p: np.ndarray, u: np.ndarray) -> str:
    """What ``auto`` runs for this model at its start state (`miura_fmu.stiffness.auto_method`)."""
    inst = model.instance()
    # the generated Jacobian where the library links it (`casadi_model.codegen.links_jacobian`: a property of the
    # model, so the choice does not depend on what the cache holds)
    linked = model.meta.get("jacobian") == "linked"
    try:
        return auto_method(lambda x: inst.rhs(x, p, u), x0, model.n_dof,
                           (lambda x: inst.jacobian(x, p, u)) if linked else None)
    finally:
        inst.close()


__all__ = ["simulate", "SimulationResult", "model_library", "initial_state", "prepare", "Prepared", "result", "run"]
