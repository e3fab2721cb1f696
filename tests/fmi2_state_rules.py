"""The FMU-state rules of the FMI-contract machine (tests/fmi2_contract.py): states got, set, freed,
serialized and deserialized in any order; freed, foreign and made-up state pointers; truncated,
corrupted, foreign-build, garbage and empty bytes. A state set back must reproduce the outputs saved
with it bit for bit."""
from __future__ import annotations

import ctypes as C
import os

from fmi2_binary import OK
from fmi2_oracle import expected
from fmi2_target import Slot
from hypothesis import strategies as st
from hypothesis.stateful import precondition, rule


class StateRules:
    """Mixed into `ContractMachine` (which has `slots`, `handles`, `blobs`, `_slot`, `_check`, ...)."""

    # -- FMU states ----------------------------------------------------------------------------
    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), into=st.sampled_from(["new", "new", "own live", "freed"]))
    def get_state(self, i, into):
        self._log("get_state", i, into)
        slot = self._slot(i)
        target = None
        if into != "new":
            cands = [h for h in self.handles if h["slot"] is slot and h["alive"] == (into == "own live")]
            target = cands[0] if cands else None
        status, ptr = slot.inst.get_state(target["ptr"] if target else None)
        want, _ = expected("fmi2GetFMUstate", slot.state, self.t.states_ok and (target is None or target["alive"]))
        self._check(slot, "fmi2GetFMUstate", status, want, f" (into {into if target else 'new'})")
        if status == OK:
            rec = target if target else {}
            rec.update(slot=slot, ptr=ptr, alive=True, state=slot.state, t=slot.t, outputs=self._readable(slot))
            if not target:
                self.handles.append(rec)

    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), k=st.integers(0, 100), which=st.sampled_from(["own", "own", "foreign", "freed", "made-up"]))
    def set_state(self, i, k, which):
        self._log("set_state", i, k, which)
        slot = self._slot(i)
        h = self._handle(slot, k, which)
        ptr = h["ptr"] if h else 0xDEADBEEF0
        status = slot.inst.call("fmi2SetFMUstate", C.c_void_p(ptr))
        valid = self.t.states_ok and bool(h) and h["alive"] and h["slot"] is slot
        want, _ = expected("fmi2SetFMUstate", slot.state, valid)
        self._check(slot, "fmi2SetFMUstate", status, want, f" ({which})")
        if status == OK:
            slot.state, slot.t = h["state"], h["t"]
            now = self._readable(slot)
            if h["outputs"] is not None and now != h["outputs"]:
                self._fail(f"fmi2SetFMUstate did not reproduce the outputs saved with the state: {now} != {h['outputs']}")

    def _handle(self, slot: Slot, k: int, which: str) -> dict | None:
        if which == "made-up":
            return None
        cands = [h for h in self.handles if (h["slot"] is slot) == (which != "foreign") and h["alive"] == (which != "freed")]
        return cands[k % len(cands)] if cands else None

    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), k=st.integers(0, 100), which=st.sampled_from(["own", "own", "foreign", "freed", "made-up", "null"]))
    def free_state(self, i, k, which):
        self._log("free_state", i, k, which)
        slot = self._slot(i)
        h = None if which == "null" else self._handle(slot, k, which)
        ptr = None if which == "null" else (h["ptr"] if h else 0xDEADBEEF0)
        status, _ = slot.inst.free_state(ptr)
        valid = self.t.states_ok and (which == "null" or (bool(h) and h["alive"] and h["slot"] is slot))
        want, _ = expected("fmi2FreeFMUstate", slot.state, valid)
        self._check(slot, "fmi2FreeFMUstate", status, want, f" ({which})")
        if status == OK and h:
            h["alive"] = False

    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), k=st.integers(0, 100), which=st.sampled_from(["own", "own", "foreign", "freed"]))
    def serialize(self, i, k, which):
        self._log("serialize", i, k, which)
        slot = self._slot(i)
        h = self._handle(slot, k, which)
        status, data = slot.inst.serialize(h["ptr"] if h else 0xDEADBEEF0)
        valid = self.t.bytes_ok and bool(h) and h["alive"] and h["slot"] is slot
        want, _ = expected("fmi2SerializedFMUstateSize", slot.state, valid)
        self._check(slot, "fmi2SerializedFMUstateSize", status, want, f" ({which})")
        if status == OK:
            self.blobs.append(dict(data=data, state=h["state"], t=h["t"], outputs=h["outputs"]))

    @precondition(lambda self: self.slots)
    @rule(i=st.integers(0, 1), k=st.integers(0, 100),
          how=st.sampled_from(["as is", "as is", "truncated", "corrupted", "foreign build", "garbage", "empty"]))
    def deserialize(self, i, k, how):
        self._log("deserialize", i, k, how)
        slot = self._slot(i)
        blob = self.blobs[k % len(self.blobs)] if self.blobs else None
        data = blob["data"] if blob else b""
        valid = self.t.bytes_ok and how == "as is" and bool(data)
        if how == "truncated":
            data = data[: len(data) // 2]
        elif how == "corrupted" and data:
            data = data[:-10] + bytes((b ^ 0x5A) for b in data[-10:])
        elif how == "foreign build" and len(data) > 40:
            data = data[:32] + b"{11111111-2222-3333-4444-555555555555}".ljust(64, b"\0") + data[96:]
        elif how == "garbage":
            data = os.urandom(200)
        elif how == "empty":
            data = b""
        status, ptr = slot.inst.deserialize(data)
        want, _ = expected("fmi2DeSerializeFMUstate", slot.state, valid)
        self._check(slot, "fmi2DeSerializeFMUstate", status, want, f" ({how}, {len(data)} bytes)")
        if status == OK:
            self.handles.append(dict(slot=slot, ptr=ptr, alive=True, state=blob["state"], t=blob["t"], outputs=blob["outputs"]))


__all__ = ["StateRules"]
