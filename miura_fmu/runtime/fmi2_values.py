"""The variables of a generic FMI 2.0 co-simulation slave: registration, the value table, lazily
evaluated outputs, typed get/set by value reference, and error reporting; nothing of any model.

`Fmi2Values` is the part of `miura_fmu.runtime.fmi2.Fmi2Adapter` (its subclass, which adds the state
machine, stepping and the FMU state) that holds the variables. The Real variables come first, and
their values live in one array ``R`` indexed by value reference, so an fmi2GetReal is one fancy-index
(its index array kept per list of value references). Outputs may be evaluated lazily in nested
levels (`set_levels`): reading one makes its level current first, with no Python call when one
evaluation does it. A model's inputs are one block of value references written through to the
model's array. Errors go to the host through the FMU's status shim (`miura_fmu/fmu/shim.c`, loaded
with ctypes), so they are seen with debug logging off and the call returns fmi2Error.
"""
from __future__ import annotations

import ctypes
import math
import traceback
from pathlib import Path
from typing import Callable

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

_INF = math.inf


def load_shim(resources: str | None, identifier: str):
    """The FMU binary's status/log entry points, or None outside an FMU (at build time, in tests)."""
    if not resources:
        return None
    path = Path(resources).parent / "binaries" / "linux64" / f"{identifier}.so"
    try:
        lib = ctypes.CDLL(str(path))
        lib.miura_shim_log.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p]
        lib.miura_shim_status.argtypes = [ctypes.c_int]
        return lib
    except (OSError, AttributeError):
        return None


class Fmi2Values:
    """The variables of one slave instance. `slave` is the pythonfmu `Fmi2Slave` of the FMU's script (its
    variable registry and log); `n_real`: how many Real variables are registered (first). The subclass
    keeps the FMI state (``_mode``, ``_stepping``, ``_t``) and whether a change is pending (``_changed``)."""

    def __init__(self, slave, n_real: int):
        self.slave = slave
        self.vars = slave.vars
        self.R = np.zeros(n_real)
        self._shim = load_shim(slave.resources, slave.modelName)
        self._level = [0] * n_real  # the lazy-output level each slot needs
        self._alias: dict[int, int] = {}  # value reference -> the slot it reads
        self._int_level: dict[int, int] = {}
        self._levels: list = []  # per level k = 1, 2, ...: (the level it needs first, evaluate() -> status)
        self._fresh = self._top = 0  # the table is current up to this level
        self._in_lo = self._in_hi = self._input_keep = 0
        self._inputs = np.zeros(0)
        self._units: dict[int, str] = {}
        self._plans: dict = {}
        self._n_reals = 0

    # -- variables ----------------------------------------------------------------------------
    def real(self, name: str, causality: Fmi2Causality, variability: Fmi2Variability, description: str, *,
             setter: Callable[[float], bool] | None = None, level: int = 0, reads: int | None = None) -> int:
        """Register a Real variable; its value is R[its value reference]. `setter(value) -> accepted`
        validates a parameter (reporting why not); `level`: the lazy level an output needs; `reads`: the
        slot it reads instead of its own (an output equal to another)."""
        vr = len(self.vars)
        if vr >= self.R.size or vr != self._n_reals:
            raise RuntimeError(f"Real `{name}`: the {self.R.size} Real variables are registered first")
        self._n_reals += 1
        R, slot = self.R, vr if reads is None else reads
        kw = {"initial": Fmi2Initial.exact} if causality == Fmi2Causality.parameter else {}
        self.slave.register_variable(Real(name, causality=causality, variability=variability, description=description,
                                          getter=(lambda: R[slot]), setter=setter, **kw), nested=False)
        self._level[vr] = level
        if reads is not None:
            self._alias[vr] = reads
        return vr

    def inputs(self, names, descriptions, units, target: np.ndarray, keep: int) -> list[int]:
        """Register continuous Real inputs (one contiguous block of value references) whose values are
        written through to `target`. A new value is a change, after which the lazy outputs up to level
        `keep` are still current; a non-finite value is refused."""
        vrs = [self.real(nm, Fmi2Causality.input, Fmi2Variability.continuous, d) for nm, d in zip(names, descriptions)]
        if vrs:
            self._in_lo, self._in_hi = vrs[0], vrs[-1] + 1
            self._inputs, self._input_keep = target, keep
            self.R[self._in_lo:self._in_hi] = target[:len(vrs)]
            self._units = dict(zip(vrs, units))
        return vrs

    def integer(self, name: str, causality: Fmi2Causality, variability: Fmi2Variability, description: str,
                getter: Callable[[], int], setter: Callable[[int], bool] | None = None, level: int = 0) -> int:
        """Register an Integer variable (after the Reals); `level` as for `real`."""
        kw = {"initial": Fmi2Initial.exact} if causality == Fmi2Causality.parameter else {}
        var = Integer(name, causality=causality, variability=variability, description=description, getter=getter,
                      setter=setter, **kw)
        self.slave.register_variable(var, nested=False)
        self._int_level[var.value_reference] = level
        return var.value_reference

    def set_levels(self, levels) -> None:
        """The lazily evaluated outputs: ``levels[k - 1] = (base, evaluate)`` makes level k current
        (``evaluate() -> status``, 0: success) once level `base` < k is."""
        self._levels = list(levels)
        self._top = len(self._levels)

    # -- errors ------------------------------------------------------------------------------------
    def error(self, msg: str, status: Fmi2Status = Fmi2Status.error) -> None:
        """Log `msg` so the host sees it with debug logging off, and raise the call's status."""
        msg = msg.replace("%", " percent")
        category = f"logStatus{status.name.capitalize()}"
        if self._shim is not None:
            self._shim.miura_shim_log(int(status), category.encode(), msg.encode())
            self._shim.miura_shim_status(int(status))
        else:
            self.slave.log(msg, status, category)

    def _failed(self, call: str, e: Exception) -> None:
        self.error(f"{call} failed: {type(e).__name__}: {e}\n" + traceback.format_exc(limit=4))

    # -- lazy outputs --------------------------------------------------------------------------
    def _bring(self, need: int) -> None:
        """Make the value table current up to level `need`."""
        if self._fresh >= need:
            return
        base, evaluate = self._levels[need - 1]
        if self._fresh < base:
            self._bring(base)
        self._fresh = need
        st = evaluate()
        if st:
            self._evaluation_failed(st)

    def _evaluation_failed(self, st: int) -> None:
        self.error(f"the outputs at t = {self._t:.9g} s could not be evaluated: {self._describe_evaluation(st)}")

    # -- typed get/set by value reference ----------------------------------------------------------
    def _not_of_type(self, call: str, typ: str, vr) -> None:
        var = self.vars.get(vr)
        if var is None:
            self.error(f"{call}: value reference {vr} is unknown: this FMU's value references are 0 .. "
                       f"{len(self.vars) - 1} (see modelDescription.xml)")
        else:
            self.error(f"{call}: variable `{var.name}` (value reference {vr}) is of type {type(var).__name__}, "
                       f"not {typ}: use fmi2{'Get' if 'Get' in call else 'Set'}{type(var).__name__}")

    def _plan(self, key: tuple):
        """(slots of R, the lazy level they need) for the value references `key`, or None if one is not
        a Real; kept for the next call."""
        n = self.R.size
        if not all(isinstance(vr, int) and 0 <= vr < n for vr in key):
            return None
        slots = [self._alias.get(vr, vr) for vr in key]
        plan = (np.array(slots, dtype=np.intp), max([0] + [self._level[s] for s in slots]))
        if len(self._plans) < 256:
            self._plans[key] = plan
        return plan

    def get_real(self, vrs):
        try:
            key = tuple(vrs)
            plan = self._plans.get(key)
            if plan is None:
                plan = self._plan(key)
                if plan is None:  # an unknown value reference: report it
                    n = self.R.size
                    for vr in key:
                        if not (isinstance(vr, int) and 0 <= vr < n):
                            self._not_of_type("fmi2GetReal", "Real", vr)
                    self._bring(self._top)
                    return [float(self.R[self._alias.get(vr, vr)]) if isinstance(vr, int) and 0 <= vr < n
                            else float("nan") for vr in key]
            idx, need = plan
            if self._fresh < need:
                base, evaluate = self._levels[need - 1]
                if self._fresh >= base:  # one evaluation (the common case: no Python call)
                    self._fresh = need
                    st = evaluate()
                    if st:
                        self._evaluation_failed(st)
                else:
                    self._bring(need)
            return self.R[idx].tolist()
        except Exception as e:
            self.error(f"fmi2GetReal failed: {type(e).__name__}: {e}")
            return [float("nan")] * len(vrs)

    def get_integer(self, vrs):
        try:
            out = []
            for vr in vrs:
                var = self.vars.get(vr)
                if isinstance(var, Integer):
                    self._bring(self._int_level[vr])
                    out.append(int(var.getter()))
                else:
                    self._not_of_type("fmi2GetInteger", "Integer", vr)
                    out.append(0)
            return out
        except Exception as e:
            self.error(f"fmi2GetInteger failed: {type(e).__name__}: {e}")
            return [0] * len(vrs)

    def get_boolean(self, vrs):
        for vr in vrs:
            self._not_of_type("fmi2GetBoolean", "Boolean (this FMU has no Boolean variables)", vr)
        return [False] * len(vrs)

    def get_string(self, vrs):
        for vr in vrs:
            self._not_of_type("fmi2GetString", "String (this FMU has no String variables)", vr)
        return [""] * len(vrs)

    def set_boolean(self, vrs, values):
        for vr in vrs:
            self._not_of_type("fmi2SetBoolean", "Boolean (this FMU has no Boolean variables)", vr)

    def set_string(self, vrs, values):
        for vr in vrs:
            self._not_of_type("fmi2SetString", "String (this FMU has no String variables)", vr)

    def _settable(self, call: str, typ: type, vr, value) -> bool:
        """Whether `vr` is a variable of type `typ` that may be set now (else report why not)."""
        var = self.vars.get(vr)
        if not isinstance(var, typ):
            self._not_of_type(call, typ.__name__, vr)
        elif var.setter is None:
            self.error(f"{call}: variable `{var.name}` (value reference {vr}) is an output: it cannot be set")
        elif var.variability == Fmi2Variability.fixed and self._mode in ("stepping", "terminated"):
            self.error(f"{call}: parameter `{var.name}` is fixed: it can only be set before "
                       f"fmi2ExitInitializationMode (got {value!r} at t = {self._t:.9g} s); value unchanged")
        else:
            return True
        return False

    def set_real(self, vrs, values):
        try:
            R, lo, hi = self.R, self._in_lo, self._in_hi
            for vr, v in zip(vrs, values):
                if lo <= vr < hi:  # an input (the common case in a coupled run)
                    if v == R[vr]:
                        continue  # the value it had: not a change
                    if not (-_INF < v < _INF):
                        self.error(f"fmi2SetReal: input `{self.vars[vr].name}` = {v!r} is invalid: it must be a "
                                   f"finite number ({self._units[vr]}); value unchanged (still {float(R[vr])!r})")
                        continue
                    self._inputs[vr - lo] = R[vr] = v
                    self._changed = True
                    if self._fresh > self._input_keep:
                        self._fresh = self._input_keep
                elif self._settable("fmi2SetReal", Real, vr, v):
                    if self._stepping and v == R[vr]:
                        continue  # the value it had: not a change
                    if self.vars[vr].setter(v):
                        R[vr] = float(v)
        except Exception as e:
            self._failed("fmi2SetReal", e)

    def set_integer(self, vrs, values):
        try:
            for vr, v in zip(vrs, values):
                if self._settable("fmi2SetInteger", Integer, vr, v):
                    self.vars[vr].setter(v)
        except Exception as e:
            self._failed("fmi2SetInteger", e)



__all__ = ["Fmi2Values", "load_shim"]
