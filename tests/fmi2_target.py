"""What the FMI-contract machine knows of the FMU under test and of its own run (tests/fmi2_contract.py):
the FMU's binary and variables, the project's rule for setting a variable, the tally of a run."""
from __future__ import annotations

import math
import os
from collections import Counter
from pathlib import Path

from fmi2_binary import Binary, Instance

OUTPUTS_READ = 4  # Real outputs compared after a state is set back


class Target:
    """An unpacked FMU under test: its binary and what its modelDescription says of its variables."""

    def __init__(self, fmu: str | Path):
        from fmpy import extract, read_model_description

        self.path = Path(fmu)
        self.folder = Path(extract(str(fmu)))
        md = read_model_description(str(fmu))
        self.guid, self.identifier = md.guid, md.coSimulation.modelIdentifier
        self.binary = Binary(self.folder, self.identifier)
        self.variables = {v.name: v for v in md.modelVariables}
        self.by_type = {k: [v for v in md.modelVariables if v.type == k] for k in ("Real", "Integer", "Boolean", "String")}
        self.max_vr = max(v.valueReference for v in md.modelVariables)
        self.outputs = [v.valueReference for v in self.by_type["Real"] if v.causality == "output"][:OUTPUTS_READ]
        self.settable = [v for v in md.modelVariables if v.causality in ("parameter", "input")]
        #: the capability flags: without them the state calls are refused (not provided)
        self.states_ok = bool(md.coSimulation.canGetAndSetFMUstate)
        self.bytes_ok = self.states_ok and bool(md.coSimulation.canSerializeFMUstate)


def set_validity(var, value, state: str) -> bool:
    """The project's rule for setting `var` to `value` in `state` (docs/fmu.md, "Variables", "Errors"):
    an output is never set; a fixed parameter before fmi2ExitInitializationMode only; a tunable
    parameter or an input at any time it may be set; the value finite and, for the start value, valid."""
    if var.causality not in ("parameter", "input"):
        return False
    if var.variability == "fixed" and state not in ("instantiated", "initializationMode"):
        return False
    if isinstance(value, float) and not math.isfinite(value):
        return False
    return value == start_value(var)


def start_value(var):
    s = var.start
    if var.type == "Real":
        return float(s)
    if var.type == "Integer":
        return int(s)
    return s


class Tally:
    """What the sequences did (one per process)."""

    def __init__(self):
        self.sequences = 0
        self.calls = Counter()
        self.refused = Counter()
        self.instances = 0  # made (fmi2Instantiate returned an instance)
        self.mismatches: list[str] = []


TALLY = Tally()


class Slot:
    """One instance of the machine and what the oracle knows of it."""

    def __init__(self, inst: Instance):
        self.inst, self.state, self.t = inst, "instantiated", 0.0
        self.quiet = False  # the master switched the error messages off


def rss_kb() -> float:
    """The resident set of this process, kB."""
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1024


def replay_all(machine_cls, sequences: list[list]) -> None:
    """Run recorded sequences ([(rule, args), ...] each) one after another, each in a new machine."""
    for steps in sequences:
        m = machine_cls()
        try:
            for call, args in steps:
                getattr(m, call)(*[float(x) if isinstance(x, str) and x in ("nan", "inf", "-inf") else x for x in args])
        finally:
            m.teardown()


__all__ = ["OUTPUTS_READ", "Slot", "TALLY", "Tally", "Target", "replay_all", "rss_kb", "set_validity", "start_value"]
