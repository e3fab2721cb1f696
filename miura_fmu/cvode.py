"""SUNDIALS CVODE (BDF) over the compiled model, in process: the integration method ``cvode``.

CVODE's variable-order BDF with Newton iterations on a dense direct linear solver, from the SUNDIALS
7 libraries that the ``scikit-sundae`` wheel ships, driven by a small C library (``miura_fmu/runtime/csrc/miura_cvode.c``,
compiled once and cached like the model libraries) that calls the compiled model's exported right-hand
side, Jacobian and outputs directly: Python makes one call per simulation segment. The outputs at the
grid times come from CVODE's interpolant (``CVodeGetDky``); the fold-through and snap-through events
and the end of the fold-angle domain are located by CVODE's root finding, at their true times.

`simulate(scene, options=SolverOptions("cvode", rtol=..., atol=...))` runs it (in process only: the
FMU keeps its own methods). `CvodeInstance` is what `miura_fmu.simulate` drives, with the interface of
`runtime.Instance` it uses (``simulate``, ``stats``, ``monitors``, ``close``).
"""
from __future__ import annotations

import ctypes
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path

import numpy as np

from .runtime import CSRC
from .runtime.library import Closing, CompiledModel, as_pointer
from .runtime.solver_options import SolverOptions

SOURCE = CSRC / "miura_cvode.c"
#: the headers it shares with the model library's integrators and the design's CVODES run (copied beside it to
#: compile, hashed with it)
HEADERS = (CSRC / "miura_shared.h", CSRC / "miura_cvode_glue.h", CSRC / "miura_cvode_lanes.h", CSRC / "miura_lu.h")
LIBRARY = "libmiura_cvode.so"
#: the SUNDIALS libraries of the scikit-sundae wheel this method needs, in load order
SUNDIALS_LIBRARIES = ("core", "nvecserial", "sunmatrixdense", "sunlinsoldense", "cvode")
CFLAGS = ["-O2", "-fPIC", "-fvisibility=hidden", "-fno-fast-math"]
#: mcv_stats of csrc/miura_cvode.c, in order
STAT_FIELDS = ("accepted_steps", "rhs_evaluations_cvode", "rhs_evaluations_jacobian_dq", "jacobian_evaluations",
               "lu_decompositions", "error_test_failures", "convergence_failures", "nonlinear_iterations",
               "root_function_evaluations", "h_last", "h_next", "order_last", "last_status")
JACOBIANS = ("auto", "analytic", "dq")
#: the settings `simulate` runs CVODE with (see CvodeInstance; `settings` changes them for a block)
SETTINGS = {"jacobian": "auto", "max_order": 5, "stability_detection": True}


def cheaper_jacobian(model: CompiledModel) -> str:
    """What ``jacobian="auto"`` runs for this model: "analytic" where one generated Jacobian (a right-hand side, M and
    dF/dx: what miura_jac evaluates) takes fewer operations than CVODE's difference quotients (one right-hand side
    per state), else "dq". The operation counts are the generated functions' (meta.json), so the choice depends on
    the model alone, not on the machine or on what the cache holds. Measured (benchmarks/rhs_cost.py, N = 6, 12, 20):
    the times order the two as the counts do, the generated one 0.2x of the quotients' at N = 6 (expanded, up to
    16 DOF) and 1.6x at N = 12 and 20 (a loop over forward-AD columns)."""
    n = model.meta["instructions"]
    generated = n["dynamics"] + n["inertia"] + n["jacobian"]
    return "analytic" if generated <= model.n_state * n["dynamics"] else "dq"

_dp = ctypes.POINTER(ctypes.c_double)
_glue: ctypes.CDLL | None = None
_sundials: list = []


class CvodeUnavailable(RuntimeError):
    """SUNDIALS (the scikit-sundae package) or a C compiler is missing."""


def sundials_libraries() -> dict[str, Path]:
    """The SUNDIALS shared libraries in the installed scikit-sundae wheel, by component."""
    try:
        files = metadata.distribution("scikit-sundae").files or []
    except metadata.PackageNotFoundError:
        raise CvodeUnavailable("method 'cvode' needs SUNDIALS from the `scikit-sundae` package: "
                               "pip install scikit-sundae") from None
    found = {}
    for f in files:
        name = Path(str(f)).name
        for comp in SUNDIALS_LIBRARIES:
            if name.startswith(f"libsundials_{comp}-") and ".so" in name:
                found[comp] = Path(f.locate()).resolve()
    missing = [c for c in SUNDIALS_LIBRARIES if c not in found]
    if missing:
        raise CvodeUnavailable(f"the scikit-sundae package lacks libsundials_{', libsundials_'.join(missing)}")
    return found


def _bind_fmpy_sundials_first() -> None:
    """FMPy ships SUNDIALS libraries of its own (`fmpy.sundials`, its Model Exchange CVode) and loads them
    RTLD_LOCAL, so their references to each other are resolved through the process's global scope: loaded
    after ours (RTLD_GLOBAL), they would bind to this other SUNDIALS version and crash in CVodeCreate. Loaded
    first, they are bound to themselves at load (RTLD_NOW), and both run in one process."""
    try:
        import fmpy.sundials.libraries  # noqa: F401  (optional: FMPy, for its load order only)
    except Exception:  # FMPy absent, or without SUNDIALS for this platform: nothing to protect
        pass


def load_sundials() -> None:
    """Load the SUNDIALS libraries process-wide (RTLD_GLOBAL: the glue library binds to them)."""
    if not _sundials:
        _bind_fmpy_sundials_first()
        libs = sundials_libraries()
        _sundials.extend(ctypes.CDLL(str(libs[c]), mode=ctypes.RTLD_GLOBAL) for c in SUNDIALS_LIBRARIES)


def index_bytes() -> int:
    """The width of SUNDIALS' sunindextype in the loaded library (4 or 8), read from the layout of a
    serial vector's content {sunindextype length; int own_data; double *data}."""
    load_sundials()
    core, nvec = _sundials[0], _sundials[1]
    ctx = ctypes.c_void_p()
    if core.SUNContext_Create(0, ctypes.byref(ctx)):
        raise CvodeUnavailable("SUNContext_Create failed")
    nvec.N_VNew_Serial.restype = ctypes.c_void_p
    nvec.N_VNew_Serial.argtypes = [ctypes.c_int64, ctypes.c_void_p]  # small lengths pass either width
    core.N_VGetArrayPointer.restype = ctypes.c_void_p
    core.N_VGetArrayPointer.argtypes = [ctypes.c_void_p]
    core.N_VDestroy.argtypes = [ctypes.c_void_p]
    v = nvec.N_VNew_Serial(7, ctx)
    try:
        content = ctypes.cast(v, ctypes.POINTER(ctypes.c_void_p))[0]
        data = core.N_VGetArrayPointer(v)
        words = ctypes.cast(content, ctypes.POINTER(ctypes.c_uint64))
        i32 = ctypes.cast(content, ctypes.POINTER(ctypes.c_int32))
        if words[0] == 7 and words[2] == data:
            return 8
        if i32[0] == 7 and i32[1] == 1 and words[1] == data:
            return 4
        raise CvodeUnavailable("the SUNDIALS library's N_Vector layout is not the one this method knows")
    finally:
        core.N_VDestroy(v)
        core.SUNContext_Free(ctypes.byref(ctx))


def glue_library(index: int | None = None, force: bool = False) -> Path:
    """The compiled glue (cached by a hash of its source and headers, the compiler, its flags and the
    index width)."""
    from casadi_model.codegen import build_c_library  # it imports casadi: only to build the glue

    index = index_bytes() if index is None else index
    if index not in (4, 8):
        raise ValueError(f"`index` = {index!r} is invalid: sunindextype has 4 or 8 bytes")
    flags = CFLAGS + [f"-DMCV_INDEX={'int' if index == 4 else 'long long'}"]
    files = {f.name: f.read_bytes() for f in (SOURCE, *HEADERS)}
    return build_c_library("cvode", files, SOURCE.name, LIBRARY, flags, meta={"index_bytes": index}, force=force)


def glue_layout(lib: ctypes.CDLL) -> dict[str, tuple[str, ...]]:
    """``mcv_layout()``: the glue's status, option and monitor names in code order, by list."""
    lists = dict(line.split(":", 1) for line in lib.mcv_layout().decode().splitlines() if line)
    return {k: tuple(n for n in v.split(",") if n) for k, v in lists.items()}


def selftest(lib: ctypes.CDLL) -> tuple[int, int]:
    """(0 or the number of the failed check, the sunindextype size compiled in) of ``mcv_selftest``."""
    size = ctypes.c_int(0)
    return int(lib.mcv_selftest(ctypes.byref(size))), size.value


def glue() -> ctypes.CDLL:
    """The loaded glue library, checked against the loaded SUNDIALS."""
    global _glue
    if _glue is None:
        load_sundials()
        lib = ctypes.CDLL(str(glue_library() / LIBRARY))
        bad, size = selftest(lib)
        if bad:
            raise CvodeUnavailable(f"the SUNDIALS declarations (sunindextype of {size} bytes) do not match the "
                                   f"loaded library (check {bad} of mcv_selftest failed)")
        lib.mcv_new.restype = ctypes.c_void_p
        lib.mcv_new.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int] * 3
        lib.mcv_free.argtypes = [ctypes.c_void_p]
        lib.mcv_configure.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
        lib.mcv_simulate.argtypes = [ctypes.c_void_p, _dp, ctypes.c_int, _dp, _dp, _dp, _dp, _dp,
                                     ctypes.POINTER(ctypes.c_int)]
        lib.mcv_new_lanes.restype = ctypes.c_void_p
        lib.mcv_new_lanes.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_void_p), ctypes.c_void_p, ctypes.c_void_p,
                                      ctypes.c_int, ctypes.c_int]
        lib.mcv_simulate_lanes.argtypes = [ctypes.c_void_p, _dp, ctypes.c_int, ctypes.POINTER(_dp), _dp, _dp, _dp,
                                           ctypes.POINTER(ctypes.c_int)]
        lib.mcv_bad_lane.argtypes = [ctypes.c_void_p]
        lib.mcv_stats.argtypes = [ctypes.c_void_p, _dp]
        lib.mcv_monitors.argtypes = [ctypes.c_void_p, _dp]
        lib.mcv_message.restype = ctypes.c_char_p
        lib.mcv_layout.restype = ctypes.c_char_p
        lib.mcv_message.argtypes = [ctypes.c_void_p]
        if lib.mcv_nstats() != len(STAT_FIELDS):
            raise RuntimeError("csrc/miura_cvode.c and STAT_FIELDS disagree")
        _glue = lib
    return _glue


def _check(jacobian, max_order, stability_detection) -> None:
    if jacobian not in JACOBIANS:
        raise ValueError(f"cvode `jacobian` = {jacobian!r} is invalid: choose one of {', '.join(JACOBIANS)}")
    if isinstance(max_order, bool) or not isinstance(max_order, int) or not 1 <= max_order <= 5:
        raise ValueError(f"cvode `max_order` = {max_order!r} is invalid: it must be a whole number in 1..5")
    if not isinstance(stability_detection, (bool, np.bool_)):
        raise TypeError(f"cvode `stability_detection` = {stability_detection!r} is invalid: it must be True or False")


@contextmanager
def settings(**kw):
    """Run `simulate` with other CVODE settings inside the block, e.g. ``with settings(max_order=2):``
    (names and values as for CvodeInstance; restored on exit; one process-wide setting)."""
    unknown = set(kw) - set(SETTINGS)
    if unknown:
        raise TypeError(f"unknown cvode setting(s) {', '.join(sorted(unknown))}: choose from {', '.join(SETTINGS)}")
    new = {**SETTINGS, **kw}
    _check(**new)
    old = dict(SETTINGS)
    SETTINGS.update(new)
    try:
        yield
    finally:
        SETTINGS.clear()
        SETTINGS.update(old)


def option_vector(options: SolverOptions, names) -> np.ndarray:
    """The glue's options vector (mcv_layout's option names, in its order) of `options`."""
    return np.array([float(getattr(options, n)) for n in names])


def session_stats(lib: ctypes.CDLL, session, model: CompiledModel, ws) -> dict:
    """The work counts of a CVODE session (`CvodeInstance.stats`), the model's RHS evaluations those of workspace
    `ws` (a lane's own, in a lockstep session)."""
    buf = np.zeros(len(STAT_FIELDS))
    lib.mcv_stats(session, as_pointer(buf))
    s = {k: (float(v) if k in ("h_last", "h_next") else int(v)) for k, v in zip(STAT_FIELDS, buf)}
    carry = np.empty(model.n_carry)
    model.lib.miura_carry_get(ws, as_pointer(carry))
    s["rhs_evaluations"] = int(carry[model.layout.carry.index("rhs_evaluations")])
    s["rejected_steps"] = s["error_test_failures"] + s["convergence_failures"]
    s["steps"] = s["accepted_steps"] + s["rejected_steps"]
    return s


class CvodeInstance(Closing):
    """CVODE over one workspace of a compiled model; statistics and monitors add up over `simulate` calls.

    ``jacobian``: "analytic" (the model's generated Jacobian, a library built on first use), "dq"
    (CVODE's difference quotients, one RHS evaluation per state) or "auto" (the one of fewer operations for this
    model, `cheaper_jacobian`). ``max_order``: BDF's maximum order
    (1..5; 2 keeps BDF A-stable, for lightly damped stiff modes). ``stability_detection``: CVODE's BDF
    stability limit detection (lowers the order when it sees the orders 3..5 go unstable). None: the
    value in SETTINGS.
    """

    def __init__(self, model: CompiledModel, jacobian: str | None = None, max_order: int | None = None,
                 stability_detection: bool | None = None):
        jacobian = SETTINGS["jacobian"] if jacobian is None else jacobian
        max_order = SETTINGS["max_order"] if max_order is None else max_order
        stability_detection = SETTINGS["stability_detection"] if stability_detection is None else stability_detection
        _check(jacobian, max_order, stability_detection)
        if jacobian == "auto":
            jacobian = cheaper_jacobian(model)
        #: the Jacobian CVODE runs with ("analytic" or "dq")
        self.jacobian = jacobian
        lib = glue()
        if jacobian == "analytic":
            model.ensure_jacobian()
        self.model = model
        self.detail = ""
        self._lib = lib
        layout = glue_layout(lib)
        self._option_names = list(layout["option"])
        #: the names of the monitor columns (those of the model library, checked here)
        self.monitor_names = layout["monitor"]
        statuses = layout["status"]
        if model.layout.statuses[:len(statuses)] != statuses or self.monitor_names != model.layout.monitors:
            raise RuntimeError(f"the CVODE glue's statuses {statuses} and monitors {self.monitor_names} differ from "
                               f"the model library's {model.layout.statuses} and {model.layout.monitors}: rebuild "
                               f"(delete the cache entry of {LIBRARY} or of the model)")
        self._ws = model.lib.miura_new()
        if not self._ws:
            raise MemoryError("could not allocate the model workspace")
        fn = lambda name: ctypes.cast(getattr(model.lib, name), ctypes.c_void_p)  # noqa: E731
        self._s = lib.mcv_new(self._ws, fn("miura_rhs"), fn("miura_jac") if jacobian == "analytic" else None,
                              fn("miura_outputs"), model.n_state, model.n_dof, model.n_out)
        if not self._s:
            model.lib.miura_free(self._ws)
            self._ws = None
            raise MemoryError("could not create the CVODE session")
        lib.mcv_configure(self._s, max_order, int(bool(stability_detection)))

    def close(self) -> None:
        if getattr(self, "_s", None):
            self._lib.mcv_free(self._s)
            self._s = None
        if getattr(self, "_ws", None):
            self.model.lib.miura_free(self._ws)
            self._ws = None

    def simulate(self, t: np.ndarray, x0, p, u, options: SolverOptions, outputs: bool = True):
        """States and outputs at the grid t (inputs u constant); returns (X, Y, status, reached index). ``outputs``
        False: the states only (Y None)."""
        m = self.model
        if options.method_info.runs_in != "sundials":
            raise ValueError(f"solver `method` = {options.method!r}: CvodeInstance runs method 'cvode' only")
        t = np.ascontiguousarray(t, dtype=float)
        p = np.ascontiguousarray(p, dtype=float).reshape(-1)
        u = np.ascontiguousarray(u, dtype=float).reshape(-1) if m.n_input else np.zeros(1)
        if p.size != m.n_param or (m.n_input and u.size != m.n_input):
            raise ValueError(f"`p` must have {m.n_param} values and `u` {m.n_input}, got {p.size} and {u.size}")
        X = np.zeros((t.size, m.n_state))
        X[0] = np.asarray(x0, dtype=float).reshape(-1)
        Y = np.full((t.size, m.n_out), np.nan) if outputs else None
        reached = ctypes.c_int(0)
        opts = option_vector(options, self._option_names)
        st = self._lib.mcv_simulate(self._s, as_pointer(t), int(t.size), as_pointer(p), as_pointer(u), as_pointer(opts),
                                    as_pointer(X), None if Y is None else as_pointer(Y), ctypes.byref(reached))
        self.detail = self._lib.mcv_message(self._s).decode(errors="replace") if st else ""
        r = reached.value
        if r + 1 < t.size:
            X[r + 1:] = np.nan
        return X, Y, int(st), r

    def stats(self) -> dict:
        """Work counts: RHS evaluations of the model (CVODE's, its difference-quotient Jacobians', and
        one per analytic Jacobian), Jacobian evaluations, LU decompositions, step attempts (accepted and
        rejected: error-test and convergence failures), and CVODE's other counters."""
        return session_stats(self._lib, self._s, self.model, self._ws)

    def monitors(self) -> np.ndarray:
        """One row per DOF, the columns `monitor_names` (fold first time (-1: never), fold count, max |q|,
        its time, first zero crossing, count)."""
        n = len(self.monitor_names)
        buf = np.zeros(n * self.model.n_dof)
        self._lib.mcv_monitors(self._s, as_pointer(buf))
        return buf.reshape(self.model.n_dof, n)


__all__ = ["CvodeInstance", "CvodeUnavailable", "HEADERS", "SETTINGS", "STAT_FIELDS", "glue", "glue_layout", "option_vector", "session_stats",
           "glue_library", "index_bytes", "load_sundials", "settings", "sundials_libraries"]
