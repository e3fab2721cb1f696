"""A generic FMI 2.0 co-simulation slave over pythonfmu 0.7.0; it knows nothing of the model it serves.

`Fmi2Adapter` is what every co-simulation slave needs: the FMI 2.0 state machine (which call is
allowed in which state; a call made in the wrong one is fmi2Error with a message naming the state),
fmi2DoStep's checks (communicationStepSize > 0, currentCommunicationPoint = the FMU's time) and
stepping, and the FMU state (and its bytes); its base `Fmi2Values` (`fmi2_values.py`) holds the
variables: the value table, typed get/set by value reference, errors through the status shim.

A model plugs in with `attach` (see `Model`) after registering its variables (`real`, `inputs`,
`integer`, `set_levels`), and supplies ``advance(t, t_target, t_cap, restart) -> status``. Steps
may run past the communication point, up to stopTime (fmi2SetupExperiment), except after a change
(`mark_changed`: a new input or tunable value), when the step stops at its point. The per-step
paths (fmi2DoStep, fmi2GetReal, fmi2SetReal of an input) make no Python call beyond the adapter's own
method. pythonfmu 0.7.0 turns a Python exception into fmi2Fatal, so every call catches and reports.
"""
from __future__ import annotations

import json
import math
from typing import Callable, Protocol

from .fmi2_values import Fmi2Values

_INF = math.inf
STATE_VERSION = 4
#: the callbacks pythonfmu makes on a slave instance: the script's class routes them to its adapter
FMI_METHODS = ("setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step", "terminate",
               "get_real", "get_integer", "get_boolean", "get_string", "set_real", "set_integer", "set_boolean",
               "set_string", "_get_fmu_state", "_set_fmu_state")
#: the FMI 2.0 co-simulation states (pythonfmu tracks none)
STATE_NAMES = {"instantiated": "Instantiated (after fmi2Instantiate or fmi2Reset)",
               "initialization": "Initialization Mode", "stepping": "slaveInitialized (stepping)",
               "terminated": "Terminated"}


def state_to_bytes(state) -> bytes:
    """A saved FMU state as bytes (fmi2SerializeFMUstate): JSON, floats round-trip exactly."""
    return json.dumps(state, allow_nan=True).encode("utf-8")


def state_from_bytes(data: bytes):
    return json.loads(data.decode("utf-8"))


class Model(Protocol):
    """What a model gives its adapter."""

    #: (t, t_target, t_cap, restart) -> status (0: success): the state at t becomes that at t_target
    advance: Callable[[float, float, float, bool], int]

    def start(self) -> None:
        """The start state from the current parameters (fills the value table)."""

    def step_error(self, status: int) -> str:
        """What a failed `advance` status means."""

    def evaluation_error(self, status: int) -> str:
        """What a failed output evaluation status means."""

    def save(self) -> dict:
        """The model's part of the FMU state (JSON-ready)."""

    def restore(self, state: dict) -> None:
        """Go back to a saved state (raise ValueError if it is not this model's)."""


class Fmi2Adapter(Fmi2Values):
    """One slave instance's FMI side. `slave` is the pythonfmu `Fmi2Slave` of the FMU's script (its
    variable registry and log); `n_real`: how many Real variables the model registers (first)."""

    def __init__(self, slave, n_real: int):
        super().__init__(slave, n_real)
        self._model: Model | None = None
        self._changed = False  # since the last step: the next one restarts
        self._t0 = 0.0
        self._set_time(0.0)
        self._set_stop(_INF)
        self._mode = "instantiated"

    def attach(self, model: Model) -> None:
        """Serve `model` (after its variables are registered), starting it."""
        self._model = model
        self.advance = model.advance
        self.reinitialize()

    # -- what the model tells the adapter ---------------------------------------------------
    @property
    def stepping(self) -> bool:
        return self._stepping

    def mark_changed(self, keep: int = 0) -> None:
        """Something the next step depends on changed: it restarts; the lazy outputs above `keep` are stale."""
        self._changed = True
        if self._fresh > keep:
            self._fresh = keep

    def _describe_evaluation(self, st: int) -> str:
        return self._model.evaluation_error(st)

    def reinitialize(self) -> None:
        """The start state again (before stepping: after a parameter changed)."""
        self._set_time(self._t0)
        self._model.start()
        self._changed = False
        self._fresh = self._top

    # -- the state machine ----------------------------------------------------------------------
    @property
    def _mode(self) -> str:
        return self._fmi_mode

    @_mode.setter
    def _mode(self, mode: str) -> None:
        self._fmi_mode = mode
        self._stepping = mode == "stepping"

    def _set_time(self, t: float) -> None:
        """The FMU's time, and the tolerance of fmi2DoStep's currentCommunicationPoint around it."""
        self._t = t
        self._t_tol = 1e-9 * max(1.0, abs(t))

    def _set_stop(self, t_stop: float) -> None:
        """stopTime (inf: none), and the window in which a step's end is taken to be stopTime."""
        self._t_stop = t_stop
        tol = 1e-9 * max(1.0, abs(t_stop)) if math.isfinite(t_stop) else 0.0
        self._snap_lo, self._snap_hi = t_stop - tol, t_stop + tol

    def _wrong_state(self, call: str, allowed: str) -> bool:
        """Report `call` made in the wrong FMI state; True if it was (the call must then do nothing)."""
        modes = allowed.split()
        if self._mode in modes:
            return False
        need = " or ".join(STATE_NAMES[m] for m in modes)
        if self._mode == "terminated":
            hint = "the instance was terminated: fmi2Reset returns it to Instantiated"
        else:
            hint = {"stepping": "call fmi2SetupExperiment, fmi2EnterInitializationMode and "
                                "fmi2ExitInitializationMode first",
                    "instantiated": "only fmi2Reset returns an instance to Instantiated",
                    "initialization": "call fmi2EnterInitializationMode first"}[modes[0]]
        self.error(f"{call} is not allowed in state {STATE_NAMES[self._mode]}: it is allowed in {need} only "
                   f"({hint}); nothing was done")
        return True

    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        try:
            if self._wrong_state("fmi2SetupExperiment", "instantiated"):
                return
            t0 = float(start_time)
            if not math.isfinite(t0):
                self.error(f"fmi2SetupExperiment: startTime = {t0!r} is invalid: it must be a finite number of "
                           "seconds; nothing was done")
                return
            t_stop = _INF if stop_time is None else float(stop_time)
            if not t_stop > t0:  # NaN, or not after the start: no limit (the master's own business)
                t_stop = _INF
            self._t0 = t0
            self._set_time(t0)
            self._set_stop(t_stop)
        except Exception as e:  # never let an exception become fmi2Fatal
            self._failed("fmi2SetupExperiment", e)

    def enter_initialization_mode(self):
        if not self._wrong_state("fmi2EnterInitializationMode", "instantiated"):
            self._mode = "initialization"

    def exit_initialization_mode(self):
        try:
            if not self._wrong_state("fmi2ExitInitializationMode", "initialization"):
                self.reinitialize()
                self._mode = "stepping"
        except Exception as e:
            self._failed("fmi2ExitInitializationMode", e)

    def terminate(self):
        if not self._wrong_state("fmi2Terminate", "stepping"):
            self._mode = "terminated"

    def _check_step(self, current_time: float, step_size: float) -> bool:
        """FMI 2.0: communicationStepSize must be > 0, and the step starts where the FMU is (tc_i+1 = tc_i + hc_i)."""
        if self._wrong_state("fmi2DoStep", "stepping"):
            return False
        t, h = float(current_time), float(step_size)
        if not (math.isfinite(h) and h > 0.0):
            self.error(f"fmi2DoStep: communicationStepSize = {h!r} is invalid: FMI 2.0 requires a finite number "
                       f"of seconds > 0; nothing was done (the FMU stays at t = {self._t:.17g} s)")
            return False
        if not math.isfinite(t) or abs(t - self._t) > 1e-9 * max(1.0, abs(self._t)):
            self.error(f"fmi2DoStep: currentCommunicationPoint = {t!r} s does not match the FMU's time "
                       f"t = {self._t!r} s (the end of the last step, or the time of a state set with "
                       "fmi2SetFMUstate): the FMU cannot jump in time; call fmi2DoStep from the FMU's time "
                       "(to 1e-9 relative), or restore an FMU state; nothing was done")
            return False
        return True

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            t = self._t
            fast_ok = self._stepping and 0.0 < step_size < _INF and -self._t_tol <= current_time - t <= self._t_tol
            if not fast_ok and not self._check_step(current_time, step_size):  # reports what is wrong
                return False
            t1 = current_time + step_size
            t_stop = self._t_stop
            if self._snap_lo <= t1 <= self._snap_hi and t < t_stop:
                t1 = t_stop  # the last step ends at stopTime, whatever the master's rounding
            restart = self._changed
            # steps may run past t1 up to stopTime; after a change the step stops at t1, since a master
            # that changed something may well change it again
            st = self.advance(t, t1, t1 if restart or t1 >= t_stop else t_stop, restart)
            if st:
                self.error(f"fmi2DoStep from t = {current_time:.9g} s with h = {step_size:.6g} s failed: "
                           f"{self._model.step_error(st)}; the state is left at t = {t:.9g} s")
                return False
            self._t = t1
            self._t_tol = 1e-9 * max(1.0, abs(t1))
            self._changed = False
            self._fresh = 0  # the outputs are evaluated when read
            return True
        except Exception as e:  # never let an exception become fmi2Fatal
            self._failed(f"fmi2DoStep at t = {current_time!r} s", e)
            return False

    # -- the FMU state: everything needed to continue exactly ------------------------------------------
    def _get_fmu_state(self):
        try:
            self._bring(self._top)  # the value table saved is that of the state saved
            return {"version": STATE_VERSION, "t": self._t, "t0": self._t0, "t_stop": self._t_stop,
                    "mode": self._mode, "changed": self._changed, "R": self.R.tolist(), **self._model.save()}
        except Exception as e:
            self._failed("fmi2GetFMUstate", e)
            return {}

    def _set_fmu_state(self, state):
        try:
            if state.get("version") != STATE_VERSION or len(state["R"]) != self.R.size:
                raise ValueError("the FMU state is not from this FMU (wrong version or sizes)")
            self._model.restore(state)
            self.R[:] = state["R"]
            self._fresh = self._top
            self._changed = bool(state["changed"])
            self._set_stop(float(state["t_stop"]))
            self._set_time(float(state["t"]))
            self._t0 = float(state["t0"])
            self._mode = state["mode"]
        except Exception as e:
            self.error(f"fmi2SetFMUstate: {type(e).__name__}: {e}")


__all__ = ["FMI_METHODS", "Fmi2Adapter", "Model", "state_from_bytes", "state_to_bytes"]
