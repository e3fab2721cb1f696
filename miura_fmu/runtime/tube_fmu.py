"""The Miura tube FMU's model: its variables mapped onto a runtime `Stepper` (numpy only, no casadi).

`build_fmu.py` ships, in ``resources/``: the slave script (`miura_fmu/fmu/script.py` as
``miura_tube_slave.py``, a thin `Fmi2Slave` whose instances each own a `MiuraTubeEngine`), this
package `miura_fmu.runtime` as it is, ``model/`` (``libmiura.so`` + ``meta.json`` from
`casadi_model.codegen.build_library`) and ``miura_fmu.json`` (the scene the FMU was built from: N,
effects, parameter start values, input start values, solver options). This module is imported once
per process; pythonfmu re-executes only the small script at each fmi2Instantiate.

The engine registers the FMU's variables with its `Fmi2Adapter` (the FMI 2.0 state machine, typed
get/set, errors, FMU state: `miura_fmu.runtime.fmi2`) and maps them onto the model: the variables follow
the compiled model (``param_names``, ``input_names``, ``quad_names``, ``output_names``), so only the
effects built in appear; units and descriptions come from `miura_fmu.runtime.variables`. Parameters are
validated by `TubeParameters`, solver settings by `SolverOptions` (under the FMU's names of
`SOLVER_OPTION_OF`). The `Stepper` owns the workspace, the state, the options and everything the
integrator carries; fmi2DoStep is one call of its ``advance`` (``miura_cosim_step``). The outputs are
evaluated when read, in three levels: theta, omega, x[i], y[i] (``miura_cosim_kinematics``), all the
model's outputs (``miura_cosim_outputs``), and the derived ones (the generated ``mz_derived``: the
energy accounts and balance, dx, dy against the start reference the stepper keeps). Inputs
(``tip_force_*``, ``base_acc_*``) start at the scene schedule's value at t = 0 and are held constant
over each communication step; the kinematics do not depend on them.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Variability

from . import digest
from .fmi2 import FMI_METHODS, Fmi2Adapter, state_from_bytes, state_to_bytes
from .fmi2_values import load_shim
from .library import CompiledModel
from .methods import METHODS
from .solver_options import SolverOptionError, SolverOptions
from .declaration import EffectDeclaration
from .params import TubeParameters, start_problem
from .stepper import Stepper
from .variables import SOLVER_INFO, STATE_PARAMETERS, declare_model, is_tunable, variable_info

HALF_PI = math.pi / 2
CONFIG_NAME = "miura_fmu.json"
AUTHOR = "miura-fmu"
DESCRIPTION = "Transient deployment dynamics of a Miura-origami tube (Wu, Fang, Chen, Xu)"
#: the FMU's solver variables and the `SolverOptions` fields they are: the one place their names differ
SOLVER_OPTION_OF = {"tolerance": "rtol", "abs_tolerance": "atol", "max_step": "h_max", "rk4_step": "h",
                    "solver_method": "method", "max_steps": "max_steps"}
INT_MAX = 2**31 - 1  # the largest FMI Integer
#: the levels of the lazily evaluated outputs
KINEMATICS, OUTPUTS, DERIVED = 1, 2, 3


class MiuraTubeEngine:
    """One FMU instance's model. `slave` is the pythonfmu `Fmi2Slave` of the FMU's script; `folder`
    holds ``miura_fmu.json`` and ``model/`` when the slave has no resources (at build time). `fmi` is
    the instance's `Fmi2Adapter`, which the script's calls go to."""

    def __init__(self, slave, folder: str | Path | None = None):
        try:
            self._setup(slave, folder)
        except Exception as e:  # pythonfmu would say nothing with debug logging off: the shim logs why
            shim = load_shim(slave.resources, slave.modelName)
            if shim is not None:
                shim.miura_shim_log(3, b"logStatusError", f"fmi2Instantiate: {e}".replace("%", " percent").encode())
            raise

    def _setup(self, slave, folder: str | Path | None) -> None:
        res = Path(slave.resources) if slave.resources else Path(folder)
        self.config = cfg = json.loads((res / CONFIG_NAME).read_text())
        if cfg.get("runtime_digest") != (here := digest()):
            raise RuntimeError(f"this process runs miura_fmu.runtime from {Path(__file__).parent} (code {here}), but the FMU "
                               f"was built with other code ({cfg.get('runtime_digest')}): it uses the run time it ships unless "
                               "the process imported miura_fmu before; load it in a process without miura_fmu, or "
                               "rebuild the FMU with the miura_fmu this process has")
        self.model = m = CompiledModel.load(res / "model")
        declare_model(m.meta)  # the effects' variables, units and tunability; the outputs' units
        self._declarations = [EffectDeclaration.from_dict(d) for d in m.meta["declarations"]]
        self.n2 = n2 = 2 * m.N
        self._theta = np.array([m.output_names.index(f"theta[{i}]") for i in range(1, n2 + 1)])  # slots of theta[i]
        self._status = {name: code for code, name in enumerate(m.layout.statuses)}
        self._pnames = list(m.param_names) + [n for n in STATE_PARAMETERS if n not in m.param_names]
        self._params = TubeParameters.from_mapping(cfg["parameters"])
        self._real_outputs = list(m.output_names) + list(m.derived_names)
        n_out = len(self._real_outputs)
        self.fmi = fmi = Fmi2Adapter(slave, n_out + len(self._pnames) + m.n_input + len(SOLVER_INFO))
        self.R = R = fmi.R
        # dense is simulate()'s output mode: the stepper interpolates from its lead point whatever it says
        s = cfg["solver"]
        options = SolverOptions(**{**s, "max_steps": min(int(s.get("max_steps", 10_000_000)), INT_MAX), "dense": False})
        self.stepper = st = Stepper(m, options, y=R[:m.n_out], d=R[m.n_out:m.n_out + m.n_derived])
        self.advance = st.advance
        st.p[:] = self._params.values_for(m.param_names)
        u0 = cfg.get("inputs", {})
        st.u[:m.n_input] = [float(u0.get(nm, 0.0)) for nm in m.input_names]
        self._register(n2, m)
        # the derived outputs (generated: accounts, energy balance, displacements, tip) come last
        fmi.set_levels([(0, st.evaluate_kinematics), (0, st.evaluate_outputs), (OUTPUTS, st.evaluate_derived)])
        fmi.attach(self)

    # -- variables -------------------------------------------------------------------------
    def _register(self, n2: int, m: CompiledModel) -> None:
        fmi, st = self.fmi, self.stepper
        out, par = Fmi2Causality.output, Fmi2Causality.parameter
        tunable, fixed = Fmi2Variability.tunable, Fmi2Variability.fixed
        # a derived output that is a model output's very expression (meta.json's same_as, found by CasADi:
        # the tip is x[2N], y[2N]) reads that output's slot, so it needs no derived evaluation
        col = {nm: j for j, nm in enumerate(m.output_names)}
        alias = {o["name"]: col[o["same_as"]] for o in m.meta["derived"] if "same_as" in o}
        for j, nm in enumerate(self._real_outputs):
            desc = variable_info(nm)[1].replace("(2N,1)", f"({n2},1)").replace("x[2N]", f"x[{n2}]")
            level = KINEMATICS if j < m.n_kin else OUTPUTS if j < m.n_out else DERIVED
            fmi.real(nm, out, Fmi2Variability.continuous, desc, level=level, reads=alias.get(nm))
        self._param_vr = {nm: fmi.real(nm, par, tunable if is_tunable(nm) else fixed, variable_info(nm)[1],
                                       setter=(lambda v, nm=nm: self._set_param(nm, v)))
                          for nm in self._pnames}
        info = [variable_info(nm) for nm in m.input_names]
        fmi.inputs(m.input_names, [d.replace("(2N,1)", f"({n2},1)") + " (held constant over each communication step)"
                                   for _, d in info], [u or "1" for u, _ in info], st.u, keep=KINEMATICS)
        self._solver_vr = {nm: fmi.real(nm, par, tunable, SOLVER_INFO[nm][1], setter=(
            lambda v, nm=nm: self._set_option("fmi2SetReal", nm, float(v)))) for nm in SOLVER_INFO}
        contact = "contact" in m.effects
        fmi.integer("fold_through", out, Fmi2Variability.discrete,
                    "number of half-cells with |theta| > pi/2 (folded through the flat-folded state: facets pass "
                    "through each other" + ("; with contact on, 0 unless contact is too soft)" if contact else ")"),
                    getter=self._fold_through, level=KINEMATICS)
        fmi.integer("solver_method", par, fixed, "integrator, by its code: " + ", ".join(
            f"{code} {name}" for code, name in enumerate(m.layout.methods)),
            getter=lambda: st.method_code, setter=self._set_method)
        fmi.integer("max_steps", par, tunable, "largest number of solver steps in one communication step",
                    getter=lambda: st.options.max_steps,
                    setter=lambda v: self._set_option("fmi2SetInteger", "max_steps", int(v)))

    def _fold_through(self) -> int:
        return int(np.count_nonzero(np.abs(self.R[self._theta]) > HALF_PI))

    # -- setters (the adapter has checked the type, causality, variability and that the value is new) --
    def _set_param(self, name: str, value) -> bool:
        try:
            new = self._params.replace(**{name: float(value)})
        except (ValueError, TypeError) as e:
            self.fmi.error(f"fmi2SetReal: {e}; value unchanged")
            return False
        if (problem := start_problem(new, self._declarations)) is not None:
            self.fmi.error(f"fmi2SetReal: parameter `{name}` = {float(value)!r} is invalid: {problem}; value unchanged")
            return False
        self._params = new
        self.stepper.p[:] = new.values_for(self.model.param_names)
        if self.fmi.stepping:  # the next step restarts here; every output may depend on a parameter
            self.fmi.mark_changed(keep=0)
        else:
            self.fmi.reinitialize()
        return True

    def _set_option(self, call: str, var: str, value) -> bool:
        """A solver setting by its FMU name, validated by `SolverOptions`. A new tolerance or step
        limit restarts the next step; max_steps only bounds the work of a step."""
        field = SOLVER_OPTION_OF[var]
        try:
            changed = self.stepper.set_options(**{field: value})
        except SolverOptionError as e:
            self.fmi.error(f"{call}: parameter `{var}` = {e.value!r} is invalid: it must be {e.rule}; value unchanged")
            return False
        if changed and field != "max_steps" and self.fmi.stepping:
            self.fmi.mark_changed(keep=DERIVED)
        return True

    def _set_method(self, value) -> bool:
        v, names = int(value), self.model.layout.methods
        if not 0 <= v < len(names):
            self.fmi.error(f"fmi2SetInteger: parameter `solver_method` = {v} is invalid: it must be one of "
                           + ", ".join(f"{i} ({n})" for i, n in enumerate(names)) + "; value unchanged")
            return False
        return self._set_option("fmi2SetInteger", "solver_method", names[v])

    # -- the model's side of the adapter --------------------------------------------------------
    def start(self) -> None:
        """The start state and its reference from the parameters (before stepping starts)."""
        m, P, st, R = self.model, self._params, self.stepper, self.R
        start = P.replace(theta_dot_init=self.config.get("theta_dot_init", 0.0))
        st.start(start.start_values(m.n_dof))
        for nm, vr in self._param_vr.items():
            v = P.get(nm)
            R[vr] = v[0] if isinstance(v, tuple) else v
        for nm, vr in self._solver_vr.items():
            R[vr] = getattr(st.options, SOLVER_OPTION_OF[nm])
        status = st.evaluate_outputs() or st.evaluate_derived()
        if status:
            self.fmi.error(f"the initial state gives non-finite outputs ({m.layout.status_message(status)})")

    def step_error(self, status: int) -> str:
        layout, code = self.model.layout, self._status
        if status == code["max_steps"]:
            stiff = " or ".join(f"{code} ({name})" for name, code in self.model.methods.items() if METHODS[name].stiff)
            return (f"the maximum number of solver steps (max_steps = {self.stepper.options.max_steps}) was reached "
                    f"in this communication step (raise `max_steps`, or use solver_method = {stiff} for stiff cases)")
        if status == code["non_finite"]:
            return (f"{layout.status_message(status)} (check the parameters; the tube may have reached a singular "
                    "configuration)")
        return layout.status_message(status)

    def evaluation_error(self, status: int) -> str:
        return self.model.layout.status_message(status)

    def save(self) -> dict:
        """The model's part of the FMU state: the stepper's (state, inputs, start reference, options,
        carry) and the parameters."""
        return {**self.stepper.save(), "params": {nm: self.R[vr] for nm, vr in self._param_vr.items()}}

    def restore(self, state: dict) -> None:
        params = self._params.replace(**state["params"])
        self.stepper.restore(state)
        self._params = params
        self.stepper.p[:] = params.values_for(self.model.param_names)


__all__ = ["AUTHOR", "DESCRIPTION", "FMI_METHODS", "MiuraTubeEngine", "SOLVER_OPTION_OF", "state_from_bytes",
           "state_to_bytes"]
