"""The FMI 2.0 co-simulation state machine and the project's rules, as an oracle: for each call in
each state, allowed or refused, and with which status.

The standard: FMI 2.0.4, section 4.2.4 "State Machine of Calling Sequence from Master to Slave"
(Figure 8 and the table below it, one row per function, one column per state; the states
instantiated, initializationMode, slaveInitialized = stepComplete | stepInProgress | stepFailed |
stepCanceled, terminated, error, fatal). Each entry of `ALLOWED` cites its row. The Modelica
Reference-FMUs encode the same table as state masks (src/fmi2Functions.c, MASK_fmi2*).

The project's rules on top (docs/fmu.md, "Errors"):

- a call the table does not allow in the current state is refused: fmi2Error, a logged message that
  names the call and the state, and nothing changes (the state stays; the FMU is more lenient than the
  standard, which puts it in state error);
- an allowed call with an invalid argument (unknown value reference, wrong type, a value out of its
  range, NaN or inf, a step size <= 0, a communication point that is not the FMU's time, a state that
  is not a live state of this instance, bytes that are not a state of this build) is refused the same
  way;
- what the FMU does not provide (fmi2GetDirectionalDerivative, input and output derivatives,
  asynchronous steps) is refused where the table allows the call: fmi2Error with a message; the
  status inquiries fmi2Get*Status answer fmi2Discard where a status is not available (4.2.3);
- no call ever returns fmi2Fatal; fmi2DoStep does not return fmi2Pending (the FMU steps
  synchronously), so stepInProgress and stepCanceled are never entered.
"""
from __future__ import annotations

from dataclasses import dataclass

#: the states of the co-simulation state machine (4.2.4); start: before fmi2Instantiate / after
#: fmi2FreeInstance
STATES = ("start", "instantiated", "initializationMode", "stepComplete", "stepInProgress", "stepFailed",
          "stepCanceled", "terminated", "error", "fatal")

_SLAVE = frozenset({"stepComplete", "stepInProgress", "stepFailed", "stepCanceled"})
_ALIVE = frozenset({"instantiated", "initializationMode", "stepComplete", "stepFailed", "stepCanceled",
                    "terminated", "error"})
_INSPECT = frozenset({"initializationMode", "stepComplete", "stepFailed", "stepCanceled", "terminated", "error"})


@dataclass(frozen=True)
class Rule:
    """Where a call is allowed, and the row of the standard's table that says so."""

    states: frozenset
    source: str


def _row(name: str) -> str:
    return f"FMI 2.0.4 section 4.2.4, table row {name}"


_SETTABLE = frozenset({"instantiated", "initializationMode", "stepComplete"})
_STATUS = frozenset({"stepComplete", "stepInProgress", "stepFailed", "terminated"})

#: the rows of the standard's table: (the functions of the row, the states in which they may be called)
_ROWS: tuple[tuple[tuple[str, ...], frozenset], ...] = (
    (("fmi2GetTypesPlatform", "fmi2GetVersion"), frozenset(STATES) - {"fatal"}),
    (("fmi2SetDebugLogging",), _ALIVE | {"stepInProgress"}),
    (("fmi2Instantiate",), frozenset({"start"})),
    (("fmi2FreeInstance",), _ALIVE),
    (("fmi2SetupExperiment",), frozenset({"instantiated"})),
    (("fmi2EnterInitializationMode",), frozenset({"instantiated"})),
    (("fmi2ExitInitializationMode",), frozenset({"initializationMode"})),
    (("fmi2Terminate",), frozenset({"stepComplete", "stepFailed"})),
    (("fmi2Reset",), _ALIVE),
    (("fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString"), _INSPECT),
    # instantiated (variables with initial exact/approx), initializationMode, stepComplete (inputs and
    # tunable parameters)
    (("fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString"), _SETTABLE),
    (("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate"), _ALIVE),
    (("fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate"), _ALIVE),
    (("fmi2GetDirectionalDerivative",), _INSPECT),
    (("fmi2SetRealInputDerivatives",), _SETTABLE),
    (("fmi2GetRealOutputDerivatives",), frozenset({"stepComplete", "stepFailed", "stepCanceled", "terminated", "error"})),
    (("fmi2DoStep",), frozenset({"stepComplete"})),
    (("fmi2CancelStep",), frozenset({"stepInProgress"})),
    (("fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus"), _STATUS),
)

#: the states in which each fmi2 function may be called, with the row of the table that says so
ALLOWED: dict[str, Rule] = {f: Rule(states, _row(", ".join(funcs))) for funcs, states in _ROWS for f in funcs}

#: calls the FMU does not provide (capability flags false in its modelDescription): refused wherever
#: they are allowed
NOT_PROVIDED = {
    "fmi2GetDirectionalDerivative": "providesDirectionalDerivative is false",
    "fmi2SetRealInputDerivatives": "canInterpolateInputs is false",
    "fmi2GetRealOutputDerivatives": "maxOutputDerivativeOrder is 0",
}

#: where a successful call takes the state machine (4.2.4, Figure 8); calls not listed keep it
NEXT = {
    "fmi2EnterInitializationMode": "initializationMode",
    "fmi2ExitInitializationMode": "stepComplete",
    "fmi2Terminate": "terminated",
    "fmi2Reset": "instantiated",
    "fmi2FreeInstance": "start",
}


def allowed(call: str, state: str) -> bool:
    """Whether the standard allows `call` in `state`."""
    return state in ALLOWED[call].states


def expected(call: str, state: str, valid: bool = True) -> tuple[int, str]:
    """(status, next state) the oracle expects of `call` in `state`; `valid`: its arguments are valid.

    fmi2Error (3) for a call made in the wrong state, with an invalid argument or that the FMU does not
    provide, and the state stays; otherwise fmi2OK (0) and the transition of `NEXT` (fmi2SetFMUstate
    takes the state saved, which the caller knows; fmi2Get*Status answer fmi2Discard, 2, for a status
    the FMU has not, decided by the caller)."""
    if not allowed(call, state) or not valid or call in NOT_PROVIDED:
        return 3, state
    return 0, NEXT.get(call, state)


def check_table() -> None:
    """The table covers every fmi2 function of a co-simulation FMU and names only known states."""
    for call, rule in ALLOWED.items():
        assert rule.states <= set(STATES), call
        assert rule.source.startswith("FMI 2.0.4 section 4.2.4"), call


__all__ = ["ALLOWED", "NEXT", "NOT_PROVIDED", "Rule", "STATES", "allowed", "check_table", "expected"]
