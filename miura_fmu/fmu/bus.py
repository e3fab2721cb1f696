"""A rigid spacecraft bus in the plane: the pythonfmu script of the bus FMU (``BusBody.fmu``).

    M_b v' = force + thrust

``force_x``, ``force_y`` (inputs) are the force the boom exerts on the bus (the tube FMU's
``base_force_x``, ``_y``); force and thrust are held constant over each communication step, so a
step of h is exact: v += h (force + thrust) / M_b. The thrust (``thrust_x``, ``thrust_y``) acts in
the steps that start in [thrust_t0, thrust_t1) (in none if thrust_t1 <= thrust_t0); ``impulse_*``
is its time integral. ``acc_*`` = (force + thrust) / M_b is the acceleration over the last step (0
before the first): no output depends directly on an input, so coupling ``acc_*`` to the tube's
``base_acc_*`` closes the loop through one step of delay on this side.

pythonfmu executes this file at every fmi2Instantiate, so it stands alone (pythonfmu and the
standard library only). `miura_fmu.fmu.ssp.build_bus_fmu` builds it (``build_fmu.py --ssp``), with
the status shim `miura_fmu/fmu/shim.c` as the FMU's binary: an invalid value (not finite, M_b <= 0,
an output) is refused with fmi2Error and a logged message, and the value stays as it was.
"""
import ctypes
import math
from pathlib import Path

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

MODEL_IDENTIFIER = "BusBody"
#: name: (start, unit, description); all tunable
PARAMETERS = {
    "M_b": (0.5, "kg", "mass of the bus (> 0)"),
    "thrust_x": (0.0, "N", "thrust along x while it is on"),
    "thrust_y": (0.0, "N", "thrust along y while it is on"),
    "thrust_t0": (0.0, "s", "the thrust acts in the steps that start in [thrust_t0, thrust_t1)"),
    "thrust_t1": (0.0, "s", "end of the thrust (none if thrust_t1 <= thrust_t0)"),
}
INPUTS = {
    "force_x": ("N", "force on the bus along x (the boom's base_force_x), held over a step"),
    "force_y": ("N", "force on the bus along y (the boom's base_force_y), held over a step"),
}
OUTPUTS = {
    "v_x": ("m/s", "velocity of the bus along x"),
    "v_y": ("m/s", "velocity of the bus along y"),
    "acc_x": ("m/s2", "acceleration of the bus along x over the last step, (force_x + thrust) / M_b"),
    "acc_y": ("m/s2", "acceleration of the bus along y over the last step, (force_y + thrust) / M_b"),
    "impulse_x": ("N.s", "time integral of thrust_x"),
    "impulse_y": ("N.s", "time integral of thrust_y"),
}


def _shim(resources):
    """The FMU binary's log/status entry points (None outside an FMU)."""
    if not resources:
        return None
    try:
        lib = ctypes.CDLL(str(Path(resources).parent / "binaries" / "linux64" / f"{MODEL_IDENTIFIER}.so"))
        lib.miura_shim_log.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p]
        lib.miura_shim_status.argtypes = [ctypes.c_int]
        return lib
    except (OSError, AttributeError):
        return None


class BusBody(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.author = "miura-fmu"
        self.description = "Rigid spacecraft bus in the plane: M_b v' = force + thrust"
        self._lib = _shim(self.resources)
        self._values = {n: start for n, (start, _, _) in PARAMETERS.items()}
        self._values.update({n: 0.0 for n in (*INPUTS, *OUTPUTS)})
        for n, (_, _, text) in PARAMETERS.items():
            self.register_variable(Real(n, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable,
                                        initial=Fmi2Initial.exact, description=text,
                                        getter=self._getter(n), setter=self._setter(n)))
        for n, (_, text) in INPUTS.items():
            self.register_variable(Real(n, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                                        description=text, getter=self._getter(n), setter=self._setter(n)))
        for n, (_, text) in OUTPUTS.items():
            self.register_variable(Real(n, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                        description=text, getter=self._getter(n), setter=self._setter(n)))

    def _getter(self, name):
        return lambda: self._values[name]

    def _setter(self, name):
        return lambda value: self._set(name, value)

    def _report(self, message):
        if self._lib is not None:
            self._lib.miura_shim_log(int(Fmi2Status.error), b"logStatusError", message.encode())
            self._lib.miura_shim_status(int(Fmi2Status.error))
        else:
            self.log(message, Fmi2Status.error, "logStatusError")

    def _set(self, name, value):
        old = self._values[name]
        if name in OUTPUTS:
            self._report(f"fmi2SetReal: `{name}` is an output and cannot be set (got {value!r}); value unchanged")
            return
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = math.nan
        unit = (PARAMETERS[name][1] if name in PARAMETERS else INPUTS[name][0])
        if not math.isfinite(v):
            self._report(f"fmi2SetReal: `{name}` = {value!r} is invalid: it must be a finite number ({unit}); "
                         f"value unchanged (still {old!r})")
        elif name == "M_b" and v <= 0.0:
            self._report(f"fmi2SetReal: parameter `M_b` = {v!r} is invalid: the mass of the bus must be > 0 (kg); "
                         f"value unchanged (still {old!r})")
        else:
            self._values[name] = v

    # -- the FMI calls pythonfmu would turn into fmi2Fatal (an unknown value reference, a type this FMU
    # does not have) or serve without a check (a step that is not from the FMU's time, or not > 0)
    def _known(self, call, vrs, kind):
        if kind != "Real" and vrs:
            self._report(f"{call}: this FMU has no {kind} variables (value references {list(vrs)}): its variables are Real; "
                         "nothing was done")
            return False
        bad = [vr for vr in vrs if vr not in self.vars]
        if bad:
            self._report(f"{call}: value reference {bad[0]} is unknown: this FMU's value references are 0 .. "
                         f"{len(self.vars) - 1}; nothing was done")
            return False
        return True

    def get_real(self, vrs):
        return super().get_real(vrs) if self._known("fmi2GetReal", vrs, "Real") else [0.0] * len(vrs)

    def set_real(self, vrs, values):
        if self._known("fmi2SetReal", vrs, "Real"):
            super().set_real(vrs, values)

    def get_integer(self, vrs):  # an empty list is a valid request
        self._known("fmi2GetInteger", vrs, "Integer")
        return [0] * len(vrs)

    def get_boolean(self, vrs):
        self._known("fmi2GetBoolean", vrs, "Boolean")
        return [False] * len(vrs)

    def get_string(self, vrs):
        self._known("fmi2GetString", vrs, "String")
        return [""] * len(vrs)

    def set_integer(self, vrs, values):
        self._known("fmi2SetInteger", vrs, "Integer")

    def set_boolean(self, vrs, values):
        self._known("fmi2SetBoolean", vrs, "Boolean")

    def set_string(self, vrs, values):
        self._known("fmi2SetString", vrs, "String")

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        if not math.isfinite(start_time):
            self._report(f"fmi2SetupExperiment: startTime = {start_time!r} is invalid: it must be a finite number of "
                         "seconds; nothing was done")
            return
        self._t = float(start_time)
        stop = math.inf if stop_time is None else float(stop_time)
        self._stop = stop if stop > self._t else math.inf  # NaN, or not after the start: no limit

    def do_step(self, current_time, step_size):
        t = getattr(self, "_t", 0.0)
        if not (math.isfinite(step_size) and step_size > 0.0):
            self._report(f"fmi2DoStep: communicationStepSize = {step_size!r} is invalid: FMI 2.0 requires a finite number "
                         f"of seconds > 0; nothing was done (the FMU stays at t = {t!r} s)")
            return True
        if not abs(current_time - t) <= 1e-9 * max(1.0, abs(t)):
            self._report(f"fmi2DoStep: currentCommunicationPoint = {current_time!r} s does not match the FMU's time "
                         f"t = {t!r} s (the end of the last step, or the time of a state set with fmi2SetFMUstate): the "
                         "FMU cannot jump in time; call fmi2DoStep from the FMU's time (to 1e-9 relative), or restore an "
                         "FMU state; nothing was done")
            return True
        # the FMU's time: the communication point plus the step, ending at stopTime within 1e-9 of it (the FMI
        # layer's rule, engine/fmi2_layer.c)
        t1, stop = current_time + step_size, getattr(self, "_stop", math.inf)
        tol = 1e-9 * max(1.0, abs(stop)) if math.isfinite(stop) else 0.0
        self._t = stop if stop - tol <= t1 <= stop + tol and t < stop else t1
        x = self._values
        on = x["thrust_t0"] <= current_time + 1e-12 < x["thrust_t1"]
        tx, ty = (x["thrust_x"], x["thrust_y"]) if on else (0.0, 0.0)
        x["acc_x"] = (x["force_x"] + tx) / x["M_b"]
        x["acc_y"] = (x["force_y"] + ty) / x["M_b"]
        x["v_x"] += step_size * x["acc_x"]
        x["v_y"] += step_size * x["acc_y"]
        x["impulse_x"] += step_size * tx
        x["impulse_y"] += step_size * ty
        return True
