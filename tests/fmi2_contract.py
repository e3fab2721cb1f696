"""Random FMI 2.0 call sequences against an FMU's binary, every result checked by the oracle
(`fmi2_oracle`): the harness of the FMI-contract tests (tests/test_fmi2_contract.py).

`ContractMachine` is a hypothesis state machine over every fmi2 function of a co-simulation FMU:
value references valid, of another type and unknown, NULL arrays; values in range, NaN and inf;
step sizes 0, negative, tiny and huge; communication points off the FMU's time; FMU states got, set,
freed and serialized in any order, freed, foreign and made-up state pointers, truncated, corrupted
and foreign bytes (another build's GUID); fmi2Reset at any point; two instances interleaved, and
calls made on another thread. After every call: the status is the oracle's, fmi2Fatal never
appears, a refused call logged a message naming the call (errors are logged whatever loggingOn
says), and a state set back reproduces the outputs saved with it bit for bit.

It runs in child processes (a crash or a hang is then a finding, not the end of the test run):

    python tests/fmi2_contract.py batch FMU N TRACE      N sequences; prints one JSON summary line
    python tests/fmi2_contract.py replay FMU TRACE K     sequence K of a trace again, alone
    python tests/fmi2_contract.py memory FMU TRACE       the trace's sequences replayed in one process: memory

Every call is appended to TRACE (a JSON line, flushed) before it is made, so the sequence a crashed
batch was in can be named and replayed.
"""
from __future__ import annotations

import ctypes as C
import json
import math
import sys
import threading
import traceback
from pathlib import Path

from fmi2_binary import DISCARD, ERROR, FATAL, OK, Instance
from fmi2_oracle import ALLOWED, NOT_PROVIDED, expected
from fmi2_state_rules import StateRules
from fmi2_target import TALLY, Slot, Target, replay_all, rss_kb, set_validity, start_value
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

STATUS_CALLS = ("fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus")
STEPS = (1e-3, 1e-3, 2e-3, 0.0, -1e-3, 1e-12, 20.0, math.nan, math.inf)


class ContractMachine(StateRules, RuleBasedStateMachine):
    """Random call sequences on `TARGET` (set by `configure`)."""

    TARGET: Target | None = None
    TRACE = None

    def __init__(self):
        super().__init__()
        self.t = self.TARGET
        self.slots: list[Slot] = []
        self.freed: list[Instance] = []
        self.handles: list[dict] = []  # {"slot", "ptr", "alive", "state", "t", "outputs"}
        self.blobs: list[dict] = []  # {"data", and the state, time and outputs saved}
        TALLY.sequences += 1
        self._log("sequence", TALLY.sequences)

    # -- bookkeeping ---------------------------------------------------------------------------
    def _log(self, call: str, *args) -> None:
        if self.TRACE is not None:
            self.TRACE.write(json.dumps([TALLY.sequences, call, [a if not isinstance(a, float) or math.isfinite(a) else repr(a)
                                                                  for a in args]]) + "\n")
            self.TRACE.flush()

    def _check(self, slot: Slot, call: str, status: int, want: int, context: str = "") -> None:
        TALLY.calls[call] += 1
        messages = slot.inst.take_messages()
        if status == FATAL:
            self._fail(f"{call}{context} returned fmi2Fatal in state {slot.state}: {messages}")
        if status != want:
            self._fail(f"{call}{context} in state {slot.state}: status {status}, the oracle says {want} "
                       f"({ALLOWED[call].source}); messages {messages}")
        if status == ERROR:
            TALLY.refused[call] += 1
            if slot.quiet and messages:
                self._fail(f"{call}{context} logged {messages} after the master switched the messages off")
            if not slot.quiet and not any(call in m for _, _, m in messages):
                self._fail(f"{call}{context} was refused in state {slot.state} without a message naming it: {messages}")

    def _fail(self, what: str) -> None:
        TALLY.mismatches.append(what)
        raise AssertionError(what)

    def _slot(self, i: int) -> Slot | None:
        return self.slots[i % len(self.slots)] if self.slots else None

    def _readable(self, slot: Slot) -> list[float] | None:
        if slot.state in ("instantiated", "start"):
            return None
        st_, vals = slot.inst.get("Real", self.t.outputs)
        slot.inst.take_messages()
        return vals if st_ == OK else None

    # -- life cycle ----------------------------------------------------------------------------
    @precondition(lambda self: len(self.slots) < 2)
    @rule(foreign_guid=st.sampled_from([False, False, False, True]), second=st.integers(0, 3))
    def instantiate(self, foreign_guid, second):
        """A first instance always; a second one now and then (interleaved calls on two instances)."""
        if self.slots and second:
            return
        self._log("instantiate", foreign_guid, second)
        guid = "{00000000-0000-0000-0000-000000000000}" if foreign_guid else self.t.guid
        inst = Instance(self.t.binary, guid, f"i{len(self.slots)}")
        TALLY.calls["fmi2Instantiate"] += 1
        if foreign_guid:
            if inst.c:
                self._fail("fmi2Instantiate accepted another build's GUID")
            if not any("fmi2Instantiate" in m for _, _, m in inst.take_messages()):
                self._fail("fmi2Instantiate refused another build's GUID without a message")
            TALLY.refused["fmi2Instantiate"] += 1
            return
        if not inst.c:
            self._fail(f"fmi2Instantiate returned NULL: {inst.take_messages()}")
        TALLY.instances += 1
        self.slots.append(Slot(inst))

    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), now=st.integers(0, 5))
    def free_instance(self, i, now):
        if now:  # rarely: a sequence goes deep into one instance's life
            return
        self._log("free_instance", i, now)
        slot = self._slot(i)
        slot.inst.free()
        TALLY.calls["fmi2FreeInstance"] += 1
        for h in self.handles:
            if h["slot"] is slot:
                h["alive"] = False
        self.slots.remove(slot)
        self.freed.append(slot.inst)

    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), start=st.sampled_from([0.0, 0.0, 0.25, math.nan]), stop=st.sampled_from([None, 2.0, -1.0]))
    def setup_experiment(self, i, start, stop):
        self._log("setup_experiment", i, start, stop)
        slot = self._slot(i)
        status = slot.inst.call("fmi2SetupExperiment", 0, 0.0, start, int(stop is not None), stop or 0.0)
        want, nxt = expected("fmi2SetupExperiment", slot.state, math.isfinite(start))
        self._check(slot, "fmi2SetupExperiment", status, want)
        if status == OK:
            slot.t = start

    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), call=st.sampled_from(["fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
                                                     "fmi2Terminate", "fmi2Reset"]))
    def transition(self, i, call):
        self._log("transition", i, call)
        slot = self._slot(i)
        status = slot.inst.call(call)
        want, nxt = expected(call, slot.state)
        self._check(slot, call, status, want)
        slot.state = nxt
        if call == "fmi2Reset" and status == OK:
            slot.t = 0.0

    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), stop=st.sampled_from([None, 5.0]))
    def start_stepping(self, i, stop):
        """What a well-behaved master does first: fmi2SetupExperiment, then enter and exit initialization."""
        self._log("start_stepping", i, stop)
        if self._slot(i).state != "instantiated":
            return
        self.setup_experiment(i, 0.0, stop)
        self.transition(i, "fmi2EnterInitializationMode")
        self.transition(i, "fmi2ExitInitializationMode")

    # -- variables -----------------------------------------------------------------------------
    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), kind=st.sampled_from(["Real", "Integer", "Boolean", "String"]),
          which=st.sampled_from(["own", "own", "other type", "unknown", "none", "null"]))
    def get(self, i, kind, which):
        self._log("get", i, kind, which)
        slot = self._slot(i)
        own = self.t.by_type[kind]
        if which == "null":
            status = slot.inst.call(f"fmi2Get{kind}", None, 1, None)
            valid = False
        else:
            vrs = self._vrs(kind, which)
            status = slot.inst.get(kind, vrs)[0]
            valid = which in ("own", "none") and (own or which == "none")
        want, _ = expected(f"fmi2Get{kind}", slot.state, bool(valid))
        self._check(slot, f"fmi2Get{kind}", status, want, f" ({which})")

    def _vrs(self, kind: str, which: str) -> list[int]:
        own = self.t.by_type[kind]
        if which == "none":
            return []
        if which == "unknown" or (which == "own" and not own):
            return [self.t.max_vr + 1000]
        if which == "other type":
            other = [v for k, vs in self.t.by_type.items() if k != kind for v in vs]
            return [other[0].valueReference] if other else [self.t.max_vr + 1000]
        return [v.valueReference for v in own[:3]]

    @precondition(lambda self: self.slots and self.t.settable)
    @rule(i=st.integers(0, 1), k=st.integers(0, 10_000), value=st.sampled_from(["start", "start", "nan", "inf", "-inf"]))
    def set(self, i, k, value):
        self._log("set", i, k, value)
        slot = self._slot(i)
        var = self.t.settable[k % len(self.t.settable)]
        v = start_value(var) if value == "start" else float(value)
        if var.type != "Real" and value != "start":
            v = -(2 ** 31) + 1  # an Integer far outside any valid range
        status = slot.inst.set(var.type, [var.valueReference], [v])
        valid = set_validity(var, v, slot.state)
        want, _ = expected(f"fmi2Set{var.type}", slot.state, valid)
        self._check(slot, f"fmi2Set{var.type}", status, want, f" ({var.name} = {v!r})")

    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), which=st.sampled_from(["output", "unknown", "null"]))
    def set_wrong(self, i, which):
        self._log("set_wrong", i, which)
        slot = self._slot(i)
        outs = [v for v in self.t.by_type["Real"] if v.causality == "output"]
        if which == "null":
            status = slot.inst.call("fmi2SetReal", None, 2, None)
        else:
            vr = outs[0].valueReference if which == "output" and outs else self.t.max_vr + 1000
            status = slot.inst.set("Real", [vr], [0.1])
        want, _ = expected("fmi2SetReal", slot.state, False)
        self._check(slot, "fmi2SetReal", status, want, f" ({which})")

    # -- stepping ------------------------------------------------------------------------------
    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), h=st.sampled_from(STEPS), off=st.sampled_from([0.0, 0.0, 0.0, 0.1, math.nan]))
    def do_step(self, i, h, off):
        self._log("do_step", i, h, off)
        slot = self._slot(i)
        status = slot.inst.call("fmi2DoStep", slot.t + off, h, 0)
        valid = off == 0.0 and math.isfinite(h) and h > 0
        want, _ = expected("fmi2DoStep", slot.state, valid)
        self._check(slot, "fmi2DoStep", status, want, f" (t = {slot.t + off!r}, h = {h!r})")
        if status == OK:
            slot.t += h

    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), h=st.sampled_from([1e-3, 2e-3]))
    def step_on_a_thread(self, i, h):
        """A step and a read made on another thread (the master's worker thread)."""
        self._log("step_on_a_thread", i, h)
        slot = self._slot(i)
        out = {}
        worker = threading.Thread(target=lambda: out.update(status=slot.inst.call("fmi2DoStep", slot.t, h, 0)))
        worker.start()
        worker.join(60)
        if worker.is_alive():
            self._fail("fmi2DoStep on another thread did not return within 60 s")
        want, _ = expected("fmi2DoStep", slot.state, True)
        self._check(slot, "fmi2DoStep", out["status"], want, " (on another thread)")
        if out["status"] == OK:
            slot.t += h

    # -- what the FMU does not provide, status inquiries, logging ------------------------------
    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), call=st.sampled_from(sorted(NOT_PROVIDED) + ["fmi2CancelStep"] + list(STATUS_CALLS)))
    def unprovided(self, i, call):
        self._log("unprovided", i, call)
        slot = self._slot(i)
        if call in STATUS_CALLS:
            value = {"fmi2GetRealStatus": C.c_double(), "fmi2GetStringStatus": C.c_char_p()}.get(call, C.c_int())
            status = slot.inst.call(call, 2 if call == "fmi2GetRealStatus" else 0, C.byref(value))
            want = ERROR if expected(call, slot.state)[0] == ERROR else DISCARD
        elif call == "fmi2CancelStep":
            status = slot.inst.call(call)
            want = expected(call, slot.state)[0]
        else:
            vr = (C.c_uint * 1)(self.t.outputs[0] if self.t.outputs else 0)
            vals, order = (C.c_double * 1)(1.0), (C.c_int * 1)(1)
            args = (vr, 1, vr, 1, vals, vals) if call == "fmi2GetDirectionalDerivative" else (vr, 1, order, vals)
            status = slot.inst.call(call, *args)
            want = expected(call, slot.state)[0]
        self._check(slot, call, status, want)

    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), on=st.booleans(), cats=st.sampled_from([[], ["logStatusError"], ["logAll"], ["no-such-category"]]))
    def set_debug_logging(self, i, on, cats):
        self._log("set_debug_logging", i, on, cats)
        slot = self._slot(i)
        arr = (C.c_char_p * max(len(cats), 1))(*[c.encode() for c in cats])
        status = slot.inst.call("fmi2SetDebugLogging", int(on), len(cats), arr)
        want, _ = expected("fmi2SetDebugLogging", slot.state, cats != ["no-such-category"])
        self._check(slot, "fmi2SetDebugLogging", status, want, f" ({on}, {cats})")
        if status == OK and (not cats or "logStatusError" in cats or "logAll" in cats):
            slot.quiet = not on

    @rule()
    def platform_and_version(self):
        """fmi2GetTypesPlatform and fmi2GetVersion, allowed in every state, with or without an instance."""
        self._log("platform_and_version")
        for call, want in (("fmi2GetTypesPlatform", b"default"), ("fmi2GetVersion", b"2.0")):
            TALLY.calls[call] += 1
            got = self.t.binary.f[call]()
            if got != want:
                self._fail(f"{call} returned {got!r}, not {want!r}")

    @invariant()
    def instances_alive(self):
        for slot in self.slots:
            assert slot.inst.c

    def teardown(self):
        for slot in self.slots:
            slot.inst.free()
        self.slots = []


def configure(fmu: str | Path, trace_path: str | None = None) -> type[ContractMachine]:
    ContractMachine.TARGET = Target(fmu)
    ContractMachine.TRACE = open(trace_path, "a") if trace_path else None
    return ContractMachine


def run_batch(fmu: str, n: int, trace: str | None) -> dict:
    from hypothesis.stateful import run_state_machine_as_test

    machine = configure(fmu, trace)
    failure = None
    try:
        run_state_machine_as_test(machine, settings=settings(max_examples=n, stateful_step_count=40, deadline=None,
                                                             database=None, suppress_health_check=list(HealthCheck)))
    except Exception as e:  # an oracle mismatch, or a harness error: both are findings
        failure = "".join(traceback.format_exception(e))[-8000:]
    return {"sequences": TALLY.sequences, "calls": sum(TALLY.calls.values()), "by_call": dict(TALLY.calls),
            "refused": dict(TALLY.refused), "failure": failure, "mismatches": TALLY.mismatches[:5]}


def replay(fmu: str, trace: str, k: int) -> dict:
    """Sequence k of a trace, call by call, in a fresh machine (no hypothesis): the same checks."""
    machine = configure(fmu)()
    steps = [json.loads(line) for line in Path(trace).read_text().splitlines()]
    failure = None
    try:
        for seq, call, args in steps:
            if seq != k or call == "sequence":
                continue
            args = [float(a) if isinstance(a, str) and a in ("nan", "inf", "-inf") else a for a in args]
            getattr(machine, call)(*args)
    except Exception as e:
        failure = "".join(traceback.format_exception(e))[-8000:]
    finally:
        machine.teardown()
    return {"sequence": k, "calls": sum(1 for s in steps if s[0] == k) - 1, "failure": failure}


def memory(fmu: str, trace: str) -> dict:
    """Memory over the sequences of a batch's trace, replayed one after another in this process (no
    hypothesis, whose own records grow with every example): the resident set's growth per instance
    made after the first 100 sequences, then the Python heap's (tracemalloc) over them once more."""
    import gc
    import tracemalloc

    sequences: list[list] = []  # each "sequence" line starts one (the numbers restart in every batch)
    for line in Path(trace).read_text().splitlines():
        _, call, args = json.loads(line)
        if call == "sequence":
            sequences.append([])
        elif sequences:
            sequences[-1].append((call, args))
    machine = configure(fmu)
    replay_all(machine, sequences[:100])
    gc.collect()
    r0, i0 = rss_kb(), TALLY.instances
    replay_all(machine, sequences[100:])
    gc.collect()
    rss, inst = rss_kb() - r0, TALLY.instances - i0
    tracemalloc.start()
    p0, i1 = tracemalloc.get_traced_memory()[0], TALLY.instances
    replay_all(machine, sequences[100:])
    gc.collect()
    return {"sequences": len(sequences) - 100, "calls": sum(TALLY.calls.values()), "rss_growth_kb": rss, "instances": inst,
            "python_growth_kb": (tracemalloc.get_traced_memory()[0] - p0) / 1024, "python_instances": TALLY.instances - i1,
            "failure": TALLY.mismatches[0] if TALLY.mismatches else None}


if __name__ == "__main__":
    mode = sys.argv[1]
    if mode == "batch":
        result = run_batch(sys.argv[2], int(sys.argv[3]), sys.argv[4])
    elif mode == "replay":
        result = replay(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    elif mode == "memory":
        result = memory(sys.argv[2], sys.argv[3])
    else:
        raise SystemExit(f"unknown mode {mode}")
    print(json.dumps(result), flush=True)
