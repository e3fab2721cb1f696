"""The design's trajectory on the C path: the compiled forward run and its discrete adjoint as one CasADi
function.

`CompiledTrajectory(name, library, t_grid, rtol, atol)` is a CasADi function ``(x0, p, tf) -> (X, J)``: the
states at the grid times t_1 .. t_K (2n x K) and the objective J = int_0^t_K G dt of the problem,
computed by a compiled run over the design's derivative library (`derivative_library.build_adjoint_library`:
CVODES with its adjoint module, ``csrc/design_cvodes.c``, or Dormand-Prince with its discrete adjoint,
``csrc/design_adjoint.c``); its reverse derivative (any number of seeds) is that run's compiled adjoint,
one backward pass for all seeds. Everything the design builds on X and J (the tip on the
grid, the KS aggregates, the base force) stays symbolic around it, so CasADi chains their derivatives
through this one. Counts of the work (RHS evaluations, steps, adjoint products) accumulate in `work`.
"""
from __future__ import annotations

import ctypes as C
import json
import os
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

from casadi_model.codegen import build_c_library
from ...runtime import CSRC as RUNTIME_CSRC
from .derivative_library import DERIVATIVE_LIBRARY

_dp = C.POINTER(C.c_double)
#: the C of the compiled runs (design_cvodes.c, design_adjoint.c, design_common.h; the model's workspace, mass matrix,
#: acceleration and Jacobian blocks, the Dormand-Prince tableau, the statuses and CVODE's forward problem are the
#: runtime's: csrc/miura_model.h, miura_dopri5.h, miura_shared.h, miura_cvode_glue.h)
CSRC = Path(__file__).resolve().parent / "csrc"


#: CVODES's steps between checkpoints: (the first run's, the least), then twice the last run's steps. CVODES
#: allocates the interpolation data of one interval up front, two vectors a step, and computes a run longer
#: than one interval again in the backward pass, interval by interval. Measured at N = 6, a uniform point (742
#: steps): one J 0.0190 s with 8000 steps an interval (the former fixed size), 0.0157 s with 4000, 0.0141 s
#: with 2000; with 1000 the optimum's 3700-step runs were computed again in the backward pass (0.45 s per
#: gradient against 0.18 s)
CHECKPOINTS = (8000, 1000)
ADJOINT_LIBRARY = "libmiura_design_adjoint.so"
#: the compiled runs: their source and what they link beyond the derivative library and libm
ADJOINT_KINDS = {
    "cvodes": ("design_cvodes.c", ["-lsundials_cvodes", "-lsundials_nvecserial", "-lsundials_sunlinsoldense",
                                   "-lsundials_sunmatrixdense"]),
    "dopri5": ("design_adjoint.c", []),
}


def build_adjoint_library(folder: Path, n_dof: int, n_param: int, kind: str = "cvodes") -> Path:
    """The compiled forward run and its adjoint over the derivative library in `folder` (linked to it by its
    path): ``kind`` "cvodes" (``csrc/design_cvodes.c``, CVODES's adjoint module, Debian's
    libsundials-dev) or "dopri5" (``csrc/design_adjoint.c``, the discrete adjoint of Dormand-Prince);
    compiled at -O2 with the project's warnings as errors and cached by a hash of the sources and that library
    (`codegen.build_c_library`); a second or two."""
    meta = json.loads((folder / "meta.json").read_text())
    source, libs = ADJOINT_KINDS[kind]
    # the source and every header it may include (the design's and the runtime's), copied beside it to compile
    files = {p.name: p.read_bytes() for p in [CSRC / source, *sorted(CSRC.glob("*.h")), *sorted(RUNTIME_CSRC.glob("*.h"))]}
    flags = ["-O2", "-fPIC", "-fno-fast-math", f"-DMDA_N={n_dof}", f"-DMDA_NP={n_param}",
             f"-DMDA_MASS_RANK={int(meta['mass_rank'])}"]
    # the derivative library by its path: every model's has the same file name, and a library needed by name is
    # the one of that name already loaded (another model's, in a process that has one)
    try:
        entry = build_c_library(f"adjoint-{kind}", files, source, ADJOINT_LIBRARY, flags,
                                link=(str(folder / DERIVATIVE_LIBRARY), *libs), depends=(meta["key"],),
                                meta={"derivatives": meta["key"]})
    except RuntimeError as e:
        hint = (" (the CVODES run needs SUNDIALS with CVODES: install Debian's libsundials-dev, or use "
                "solver='casadi')") if kind == "cvodes" and "sundials" in str(e) else ""
        raise RuntimeError(f"building the design's adjoint failed{hint}: {e}") from None
    return entry / ADJOINT_LIBRARY



def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_dp)


def _array(buffer, n: int) -> np.ndarray:
    """A CasADi input buffer as an array (read only, valid during the call); an absent input is zeros."""
    return np.zeros(n) if buffer is None else np.frombuffer(buffer, dtype=float)


class _Library:
    """The derivative library's forward and adjoint entry points (ctypes)."""

    def __init__(self, path: str):
        # RTLD_DEEPBIND: its SUNDIALS (Debian's) before any other SUNDIALS in the process (scikit-sundae's, which
        # the in-process cvode method loads, has another ABI)
        L = C.CDLL(path, mode=os.RTLD_NOW | os.RTLD_LOCAL | getattr(os, "RTLD_DEEPBIND", 0))
        L.mda_forward.argtypes = [_dp, _dp, _dp, C.c_int, _dp, C.c_double, C.c_double, C.c_long, C.c_long, _dp,
                                  _dp, C.POINTER(C.c_void_p), _dp]
        L.mda_forward.restype = C.c_int
        L.mda_backward.argtypes = [C.c_void_p, C.c_int, C.c_int, _dp, _dp, _dp, _dp, _dp, _dp]
        L.mda_backward.restype = C.c_int
        L.mda_free.argtypes = [C.c_void_p]
        L.mda_statuses.restype = C.c_char_p
        dims = (C.c_int * 2)()
        L.mda_dims(dims)
        self.n_dof, self.n_param = dims[0], dims[1]
        #: the statuses by code, the model library's (csrc/miura_shared.h)
        self.statuses = L.mda_statuses().decode().rstrip(",").split(",")
        self.lib = L

    def message(self, status: int) -> str:
        name = self.statuses[status] if 0 <= status < len(self.statuses) else None
        return STATUS.get(name, f"status {status}")


#: what a failed run says, by the status's name
STATUS = {"max_steps": "too many steps", "step_underflow": "step size underflow", "non_finite": "a non-finite value",
          "singular": "a singular mass matrix", "bad_argument": "a bad argument",
          "domain": "a half-cell folded over itself"}


class CompiledTrajectory(ca.Callback):
    """``(x0, p, tf) -> (X, J)`` by the compiled forward run; its reverse derivative the compiled adjoint."""

    def __init__(self, name: str, library_path: str, t_grid, rtol: float, atol: float, max_steps: int = 1_000_000):
        ca.Callback.__init__(self)
        self._L = _Library(library_path)
        self.nx, self.np = 2 * self._L.n_dof, self._L.n_param
        self.t = np.ascontiguousarray(t_grid, dtype=float)
        self.K = self.t.size - 1
        self.rtol, self.atol, self.max_steps = float(rtol), float(atol), int(max_steps)
        #: CVODES's steps between checkpoints, sized to the last run (`CHECKPOINTS`)
        self.checkpoint_steps = min(self.max_steps, CHECKPOINTS[0])
        self.work = {"forward_runs": 0, "backward_runs": 0, "rhs_evaluations": 0, "steps": 0, "jacobians": 0,
                     "runs_over_one_interval": 0, "adjoint_products": 0, "backward_rhs_evaluations": 0,
                     "backward_jacobians": 0, "backward_steps": 0, "backward_restarts": 0,
                     "forward_seconds": 0.0, "backward_seconds": 0.0}
        self._tape = None
        self._key: bytes | None = None
        self._last: tuple = (None, 0.0)
        self._fresh = False
        self._reverse: dict = {}
        self.construct(name, {"enable_fd": False})

    def __del__(self):
        if getattr(self, "_tape", None):
            self._L.lib.mda_free(self._tape)
            self._tape = None

    # -- the CasADi side ----------------------------------------------------------------------
    def get_n_in(self):
        return 3

    def get_n_out(self):
        return 2

    def get_name_in(self, i):
        return ("x0", "p", "tf")[i]

    def get_name_out(self, i):
        return ("X", "J")[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense((self.nx, self.np, 2)[i], 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.nx, self.K) if i == 0 else ca.Sparsity.dense(1, 1)

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        """CasADi's buffers as they are (no copies into DM): X is column-major, a column per grid time, as
        the compiled run writes it."""
        x0, p, tf = (_array(a, n) for a, n in zip(arg, (self.nx, self.np, 2)))
        if self._key != x0.tobytes() + p.tobytes() + tf.tobytes():  # the last run's, taped: not run again
            self._last = self.forward(x0, p, tf)
        X, J = self._last
        if res[0] is not None:
            np.frombuffer(res[0], dtype=float)[:] = X
        if res[1] is not None:
            np.frombuffer(res[1], dtype=float)[0] = J
        return 0

    def has_reverse(self, nadj):
        return True

    def get_reverse(self, nadj, name, inames, onames, opts):
        rev = _Reverse(name, self, nadj)
        self._reverse[(nadj, name)] = rev  # CasADi keeps no Python reference: keep one
        return rev

    # -- the compiled runs ----------------------------------------------------------------------
    def forward(self, x0: np.ndarray, p: np.ndarray, tf: np.ndarray) -> tuple[np.ndarray, float]:
        """The run from x0 with parameters p and rest tip tf, taped for the adjoint."""
        x0, p, tf = (np.ascontiguousarray(v, dtype=float) for v in (x0, p, tf))
        if self._tape:
            self._L.lib.mda_free(self._tape)
            self._tape, self._key = None, None
        X = np.zeros(self.K * self.nx)
        J = np.zeros(1)
        stats = np.zeros(4)
        tape = C.c_void_p()
        t0 = time.perf_counter()
        st = self._L.lib.mda_forward(_ptr(x0), _ptr(p), _ptr(tf), self.K, _ptr(self.t), self.rtol, self.atol,
                                     self.max_steps, self.checkpoint_steps, _ptr(X), _ptr(J), C.byref(tape),
                                     _ptr(stats))
        self.work["forward_seconds"] += time.perf_counter() - t0
        self._tape = tape.value
        self.work["forward_runs"] += 1
        self.work["rhs_evaluations"] += int(stats[0])
        self.work["steps"] += int(stats[1])
        self.work["runs_over_one_interval"] += int(stats[3] > 1)  # its backward pass computes it again
        if not st:
            self.checkpoint_steps = min(self.max_steps, max(CHECKPOINTS[1], 2 * int(stats[1])))
        self.work["jacobians"] += int(stats[2])
        if st:
            raise RuntimeError(f"the compiled design run failed: {self._L.message(st)}")
        self._key = x0.tobytes() + p.tobytes() + tf.tobytes()
        self._fresh = True
        return X, float(J[0])

    def backward(self, x0, p, tf, adj_X: np.ndarray, adj_J: np.ndarray, nadj: int):
        """(adj_x0, adj_p, adj_tf) for nadj seeds, from the tape of the run at (x0, p, tf) (run again if the
        last run was elsewhere)."""
        x0, p, tf = (np.ascontiguousarray(v, dtype=float) for v in (x0, p, tf))
        if self._key != x0.tobytes() + p.tobytes() + tf.tobytes() or not self._fresh:  # a tape serves one backward pass
            self._last = self.forward(x0, p, tf)
        self._fresh = False
        ax0, ap, atf = np.zeros(nadj * self.nx), np.zeros(nadj * self.np), np.zeros(nadj * 2)
        stats = np.zeros(5)
        t0 = time.perf_counter()
        st = self._L.lib.mda_backward(self._tape, nadj, self.K, _ptr(np.ascontiguousarray(adj_J, dtype=float)),
                                      _ptr(np.ascontiguousarray(adj_X, dtype=float)), _ptr(ax0), _ptr(ap), _ptr(atf),
                                      _ptr(stats))
        self.work["backward_seconds"] += time.perf_counter() - t0
        self.work["backward_runs"] += 1
        self.work["adjoint_products"] += int(stats[0])
        self.work["backward_jacobians"] += int(stats[1])
        self.work["backward_rhs_evaluations"] += int(stats[2])
        self.work["backward_steps"] += int(stats[3])
        self.work["backward_restarts"] += int(stats[4])  # CVODES's, at grid cotangents
        if st:
            raise RuntimeError(f"the compiled adjoint failed: {self._L.message(st)}")
        return ax0, ap, atf


class _Reverse(ca.Callback):
    """The reverse derivative of a `CompiledTrajectory` for nadj seeds: inputs (x0, p, tf, X, J, adj_X,
    adj_J), outputs (adj_x0, adj_p, adj_tf), each seed a block of columns."""

    def __init__(self, name: str, parent: CompiledTrajectory, nadj: int):
        ca.Callback.__init__(self)
        self.parent, self.nadj = parent, nadj
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return 7

    def get_n_out(self):
        return 3

    def get_sparsity_in(self, i):
        P, a = self.parent, self.nadj
        return [ca.Sparsity.dense(P.nx, 1), ca.Sparsity.dense(P.np, 1), ca.Sparsity.dense(2, 1),
                ca.Sparsity.dense(P.nx, P.K), ca.Sparsity.dense(1, 1), ca.Sparsity.dense(P.nx, P.K * a),
                ca.Sparsity.dense(1, a)][i]

    def get_sparsity_out(self, i):
        P, a = self.parent, self.nadj
        return [ca.Sparsity.dense(P.nx, a), ca.Sparsity.dense(P.np, a), ca.Sparsity.dense(2, a)][i]

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        """CasADi's buffers as they are: the seeds' columns (adj_X: K per seed) in the compiled adjoint's
        layout."""
        P, a = self.parent, self.nadj
        x0, p, tf = (_array(v, n) for v, n in zip(arg[:3], (P.nx, P.np, 2)))
        adj_X, adj_J = _array(arg[5], P.nx * P.K * a), _array(arg[6], a)
        for out, value in zip(res, P.backward(x0, p, tf, adj_X, adj_J, a)):
            if out is not None:
                np.frombuffer(out, dtype=float)[:] = value
        return 0


def resolved_solver(model, solver: str) -> str:
    """`DesignSettings.solver` as run: "auto" is "cvodes" where its library builds (SUNDIALS with CVODES:
    Debian's libsundials-dev), else "casadi", said once on stderr."""
    if solver != "auto":
        return solver
    try:
        build_adjoint_library(model.folder, model.n_dof, len(model.param_names), "cvodes")
        return "cvodes"
    except RuntimeError as e:
        if "libsundials-dev" not in str(e):
            raise
        if not _FALLBACK_SAID:
            print("miura: the compiled CVODES adjoint needs SUNDIALS with CVODES (Debian's libsundials-dev); the "
                  "design runs CVODES through CasADi instead (slower gradients)", file=sys.stderr)
            _FALLBACK_SAID.append(True)
        return "casadi"


_FALLBACK_SAID: list = []


__all__ = ["ADJOINT_KINDS", "CompiledTrajectory", "build_adjoint_library", "resolved_solver"]
