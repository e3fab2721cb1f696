"""The one table of solver methods: what each is, where it runs, what it needs, its defaults.

Every caller reads it: `SolverOptions` (which names are valid, the default settings), the scenes
(`solver.method`, `solver.fmu_method`), the CLI's ``--method`` choices, `simulate` (which instance
runs a method), the FMU's ``solver_method`` (the methods of the model library),
and the library loader (the compiled library must know exactly the methods listed as ``library``).

A method runs in one of two places:

- ``library``: an integrator of the model library (``csrc/miura_solvers.c``; its code there is
  `c_name`, and the library reports its methods by name in ``miura_layout``): in process and in
  the FMU;
- ``sundials``: SUNDIALS CVODE over the compiled model (``csrc/miura_cvode.c``, `miura_fmu.cvode`): in
  process only.
- ``auto``: not a method of its own: `simulate` runs ``cvode`` or ``rodas4`` in its place, from the stiffness of
  the model at the start state (`miura_fmu.stiffness`); in process only.

Adding a method is a row here plus its C (and, for a new place, the instance that runs it).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

#: the settings of every method unless its row says otherwise (the `SolverOptions` fields, method aside)
OPTION_DEFAULTS: Mapping[str, Any] = {"rtol": 1e-8, "atol": 1e-10, "h": 1e-4, "h_max": 0.0, "max_steps": 10_000_000,
                                      "h_init": 0.0, "dense": True}


@dataclass(frozen=True)
class Method:
    """One solver method. `options`: the settings it reads (the others are ignored); `defaults`:
    its settings where they differ from `OPTION_DEFAULTS`; `jacobian`: it needs the model's
    Jacobian ("required": bound before it runs; "optional": used when asked for; "none"); `stiff`: it
    is made for stiff problems; `c_name`: its code in the model library's C (None: not there)."""

    name: str
    description: str
    use: str
    runs_in: str
    jacobian: str
    adaptive: bool
    stiff: bool
    c_name: str | None
    options: tuple[str, ...]
    defaults: Mapping[str, Any] = field(default_factory=dict)

    @property
    def in_fmu(self) -> bool:
        """Whether the FMU runs it (the model library's integrators only)."""
        return self.runs_in == "library"

    @property
    def needs_jacobian(self) -> bool:
        return self.jacobian == "required"

    def default(self, option: str) -> Any:
        return self.defaults.get(option, OPTION_DEFAULTS[option])


_ADAPTIVE = ("rtol", "atol", "h_max", "max_steps", "h_init", "dense")

#: every method, in the order of the model library's codes (the FMU's ``solver_method`` values)
METHODS: Mapping[str, Method] = {m.name: m for m in (
    Method("rk4", "classical fixed-step Runge-Kutta 4 (the paper's method; step `h`)",
           "reproduction, fixed cost", "library", "none", False, False, "M_RK4", ("h", "max_steps")),
    Method("dopri5", "adaptive explicit Dormand-Prince 5(4) (non-stiff), order-4 dense output",
           "the FMU's method for the shipped scenes; snap-through, the rigid twin", "library", "none", True, False, "M_DOPRI5",
           _ADAPTIVE),
    Method("rodas4", "adaptive L-stable Rosenbrock RODAS4 with the exact Jacobian (stiff), order-3 dense output",
           "stiff creases (large lambda), heavy damping", "library", "required", True, True, "M_RODAS4", _ADAPTIVE),
    Method("cvode", "SUNDIALS CVODE, variable-order BDF over the compiled model (miura_fmu.cvode)",
           "the in-process default of the mildly stiff scenes: fewest RHS evaluations per accuracy", "sundials",
           "optional", True, True, None, ("rtol", "atol", "h_max", "max_steps", "h_init")),
    Method("auto", "cvode, or rodas4 where the tube has stiff, lightly damped modes (chosen at the start: "
           "miura_fmu.stiffness)", "the in-process default of the shipped scenes: fastest at equal tip error over "
           "lambda's range", "auto", "none", True, True, None, _ADAPTIVE),
)}

#: the methods of the model library (in process and in the FMU), in the order of their codes
LIBRARY_METHODS: tuple[str, ...] = tuple(n for n, m in METHODS.items() if m.runs_in == "library")
#: the methods the FMU runs
FMU_METHODS: tuple[str, ...] = tuple(n for n, m in METHODS.items() if m.in_fmu)
#: the methods that run in process only
IN_PROCESS_ONLY: tuple[str, ...] = tuple(n for n, m in METHODS.items() if not m.in_fmu)


def method(name: str) -> Method:
    """The row of method `name`; an unknown name is a ValueError that lists the known ones."""
    if not isinstance(name, str) or name not in METHODS:
        raise ValueError(f"solver method {name!r} is unknown: it must be one of {', '.join(METHODS)}")
    return METHODS[name]


__all__ = ["FMU_METHODS", "IN_PROCESS_ONLY", "LIBRARY_METHODS", "METHODS", "Method", "OPTION_DEFAULTS", "method"]
