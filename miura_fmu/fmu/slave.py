"""The engine of the Miura tube FMU's pythonfmu slave: a thin adapter over `miura_fmu.runtime`.

Runs inside the FMU with numpy only (no casadi, no compiler). `build_fmu.py` ships, in
``resources/``: the slave script (`miura_fmu/fmu/script.py` as ``miura_tube_slave.py``, a thin
`Fmi2Slave` whose instances each own a `MiuraTubeEngine`), the package ``miura_fmu_rt`` (copies of
this file, ``miura_fmu/runtime.py`` and ``casadi_model/params.py``), ``model/`` (``libmiura.so`` +
``meta.json`` from `casadi_model.codegen.build_library`) and ``miura_fmu.json`` (the scene the FMU
was built from: N, effects, parameter start values, input start values, solver options). This
module is imported once per process; pythonfmu re-executes only the small script at each
fmi2Instantiate.

The variables follow the compiled model (``CompiledModel.param_names``, ``input_names``,
``quad_names``, ``output_names``): only the effects built in appear. Units and descriptions come
from the tables below and `PARAMETER_INFO`; a parameter is tunable if it is in `TUNABLE`, else fixed.
Inputs (``tip_force_*``, ``base_acc_*``) start at the scene schedule's value at t = 0 and are held
constant over each communication step; setting one re-evaluates the outputs that depend on it
directly (``base_force_*``) before they are read.

Value references follow the registration order below; the Real values live in one numpy array
``_R`` indexed by value reference, so ``fmi2GetReal`` is one fancy-index (its index array is kept per
list of value references). ``do_step`` is one ``miura_cosim_step`` call (`miura_advance` on arrays
bound once): when nothing the right-hand side depends on changed since the last step (an input, a
tunable parameter or a solver option set to a new value; setting the value it had is no change), the
integrator goes on from its lead point, which may lie past the communication point, and the state
there is interpolated; steps end at stopTime at the latest. At a change it restarts from the state at
the communication point, and that step stops at its end. RK4 stops at every point. The outputs are
evaluated (``miura_cosim_outputs``, then the derived ones) only when one is read.

Errors (invalid parameter values, solver failures, anything raised) are caught, logged with status
fmi2Error through the FMU's status shim (`miura_fmu/fmu/shim.c`) so that hosts see them with debug logging
off, and returned as fmi2Error; the instance stays usable (a failed step leaves the state as it
was before the step).
"""
from __future__ import annotations

import ctypes
import json
import math
import traceback
from pathlib import Path

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

try:  # inside the FMU: the copies shipped in resources/
    from miura_fmu_rt.params import TubeParameters
    from miura_fmu_rt.runtime import METHODS, N_OPTIONS, STATUS, CompiledModel
    from miura_fmu_rt.variables import (QUAD_INFO, SOLVER_INFO, STATE_PARAMETERS, declare,
                                        is_tunable, variable_info)
except ImportError:  # in the repository (tests, build-time checks)
    from casadi_model.params import TubeParameters
    from miura_fmu.fmu.variables import (QUAD_INFO, SOLVER_INFO, STATE_PARAMETERS, declare,
                                         is_tunable, variable_info)
    from miura_fmu.runtime import METHODS, N_OPTIONS, STATUS, CompiledModel

HALF_PI = math.pi / 2
_INF = math.inf
CONFIG_NAME = "miura_fmu.json"

class _Shim:
    """The FMU binary's status/log entry points (absent when run outside an FMU)."""

    def __init__(self, resources: str | None):
        self.lib = None
        if not resources:
            return
        ident = "MiuraTube"
        for cand in (Path(resources).parent / "binaries" / "linux64" / f"{ident}.so",):
            if cand.exists():
                try:
                    lib = ctypes.CDLL(str(cand))
                    lib.miura_shim_log.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p]
                    lib.miura_shim_status.argtypes = [ctypes.c_int]
                    self.lib = lib
                except (OSError, AttributeError):
                    self.lib = None


AUTHOR = "miura-fmu"
DESCRIPTION = "Transient deployment dynamics of a Miura-origami tube (Wu, Fang, Chen, Xu)"
#: the callbacks pythonfmu makes on a slave instance: the script's thin class routes them to its engine
FMI_METHODS = ("setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step", "terminate",
               "get_real", "get_integer", "get_boolean", "get_string", "set_real", "set_integer", "set_boolean",
               "set_string", "_get_fmu_state", "_set_fmu_state")


def state_to_bytes(state) -> bytes:
    """A saved FMU state as bytes (fmi2SerializeFMUstate): JSON, floats round-trip exactly."""
    return json.dumps(state, allow_nan=True).encode("utf-8")


def state_from_bytes(data: bytes):
    return json.loads(data.decode("utf-8"))


class MiuraTubeEngine:
    """Everything of one FMU instance: variables, parameters, stepping, state. `slave` is the pythonfmu
    `Fmi2Slave` of the FMU's script (it holds the variable registry and the log queue); `folder` holds
    ``miura_fmu.json`` and ``model/`` when the slave has no resources (at build time)."""

    def __init__(self, slave: Fmi2Slave, folder: str | Path | None = None):
        self.slave = slave
        self.vars = slave.vars
        self.resources = slave.resources
        res = Path(self.resources) if self.resources else Path(folder)
        self._shim = _Shim(self.resources)
        cfg = json.loads((res / CONFIG_NAME).read_text())
        self.config = cfg
        self.model = CompiledModel.load(res / "model")
        declare(self.model.meta.get("declarations", ()))  # the effects' variables, units and tunability
        self.inst = self.model.instance()
        m = self.model
        self.n2 = n2 = 2 * m.N
        self._mode = "instantiated"

        # -- parameter values (scene names), the model's p vector and its inputs u --------------
        self._pnames = list(m.param_names) + [n for n in STATE_PARAMETERS if n not in m.param_names]
        self._params = TubeParameters.from_mapping(cfg["parameters"])
        self._p = np.array(self._params.values_for(m.param_names))
        self._inames = list(m.input_names)
        u0 = cfg.get("inputs", {})
        self._u = np.zeros(max(m.n_input, 1))  # held constant over each communication step
        self._u[:m.n_input] = [float(u0.get(nm, 0.0)) for nm in self._inames]
        # what changed since the last step (an input, a tunable parameter, a solver option): the next
        # doStep restarts the integrator there; and whether the value table lags the state
        self._changed = False
        self._stale_k = False  # theta, omega, x[i], y[i] (miura_kinematics) are not those of the current state
        self._stale = False    # nor all the model outputs (miura_outputs)
        self._stale_d = False  # nor the derived ones (dx, dy, the energy accounts and balance)
        self._set_stop(math.inf)  # stopTime of fmi2SetupExperiment: the integrator's steps end there at the latest
        s = cfg["solver"]
        self.solver_method = int(METHODS[s["method"]])
        self.tolerance = float(s["rtol"])
        self.abs_tolerance = float(s["atol"])
        self.max_step = float(s.get("h_max", 0.0))
        self.rk4_step = float(s.get("h", 1e-4))
        self.max_steps = int(min(s.get("max_steps", 10_000_000), 2**31 - 1))
        self._opts = np.zeros(N_OPTIONS)  # the C layout O_RTOL..O_DENSE
        self._set_opts()

        # -- the Real value table, laid out as the registration order --------------------------
        # model outputs: theta[1..2N], omega, x[1..2N], y[1..2N], T, V, then the effects' outputs
        names = list(m.output_names)
        self._quads = list(m.quad_names)
        extra = (self._quads + ["energy_residual"] + [f"dx[{i}]" for i in range(1, n2 + 1)]
                 + [f"dy[{i}]" for i in range(1, n2 + 1)] + ["tip_x", "tip_y", "length"])
        self._real_outputs = names + extra
        self._idx = {nm: i for i, nm in enumerate(self._real_outputs)}
        n_out = len(self._real_outputs)
        self._param_vr = {nm: n_out + j for j, nm in enumerate(self._pnames)}
        n_pu = n_out + len(self._pnames)
        self._input_vr = {nm: n_pu + j for j, nm in enumerate(self._inames)}
        self._input_vr0 = n_pu
        self._input_names_by_vr = {vr: nm for nm, vr in self._input_vr.items()}
        n_pu += len(self._inames)
        self._solver_vr = {nm: n_pu + j for j, nm in enumerate(SOLVER_INFO)}
        self._R = np.zeros(n_pu + len(SOLVER_INFO))
        self._R[n_pu - len(self._inames):n_pu] = self._u[:m.n_input]
        self._y_view = self._R[:m.n_out]
        self._sl_x = slice(2 * n2, 3 * n2)
        self._sl_y = slice(3 * n2, 4 * n2)
        i = self._idx
        self._sl_dx = slice(i["dx[1]"], i["dx[1]"] + n2)
        self._sl_dy = slice(i["dy[1]"], i["dy[1]"] + n2)
        self._i_T, self._i_V, self._i_res = i["T"], i["V"], i["energy_residual"]
        self._i_tipx, self._i_tipy, self._i_len = i["tip_x"], i["tip_y"], i["length"]
        # energy accounts: their state slots, their output slots, their signs in the balance
        self._sl_qstate = slice(2 * m.n_dof, 2 * m.n_dof + len(self._quads))
        self._sl_qout = slice(i[self._quads[0]], i[self._quads[0]] + len(self._quads)) if self._quads else slice(0, 0)
        self._qsign = np.array([QUAD_INFO.get(q, ("", 1.0))[1] for q in self._quads])
        lib = m.lib
        self._c_outputs = lib.miura_outputs
        self._c_bind, self._c_step, self._c_outs = lib.miura_cosim_bind, lib.miura_cosim_step, lib.miura_cosim_outputs
        self._c_kin = lib.miura_cosim_kinematics
        dp = ctypes.POINTER(ctypes.c_double)
        self._x = np.zeros(m.n_state)
        self._px = self._x.ctypes.data_as(dp)
        self._pp = self._p.ctypes.data_as(dp)
        self._pu = self._u.ctypes.data_as(dp)
        self._py = self._y_view.ctypes.data_as(dp)
        self._popts = self._opts.ctypes.data_as(dp)
        self._ws = self.inst._ws
        self._set_time(0.0)
        self._E0 = 0.0
        self._x_start = np.zeros(n2)
        self._y_start = np.zeros(n2)

        self._register(n2)
        # fmi2GetReal: value references -> (indexes into _R, what must be evaluated first); tip_x, tip_y and
        # length read the model output they copy (x[2N], y[2N]), so reading them needs no derived outputs
        self._alias = {self._idx["tip_x"]: 3 * n2 - 1, self._idx["tip_y"]: 4 * n2 - 1, self._idx["length"]: 3 * n2 - 1}
        self._n_kin = m.n_kin
        self._n_model_out = m.n_out
        self._n_out = n_out
        self._plans: dict = {}
        self._start()

    # -- variables -------------------------------------------------------------------------
    def _register(self, n2: int) -> None:
        out = Fmi2Causality.output
        R = self._R
        for j, nm in enumerate(self._real_outputs):
            desc = variable_info(nm)[1].replace("(2N,1)", f"({n2},1)").replace("x[2N]", f"x[{n2}]")
            self.slave.register_variable(Real(nm, causality=out, variability=Fmi2Variability.continuous,
                                        description=desc, getter=(lambda j=j: R[j])), nested=False)
        for nm in self._pnames:
            var = Fmi2Variability.tunable if is_tunable(nm) else Fmi2Variability.fixed
            vr = self._param_vr[nm]
            self.slave.register_variable(Real(nm, causality=Fmi2Causality.parameter, variability=var,
                                        initial=Fmi2Initial.exact, description=variable_info(nm)[1],
                                        getter=(lambda vr=vr: R[vr]), setter=(lambda v, nm=nm: self._set_param(nm, v))),
                                   nested=False)
        for nm, vr in self._input_vr.items():
            desc = variable_info(nm)[1].replace("(2N,1)", f"({n2},1)")
            self.slave.register_variable(Real(nm, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                                        description=desc + " (held constant over each communication step)",
                                        getter=(lambda vr=vr: R[vr]), setter=(lambda v, nm=nm: self._set_input(nm, v))),
                                   nested=False)
        for nm, vr in self._solver_vr.items():
            self.slave.register_variable(Real(nm, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable,
                                        initial=Fmi2Initial.exact, description=SOLVER_INFO[nm][1],
                                        getter=(lambda vr=vr: R[vr]), setter=(lambda v, nm=nm: self._set_solver(nm, v))),
                                   nested=False)
        contact = "contact" in self.model.effects
        self.slave.register_variable(Integer("fold_through", causality=out, variability=Fmi2Variability.discrete,
                                       description="number of half-cells with |theta| > pi/2 (folded through the "
                                                   "flat-folded state: facets pass through each other"
                                                   + ("; with contact on, 0 unless contact is too soft)" if contact
                                                      else ")"),
                                       getter=self._fold_through), nested=False)
        self.slave.register_variable(Integer("solver_method", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact,
                                       description="integrator: 0 rk4 (fixed step), 1 dopri5 (adaptive), 2 rodas4 (stiff)",
                                       getter=lambda: self.solver_method,
                                       setter=lambda v: self._set_int("solver_method", v)), nested=False)
        self.slave.register_variable(Integer("max_steps", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.tunable, initial=Fmi2Initial.exact,
                                       description="largest number of solver steps in one communication step",
                                       getter=lambda: self.max_steps,
                                       setter=lambda v: self._set_int("max_steps", v)), nested=False)
        self._int_vrs = {v.value_reference for v in self.vars.values() if isinstance(v, Integer)}
        self._real_vr_max = len(R)

    def _fold_through(self) -> int:
        if self._stale_k:
            self._stale_k = False
            if self._c_kin(self._ws):
                self._refresh(2)  # evaluates all and reports
        return int(np.count_nonzero(np.abs(self._R[:self.n2]) > HALF_PI))

    # -- errors --------------------------------------------------------------------------------
    def _report(self, msg: str, status: Fmi2Status = Fmi2Status.error) -> None:
        """Log `msg` so the host sees it with debug logging off, and raise the call's status."""
        msg = msg.replace("%", " percent")
        category = f"logStatus{status.name.capitalize()}"
        if self._shim.lib is not None:
            self._shim.lib.miura_shim_log(int(status), category.encode(), msg.encode())
            self._shim.lib.miura_shim_status(int(status))
        else:
            self.slave.log(msg, status, category)

    # -- parameters ------------------------------------------------------------------------
    def _set_param(self, name: str, value) -> None:
        if not is_tunable(name) and self._mode in ("stepping", "terminated"):
            self._report(f"fmi2SetReal: parameter `{name}` is fixed: it can only be set before "
                         f"fmi2ExitInitializationMode (got {value!r} at t = {self._t:.9g} s); value unchanged")
            return
        try:
            new = self._params.replace(**{"lambda" if name == "lambda" else name: float(value)})
        except (ValueError, TypeError) as e:
            self._report(f"fmi2SetReal: {e}; value unchanged")
            return
        if "contact" in self.model.effects and max(abs(v) for v in new.theta_init) >= new.contact_angle:
            self._report(f"fmi2SetReal: parameter `{name}` = {float(value)!r} is invalid: the initial angle |theta_init| = "
                         f"{max(abs(v) for v in new.theta_init)!r} rad must stay below `contact_angle` = "
                         f"{new.contact_angle!r} rad (the facets would start interpenetrated); value unchanged")
            return
        vr = self._param_vr[name]
        if self._mode == "stepping" and float(value) == self._R[vr]:
            return  # the value it had: not a change
        self._params = new
        self._p[:] = new.values_for(self.model.param_names)
        self._R[vr] = float(value)
        if self._mode != "stepping":
            self._start()
        else:  # the next step restarts here; outputs that depend on parameters (V, base_force_*) are re-evaluated
            self._changed = self._stale_k = self._stale = self._stale_d = True

    def _set_input(self, name: str, value) -> None:
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = float("nan")
        if not math.isfinite(v):
            self._report(f"fmi2SetReal: input `{name}` = {value!r} is invalid: it must be a finite number "
                         f"({variable_info(name)[0] or '1'}); value unchanged (still {float(self._R[self._input_vr[name]])!r})")
            return
        vr = self._input_vr[name]
        if v == self._R[vr]:
            return  # the value it had: not a change
        self._u[vr - self._input_vr0] = v
        self._R[vr] = v
        # the next step restarts here; outputs with direct feedthrough (base_force_*) are re-evaluated when read
        # (theta, omega, x[i], y[i] do not depend on the inputs)
        self._changed = self._stale = self._stale_d = True

    def _refresh(self, need: int = 3) -> None:
        """Evaluate the outputs at the current state with the current inputs: the model's (need >= 1),
        and the derived ones too (need = 3)."""
        if self._stale:
            self._stale = self._stale_k = False
            st = self._c_outs(self._ws)
            if st:
                self._report(f"the outputs at t = {self._t:.9g} s are not finite ({STATUS.get(st, st)})")
        if need == 3 and self._stale_d:
            self._stale_d = False
            self._derived()

    def _set_opts(self) -> None:
        o = self._opts
        # dense = 0: the FMU stops the integrator at every communication point
        o[0], o[1], o[2], o[3], o[4], o[5], o[6] = (self.tolerance, self.abs_tolerance, self.max_step,
                                                    self.rk4_step, float(self.max_steps), 0.0, 0.0)

    def _set_solver(self, name: str, value) -> None:
        v = float(value)
        ok = math.isfinite(v) and (v >= 0 if name == "max_step" else v > 0)
        if name == "tolerance" and ok and v < 1e-14:
            ok = False
        if not ok:
            rule = {"tolerance": "a finite number in [1e-14, inf)", "abs_tolerance": "a finite number > 0",
                    "max_step": "a finite number of seconds >= 0 (0: unlimited)",
                    "rk4_step": "a finite number of seconds > 0"}[name]
            self._report(f"fmi2SetReal: parameter `{name}` = {v!r} is invalid: it must be {rule}; value unchanged")
            return
        if v != getattr(self, name) and self._mode == "stepping":
            self._changed = True  # a new tolerance or step limit: the next step restarts here
        setattr(self, name, v)
        self._R[self._solver_vr[name]] = v
        self._set_opts()

    def _set_int(self, name: str, value) -> None:
        v = int(value)
        if name == "solver_method":
            if self._mode in ("stepping", "terminated"):
                self._report(f"fmi2SetInteger: parameter `solver_method` is fixed: it can only be set before "
                             f"fmi2ExitInitializationMode (got {v}); value unchanged")
                return
            if v not in METHODS.values():
                self._report(f"fmi2SetInteger: parameter `solver_method` = {v} is invalid: it must be one of "
                             + ", ".join(f"{i} ({k})" for k, i in METHODS.items()) + "; value unchanged")
                return
            if v != self.solver_method:
                self.inst.reset()
        elif v < 1:
            self._report(f"fmi2SetInteger: parameter `max_steps` = {v} is invalid: it must be a whole number >= 1; "
                         "value unchanged")
            return
        setattr(self, name, v)
        self._set_opts()

    # -- state -------------------------------------------------------------------------------
    def _start(self) -> None:
        """The initial state from the parameters (before stepping starts)."""
        m, P = self.model, self._params
        n = m.n_dof
        th, thd = np.array(P.theta_init), np.array(self.config.get("theta_dot_init", [0.0] * self.n2))
        x = self._x
        x[:] = 0.0
        if n == 1:
            x[0], x[1] = th[0], thd[0]
        else:
            x[:n], x[n:2 * n] = th, thd
        self._set_time(float(self._t0) if hasattr(self, "_t0") else 0.0)
        self.inst.reset()
        for nm, vr in self._param_vr.items():
            v = P.get(nm)
            self._R[vr] = v[0] if isinstance(v, tuple) else v
        for nm, vr in self._solver_vr.items():
            self._R[vr] = getattr(self, nm)
        self._changed = self._stale_k = self._stale = self._stale_d = False
        self._bind()
        st = self._c_outputs(self._ws, self._px, self._pp, self._pu, self._py)
        if st:
            self._report(f"the initial state gives non-finite outputs ({STATUS.get(st, st)})")
        self._x_start[:] = self._R[self._sl_x]
        self._y_start[:] = self._R[self._sl_y]
        self._E0 = float(self._R[self._i_T] + self._R[self._i_V])
        self._derived()

    @property
    def _mode(self) -> str:
        """The FMI state: instantiated, initialization, stepping or terminated."""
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

    def _bind(self) -> None:
        """Bind the state, parameter, input, option and output arrays to the C workspace (once per method)."""
        self._c_bind(self._ws, self.solver_method, self._px, self._pp, self._pu, self._popts, self._py)

    def _derived(self) -> None:
        R = self._R
        np.subtract(R[self._sl_x], self._x_start, out=R[self._sl_dx])
        np.subtract(R[self._sl_y], self._y_start, out=R[self._sl_dy])
        R[self._i_tipx] = R[self._i_len] = R[3 * self.n2 - 1]
        R[self._i_tipy] = R[4 * self.n2 - 1]
        q = self._x[self._sl_qstate]
        R[self._sl_qout] = q
        R[self._i_res] = R[self._i_T] + R[self._i_V] + float(np.dot(self._qsign, q)) - self._E0

    # -- FMI -----------------------------------------------------------------------------------
    #: the FMI 2.0 co-simulation states (pythonfmu tracks none): which call is allowed in which
    _STATE_NAMES = {"instantiated": "Instantiated (after fmi2Instantiate or fmi2Reset)",
                    "initialization": "Initialization Mode", "stepping": "slaveInitialized (stepping)",
                    "terminated": "Terminated"}

    def _wrong_state(self, call: str, allowed: str) -> bool:
        """Report `call` made in the wrong FMI state; True if it was (the call must then do nothing)."""
        modes = allowed.split()
        if self._mode in modes:
            return False
        need = " or ".join(self._STATE_NAMES[m] for m in modes)
        if self._mode == "terminated":
            hint = "the instance was terminated: fmi2Reset returns it to Instantiated"
        else:
            hint = {"stepping": "call fmi2SetupExperiment, fmi2EnterInitializationMode and "
                                "fmi2ExitInitializationMode first",
                    "instantiated": "only fmi2Reset returns an instance to Instantiated",
                    "initialization": "call fmi2EnterInitializationMode first"}[modes[0]]
        self._report(f"{call} is not allowed in state {self._STATE_NAMES[self._mode]}: it is allowed in {need} only "
                     f"({hint}); nothing was done")
        return True

    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        try:
            if self._wrong_state("fmi2SetupExperiment", "instantiated"):
                return
            t0 = float(start_time)
            if not math.isfinite(t0):
                self._report(f"fmi2SetupExperiment: startTime = {t0!r} is invalid: it must be a finite number of "
                             "seconds; nothing was done")
                return
            t_stop = math.inf if stop_time is None else float(stop_time)
            if not t_stop > t0:  # NaN, or not after the start: no limit (the master's own business)
                t_stop = math.inf
            self._t0 = t0
            self._set_time(t0)
            self._set_stop(t_stop)
        except Exception as e:  # never let an exception become fmi2Fatal
            self._report(f"fmi2SetupExperiment failed: {type(e).__name__}: {e}\n" + traceback.format_exc(limit=4))

    def enter_initialization_mode(self):
        if self._wrong_state("fmi2EnterInitializationMode", "instantiated"):
            return
        self._mode = "initialization"

    def exit_initialization_mode(self):
        try:
            if self._wrong_state("fmi2ExitInitializationMode", "initialization"):
                return
            self._start()
            self._mode = "stepping"
        except Exception as e:
            self._report(f"fmi2ExitInitializationMode failed: {type(e).__name__}: {e}\n"
                         + traceback.format_exc(limit=4))

    def _check_step(self, current_time: float, step_size: float) -> bool:
        """FMI 2.0: communicationStepSize must be > 0, and the step starts where the FMU is (tc_i+1 = tc_i + hc_i)."""
        if self._wrong_state("fmi2DoStep", "stepping"):
            return False
        t, h = float(current_time), float(step_size)
        if not (math.isfinite(h) and h > 0.0):
            self._report(f"fmi2DoStep: communicationStepSize = {h!r} is invalid: FMI 2.0 requires a finite number "
                         f"of seconds > 0; nothing was done (the FMU stays at t = {self._t:.17g} s)")
            return False
        if not math.isfinite(t) or abs(t - self._t) > 1e-9 * max(1.0, abs(self._t)):
            self._report(f"fmi2DoStep: currentCommunicationPoint = {t!r} s does not match the FMU's time "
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
            # steps may run past t1 (the value there is interpolated), up to stopTime; after a change the
            # step stops at t1, since a master that changed something may well change it again
            st = self._c_step(self._ws, t, t1, t1 if restart or t1 >= t_stop else t_stop, restart)
            if st:
                msg = {1: f"the maximum number of solver steps (max_steps = {self.max_steps}) was reached in this "
                          "communication step (raise `max_steps`, or use solver_method = 2 (rodas4) for stiff cases)",
                       3: f"{STATUS[3]} (check the parameters; the tube may have reached a singular configuration)",
                       }.get(st, STATUS.get(st, f"status {st}"))
                self._report(f"fmi2DoStep from t = {current_time:.9g} s with h = {step_size:.6g} s failed: "
                             f"{msg}; the state is left at t = {t:.9g} s")
                return False
            self._set_time(t1)
            self._changed = False
            self._stale_k = self._stale = self._stale_d = True  # the outputs are evaluated when read
            return True
        except Exception as e:  # never let an exception become fmi2Fatal
            self._report(f"fmi2DoStep at t = {current_time!r} s failed: {type(e).__name__}: {e}\n"
                         + traceback.format_exc(limit=4))
            return False

    def terminate(self):
        if self._wrong_state("fmi2Terminate", "stepping"):
            return
        self._mode = "terminated"

    # -- fast getters/setters (the default ones loop over variable objects) --------------------
    def _not_of_type(self, call: str, typ: str, vr) -> None:
        var = self.vars.get(vr)
        if var is None:
            n = len(self.vars)
            self._report(f"{call}: value reference {vr} is unknown: this FMU's value references are 0 .. {n - 1} "
                         "(see modelDescription.xml)")
        else:
            self._report(f"{call}: variable `{var.name}` (value reference {vr}) is of type "
                         f"{type(var).__name__}, not {typ}: use fmi2{'Get' if 'Get' in call else 'Set'}"
                         f"{type(var).__name__}")

    def get_real(self, vrs):
        try:
            key = tuple(vrs)
            plan = self._plans.get(key)
            if plan is None:
                plan = self._plan(key)
                if plan is None:  # an unknown value reference: report it
                    for vr in key:
                        if not 0 <= vr < self._real_vr_max:
                            self._not_of_type("fmi2GetReal", "Real", vr)
                    self._refresh()
                    return [float(self._R[vr]) if 0 <= vr < self._real_vr_max else float("nan") for vr in key]
            idx, need = plan
            if need == 1:
                if self._stale_k:
                    self._stale_k = False
                    if self._c_kin(self._ws):
                        self._report(f"the outputs at t = {self._t:.9g} s are not finite ({STATUS[3]})")
            elif need and (self._stale or (need == 3 and self._stale_d)):
                self._refresh(need)
            return self._R[idx].tolist()
        except Exception as e:
            self._report(f"fmi2GetReal failed: {type(e).__name__}: {e}")
            return [float("nan")] * len(vrs)

    def _plan(self, key: tuple):
        """(indexes into _R, what must be current: 0 nothing, 1 theta, omega, x[i], y[i], 2 all the model
        outputs, 3 the derived ones too) for the value references `key`, or None if one is not a Real;
        kept for the next call."""
        if not all(isinstance(vr, int) and 0 <= vr < self._real_vr_max for vr in key):
            return None
        idx = np.array([self._alias.get(vr, vr) for vr in key], dtype=np.intp)
        need = max([0] + [(1 if i < self._n_kin else 2 if i < self._n_model_out else 3) for i in idx if i < self._n_out])
        if len(self._plans) < 256:
            self._plans[key] = (idx, need)
        return idx, need

    def get_integer(self, vrs):
        out = []
        for vr in vrs:
            var = self.vars.get(vr)
            if isinstance(var, Integer):
                out.append(int(var.getter()))
            else:
                self._not_of_type("fmi2GetInteger", "Integer", vr)
                out.append(0)
        return out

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

    def set_real(self, vrs, values):
        try:
            R, u0, inputs = self._R, self._input_vr0, self._input_names_by_vr
            for vr, v in zip(vrs, values):
                if vr in inputs:  # an input (the common case in a coupled run): no variable object needed
                    if v == R[vr]:
                        continue  # the value it had: not a change
                    if not (-_INF < v < _INF):
                        self._set_input(inputs[vr], v)  # reports it
                        continue
                    self._u[vr - u0] = R[vr] = v
                    self._changed = self._stale = self._stale_d = True
                else:
                    self._set_real((vr,), (v,))
        except Exception as e:
            self._report(f"fmi2SetReal failed: {type(e).__name__}: {e}\n" + traceback.format_exc(limit=4))

    def _set_real(self, vrs, values):
        for vr, v in zip(vrs, values):
            var = self.vars.get(vr)
            if var is None or not isinstance(var, Real):
                self._not_of_type("fmi2SetReal", "Real", vr)
            elif var.setter is None or var.causality not in (Fmi2Causality.parameter, Fmi2Causality.input):
                self._report(f"fmi2SetReal: variable `{var.name}` (value reference {vr}) is an output: "
                             "it cannot be set")
            else:
                var.setter(v)

    def set_integer(self, vrs, values):
        try:
            for vr, v in zip(vrs, values):
                var = self.vars.get(vr)
                if var is None or not isinstance(var, Integer):
                    self._not_of_type("fmi2SetInteger", "Integer", vr)
                elif var.setter is None:
                    self._report(f"fmi2SetInteger: variable `{var.name}` (value reference {vr}) is an output: "
                                 "it cannot be set")
                else:
                    var.setter(v)
        except Exception as e:
            self._report(f"fmi2SetInteger failed: {type(e).__name__}: {e}\n" + traceback.format_exc(limit=4))

    # -- FMU state: everything needed to continue exactly -------------------------------------
    def _get_fmu_state(self):
        self._refresh()  # the value table saved is that of the state saved
        return {
            "version": 3,
            "t": self._t,
            "x": self._x.tolist(),
            "u": self._u.tolist(),
            "R": self._R.tolist(),
            "carry": self.inst.carry().tolist(),
            "params": {nm: self._R[vr] for nm, vr in self._param_vr.items()},
            "solver": [self.solver_method, self.tolerance, self.abs_tolerance, self.max_step, self.rk4_step,
                       self.max_steps],
            "E0": self._E0,
            "x_start": self._x_start.tolist(),
            "y_start": self._y_start.tolist(),
            "mode": self._mode,
            "t0": getattr(self, "_t0", 0.0),
            "t_stop": self._t_stop,
            "changed": self._changed,
        }

    def _set_fmu_state(self, state):
        try:
            if state.get("version") != 3 or len(state["x"]) != self._x.size or len(state["R"]) != self._R.size:
                raise ValueError("the FMU state is not from this FMU (wrong version or sizes)")
            kw = {("lambda" if nm == "lambda" else nm): v for nm, v in state["params"].items()}
            self._params = self._params.replace(**kw)
            self._p[:] = self._params.values_for(self.model.param_names)
            (self.solver_method, self.tolerance, self.abs_tolerance, self.max_step, self.rk4_step,
             self.max_steps) = state["solver"]
            self._set_opts()
            self._bind()
            self._x[:] = state["x"]
            self._R[:] = state["R"]
            self._u[:] = state["u"]
            self._stale_k = self._stale = self._stale_d = False
            self._changed = bool(state["changed"])
            self._set_stop(float(state["t_stop"]))
            self.inst.set_carry(np.array(state["carry"]))
            self._set_time(float(state["t"]))
            self._t0 = state["t0"]
            self._E0 = state["E0"]
            self._x_start[:] = state["x_start"]
            self._y_start[:] = state["y_start"]
            self._mode = state["mode"]
        except Exception as e:
            self._report(f"fmi2SetFMUstate: {type(e).__name__}: {e}")



__all__ = ["FMI_METHODS", "MiuraTubeEngine", "state_from_bytes", "state_to_bytes"]
