"""The FMI 3.0 state machines of both interface types and the project's rules, as an oracle: for each call in
each state of a Model Exchange or co-simulation instance, allowed or refused, and where a successful call takes it.

The standard: FMI 3.0.2, section 2.3.1 (the common states: Instantiated, Initialization Mode, Terminated and
the calls allowed in every state), section 3.2 "State Machine for Model Exchange" (Event Mode,
Continuous-Time Mode; Figure 28 and its table) and section 4.2 "State Machine for Co-Simulation" (Step Mode;
Figure 37 and its table), without Event Mode in co-simulation (hasEventMode is false) and without
Configuration Mode (no structural parameters). The Modelica Reference-FMUs encode the same tables as state
masks (src/fmi3Functions.c, MASK_fmi3*). On top, the project's rules (docs/fmu.md): a call the table does not
allow, or one this FMU does not provide, is refused with fmi3Error and a message, and the state stays; the
other interface type's functions are refused; a tunable parameter is set in Initialization or Event Mode (Model
Exchange) and Step Mode (co-simulation), not in Continuous-Time Mode; Int32 parameters are not set in
Continuous-Time Mode; directional and adjoint derivatives are provided in Model Exchange only; no call
returns fmi3Fatal.
"""
from __future__ import annotations

STATES = ("instantiated", "initializationMode", "eventMode", "continuousTimeMode", "stepMode", "terminated")
_ALIVE = frozenset(STATES)
_INIT = frozenset({"initializationMode"})
_INSPECT = frozenset({"initializationMode", "eventMode", "continuousTimeMode", "stepMode", "terminated"})
_ME_RUN = frozenset({"eventMode", "continuousTimeMode"})

_COMMON: tuple[tuple[tuple[str, ...], frozenset], ...] = (
    (("fmi3EnterInitializationMode",), frozenset({"instantiated"})),
    (("fmi3ExitInitializationMode",), _INIT),
    (("fmi3Reset", "fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState", "fmi3SetDebugLogging",
      "fmi3SerializeFMUState"), _ALIVE),
    (("fmi3GetFloat64", "fmi3GetInt32"), _INSPECT),
    (("fmi3SetFloat64",), frozenset({"instantiated", "initializationMode", "eventMode", "continuousTimeMode", "stepMode"})),
    (("fmi3SetInt32",), frozenset({"instantiated", "initializationMode", "eventMode", "stepMode"})),
    # not provided by this FMU: refused everywhere
    (("fmi3GetClock", "fmi3EnterConfigurationMode", "fmi3GetOutputDerivatives", "fmi3EvaluateDiscreteStates"), frozenset()),
)
_ME: tuple[tuple[tuple[str, ...], frozenset], ...] = (
    (("fmi3Terminate",), _ME_RUN),
    (("fmi3EnterEventMode",), _ME_RUN),
    (("fmi3UpdateDiscreteStates", "fmi3EnterContinuousTimeMode"), frozenset({"eventMode"})),
    (("fmi3CompletedIntegratorStep", "fmi3SetContinuousStates"), frozenset({"continuousTimeMode"})),
    (("fmi3SetTime",), _ME_RUN),
    (("fmi3GetContinuousStates", "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators",
      "fmi3GetNominalsOfContinuousStates", "fmi3GetDirectionalDerivative", "fmi3GetAdjointDerivative"), _INSPECT),
    (("fmi3GetNumberOfContinuousStates", "fmi3GetNumberOfEventIndicators"), _ALIVE),
    (("fmi3DoStep", "fmi3EnterStepMode"), frozenset()),  # co-simulation's
)
_CS: tuple[tuple[tuple[str, ...], frozenset], ...] = (
    (("fmi3Terminate",), frozenset({"stepMode"})),
    (("fmi3DoStep",), frozenset({"stepMode"})),
    # Event Mode is not used in co-simulation (hasEventMode false); Model Exchange's calls and the derivatives are refused
    (("fmi3EnterEventMode", "fmi3EnterStepMode", "fmi3UpdateDiscreteStates", "fmi3EnterContinuousTimeMode",
      "fmi3CompletedIntegratorStep", "fmi3SetContinuousStates", "fmi3SetTime", "fmi3GetContinuousStates",
      "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators", "fmi3GetNominalsOfContinuousStates",
      "fmi3GetNumberOfContinuousStates", "fmi3GetNumberOfEventIndicators", "fmi3GetDirectionalDerivative",
      "fmi3GetAdjointDerivative"), frozenset()),
)

#: the states in which each function may be called, per interface type
ALLOWED: dict[str, dict[str, frozenset]] = {
    "ME": {f: s for funcs, s in (*_COMMON, *_ME) for f in funcs},
    "CS": {f: s for funcs, s in (*_COMMON, *_CS) for f in funcs},
}

#: where a successful call takes the state machine; calls not listed keep it
NEXT = {
    "ME": {"fmi3EnterInitializationMode": "initializationMode", "fmi3ExitInitializationMode": "eventMode",
           "fmi3EnterEventMode": "eventMode", "fmi3EnterContinuousTimeMode": "continuousTimeMode",
           "fmi3Terminate": "terminated", "fmi3Reset": "instantiated"},
    "CS": {"fmi3EnterInitializationMode": "initializationMode", "fmi3ExitInitializationMode": "stepMode",
           "fmi3Terminate": "terminated", "fmi3Reset": "instantiated"},
}


def expected(kind: str, call: str, state: str, valid: bool = True) -> tuple[int, str]:
    """(status, next state): fmi3Error (3) and the same state for a call the table does not allow or with an
    invalid argument; fmi3OK (0) and the transition of `NEXT` otherwise."""
    if state not in ALLOWED[kind][call] or not valid:
        return 3, state
    return 0, NEXT[kind].get(call, state)


__all__ = ["ALLOWED", "NEXT", "STATES", "expected"]
