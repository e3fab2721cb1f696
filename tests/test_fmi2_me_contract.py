"""The Model Exchange contract of the native tube FMU under random call sequences.

A hypothesis state machine drives one Model Exchange instance with every Model Exchange call (and the
co-simulation ones, which it must refuse), valid and invalid arguments, in any order, and checks each
status and state transition against the oracle of FMI 2.0.4 section 3.2.3 (tests/fmi2_me_oracle.py): a
refused call is fmi2Error with a logged message and leaves the state as it was; no call is fmi2Fatal; a
state set back with fmi2SetFMUstate returns the continuous states it was saved with.
"""
from __future__ import annotations

import ctypes as C
import math
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmi2_binary import LOGGER, Binary, Callbacks
from fmi2_me_oracle import ALLOWED, expected
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

_comp, _vr, _size, _real, _int, _state = C.c_void_p, C.c_uint, C.c_size_t, C.c_double, C.c_int, C.c_void_p


class EventInfo(C.Structure):
    _fields_ = [("newDiscreteStatesNeeded", _int), ("terminateSimulation", _int),
                ("nominalsOfContinuousStatesChanged", _int), ("valuesOfContinuousStatesChanged", _int),
                ("nextEventTimeDefined", _int), ("nextEventTime", _real)]


ME_PROTOTYPES = {
    "fmi2EnterEventMode": [_comp], "fmi2EnterContinuousTimeMode": [_comp],
    "fmi2NewDiscreteStates": [_comp, C.POINTER(EventInfo)],
    "fmi2CompletedIntegratorStep": [_comp, _int, C.POINTER(_int), C.POINTER(_int)],
    "fmi2SetTime": [_comp, _real], "fmi2SetContinuousStates": [_comp, C.POINTER(_real), _size],
    "fmi2GetContinuousStates": [_comp, C.POINTER(_real), _size], "fmi2GetDerivatives": [_comp, C.POINTER(_real), _size],
    "fmi2GetEventIndicators": [_comp, C.POINTER(_real), _size],
    "fmi2GetNominalsOfContinuousStates": [_comp, C.POINTER(_real), _size],
}


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    from miura_fmu.fmu.builder import build_fmu

    d = tmp_path_factory.mktemp("me_contract")
    path = build_fmu("paper-nominal", {"t_end": 1.0}, d / "MiuraTube.fmu", native=True)
    with zipfile.ZipFile(path) as z:
        z.extractall(d / "unzipped")
        root = ET.fromstring(z.read("modelDescription.xml"))
    binary = Binary(d / "unzipped", "MiuraTube")
    for name, args in ME_PROTOTYPES.items():
        fn = getattr(binary.lib, name)
        fn.restype, fn.argtypes = _int, args
        binary.f[name] = fn
    svs = list(root.iter("ScalarVariable"))
    vr = {sv.get("name"): int(sv.get("valueReference")) for sv in svs}
    ders = [sv for sv in svs if sv.find("Real") is not None and sv.find("Real").get("derivative")]
    states = [int(svs[int(sv.find("Real").get("derivative")) - 1].get("valueReference")) for sv in ders]
    return {"binary": binary, "guid": root.get("guid"), "vr": vr, "states": states,
            "ders": [int(sv.get("valueReference")) for sv in ders], "nz": int(root.get("numberOfEventIndicators"))}


def test_the_oracle_covers_every_model_exchange_function(fmu):
    assert set(ME_PROTOTYPES) <= set(ALLOWED)
    assert {"fmi2GetDirectionalDerivative", "fmi2SetFMUstate", "fmi2DoStep"} <= set(ALLOWED)


def machine(fmu, seen: set | None = None):
    """The state machine over `fmu`; the (call, state) pairs it tried go into `seen`."""
    b, nx, nz = fmu["binary"], len(fmu["states"]), fmu["nz"]
    seen = set() if seen is None else seen

    class MeMachine(RuleBasedStateMachine):
        @initialize()
        def instantiate(self):
            self.messages = []

            def logger(env, instance, status, category, message):
                self.messages.append((status, (message or b"").decode(errors="replace")))

            libc = C.CDLL(None)
            from fmi2_binary import ALLOC, FREE, STEP_FINISHED

            self.keep = [LOGGER(logger), ALLOC(C.cast(libc.calloc, C.c_void_p).value),
                         FREE(C.cast(libc.free, C.c_void_p).value), STEP_FINISHED(lambda env, status: None)]
            self.cb = Callbacks(*self.keep, None)
            self.c = b.f["fmi2Instantiate"](b"me", 0, fmu["guid"].encode(), b.resources.encode(), C.byref(self.cb), 0, 0)
            assert self.c, self.messages
            self.state = "instantiated"
            self.x = None  # the continuous states the FMU holds, once known
            self.saved = []  # (handle, state, x)

        def teardown(self):
            if getattr(self, "c", None):
                for h, _, _ in self.saved:
                    b.f["fmi2FreeFMUstate"](self.c, C.byref(_state(h)))
                b.f["fmi2FreeInstance"](self.c)
                self.c = None

        def check(self, call, status, valid=True):
            seen.add((call, self.state))
            want, nxt = expected(call, self.state, valid)
            assert status != 4, f"{call} returned fmi2Fatal"
            assert status == want, f"{call} in {self.state} (valid={valid}): {status}, the oracle says {want}; {self.messages[-3:]}"
            if status == 3:
                assert self.messages and self.messages[-1][0] == 3 and self.messages[-1][1], f"{call}: no message"
            self.messages.clear()
            self.state = nxt
            return status

        def knows_x(self):
            if self.x is None and self.state in ("initializationMode", "eventMode", "continuousTimeMode", "terminated"):
                out = (_real * nx)()
                assert b.f["fmi2GetContinuousStates"](self.c, out, nx) == 0
                self.x = np.array(out[:])

        # -- the calls --------------------------------------------------------------------------
        @rule(name=st.sampled_from(["fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2EnterEventMode",
                                    "fmi2EnterContinuousTimeMode", "fmi2Terminate", "fmi2Reset", "fmi2CancelStep"]))
        def simple(self, name):
            st_ = self.check(name, b.f[name](self.c))
            if name in ("fmi2Reset", "fmi2ExitInitializationMode") and st_ == 0:
                self.x = None

        @rule(goal=st.sampled_from(["initializationMode", "eventMode", "continuousTimeMode", "terminated"]))
        def go(self, goal):
            """Reach `goal` by valid calls (fmi2Reset first): every state is visited often."""
            path = {"initializationMode": ["fmi2EnterInitializationMode"],
                    "eventMode": ["fmi2EnterInitializationMode", "fmi2ExitInitializationMode"],
                    "continuousTimeMode": ["fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
                                           "fmi2EnterContinuousTimeMode"],
                    "terminated": ["fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate"]}[goal]
            for name in ["fmi2Reset", *path]:
                assert self.check(name, b.f[name](self.c)) == 0
            self.x = None

        @rule(t0=st.sampled_from([0.0, 0.5, math.nan]))
        def setup_experiment(self, t0):
            self.check("fmi2SetupExperiment", b.f["fmi2SetupExperiment"](self.c, 0, 0.0, t0, 0, 0.0), math.isfinite(t0))

        @rule()
        def new_discrete_states(self):
            info = EventInfo()
            st_ = self.check("fmi2NewDiscreteStates", b.f["fmi2NewDiscreteStates"](self.c, C.byref(info)))
            if st_ == 0:
                assert not info.newDiscreteStatesNeeded and not info.terminateSimulation

        @rule()
        def completed_step(self):
            enter, term = _int(7), _int(7)
            st_ = self.check("fmi2CompletedIntegratorStep", b.f["fmi2CompletedIntegratorStep"](self.c, 1, C.byref(enter),
                                                                                               C.byref(term)))
            if st_ == 0:
                assert enter.value == 0 and term.value == 0

        @rule(t=st.sampled_from([0.1, 0.25, math.inf]))
        def set_time(self, t):
            self.check("fmi2SetTime", b.f["fmi2SetTime"](self.c, t), math.isfinite(t))

        @rule(kind=st.sampled_from(["valid", "valid", "nan", "short"]), dx=st.floats(-0.05, 0.05))
        def set_states(self, kind, dx):
            self.knows_x()
            base = self.x if self.x is not None else np.full(nx, 1.0)
            x = base.copy()
            x[0] += dx
            if kind == "nan":
                x[3] = math.nan
            n = nx - 1 if kind == "short" else nx
            st_ = self.check("fmi2SetContinuousStates", b.f["fmi2SetContinuousStates"](self.c, (_real * nx)(*x), n),
                             kind == "valid")
            if st_ == 0:
                self.x = x

        @rule(name=st.sampled_from(["fmi2GetContinuousStates", "fmi2GetDerivatives", "fmi2GetEventIndicators",
                                    "fmi2GetNominalsOfContinuousStates"]), wrong=st.booleans())
        def get_vector(self, name, wrong):
            n = nz if name == "fmi2GetEventIndicators" else nx
            out = (_real * (n + 1))()
            st_ = self.check(name, b.f[name](self.c, out, n + int(wrong)), not wrong)
            if st_ == 0 and name == "fmi2GetContinuousStates" and self.x is not None:
                assert np.array_equal(out[:n], self.x)
            if st_ == 0:
                assert all(math.isfinite(v) for v in out[:n])

        @rule(kind=st.sampled_from(["state", "state", "output", "parameter"]), j=st.integers(0, 200))
        def directional(self, kind, j):
            known = {"state": fmu["states"][j % nx], "output": fmu["vr"]["tip_x"], "parameter": fmu["vr"]["k"]}[kind]
            unknowns = fmu["ders"] + [fmu["vr"]["tip_x"]]
            out = (_real * len(unknowns))()
            st_ = self.check("fmi2GetDirectionalDerivative", b.f["fmi2GetDirectionalDerivative"](
                self.c, (_vr * len(unknowns))(*unknowns), len(unknowns), (_vr * 1)(known), 1, (_real * 1)(1.0), out),
                kind == "state")
            if st_ == 0:
                assert all(math.isfinite(v) for v in out)

        @rule(value=st.sampled_from([0.012, 0.02, -1.0]))
        def set_tunable(self, value):  # k: tunable; in Continuous-Time Mode refused (3.2.3), < 0 refused (its range)
            ok = value > 0 and self.state != "continuousTimeMode"
            st_ = self.check("fmi2SetReal", b.f["fmi2SetReal"](self.c, (_vr * 1)(fmu["vr"]["k"]), 1, (_real * 1)(value)), ok)
            if st_ == 0 and self.state in ("instantiated", "initializationMode"):
                self.x = None  # the start state follows the parameters

        @rule(n=st.sampled_from([1000, 0]))
        def set_integer(self, n):
            self.check("fmi2SetInteger", b.f["fmi2SetInteger"](self.c, (_vr * 1)(fmu["vr"]["max_steps"]), 1, (_int * 1)(n)),
                       n >= 1)

        @rule()
        def get_outputs(self):
            out = (_real * 2)()
            self.check("fmi2GetReal", b.f["fmi2GetReal"](self.c, (_vr * 2)(fmu["vr"]["tip_x"], fmu["vr"]["T"]), 2, out))

        @rule()
        def do_step(self):
            self.check("fmi2DoStep", b.f["fmi2DoStep"](self.c, 0.0, 0.01, 1))

        @rule()
        def get_state(self):
            h = _state(None)
            st_ = self.check("fmi2GetFMUstate", b.f["fmi2GetFMUstate"](self.c, C.byref(h)))
            if st_ == 0:
                self.knows_x()
                self.saved.append((h.value, self.state, None if self.x is None else self.x.copy()))

        @precondition(lambda self: self.saved)
        @rule(k=st.integers(0, 100))
        def set_state(self, k):
            h, state, x = self.saved[k % len(self.saved)]
            self.check("fmi2SetFMUstate", b.f["fmi2SetFMUstate"](self.c, _state(h)))
            self.state, self.x = state, x
            if x is not None:
                out = (_real * nx)()
                assert b.f["fmi2GetContinuousStates"](self.c, out, nx) == 0 and np.array_equal(out[:], x)

        @invariant()
        def alive(self):
            assert getattr(self, "c", None)

    return MeMachine


def test_random_model_exchange_sequences_keep_the_contract(fmu):
    seen: set = set()
    m = machine(fmu, seen)
    m.TestCase.settings = settings(max_examples=150, stateful_step_count=40, deadline=None,
                                   suppress_health_check=list(HealthCheck))
    m.TestCase().runTest()
    # the sequences reached every state and tried nearly every call in each (22 calls, 5 states)
    assert {s for _, s in seen} == {"instantiated", "initializationMode", "eventMode", "continuousTimeMode", "terminated"}
    assert len(seen) >= 90, sorted(seen)
