"""The FMI 3.0 contract of the native tube FMU under random call sequences, both interface types.

A hypothesis state machine drives one instance (Model Exchange or co-simulation) with the FMI 3.0 calls of
both interface types and some the FMU does not provide, valid and invalid arguments, in any order, and checks
each status and state transition against the oracle of FMI 3.0.2 sections 2.3, 3.2 and 4.2
(tests/fmi3_oracle.py): a refused call is fmi3Error with a logged message and leaves the state as it was; no
call is fmi3Fatal; a state set back with fmi3SetFMUState returns the values it was saved with.

MIURA_CONTRACT_EXAMPLES sets the number of sequences per interface type (default 150; docs/hard-cases.md
records a run of 10,000).
"""
from __future__ import annotations

import ctypes as C
import math
import os
import zipfile
from xml.etree import ElementTree as ET

import pytest
from fmi3_oracle import ALLOWED, STATES, expected
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

_inst, _vr, _size, _f64, _i32, _bool, _ptr = C.c_void_p, C.c_uint32, C.c_size_t, C.c_double, C.c_int32, C.c_bool, C.c_void_p
LOG = C.CFUNCTYPE(None, C.c_void_p, C.c_int, C.c_char_p, C.c_char_p)
UPDATE = C.CFUNCTYPE(None, C.c_void_p, C.c_double, C.c_bool, C.c_bool, C.c_bool, C.c_bool, C.POINTER(C.c_bool),
                     C.POINTER(C.c_double))
PB, PF = C.POINTER(_bool), C.POINTER(_f64)
PROTOTYPES = {
    "fmi3InstantiateModelExchange": (_inst, [C.c_char_p, C.c_char_p, C.c_char_p, _bool, _bool, C.c_void_p, LOG]),
    "fmi3InstantiateCoSimulation": (_inst, [C.c_char_p, C.c_char_p, C.c_char_p, _bool, _bool, _bool, _bool,
                                            C.POINTER(_vr), _size, C.c_void_p, LOG, UPDATE]),
    "fmi3FreeInstance": (None, [_inst]),
    "fmi3EnterInitializationMode": (C.c_int, [_inst, _bool, _f64, _f64, _bool, _f64]),
    **{name: (C.c_int, [_inst]) for name in ("fmi3ExitInitializationMode", "fmi3EnterEventMode", "fmi3Terminate",
                                             "fmi3Reset", "fmi3EnterContinuousTimeMode", "fmi3EnterStepMode",
                                             "fmi3EnterConfigurationMode", "fmi3EvaluateDiscreteStates")},
    "fmi3GetFloat64": (C.c_int, [_inst, C.POINTER(_vr), _size, PF, _size]),
    "fmi3SetFloat64": (C.c_int, [_inst, C.POINTER(_vr), _size, PF, _size]),
    "fmi3GetInt32": (C.c_int, [_inst, C.POINTER(_vr), _size, C.POINTER(_i32), _size]),
    "fmi3SetInt32": (C.c_int, [_inst, C.POINTER(_vr), _size, C.POINTER(_i32), _size]),
    "fmi3GetClock": (C.c_int, [_inst, C.POINTER(_vr), _size, PB]),
    "fmi3GetOutputDerivatives": (C.c_int, [_inst, C.POINTER(_vr), _size, C.POINTER(_i32), PF, _size]),
    "fmi3DoStep": (C.c_int, [_inst, _f64, _f64, _bool, PB, PB, PB, PF]),
    "fmi3UpdateDiscreteStates": (C.c_int, [_inst, PB, PB, PB, PB, PB, PF]),
    "fmi3CompletedIntegratorStep": (C.c_int, [_inst, _bool, PB, PB]),
    "fmi3SetTime": (C.c_int, [_inst, _f64]),
    **{name: (C.c_int, [_inst, PF, _size]) for name in ("fmi3SetContinuousStates", "fmi3GetContinuousStates",
                                                        "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators",
                                                        "fmi3GetNominalsOfContinuousStates")},
    **{name: (C.c_int, [_inst, C.POINTER(_size)]) for name in ("fmi3GetNumberOfContinuousStates",
                                                               "fmi3GetNumberOfEventIndicators")},
    **{name: (C.c_int, [_inst, C.POINTER(_vr), _size, C.POINTER(_vr), _size, PF, _size, PF, _size])
       for name in ("fmi3GetDirectionalDerivative", "fmi3GetAdjointDerivative")},
    "fmi3GetFMUState": (C.c_int, [_inst, C.POINTER(_ptr)]),
    "fmi3SetFMUState": (C.c_int, [_inst, _ptr]),
    "fmi3FreeFMUState": (C.c_int, [_inst, C.POINTER(_ptr)]),
    "fmi3SerializedFMUStateSize": (C.c_int, [_inst, _ptr, C.POINTER(_size)]),
    "fmi3SerializeFMUState": (C.c_int, [_inst, _ptr, C.c_char_p, _size]),
    "fmi3SetDebugLogging": (C.c_int, [_inst, _bool, _size, C.POINTER(C.c_char_p)]),
}
NX, NZ = 25, 24


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    from miura_fmu.fmu.builder import build_fmu

    d = tmp_path_factory.mktemp("fmi3_contract")
    path = build_fmu("paper-nominal", {"t_end": 1.0}, d / "MiuraTube.fmu", native=True, fmi=3)
    with zipfile.ZipFile(path) as z:
        z.extractall(d / "x")
        root = ET.fromstring(z.read("modelDescription.xml"))
    lib = C.CDLL(str(d / "x" / "binaries" / "x86_64-linux" / "MiuraTube.so"))
    f = {}
    for name, (res, args) in PROTOTYPES.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
        f[name] = fn
    vr = {v.get("name"): int(v.get("valueReference")) for v in root.find("ModelVariables")}
    return {"f": f, "token": root.get("instantiationToken").encode(), "vr": vr}


def test_the_oracle_covers_both_interface_types(fmu):
    for kind in ("ME", "CS"):
        assert set(ALLOWED[kind]) <= set(PROTOTYPES) | {"fmi3SerializeFMUState"}
        assert {"fmi3DoStep", "fmi3SetContinuousStates", "fmi3GetAdjointDerivative"} <= set(ALLOWED[kind])


def machine(fmu, kind: str, seen: set):
    f, vr = fmu["f"], fmu["vr"]
    states_vr = [vr["theta"], vr["omega"], vr["E_dissipated"]]
    ders_vr = [vr["der(theta)"], vr["der(omega)"], vr["der(E_dissipated)"]]

    class Fmi3Machine(RuleBasedStateMachine):
        @initialize()
        def instantiate(self):
            self.messages = []

            def logger(env, status, category, message):
                self.messages.append((status, (message or b"").decode(errors="replace")))

            self.keep = [LOG(logger), UPDATE()]
            if kind == "ME":
                self.c = f["fmi3InstantiateModelExchange"](b"me", fmu["token"], b"", False, False, None, self.keep[0])
            else:
                self.c = f["fmi3InstantiateCoSimulation"](b"cs", fmu["token"], b"", False, False, False, False, None, 0,
                                                          None, self.keep[0], self.keep[1])
            assert self.c, self.messages
            self.state, self.t, self.saved = "instantiated", 0.0, []

        def teardown(self):
            if getattr(self, "c", None):
                for h, _, _ in self.saved:
                    f["fmi3FreeFMUState"](self.c, C.byref(_ptr(h)))
                f["fmi3FreeInstance"](self.c)
                self.c = None

        def check(self, call, status, valid=True):
            seen.add((call, self.state))
            want, nxt = expected(kind, call, self.state, valid)
            assert status != 4, f"{call} returned fmi3Fatal"
            assert status == want, f"{kind} {call} in {self.state} (valid={valid}): {status}, the oracle says {want}; " \
                                   f"{self.messages[-3:]}"
            if status == 3:
                assert self.messages and self.messages[-1][0] == 3 and self.messages[-1][1], f"{call}: no message"
            self.messages.clear()
            if nxt in ("instantiated", "stepMode") and nxt != self.state:
                self.t = 0.0
            self.state = nxt
            return status

        def theta(self):
            out = (_f64 * 12)()
            return out[:] if f["fmi3GetFloat64"](self.c, (_vr * 1)(vr["theta"]), 1, out, 12) == 0 else None

        @rule(name=st.sampled_from(["fmi3ExitInitializationMode", "fmi3EnterEventMode", "fmi3EnterContinuousTimeMode",
                                    "fmi3Terminate", "fmi3Reset", "fmi3EnterStepMode", "fmi3EnterConfigurationMode",
                                    "fmi3EvaluateDiscreteStates"]))
        def simple(self, name):
            self.check(name, f[name](self.c))

        @rule(t0=st.sampled_from([0.0, 0.0, math.nan]))
        def enter_initialization(self, t0):
            self.check("fmi3EnterInitializationMode", f["fmi3EnterInitializationMode"](self.c, False, 0.0, t0, True, 1.0),
                       math.isfinite(t0))

        @rule(goal=st.sampled_from(["initializationMode", "running", "continuousTimeMode", "terminated"]))
        def go(self, goal):
            """Reach `goal` by valid calls (fmi3Reset first): every state is visited often."""
            run = "eventMode" if kind == "ME" else "stepMode"
            path = {"initializationMode": [], "running": ["fmi3ExitInitializationMode"],
                    "continuousTimeMode": ["fmi3ExitInitializationMode"] + (["fmi3EnterContinuousTimeMode"] if kind == "ME"
                                                                            else []),
                    "terminated": ["fmi3ExitInitializationMode", "fmi3Terminate"]}[goal]
            assert self.check("fmi3Reset", f["fmi3Reset"](self.c)) == 0
            assert self.check("fmi3EnterInitializationMode",
                              f["fmi3EnterInitializationMode"](self.c, False, 0.0, 0.0, True, 1.0)) == 0
            for name in path:
                assert self.check(name, f[name](self.c)) == 0
            assert goal != "running" or self.state == run

        @rule(h=st.sampled_from([1e-3, 1e-3, 0.0, math.nan]), off=st.booleans())
        def do_step(self, h, off):
            b, last = _bool(), _f64()
            tc = self.t + (0.5 if off else 0.0)
            st_ = self.check("fmi3DoStep", f["fmi3DoStep"](self.c, tc, h, True, C.byref(b), C.byref(b), C.byref(b),
                                                           C.byref(last)), h > 0 and not off)
            if st_ == 0:
                self.t = last.value

        @rule()
        def update_discrete_states(self):
            b = [_bool() for _ in range(5)]
            self.check("fmi3UpdateDiscreteStates", f["fmi3UpdateDiscreteStates"](self.c, *map(C.byref, b),
                                                                                  C.byref(_f64())))

        @rule()
        def completed_step(self):
            a, b = _bool(), _bool()
            self.check("fmi3CompletedIntegratorStep", f["fmi3CompletedIntegratorStep"](self.c, True, C.byref(a),
                                                                                       C.byref(b)))

        @rule(t=st.sampled_from([0.1, 0.25, math.inf]))
        def set_time(self, t):
            self.check("fmi3SetTime", f["fmi3SetTime"](self.c, t), math.isfinite(t))

        @rule(name=st.sampled_from(["fmi3SetContinuousStates", "fmi3GetContinuousStates", "fmi3GetContinuousStateDerivatives",
                                    "fmi3GetEventIndicators", "fmi3GetNominalsOfContinuousStates"]),
              wrong=st.booleans(), nan=st.booleans())
        def vector(self, name, wrong, nan):
            n = NZ if name == "fmi3GetEventIndicators" else NX
            x = (_f64 * (n + 1))()
            if name == "fmi3SetContinuousStates":
                assert f["fmi3GetContinuousStates"](self.c, x, NX) in (0, 3)
                if all(v == 0 for v in x[:NX]):
                    x[:12] = [1.2] * 12
                x[3] = math.nan if nan else x[3]
            valid = not wrong and not (nan and name == "fmi3SetContinuousStates")
            self.check(name, f[name](self.c, x, n + int(wrong)), valid)

        @rule(name=st.sampled_from(["fmi3GetNumberOfContinuousStates", "fmi3GetNumberOfEventIndicators"]))
        def numbers(self, name):
            n = _size()
            if self.check(name, f[name](self.c, C.byref(n))) == 0:
                assert n.value == (NX if "States" in name else NZ)

        @rule(name=st.sampled_from(["fmi3GetDirectionalDerivative", "fmi3GetAdjointDerivative"]),
              known=st.sampled_from(["states", "states", "parameter"]), j=st.integers(0, NX - 1))
        def derivative(self, name, known, j):
            knowns = states_vr if known == "states" else [vr["k"]]
            n_k = NX if known == "states" else 1
            unknowns = ders_vr + [vr["tip_x"]]
            n_u = NX + 1
            seed = (_f64 * max(n_k, n_u))()
            seed[j % len(seed)] = 1.0
            out = (_f64 * max(n_k, n_u))()
            ns, no = (n_k, n_u) if name == "fmi3GetDirectionalDerivative" else (n_u, n_k)
            st_ = self.check(name, f[name](self.c, (_vr * 4)(*unknowns), 4, (_vr * 3)(*knowns), len(knowns), seed, ns, out,
                                           no), known == "states")
            if st_ == 0:
                assert all(math.isfinite(v) for v in out[:no])

        @rule(value=st.sampled_from([0.012, 0.02, -1.0]), n_values=st.sampled_from([1, 1, 2]))
        def set_tunable(self, value, n_values):
            ok = value > 0 and self.state != "continuousTimeMode" and n_values == 1
            self.check("fmi3SetFloat64", f["fmi3SetFloat64"](self.c, (_vr * 1)(vr["k"]), 1, (_f64 * 2)(value, value),
                                                            n_values), ok)

        @rule(name=st.sampled_from(["time", "theta", "fold_indicator"]))
        def set_read_only(self, name):
            self.check("fmi3SetFloat64", f["fmi3SetFloat64"](self.c, (_vr * 1)(vr[name]), 1, (_f64 * 12)(),
                                                            1 if name == "time" else 12), False)

        @rule(n=st.sampled_from([1000, 0]))
        def set_integer(self, n):
            self.check("fmi3SetInt32", f["fmi3SetInt32"](self.c, (_vr * 1)(vr["max_steps"]), 1, (_i32 * 1)(n), 1), n >= 1)

        @rule(n_values=st.sampled_from([14, 14, 13]), wrong_type=st.booleans())
        def get_values(self, n_values, wrong_type):
            out = (_f64 * 14)()
            refs = (_vr * 3)(vr["tip_x"], vr["fold_through"] if wrong_type else vr["tip_y"], vr["theta"])
            self.check("fmi3GetFloat64", f["fmi3GetFloat64"](self.c, refs, 3, out, n_values),
                       n_values == 14 and not wrong_type)
            i = (_i32 * 1)()
            self.check("fmi3GetInt32", f["fmi3GetInt32"](self.c, (_vr * 1)(vr["fold_through"]), 1, i, 1))

        @rule(name=st.sampled_from(["fmi3GetClock", "fmi3GetOutputDerivatives"]))
        def not_provided(self, name):
            refs = (_vr * 1)(vr["tip_x"])
            args = (refs, 1, (_bool * 1)()) if name == "fmi3GetClock" else (refs, 1, (_i32 * 1)(1), (_f64 * 1)(), 1)
            self.check(name, f[name](self.c, *args))

        @rule()
        def get_state(self):
            h = _ptr(None)
            if self.check("fmi3GetFMUState", f["fmi3GetFMUState"](self.c, C.byref(h))) == 0:
                size = _size()
                assert f["fmi3SerializedFMUStateSize"](self.c, h, C.byref(size)) == 0
                buf = C.create_string_buffer(size.value)
                self.check("fmi3SerializeFMUState", f["fmi3SerializeFMUState"](self.c, h, buf, size.value))
                self.saved.append((h.value, self.state, (self.t, self.theta())))

        @precondition(lambda self: self.saved)
        @rule(k=st.integers(0, 100))
        def set_state(self, k):
            h, state, (t, theta) = self.saved[k % len(self.saved)]
            self.check("fmi3SetFMUState", f["fmi3SetFMUState"](self.c, _ptr(h)))
            self.state, self.t = state, t
            assert self.theta() == theta

        @invariant()
        def alive(self):
            assert getattr(self, "c", None)

    return Fmi3Machine


@pytest.mark.parametrize("kind", ["ME", "CS"])
def test_random_fmi3_sequences_keep_the_contract(fmu, kind):
    seen: set = set()
    m = machine(fmu, kind, seen)
    m.TestCase.settings = settings(max_examples=int(os.environ.get("MIURA_CONTRACT_EXAMPLES", "150")),
                                   stateful_step_count=40, deadline=None, suppress_health_check=list(HealthCheck),
                                   derandomize=True, database=None)  # the same sequences every run: the coverage check below is not a draw
    m.TestCase().runTest()
    reached = {s for _, s in seen}
    assert reached == (set(STATES) - ({"stepMode"} if kind == "ME" else {"eventMode", "continuousTimeMode"}))
    assert len(seen) >= 100, sorted(seen)
