"""The FMI 2.0 Model Exchange state machine and the project's rules, as an oracle: for each call in each
state of a Model Exchange instance, allowed or refused, and where a successful call takes it.

The standard: FMI 2.0.4, section 3.2.3 "State Machine of Calling Sequence" (Figure 6 and the table below
it; the states instantiated, initializationMode, eventMode, continuousTimeMode, terminated, error,
fatal). The Modelica Reference-FMUs encode the same table as state masks (src/fmi2Functions.c, MASK_fmi2*).
On top, the project's rules (docs/fmu.md, "Errors", "Model Exchange"): a call the table does not allow is
refused with fmi2Error and a message, and the state stays; the co-simulation functions are refused in a
Model Exchange instance; a tunable parameter is set in Initialization or Event Mode, not in
Continuous-Time Mode; no call returns fmi2Fatal.
"""
from __future__ import annotations

STATES = ("start", "instantiated", "initializationMode", "eventMode", "continuousTimeMode", "terminated")
_ALIVE = frozenset(STATES[1:])
_INSPECT = frozenset({"initializationMode", "eventMode", "continuousTimeMode", "terminated"})
_ME = frozenset({"eventMode", "continuousTimeMode"})

_ROWS: tuple[tuple[tuple[str, ...], frozenset], ...] = (
    (("fmi2SetupExperiment", "fmi2EnterInitializationMode"), frozenset({"instantiated"})),
    (("fmi2ExitInitializationMode",), frozenset({"initializationMode"})),
    (("fmi2Terminate",), _ME),
    (("fmi2Reset", "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SetDebugLogging"), _ALIVE),
    (("fmi2GetReal", "fmi2GetInteger"), _INSPECT),
    (("fmi2SetReal",), frozenset({"instantiated", "initializationMode", "eventMode", "continuousTimeMode"})),
    (("fmi2SetInteger",), frozenset({"instantiated", "initializationMode", "eventMode"})),
    (("fmi2GetDirectionalDerivative",), _INSPECT),
    (("fmi2EnterEventMode",), _ME),
    (("fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode"), frozenset({"eventMode"})),
    (("fmi2CompletedIntegratorStep", "fmi2SetContinuousStates"), frozenset({"continuousTimeMode"})),
    (("fmi2SetTime",), _ME),
    (("fmi2GetEventIndicators", "fmi2GetContinuousStates"), _INSPECT),
    (("fmi2GetDerivatives",), _ME | {"terminated"}),
    (("fmi2GetNominalsOfContinuousStates",), frozenset({"instantiated", "eventMode", "continuousTimeMode", "terminated"})),
    # the co-simulation functions: never in a Model Exchange instance
    (("fmi2DoStep", "fmi2CancelStep", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives"), frozenset()),
)

#: the states in which each function may be called in a Model Exchange instance
ALLOWED: dict[str, frozenset] = {f: states for funcs, states in _ROWS for f in funcs}

#: where a successful call takes the state machine (3.2.3, Figure 6); calls not listed keep it
NEXT = {
    "fmi2EnterInitializationMode": "initializationMode",
    "fmi2ExitInitializationMode": "eventMode",
    "fmi2EnterEventMode": "eventMode",
    "fmi2EnterContinuousTimeMode": "continuousTimeMode",
    "fmi2Terminate": "terminated",
    "fmi2Reset": "instantiated",
}


def expected(call: str, state: str, valid: bool = True) -> tuple[int, str]:
    """(status, next state): fmi2Error (3) and the same state for a call the table does not allow or with an
    invalid argument; fmi2OK (0) and the transition of `NEXT` otherwise."""
    if state not in ALLOWED[call] or not valid:
        return 3, state
    return 0, NEXT.get(call, state)


__all__ = ["ALLOWED", "NEXT", "STATES", "expected"]
