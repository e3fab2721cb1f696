"""Loads a compiled tube model and runs its integrators: numpy and ctypes only, no casadi.

This is what runs inside the FMU. A model library (built by `casadi_model.codegen`) exports::

    miura_new / miura_free / miura_reset          one workspace per instance
    miura_integrate(ws, method, t0, t1, x, p, u, opts)      x in place
    miura_advance(ws, method, t, t_target, t_stop, x, p, u, opts, restart)
                                                  x in place, continuing from the lead point
    miura_simulate(ws, method, t[], nt, p, u, opts, X, Y, &reached)
    miura_rhs / miura_jac / miura_outputs / miura_kinematics / miura_vertices
    miura_carry_get / miura_carry_set             solver state carried between calls
    miura_cosim_bind / miura_cosim_step / miura_cosim_outputs
                                                  miura_advance and miura_outputs on arrays bound once

State x = (q, q', E) as listed in ``meta.json`` ('state_names').
"""
from __future__ import annotations

import ctypes
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

METHODS = {"rk4": 0, "dopri5": 1, "rodas4": 2}
METHOD_INFO = {
    "rk4": "classical fixed-step Runge-Kutta 4 (the paper's method; step `h`)",
    "dopri5": "adaptive explicit Dormand-Prince 5(4) (non-stiff)",
    "rodas4": "adaptive L-stable Rosenbrock RODAS4 with the exact Jacobian (stiff)",
}
#: methods that run in process only, beside those of the compiled library (METHODS); never in the FMU
IN_PROCESS_METHODS = {"cvode": "SUNDIALS CVODE, variable-order BDF over the compiled model (miura_fmu.cvode)"}
STATUS = {
    0: "success",
    1: "the maximum number of steps was reached (raise `max_steps`, or use method 'rodas4' for stiff cases)",
    2: "the step size fell below its floor (the solution may be singular here)",
    3: "a non-finite value (NaN or Inf) appeared in the model",
    4: "a singular matrix (mass matrix not positive definite, or singular iteration matrix)",
    5: "a bad argument reached the solver",
    6: ("a half-cell folded over itself (|theta| reached 180 deg), where the fold-angle model ends; "
        "add the `contact` effect or reduce the load"),
}
CARRY_FIELDS = ("h_next", "rhs_evaluations", "jacobian_evaluations", "lu_decompositions", "steps",
                "accepted_steps", "rejected_steps", "last_status", "h_last", "lead", "t_lead", "t_prev", "h_dense")
#: carry fields that are counts (the others are times and step sizes)
_COUNTS = frozenset({"rhs_evaluations", "jacobian_evaluations", "lu_decompositions", "steps", "accepted_steps",
                     "rejected_steps", "last_status", "lead"})
MONITOR_FIELDS = ("fold_first_time", "fold_count", "max_abs_q", "max_abs_q_time", "zero_first_time", "zero_count")

_dp = ctypes.POINTER(ctypes.c_double)


def monitors_of(carry: np.ndarray, n_dof: int, n_mon: int) -> np.ndarray:
    """The monitors in a carry buffer (see `Instance.monitors`)."""
    k = len(CARRY_FIELDS)
    return np.asarray(carry[k:k + n_dof * n_mon]).reshape(n_dof, n_mon)


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_dp)


class SolverError(RuntimeError):
    """The integrator stopped with a failure status (see `status`, `message`)."""

    def __init__(self, status: int, where: str):
        self.status = status
        self.message = STATUS.get(status, f"unknown status {status}")
        super().__init__(f"{where}: {self.message}")


@dataclass(frozen=True)
class SolverOptions:
    """Integration options. `rtol`/`atol` for the adaptive methods, `h` the RK4 step (s).

    `dense` (adaptive methods): True integrates continuously over the whole output grid and
    interpolates the outputs (DOPRI5's order-4 continuous extension, RODAS4's order-3 one), so the
    output grid does not limit the step size; False stops the integrator at every output time (what
    the FMU does when its master changes an input at every communication point). RK4 is fixed-step and always stops at output times.
    `max_steps` counts per output interval with dense = False, per run with dense = True.
    """

    method: str = "dopri5"
    rtol: float = 1e-8
    atol: float = 1e-10
    h: float = 1e-4
    h_max: float = 0.0
    max_steps: int = 10_000_000
    h_init: float = 0.0
    dense: bool = True

    def __post_init__(self):
        if self.method not in METHODS and self.method not in IN_PROCESS_METHODS:
            raise ValueError(f"solver `method` = {self.method!r} is invalid: choose one of "
                             f"{', '.join([*METHODS, *IN_PROCESS_METHODS])}")
        for name in ("rtol", "atol", "h"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                raise ValueError(f"solver option `{name}` = {v!r} is invalid: it must be a finite number > 0")
        if self.rtol < 1e-14:
            raise ValueError(f"solver option `rtol` = {self.rtol!r} is invalid: it must be >= 1e-14 (double precision)")
        for name in ("h_max", "h_init"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ValueError(f"solver option `{name}` = {v!r} is invalid: it must be a finite number >= 0 (0: automatic)")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ValueError(f"solver option `max_steps` = {self.max_steps!r} is invalid: it must be a whole number >= 1")
        if not isinstance(self.dense, (bool, np.bool_)):
            raise TypeError(f"solver option `dense` = {self.dense!r} is invalid: it must be True or False")

    def vector(self) -> np.ndarray:
        """The C options vector, laid out as O_RTOL..O_DENSE in csrc/miura_solvers.c."""
        return np.array([self.rtol, self.atol, self.h_max, self.h, float(self.max_steps), self.h_init,
                         1.0 if self.dense else 0.0])


#: length of the C options vector (O_NOPT in csrc/miura_solvers.c)
N_OPTIONS = 7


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
        self.lib = ctypes.CDLL(str(folder / self.meta["library"]))
        L = self.lib
        L.miura_new.restype = ctypes.c_void_p
        L.miura_free.argtypes = [ctypes.c_void_p]
        L.miura_reset.argtypes = [ctypes.c_void_p]
        L.miura_integrate.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double, _dp, _dp, _dp, _dp]
        L.miura_advance.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                    _dp, _dp, _dp, _dp, ctypes.c_int]
        L.miura_cosim_bind.argtypes = [ctypes.c_void_p, ctypes.c_int, _dp, _dp, _dp, _dp, _dp]
        L.miura_cosim_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                       ctypes.c_int]
        L.miura_cosim_outputs.argtypes = [ctypes.c_void_p]
        L.miura_cosim_kinematics.argtypes = [ctypes.c_void_p]
        L.miura_kinematics.argtypes = [ctypes.c_void_p, _dp, _dp, _dp]
        L.miura_simulate.argtypes = [ctypes.c_void_p, ctypes.c_int, _dp, ctypes.c_int, _dp, _dp, _dp, _dp, _dp,
                                     ctypes.POINTER(ctypes.c_int)]
        for name in ("miura_rhs", "miura_jac", "miura_outputs"):
            getattr(L, name).argtypes = [ctypes.c_void_p, _dp, _dp, _dp, _dp]
        L.miura_vertices.argtypes = [ctypes.c_void_p, _dp, _dp, _dp]
        L.miura_carry_get.argtypes = [ctypes.c_void_p, _dp]
        L.miura_carry_set.argtypes = [ctypes.c_void_p, _dp]
        dims = (ctypes.c_int * 10)()
        L.miura_dims(dims)
        (self.n_dof, self.n_quad, self.n_param, self.n_input, self.n_out, self.n_vert, self.n_state, self.n_carry,
         self.n_mon, self.n_kin) = list(dims)
        if self.n_dof != self.meta["n_dof"] or self.n_param != len(self.meta["param_names"]):
            raise RuntimeError(f"compiled model in {folder} does not match its meta.json")
        self.N = int(self.meta["N"])
        self.effects = tuple(self.meta["effects"])
        self.param_names = tuple(self.meta["param_names"])
        self.input_names = tuple(self.meta["input_names"])
        self.quad_names = tuple(self.meta["quad_names"])
        self.output_names = tuple(self.meta["output_names"])
        # the stiff solver's Jacobian: linked in (the FMU), or a second library bound on first use
        self._jacobian_lib = None
        if self.meta.get("jacobian", "linked") == "separate":
            L.miura_set_jacobian.argtypes = [ctypes.c_void_p]
            L.miura_has_jacobian.restype = ctypes.c_int
            self.jacobian_bound = bool(L.miura_has_jacobian())
        else:
            self.jacobian_bound = True

    def bind_jacobian(self, folder: str | Path) -> None:
        """Plug in the separately compiled Jacobian (``casadi_model.codegen.build_jacobian_library``)."""
        meta = json.loads((Path(folder) / "meta.json").read_text())
        if (meta["N"], tuple(meta["effects"]), tuple(meta.get("per_half_cell", ()))) != (
                self.N, self.effects, tuple(self.meta.get("per_half_cell", ()))):
            raise RuntimeError(f"the Jacobian library in {folder} is for another model")
        jlib = ctypes.CDLL(str(Path(folder) / meta["library"]))
        self.lib.miura_set_jacobian(ctypes.cast(jlib.mz_jacobian, ctypes.c_void_p))
        self._jacobian_lib = jlib  # keep it loaded
        self.jacobian_bound = True

    def ensure_jacobian(self) -> None:
        """Bind the Jacobian if this library was built without it, building it on first use (this
        needs casadi and a C compiler: in process, never in the FMU, whose library links it)."""
        if self.jacobian_bound:
            return
        try:
            from casadi_model.codegen import build_jacobian_library
        except ImportError:
            raise RuntimeError("this model library has no Jacobian (needed by rodas4) and casadi is not "
                               "available to build it; build the model with its Jacobian linked") from None
        self.bind_jacobian(build_jacobian_library(self.N, self.effects,
                                                  per_half_cell=tuple(self.meta.get("per_half_cell", ()))))

    @classmethod
    def load(cls, folder: str | Path) -> "CompiledModel":
        key = str(Path(folder).resolve())
        if key not in cls._cache:
            cls._cache[key] = cls(folder)
        return cls._cache[key]

    def instance(self) -> "Instance":
        return Instance(self)


class Instance:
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

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def reset(self) -> None:
        self.model.lib.miura_reset(self._ws)

    # -- carried solver state ------------------------------------------------------------
    def carry(self) -> np.ndarray:
        buf = np.empty(self.model.n_carry)
        self.model.lib.miura_carry_get(self._ws, _ptr(buf))
        return buf

    def set_carry(self, buf: np.ndarray) -> None:
        buf = np.ascontiguousarray(buf, dtype=float)
        if buf.shape != (self.model.n_carry,):
            raise ValueError(f"solver state must have {self.model.n_carry} values, got {buf.shape}")
        self.model.lib.miura_carry_set(self._ws, _ptr(buf))

    def stats(self) -> dict:
        c = self.carry()
        return {k: (int(c[i]) if k in _COUNTS else float(c[i])) for i, k in enumerate(CARRY_FIELDS)}

    def monitors(self) -> np.ndarray:
        """Per DOF: fold first time (-1: never), fold count, max |q|, its time, first zero crossing, count."""
        return monitors_of(self.carry(), self.model.n_dof, self.model.n_mon)

    # -- evaluation -------------------------------------------------------------------------
    def _vec(self, v, n, what):
        a = np.ascontiguousarray(v, dtype=float).reshape(-1)
        if a.size != n:
            raise ValueError(f"`{what}` must have {n} values, got {a.size}")
        return a

    def _call(self, fname: str, size: int, x, p, u) -> np.ndarray:
        """The one place that calls an evaluation function of the library; a status becomes SolverError."""
        m = self.model
        x, p, u = self._vec(x, m.n_state, "x"), self._vec(p, m.n_param, "p"), self._vec(u, m.n_input, "u")
        out = np.empty(size)
        st = getattr(m.lib, fname)(self._ws, _ptr(x), _ptr(p), _ptr(u if u.size else np.zeros(1)), _ptr(out))
        if st:
            raise SolverError(st, fname)
        return out

    def rhs(self, x, p, u=()) -> np.ndarray:
        """x' = F(x, p, u)."""
        return self._call("miura_rhs", self.model.n_state, x, p, u)

    def jacobian(self, x, p, u=()) -> np.ndarray:
        """dF/dx (n_state x n_state)."""
        self.model.ensure_jacobian()
        n = self.model.n_state
        return self._call("miura_jac", n * n, x, p, u).reshape(n, n, order="F")

    def outputs(self, x, p, u=()) -> np.ndarray:
        """theta, omega, x[i], y[i] of vertices (i,1), T, V (see meta 'output_names')."""
        return self._call("miura_outputs", self.model.n_out, x, p, u)

    def kinematics(self, x, p) -> np.ndarray:
        """The leading outputs theta, omega, x[i], y[i] alone (4 x 2N values, no energies)."""
        m = self.model
        x, p = self._vec(x, m.n_state, "x"), self._vec(p, m.n_param, "p")
        out = np.empty(m.n_kin)
        if m.lib.miura_kinematics(self._ws, _ptr(x), _ptr(p), _ptr(out)):
            raise SolverError(3, "miura_kinematics")
        return out

    def vertices(self, x, p) -> np.ndarray:
        """Vertices (i,j), j = 1..4, i = 0..2N: array (4, 2N+1, 3)."""
        m = self.model
        x, p = self._vec(x, m.n_state, "x"), self._vec(p, m.n_param, "p")
        out = np.empty(m.n_vert)
        m.lib.miura_vertices(self._ws, _ptr(x), _ptr(p), _ptr(out))
        return out.reshape(4, 2 * m.N + 1, 3)

    # -- integration ------------------------------------------------------------------------
    def integrate(self, t0: float, t1: float, x: np.ndarray, p: np.ndarray, u: np.ndarray, opts: np.ndarray,
                  method: int) -> int:
        """Advance x (float64, contiguous, modified in place) from t0 to t1; return the status."""
        if method == METHODS["rodas4"]:
            self.model.ensure_jacobian()
        return self.model.lib.miura_integrate(self._ws, method, t0, t1, _ptr(x), _ptr(p), _ptr(u), _ptr(opts))

    def advance(self, t: float, t_target: float, x: np.ndarray, p: np.ndarray, u: np.ndarray, opts: np.ndarray,
                method: int, t_stop: float = math.inf, restart: bool = False) -> int:
        """The state x at t (modified in place) becomes the state at t_target, continuing from the lead
        point of the last call (see miura_advance); return the status. On failure nothing changes."""
        if method == 2 and not self.model.jacobian_bound:  # rodas4 on a library built without its Jacobian
            self.model.ensure_jacobian()
        return self.model.lib.miura_advance(self._ws, method, t, t_target, t_stop, _ptr(x), _ptr(p), _ptr(u),
                                            _ptr(opts), int(restart))

    def simulate(self, t: np.ndarray, x0, p, u, options: SolverOptions):
        """States and outputs at the grid t; returns (X, Y, status, reached index)."""
        m = self.model
        if options.method == "rodas4":
            m.ensure_jacobian()
        t = np.ascontiguousarray(t, dtype=float)
        p = self._vec(p, m.n_param, "p")
        u = self._vec(u, m.n_input, "u") if m.n_input else np.zeros(1)
        X = np.zeros((t.size, m.n_state))
        X[0] = self._vec(x0, m.n_state, "x0")
        Y = np.full((t.size, m.n_out), np.nan)
        reached = ctypes.c_int(0)
        st = m.lib.miura_simulate(self._ws, METHODS[options.method], _ptr(t), int(t.size), _ptr(p), _ptr(u),
                                  _ptr(options.vector()), _ptr(X), _ptr(Y), ctypes.byref(reached))
        r = reached.value
        if r + 1 < t.size:
            X[r + 1:] = np.nan
        return X, Y, int(st), r
