"""The FMI 2.0 contract under random call sequences, for every FMU the project builds (the tube's, with
and without inputs, pythonfmu and native, and the spacecraft bus of the SSP system).

Random sequences (tests/fmi2_contract.py, hypothesis stateful testing) run in batches in child
processes; every call is checked against the oracle (tests/fmi2_oracle.py: the standard's state table
and the project's rules). A batch that crashes or hangs (time limit) is a finding: its sequences are
then replayed one at a time from its trace, and the one that fails is named. What must hold: the
process survives, every status is the oracle's, every refusal logged a message naming the call, no
fmi2Fatal, a state set back reproduces its outputs bit for bit, and memory stays bounded over 1,000
sequences in one process. Every sequence that failed once is a named regression example below.

    python3 -m pytest tests/test_fmi2_contract.py             # 300 sequences per FMU (the memory and sanitizer runs: -m long)
    MIURA_CONTRACT_SEQUENCES=10000 python3 -m pytest -n0 -m "" tests/test_fmi2_contract.py -s   # the slow run (figures)
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fmi2_binary import PROTOTYPES
from fmi2_oracle import ALLOWED, STATES, check_table

HERE = Path(__file__).resolve().parent
SEQUENCES = int(os.environ.get("MIURA_CONTRACT_SEQUENCES", "300"))
BATCH = 150  # sequences per child process
TIME_LIMIT = 600  # s per batch: longer is a hang


@pytest.fixture(scope="session")
def contract_fmus(short_fmus, native_fmus, tmp_path_factory) -> dict[str, Path]:
    from miura_fmu.fmu.ssp import build_bus_fmu

    return {"tube": short_fmus["nominal"], "tube with inputs": short_fmus["boom"],
            "bus": build_bus_fmu(tmp_path_factory.mktemp("bus") / "BusBody.fmu"),
            "native tube": native_fmus["nominal"], "native tube with inputs": native_fmus["boom"]}


def child(*args: str, timeout: float = TIME_LIMIT, extra_env: dict | None = None) -> dict:
    """Run tests/fmi2_contract.py in a child process: its JSON result, or what went wrong with it."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), str(HERE.parent), os.environ.get("PYTHONPATH", "")]),
           **(extra_env or {})}
    try:
        proc = subprocess.run([sys.executable, str(HERE / "fmi2_contract.py"), *args], capture_output=True, text=True,
                              timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return {"crash": f"hang: no result within {timeout} s"}
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        return {"crash": f"exit code {proc.returncode}: {proc.stderr[-2000:]}"}
    return json.loads(lines[-1])


def name_the_crash(fmu: Path, trace: Path) -> str:
    """Replay every sequence of a crashed batch's trace alone; the first that fails again, named."""
    seqs = sorted({json.loads(line)[0] for line in trace.read_text().splitlines()})
    for k in reversed(seqs):  # the crash is most likely in the last sequence started
        r = child("replay", str(fmu), str(trace), str(k), timeout=120)
        if r.get("crash") or r.get("failure"):
            steps = [json.loads(line)[1:] for line in trace.read_text().splitlines() if json.loads(line)[0] == k]
            return f"sequence {k}: {r.get('crash') or r.get('failure')}\n steps: {steps}"
    return "no single sequence of the batch fails alone"


def test_the_oracle_covers_every_function_of_a_co_simulation_fmu():
    check_table()
    assert set(ALLOWED) == set(PROTOTYPES)  # every fmi2 function of a co-simulation FMU, and only those
    assert {s for r in ALLOWED.values() for s in r.states} <= set(STATES)


@pytest.mark.parametrize("name", ["tube", "tube with inputs", "bus", "native tube", "native tube with inputs"])
def test_random_call_sequences_keep_the_contract(contract_fmus, name, tmp_path):
    fmu = contract_fmus[name]
    done, calls, refused, n = 0, 0, {}, 0
    while done < SEQUENCES:
        trace = tmp_path / f"trace{n}.jsonl"
        r = child("batch", str(fmu), str(min(BATCH, SEQUENCES - done)), str(trace))
        n += 1
        if r.get("crash"):
            pytest.fail(f"{name}: a batch crashed ({r['crash']}); {name_the_crash(fmu, trace)}")
        assert r["failure"] is None, f"{name}: {r['failure']}"
        done += r["sequences"]
        calls += r["calls"]
        for k, v in r["refused"].items():
            refused[k] = refused.get(k, 0) + v
    print(f"\n{name}: {done} sequences, {calls} calls, {sum(refused.values())} refused "
          f"({', '.join(f'{k} {v}' for k, v in sorted(refused.items(), key=lambda kv: -kv[1]))}), crashes 0, hangs 0")
    assert done >= SEQUENCES and calls > 10 * done


@pytest.mark.long
def test_memory_stays_bounded_over_a_thousand_sequences(contract_fmus, tmp_path):
    """1,100 random sequences, recorded, then replayed one after another in one process (hypothesis's own
    records, which grow with every example, are not in it): after the first 100, memory grows with the
    instances made, not with the calls. pythonfmu 0.7.0 keeps each instance's class alive (7.9 kB of
    Python objects per fmi2Instantiate, with and without FMU states: the floor of any pythonfmu FMU).
    So the Python heap may grow by at most 10 kB per instance, and the resident set by at most 32 kB."""
    trace = tmp_path / "trace.jsonl"
    for _ in range(8):  # batches appended to one trace until it holds 1,100 sequences
        r = child("batch", str(contract_fmus["tube"]), str(BATCH), str(trace))
        assert not r.get("crash") and r["failure"] is None, r
    r = child("memory", str(contract_fmus["tube"]), str(trace), timeout=1800)
    assert not r.get("crash") and r["failure"] is None and r["sequences"] >= 1000, r
    rss, heap = r["rss_growth_kb"] / max(r["instances"], 1), r["python_growth_kb"] / max(r["python_instances"], 1)
    print(f"\nmemory: {r['sequences']} sequences replayed, {r['instances']} instances: resident "
          f"+{r['rss_growth_kb']:.0f} kB ({rss:.1f} kB per instance); Python heap {heap:.2f} kB per instance")
    assert heap <= 10.0 and rss <= 32.0, r


@pytest.mark.long
def test_random_call_sequences_under_address_and_undefined_behaviour_sanitizers(tmp_path):
    """300 random sequences on the native FMU whose engine, integrators and generated code are built with
    AddressSanitizer and UndefinedBehaviorSanitizer (their run time preloaded into the child): a report
    halts the child, which fails the test (leaks are the C-host test's: Python's own are not the FMU's)."""
    import subprocess as sp

    from miura_fmu.fmu.builder import build_fmu

    fmu = build_fmu("paper-nominal", {"t_end": 1.0}, tmp_path / "sanitized.fmu", native=True, sanitize=True)
    runtime = [sp.run(["gcc", f"-print-file-name={lib}"], capture_output=True, text=True).stdout.strip()
               for lib in ("libasan.so", "libubsan.so")]
    env = {"LD_PRELOAD": " ".join(runtime), "ASAN_OPTIONS": "detect_leaks=0:halt_on_error=1",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
    done = 0
    while done < 300:
        r = child("batch", str(fmu), str(BATCH), str(tmp_path / f"trace{done}.jsonl"), extra_env=env)
        assert not r.get("crash") and r["failure"] is None, r
        done += r["sequences"]


#: sequences that failed once (each found by the random sequences), replayed as they were found
REGRESSIONS = {
    # fmi2DeSerializeFMUstate of garbage bytes returned fmi2Fatal, with a message only with logging on
    "deserializing garbage": ("tube", [["instantiate", [False, 0]], ["start_stepping", [0, None]],
                                       ["deserialize", [0, 0, "garbage"]], ["deserialize", [0, 0, "empty"]]]),
    "deserializing truncated and corrupted bytes": ("tube", [
        ["instantiate", [False, 0]], ["start_stepping", [0, None]], ["get_state", [0, "new"]], ["serialize", [0, 0, "own"]],
        ["deserialize", [0, 0, "truncated"]], ["deserialize", [0, 0, "corrupted"]], ["deserialize", [0, 0, "foreign build"]],
        ["deserialize", [0, 0, "as is"]], ["set_state", [0, 1, "own"]]]),
    # a freed or foreign state pointer reached pythonfmu, which dereferenced it
    "freed, foreign and made-up state pointers": ("tube", [
        ["instantiate", [False, 0]], ["instantiate", [False, 0]], ["get_state", [0, "new"]], ["free_state", [0, 0, "own"]],
        ["set_state", [0, 0, "freed"]], ["free_state", [0, 0, "freed"]], ["get_state", [1, "new"]],
        ["set_state", [0, 0, "foreign"]], ["set_state", [0, 0, "made-up"]], ["free_state", [0, 0, "null"]]]),
    # fmi2GetReal in Instantiated returned fmi2OK (variables are read from Initialization Mode on)
    "reading before initialization": ("tube", [["instantiate", [False, 0]], ["get", [0, "Real", "own"]]]),
    # a refused fmi2ExitInitializationMode moved the shim's state to stepComplete all the same
    "a refused transition leaves the state": ("tube", [["instantiate", [False, 0]],
                                                       ["transition", [0, "fmi2ExitInitializationMode"]],
                                                       ["unprovided", [0, "fmi2GetStatus"]]]),
    # fmi2SetReal of a tunable parameter in Terminated returned fmi2OK
    "setting after terminate": ("tube", [["instantiate", [False, 0]], ["start_stepping", [0, None]],
                                         ["transition", [0, "fmi2Terminate"]], ["set", [0, 2, "start"]]]),
    # fmi2SetDebugLogging accepted a category the FMU does not declare
    "an unknown log category": ("tube", [["instantiate", [False, 0]], ["set_debug_logging", [0, True, ["no-such-category"]]]]),
    # fmi2CancelStep, fmi2Get*Status and the derivatives returned fmi2Error without a message
    "what the FMU does not provide": ("tube", [["instantiate", [False, 0]], ["start_stepping", [0, None]]] + [
        ["unprovided", [0, c]] for c in ("fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetDirectionalDerivative",
                                         "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives")]),
    # the bus: an unknown value reference became fmi2Fatal; a step of h <= 0 or off its time was taken
    "bus: unknown value reference and bad steps": ("bus", [
        ["instantiate", [False, 0]], ["set_wrong", [0, "unknown"]], ["get", [0, "Real", "unknown"]],
        ["start_stepping", [0, None]], ["do_step", [0, -0.001, 0.0]], ["do_step", [0, 0.001, 0.1]], ["do_step", [0, 0.001, 0.0]],
        ["get", [0, "Integer", "none"]], ["get_state", [0, "new"]]]),
    # another build's GUID was accepted by fmi2Instantiate
    "another build's GUID": ("tube", [["instantiate", [True, 0]]]),
}


@pytest.mark.parametrize("name, native", [(n, False) for n in sorted(REGRESSIONS)]
                         + [(n, True) for n in sorted(REGRESSIONS) if REGRESSIONS[n][0] == "tube"])
def test_regression_examples(contract_fmus, name, native, tmp_path):
    """Each example on the FMU it was found on; the tube's also on the native tube (one engine, one contract)."""
    fmu, steps = REGRESSIONS[name]
    if native:
        fmu = "native tube"
    trace = tmp_path / "trace.jsonl"
    trace.write_text("".join(json.dumps([1, call, args]) + "\n" for call, args in steps))
    r = child("replay", str(contract_fmus[fmu]), str(trace), "1", timeout=120)
    assert not r.get("crash") and r["failure"] is None, r
