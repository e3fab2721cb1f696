"""Loads a compiled tube model and runs its integrators: numpy and ctypes only, no casadi.

This is what runs inside the FMU. A model library (built by `casadi_model.codegen`) exports::

    miura_new / miura_free / miura_reset          one workspace per instance
    miura_integrate(ws, method, t0, t1, x, p, u, opts)      x in place
    miura_advance(ws, method, t, t_target, t_stop, x, p, u, opts, restart)   x in place, from the lead point
    miura_simulate(ws, method, t[], nt, p, u, opts, X, Y, &reached)
    miura_rhs / miura_jac / miura_outputs / miura_kinematics / miura_vertices / miura_post / miura_rhs4
    miura_carry_get / miura_carry_set             solver state carried between calls
    miura_cosim_bind / _step / _outputs           miura_advance and miura_outputs on arrays bound once
    miura_dims / miura_layout                     sizes; the enums' names (statuses, methods, options, carry, monitors)

State x = (q, q', E) as listed in ``meta.json`` ('state_names').
"""
from __future__ import annotations

import ctypes
import functools
import json
import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from .methods import LIBRARY_METHODS, METHODS
from .variables import declare_model
from .solver_options import SolverOptions

#: what each solver status means, by the library's name of it (its code comes from the library)
STATUS_INFO = {
    "ok": "success",
    "max_steps": "the maximum number of steps was reached (raise `max_steps`, or use method 'rodas4' for stiff cases)",
    "step_underflow": "the step size fell below its floor (the solution may be singular here)",
    "non_finite": "a non-finite value (NaN or Inf) appeared in the model",
    "singular": "a singular matrix (mass matrix not positive definite, or singular iteration matrix)",
    "bad_argument": "a bad argument reached the solver",
    "domain": ("a half-cell folded over itself (|theta| reached 180 deg), where the fold-angle model ends; "
               "add the `contact` effect or reduce the load"),
}
#: carry fields that are counts (the others are times and step sizes)
_COUNTS = frozenset({"rhs_evaluations", "jacobian_evaluations", "lu_decompositions", "steps", "accepted_steps",
                     "rejected_steps", "last_status", "lead"})

_dp = ctypes.POINTER(ctypes.c_double)


def monitor_columns(mon: np.ndarray, names) -> dict[str, np.ndarray]:
    """A monitors array (one row per DOF, the columns `names`: `SolverLayout.monitors`, or the CVODE
    glue's) as {monitor name: its column, one value per DOF}, to read the monitors by name."""
    mon = np.asarray(mon)
    names = tuple(names)
    if mon.ndim != 2 or mon.shape[1] != len(names):
        raise ValueError(f"the monitors have shape {mon.shape}, not (DOF, {len(names)}) for the names {names}")
    return {name: mon[:, k] for k, name in enumerate(names)}


def as_pointer(a: np.ndarray):
    """A float64 array's data as a ``double *`` for the library's entry points (no copy)."""
    return a.ctypes.data_as(_dp)


#: what builds a model's functions compiled apart (`casadi_model.separate`: "jacobian", "dynamics4"), by kind:
#: (N, effects, per_half_cell) -> its cache folder. Set when casadi_model is imported; empty in the FMU.
_builders: dict = {}


def set_builder(kind: str, build) -> None:
    """Make `build(N, effects, per_half_cell=...)` the way a library without its function `kind` gets it."""
    _builders[kind] = build


class SolverError(RuntimeError):
    """The integrator stopped with a failure status (see `status`, `message`)."""

    def __init__(self, status: int, where: str, message: str):
        self.status = status
        self.message = message
        super().__init__(f"{where}: {message}")


@dataclass(frozen=True)
class SolverLayout:
    """The enums of a model library (``miura_layout()``): status, method, option, carry and monitor
    names in code order."""

    statuses: tuple[str, ...]
    methods: tuple[str, ...]
    options: tuple[str, ...]
    carry: tuple[str, ...]
    monitors: tuple[str, ...]

    @classmethod
    def read(cls, lib, where, n_mon: int) -> "SolverLayout":
        lib.miura_layout.restype = ctypes.c_char_p
        lists = dict(line.split(":", 1) for line in lib.miura_layout().decode().splitlines() if line)
        layout = cls(*(tuple(n for n in lists[k].split(",") if n) for k in ("status", "method", "option", "carry",
                                                                              "monitor")))
        expect = tuple(f.name for f in fields(SolverOptions) if f.name != "method")
        if (layout.options != expect or layout.methods != LIBRARY_METHODS
                or not set(layout.statuses) <= set(STATUS_INFO) or len(layout.monitors) != n_mon):
            raise RuntimeError(f"the compiled model in {where} has solver layout {layout}, which this runtime does "
                               f"not know (options {expect}, methods {LIBRARY_METHODS}): rebuild the model")
        return layout

    def status_message(self, status: int) -> str:
        """What a status code means."""
        return STATUS_INFO[self.statuses[status]] if 0 <= status < len(self.statuses) else f"unknown status {status}"

    def stats(self, carry: np.ndarray) -> dict:
        """The carry buffer's leading fields by name (counts as int)."""
        return {k: (int(carry[i]) if k in _COUNTS else float(carry[i])) for i, k in enumerate(self.carry)}

    def monitors_of(self, carry: np.ndarray, n_dof: int) -> np.ndarray:
        """The monitors in a carry buffer: one row per DOF, `monitors` columns."""
        k, n = len(self.carry), len(self.monitors)
        return np.asarray(carry[k:k + n_dof * n]).reshape(n_dof, n)


class CompiledModel:
    """A loaded model library and its metadata (shared by all instances in a process)."""

    _cache: dict[str, "CompiledModel"] = {}

    def __init__(self, folder: str | Path):
        folder = Path(folder)
        meta_path = folder / "meta.json"
        if not meta_path.exists():
            raise FileNotFoundError(f"no compiled model in {folder} (meta.json missing)")
        self.folder = folder
        self.meta = json.loads(meta_path.read_text())
        declare_model(self.meta)  # its effects' parameters and variables are known from here on
        self.lib = ctypes.CDLL(str(folder / self.meta["library"]))
        L = self.lib
        L.miura_new.restype = ctypes.c_void_p
        vp, i, d = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        for name, args in (("miura_free", [vp]), ("miura_reset", [vp]), ("miura_integrate", [vp, i, d, d, _dp, _dp, _dp, _dp]),
                           ("miura_advance", [vp, i, d, d, d, _dp, _dp, _dp, _dp, i]),
                           ("miura_cosim_bind", [vp, i, _dp, _dp, _dp, _dp, _dp]), ("miura_cosim_step", [vp, d, d, d, i]),
                           ("miura_cosim_outputs", [vp]), ("miura_cosim_kinematics", [vp]),
                           ("miura_kinematics", [vp, _dp, _dp, _dp]), ("miura_vertices", [vp, _dp, _dp, _dp]),
                           ("miura_simulate", [vp, i, _dp, i, _dp, _dp, _dp, _dp, _dp, ctypes.POINTER(i)]),
                           ("miura_rhs", [vp, _dp, _dp, _dp, _dp]), ("miura_jac", [vp, _dp, _dp, _dp, _dp]),
                           ("miura_outputs", [vp, _dp, _dp, _dp, _dp]), ("miura_start", [vp, _dp, _dp, _dp]),
                           ("miura_reference", [vp, _dp, _dp, _dp]), ("miura_derived", [vp, i, _dp, _dp, _dp, _dp]),
                           ("miura_post", [vp, i, _dp, _dp, _dp, _dp, _dp, _dp, ctypes.POINTER(i)]),
                           ("miura_carry_get", [vp, _dp]), ("miura_carry_set", [vp, _dp])):
            getattr(L, name).argtypes = args
        dims = (ctypes.c_int * 13)()
        L.miura_dims(dims)
        (self.n_dof, self.n_quad, self.n_param, self.n_input, self.n_out, self.n_vert, self.n_state, self.n_carry,
         self.n_mon, self.n_kin, self.n_start, self.n_ref, self.n_derived) = list(dims)
        if self.n_dof != self.meta["n_dof"] or self.n_param != len(self.meta["param_names"]):
            raise RuntimeError(f"compiled model in {folder} does not match its meta.json")
        self.layout = SolverLayout.read(L, folder, self.n_mon)
        #: method name -> the library's code for it
        self.methods = {name: code for code, name in enumerate(self.layout.methods)}
        self.N = int(self.meta["N"])
        self.effects = tuple(self.meta["effects"])
        self.param_names = tuple(self.meta["param_names"])
        self.input_names = tuple(self.meta["input_names"])
        self.quad_names = tuple(self.meta["quad_names"])
        self.output_names = tuple(self.meta["output_names"])
        self.derived_names = tuple(self.meta["derived_names"])
        # the stiff solver's Jacobian: linked in (the FMU), or a second library bound on first use
        self._jacobian_lib = None
        self._lanes_lib = None  # the lockstep runs' four-lane right-hand side (ensure_lanes); False: none here
        if self.meta.get("jacobian", "linked") == "separate":
            L.miura_set_jacobian.argtypes = [ctypes.c_void_p]
            L.miura_has_jacobian.restype = ctypes.c_int
            self.jacobian_bound = bool(L.miura_has_jacobian())
        else:
            self.jacobian_bound = True

    def bind_jacobian(self, folder: str | Path) -> None:
        """Plug in the separately compiled Jacobian (``casadi_model.separate.build_jacobian_library``)."""
        meta = json.loads((Path(folder) / "meta.json").read_text())
        if (meta["N"], tuple(meta["effects"]), tuple(meta.get("per_half_cell", ()))) != (
                self.N, self.effects, tuple(self.meta.get("per_half_cell", ()))):
            raise RuntimeError(f"the Jacobian library in {folder} is for another model")
        jlib = ctypes.CDLL(str(Path(folder) / meta["library"]))
        self.lib.miura_set_jacobian(ctypes.cast(jlib.miura_jacobian, ctypes.c_void_p))
        self._jacobian_lib = jlib  # keep it loaded
        self.jacobian_bound = True

    def ensure_jacobian(self) -> None:
        """Bind the Jacobian if this library was built without it, building it on first use (this
        needs casadi and a C compiler: in process, never in the FMU, whose library links it)."""
        if self.jacobian_bound:
            return
        if "jacobian" not in _builders:
            raise RuntimeError("this model library has no Jacobian (needed by rodas4) and nothing here can build "
                               "it (that needs casadi_model and a C compiler); build the model with its Jacobian linked")
        self.bind_jacobian(_builders["jacobian"](self.N, self.effects, per_half_cell=tuple(self.meta.get("per_half_cell", ()))))

    def ensure_lanes(self) -> bool:
        """Bind the four-lane right-hand side of the lockstep runs (`miura_fmu.lockstep`), building its library on
        first use; whether the library has it bound (False: it has no lanes code, or this machine or model none)."""
        if not hasattr(self.lib, "miura_set_dynamics4"):
            return False
        if self._lanes_lib is None:
            try:
                folder = Path(_builders["dynamics4"](self.N, self.effects,
                                                     per_half_cell=tuple(self.meta.get("per_half_cell", ()))))
            except (KeyError, RuntimeError, ValueError):  # no builder here, no lanes code, or no lanes form
                self._lanes_lib = False
            else:
                self._lanes_lib = ctypes.CDLL(str(folder / json.loads((folder / "meta.json").read_text())["library"]))
                self.lib.miura_set_dynamics4.argtypes = [ctypes.c_void_p]
                self.lib.miura_set_dynamics4(ctypes.cast(self._lanes_lib.miura_dynamics4, ctypes.c_void_p))
        return self._lanes_lib is not False

    @classmethod
    def load(cls, folder: str | Path) -> "CompiledModel":
        key = str(Path(folder).resolve())
        if key not in cls._cache:
            cls._cache[key] = cls(folder)
        return cls._cache[key]

    def instance(self) -> "Instance":
        return Instance(self)


class Closing:
    """Frees its native resources in `close()` (a subclass's), also on garbage collection."""

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


class Instance(Closing):
    """One workspace of a compiled model: the integrator's carried state lives here."""

    def __init__(self, model: CompiledModel):
        self.model = model
        self._ws = model.lib.miura_new()
        if not self._ws:
            raise MemoryError("could not allocate the model workspace")
        self._free = model.lib.miura_free

    def close(self) -> None:
        if self._ws:
            self._free(self._ws)
            self._ws = None

    def reset(self) -> None:
        self.model.lib.miura_reset(self._ws)

    # -- carried solver state ------------------------------------------------------------
    def carry(self) -> np.ndarray:
        buf = np.empty(self.model.n_carry)
        self.model.lib.miura_carry_get(self._ws, as_pointer(buf))
        return buf

    def set_carry(self, buf: np.ndarray) -> None:
        buf = np.ascontiguousarray(buf, dtype=float)
        if buf.shape != (self.model.n_carry,):
            raise ValueError(f"solver state must have {self.model.n_carry} values, got {buf.shape}")
        self.model.lib.miura_carry_set(self._ws, as_pointer(buf))

    def stats(self) -> dict:
        return self.model.layout.stats(self.carry())

    @property
    def monitor_names(self) -> tuple[str, ...]:
        """The names of the columns of `monitors` (`SolverLayout.monitors`)."""
        return self.model.layout.monitors

    def monitors(self) -> np.ndarray:
        """One row per DOF, the columns `monitor_names` (fold first time (-1: never), fold count, max |q|,
        its time, first zero crossing, count); `monitor_columns` reads them by name."""
        return self.model.layout.monitors_of(self.carry(), self.model.n_dof)

    def entry(self, name: str):
        """The library function `name` with this workspace bound as its first argument: one foreign call
        and no Python frame per use (for per-step paths). Valid until `close`."""
        return functools.partial(getattr(self.model.lib, name), self._ws)

    # -- evaluation -------------------------------------------------------------------------
    def _vec(self, v, n, what):
        a = np.ascontiguousarray(v, dtype=float).reshape(-1)
        if a.size != n:
            raise ValueError(f"`{what}` must have {n} values, got {a.size}")
        return a

    def _eval(self, fname: str, size: int, *args) -> np.ndarray:
        """The one place that calls an evaluation function of the library; a status becomes SolverError."""
        out = np.empty(size)
        st = getattr(self.model.lib, fname)(self._ws, *[as_pointer(a if a.size else np.zeros(1)) for a in args], as_pointer(out))
        if st:
            raise SolverError(st, fname, self.model.layout.status_message(st))
        return out

    def _xpu(self, x, p, u=None) -> list:
        m = self.model
        return [self._vec(x, m.n_state, "x"), self._vec(p, m.n_param, "p")] + (
            [] if u is None else [self._vec(u, m.n_input, "u")])

    def rhs(self, x, p, u=()) -> np.ndarray:
        """x' = F(x, p, u)."""
        return self._eval("miura_rhs", self.model.n_state, *self._xpu(x, p, u))

    def jacobian(self, x, p, u=()) -> np.ndarray:
        """dF/dx (n_state x n_state)."""
        self.model.ensure_jacobian()
        n = self.model.n_state
        return self._eval("miura_jac", n * n, *self._xpu(x, p, u)).reshape(n, n, order="F")

    def outputs(self, x, p, u=()) -> np.ndarray:
        """theta, omega, x[i], y[i] of vertices (i,1), T, V and the effects' outputs (meta 'output_names')."""
        return self._eval("miura_outputs", self.model.n_out, *self._xpu(x, p, u))

    def kinematics(self, x, p) -> np.ndarray:
        """The leading outputs theta, omega, x[i], y[i] alone (4 x 2N values, no energies)."""
        return self._eval("miura_kinematics", self.model.n_kin, *self._xpu(x, p))

    def vertices(self, x, p) -> np.ndarray:
        """Vertices (i,j), j = 1..4, i = 0..2N: array (4, 2N+1, 3)."""
        return self._eval("miura_vertices", self.model.n_vert, *self._xpu(x, p)).reshape(4, 2 * self.model.N + 1, 3)

    def start_state(self, s, p) -> np.ndarray:
        """x0 from the start values s (meta 'start_names': theta_init[1..2N], theta_dot_init[1..2N]), p."""
        m = self.model
        return self._eval("miura_start", m.n_state, self._vec(s, m.n_start, "s"), self._vec(p, m.n_param, "p"))

    def reference(self, x0, p) -> np.ndarray:
        """The start reference r of the start state x0: the positions x[i], y[i] and T + V."""
        return self._eval("miura_reference", self.model.n_ref, *self._xpu(x0, p))

    def derived(self, X, p, r) -> np.ndarray:
        """The derived outputs (``model.derived_names``: energy accounts and residual, dx, dy, the tip) at
        the states X (one per row) against the start reference r: array (rows of X, n_derived)."""
        m = self.model
        X = np.ascontiguousarray(np.atleast_2d(X), dtype=float)
        if X.shape[1] != m.n_state:
            raise ValueError(f"`X` must have {m.n_state} columns (the state), got {X.shape[1]}")
        D = np.empty((X.shape[0], m.n_derived))
        m.lib.miura_derived(self._ws, X.shape[0], as_pointer(X), as_pointer(self._vec(p, m.n_param, "p")),
                            as_pointer(self._vec(r, m.n_ref, "r")), as_pointer(D))
        return D

    def post(self, X, p, u, r) -> tuple[np.ndarray, np.ndarray, int, int]:
        """The outputs Y and the derived outputs D at the stored states X (one per row) against the start reference
        r, from one generated function: (Y, D, status, the first row whose values are not finite or -1)."""
        m = self.model
        X = np.ascontiguousarray(np.atleast_2d(X), dtype=float)
        if X.shape[1] != m.n_state:
            raise ValueError(f"`X` must have {m.n_state} columns (the state), got {X.shape[1]}")
        Y, D = np.empty((X.shape[0], m.n_out)), np.empty((X.shape[0], m.n_derived))
        bad = ctypes.c_int(-1)
        u = self._vec(u, m.n_input, "u") if m.n_input else np.zeros(1)
        st = m.lib.miura_post(self._ws, X.shape[0], as_pointer(X), as_pointer(self._vec(p, m.n_param, "p")), as_pointer(u),
                              as_pointer(self._vec(r, m.n_ref, "r")), as_pointer(Y), as_pointer(D), ctypes.byref(bad))
        return Y, D, int(st), bad.value

    # -- integration ------------------------------------------------------------------------
    def integrate(self, t0: float, t1: float, x: np.ndarray, p: np.ndarray, u: np.ndarray, opts: np.ndarray,
                  method: int) -> int:
        """Advance x (float64, contiguous, modified in place) from t0 to t1; return the status."""
        if METHODS[self.model.layout.methods[method]].needs_jacobian:
            self.model.ensure_jacobian()
        return self.model.lib.miura_integrate(self._ws, method, t0, t1, as_pointer(x), as_pointer(p), as_pointer(u), as_pointer(opts))

    def advance(self, t: float, t_target: float, x: np.ndarray, p: np.ndarray, u: np.ndarray, opts: np.ndarray,
                method: int, t_stop: float = math.inf, restart: bool = False) -> int:
        """The state x at t (modified in place) becomes the state at t_target, continuing from the lead
        point of the last call (see miura_advance); return the status. On failure nothing changes."""
        if METHODS[self.model.layout.methods[method]].needs_jacobian and not self.model.jacobian_bound:
            self.model.ensure_jacobian()
        return self.model.lib.miura_advance(self._ws, method, t, t_target, t_stop, as_pointer(x), as_pointer(p), as_pointer(u),
                                            as_pointer(opts), int(restart))

    def simulate(self, t: np.ndarray, x0, p, u, options: SolverOptions, outputs: bool = True):
        """States and outputs at the grid t; returns (X, Y, status, reached index). ``outputs`` False: the states
        only (Y None; `post` computes the outputs from them)."""
        m = self.model
        if options.method_info.needs_jacobian:
            m.ensure_jacobian()
        t = np.ascontiguousarray(t, dtype=float)
        p = self._vec(p, m.n_param, "p")
        u = self._vec(u, m.n_input, "u") if m.n_input else np.zeros(1)
        X = np.zeros((t.size, m.n_state))
        X[0] = self._vec(x0, m.n_state, "x0")
        Y = np.full((t.size, m.n_out), np.nan) if outputs else None
        reached = ctypes.c_int(0)
        st = m.lib.miura_simulate(self._ws, m.methods[options.method], as_pointer(t), int(t.size), as_pointer(p), as_pointer(u),
                                  as_pointer(options.vector()), as_pointer(X), None if Y is None else as_pointer(Y),
                                  ctypes.byref(reached))
        r = reached.value
        if r + 1 < t.size:
            X[r + 1:] = np.nan
        return X, Y, int(st), r


__all__ = ["Closing", "CompiledModel", "Instance", "STATUS_INFO", "SolverError", "SolverLayout", "as_pointer",
           "monitor_columns", "set_builder"]
