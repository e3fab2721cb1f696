"""A compiled model stepped one communication interval at a time: numpy and ctypes only, no casadi.

A `Stepper` owns one workspace of a `CompiledModel`, the arrays its integrator works on (the state
x, the parameters p, the inputs u, the outputs y), the options vector and the `SolverOptions` it
comes from, and the whole state the integrator carries between calls: the lead point (the end of
the last accepted step, which may lie past the last target time), the proposed step size, the
dense-output coefficients of the step that covers the target, the fold-through and snap-through
monitors and the work counters. `save` and `restore` hold all of it, so a restored stepper goes on
bit for bit.

The arrays are bound to the workspace once (``miura_cosim_bind``); the per-step entry points are
library functions with the workspace bound (`Instance.entry`), so a caller's step is one foreign call:

    advance(t, t_target, t_cap, restart) -> status     x(t) becomes x(t_target) (miura_advance)
    evaluate_outputs() -> status                       y = the outputs at (x, p, u)
    evaluate_kinematics() -> status                    the leading n_kin outputs alone
    evaluate_derived() -> status                       d = the derived outputs at (x, p) against r

`start(s)` sets x to the generated start state of the start values s and r to its start reference
(the positions and T + V the derived outputs dx, dy and energy_residual are measured from).

Steps end at t_cap at the latest. Without `restart` the adaptive methods go on from the lead point
and interpolate x(t_target); `restart` (something the right-hand side depends on changed at t)
starts from (t, x) again, keeping the proposed step size. RK4 stops at every t_target. Write into
`x`, `p`, `u` in place (the workspace holds their addresses); change options with `set_options`,
which validates them (`SolverOptions`). The FMU's slave engine is built on this; it runs inside the FMU.
"""
from __future__ import annotations

import dataclasses
import functools

import numpy as np

from .library import CompiledModel, as_pointer
from .solver_options import SolverOptionError, SolverOptions


class Stepper:
    """One workspace of `model` with its bound arrays, options and carried integrator state.

    `y`, `d`: the arrays the outputs and the derived outputs are written into (float64, contiguous,
    ``model.n_out`` and ``model.n_derived`` values; e.g. views of a caller's value table), or None for
    arrays of their own.
    """

    def __init__(self, model: CompiledModel, options: SolverOptions, y: np.ndarray | None = None,
                 d: np.ndarray | None = None):
        if not isinstance(options, SolverOptions):
            raise TypeError(f"`options` must be a SolverOptions, got {type(options).__name__}")
        y, d = _buffer("y", y, model.n_out), _buffer("d", d, model.n_derived)
        self.model = model
        self.x = np.zeros(model.n_state)
        self.p = np.zeros(model.n_param)
        self.u = np.zeros(max(model.n_input, 1))
        self.r = np.zeros(model.n_ref)
        self.y, self.d = y, d
        self._opts = np.zeros(len(model.layout.options))
        self._inst = model.instance()
        entry = self._inst.entry
        self.advance = entry("miura_cosim_step")
        self.evaluate_outputs = entry("miura_cosim_outputs")
        self.evaluate_kinematics = entry("miura_cosim_kinematics")
        self._bind_entry = entry("miura_cosim_bind")
        self.evaluate_derived = functools.partial(entry("miura_derived"), 1, as_pointer(self.x), as_pointer(self.p), as_pointer(self.r),
                                                  as_pointer(self.d))
        self.options = options
        self._use(options)

    # -- options ---------------------------------------------------------------------------
    def _use(self, options: SolverOptions) -> None:
        """Write `options` into the bound options vector (in the library's order) and bind."""
        if options.method not in self.model.methods:
            raise SolverOptionError("method", options.method, "one of the compiled library's methods, "
                                    f"{', '.join(self.model.methods)} ('{options.method}' runs in process only, "
                                    "through simulate())")
        if options.method_info.needs_jacobian:
            self.model.ensure_jacobian()
        self._opts[:] = [float(getattr(options, name)) for name in self.model.layout.options]
        self.options = options
        self._bind()

    def _bind(self) -> None:
        """Give the workspace the method and the addresses of x, p, u, the options and y."""
        self._bind_entry(self.method_code, as_pointer(self.x), as_pointer(self.p), as_pointer(self.u), as_pointer(self._opts), as_pointer(self.y))

    def set_options(self, **changes) -> bool:
        """Change solver options by `SolverOptions` field name; they are validated there (a bad value
        raises `SolverOptionError` and nothing changes). A new method starts the integrator over
        (`reset`). Returns whether anything changed."""
        new = dataclasses.replace(self.options, **changes)
        if new == self.options:
            return False
        if new.method != self.options.method:
            self._inst.reset()
        self._use(new)
        return True

    @property
    def method_code(self) -> int:
        """The library's code of the current method."""
        return self.model.methods[self.options.method]

    # -- the start -------------------------------------------------------------------------
    def start(self, s) -> None:
        """x = the start state of the start values s (``model`` meta 'start_names') and the parameters
        p, r = its start reference; the integrator starts over (`reset`)."""
        self.x[:] = self._inst.start_state(s, self.p)
        self.r[:] = self._inst.reference(self.x, self.p)
        self.reset()

    # -- the carried state -----------------------------------------------------------------
    def reset(self) -> None:
        """Forget the lead point, the step size, the monitors and the work counters."""
        self._inst.reset()

    def carry(self) -> np.ndarray:
        """The carried integrator state (`SolverLayout.carry` fields first, then the monitors, ...)."""
        return self._inst.carry()

    def stats(self) -> dict:
        return self._inst.stats()

    def monitors(self) -> np.ndarray:
        """One row per DOF, the columns `SolverLayout.monitors` (`library.monitor_columns` reads them by name)."""
        return self._inst.monitors()

    def save(self) -> dict:
        """Everything needed to go on exactly (JSON-ready: floats round-trip): x, u, the start reference,
        the options, the carry."""
        return {"x": self.x.tolist(), "u": self.u.tolist(), "r": self.r.tolist(),
                "solver": dataclasses.asdict(self.options), "carry": self._inst.carry().tolist()}

    def restore(self, state: dict) -> None:
        """Go back to a state of `save` (of a stepper of the same model); p is the caller's to set."""
        m = self.model
        sizes = {"x": m.n_state, "u": self.u.size, "r": m.n_ref, "carry": m.n_carry}
        for key, n in sizes.items():
            if len(state[key]) != n:
                raise ValueError(f"the saved state has {len(state[key])} values of `{key}`, this model {n}: "
                                 "it is not a state of this model")
        options = SolverOptions(**state["solver"])
        if options != self.options:
            self._use(options)
        self.x[:] = state["x"]
        self.u[:] = state["u"]
        self.r[:] = state["r"]
        self._inst.set_carry(np.array(state["carry"], dtype=float))

    def close(self) -> None:
        """Free the workspace (the entry points are unusable afterwards)."""
        self.advance = self.evaluate_outputs = self.evaluate_kinematics = self.evaluate_derived = None
        self._bind_entry = None
        self._inst.close()


def _buffer(name: str, a: np.ndarray | None, n: int) -> np.ndarray:
    """`a` if it is a writeable contiguous float64 array of n values, a new one if None."""
    if a is None:
        return np.zeros(n)
    if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == (n,) and a.flags.c_contiguous
            and a.flags.writeable):
        raise ValueError(f"`{name}` must be a writeable contiguous float64 array of {n} values")
    return a


__all__ = ["Stepper"]
