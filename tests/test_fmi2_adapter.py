"""The generic FMI 2.0 slave (`miura_fmu.runtime.fmi2`) with a model that is not the tube: x' = u - a x.

In process, without building an FMU: a pythonfmu `Fmi2Slave` host (its messages go to its log queue),
the adapter, and a toy model whose advance is exact. Checked: the state machine and the step checks,
typed get/set (unknown references, outputs, fixed parameters, non-finite inputs), lazy outputs
evaluated only when read, the restart flag and the step cap (stopTime, or the communication point
after a change), and the FMU state through its bytes.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import pythonfmu  # noqa: E402,F401 (a dependency: its absence is a failure)
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability  # noqa: E402

from miura_fmu.runtime import fmi2  # noqa: E402

OUT, PAR = Fmi2Causality.output, Fmi2Causality.parameter


class Host(Fmi2Slave):
    def do_step(self, current_time, step_size):
        raise AssertionError("the adapter serves the calls")


class Decay:
    """x' = u - a x, exact steps; the output y = x is evaluated lazily (level 1)."""

    def __init__(self, fmi: fmi2.Fmi2Adapter):
        self.fmi, self.a, self.x0, self.x = fmi, 2.0, 1.0, 1.0
        self.u = np.zeros(1)
        self.calls: list[tuple] = []
        self.evaluations = 0
        self.vr = {"y": fmi.real("y", OUT, Fmi2Variability.continuous, "x", level=1),
                   "a": fmi.real("a", PAR, Fmi2Variability.tunable, "rate", setter=self._set_a),
                   "x0": fmi.real("x0", PAR, Fmi2Variability.fixed, "start", setter=self._set_x0)}
        self.vr["u"] = fmi.inputs(["u"], ["forcing"], ["1/s"], self.u, keep=0)[0]
        self.vr["n"] = fmi.integer("n", OUT, Fmi2Variability.discrete, "steps", getter=lambda: len(self.calls))
        fmi.set_levels([(0, self._evaluate)])
        self.advance = self._advance
        fmi.attach(self)

    def _set_a(self, v) -> bool:
        if not v > 0:
            self.fmi.error(f"fmi2SetReal: parameter `a` = {v!r} is invalid: it must be > 0; value unchanged")
            return False
        self.a = v
        self.fmi.mark_changed(keep=0) if self.fmi.stepping else self.fmi.reinitialize()
        return True

    def _set_x0(self, v) -> bool:
        self.x0 = v
        self.fmi.reinitialize()
        return True

    def _advance(self, t, t1, t_cap, restart) -> int:
        self.calls.append((t, t1, t_cap, restart))
        if not t1 - t < 10.0:
            return 7
        xs = self.u[0] / self.a
        self.x = xs + (self.x - xs) * math.exp(-self.a * (t1 - t))
        return 0

    def _evaluate(self) -> int:
        self.evaluations += 1
        self.fmi.R[self.vr["y"]] = self.x
        return 0

    def start(self):
        self.x = self.x0
        self.fmi.R[self.vr["a"]], self.fmi.R[self.vr["x0"]] = self.a, self.x0
        self._evaluate()

    def step_error(self, status):
        return f"step of at least 10 s (status {status})"

    def evaluation_error(self, status):
        return f"status {status}"

    def save(self):
        return {"x": self.x, "a": self.a, "x0": self.x0, "u": self.u.tolist()}

    def restore(self, state):
        self.x, self.a, self.x0, self.u[:] = state["x"], state["a"], state["x0"], state["u"]


@pytest.fixture
def toy():
    host = Host(instance_name="toy")
    fmi = fmi2.Fmi2Adapter(host, 4)
    return host, fmi, Decay(fmi)


def errors(host) -> list[str]:
    return [m.msg for m in host.log_queue if m.status == 3]


def test_state_machine_and_step_checks(toy):
    host, fmi, m = toy
    assert fmi.do_step(0.0, 0.1) is False and "not allowed in state Instantiated" in errors(host)[-1]
    fmi.setup_experiment(0.0, 1.0)
    fmi.enter_initialization_mode()
    fmi.enter_initialization_mode()
    assert "fmi2EnterInitializationMode is not allowed" in errors(host)[-1]
    fmi.exit_initialization_mode()
    assert fmi.do_step(0.0, 0.0) is False and "communicationStepSize = 0.0" in errors(host)[-1]
    assert fmi.do_step(0.5, 0.1) is False and "does not match the FMU's time" in errors(host)[-1]
    assert m.calls == []  # nothing was stepped
    assert fmi.do_step(0.0, 20.0) is False and "step of at least 10 s (status 7)" in errors(host)[-1]
    fmi.setup_experiment(0.0)
    assert "fmi2SetupExperiment is not allowed" in errors(host)[-1]
    assert fmi.do_step(0.0, 0.1) is True
    fmi.terminate()
    assert fmi.do_step(0.1, 0.1) is False and "fmi2Reset" in errors(host)[-1]


def test_values_lazy_outputs_restarts_and_the_step_cap(toy):
    host, fmi, m = toy
    v = m.vr
    fmi.setup_experiment(0.0, 1.0)
    fmi.enter_initialization_mode()
    fmi.set_real([v["x0"]], [3.0])
    fmi.exit_initialization_mode()
    assert fmi.get_real([v["y"], v["x0"]]) == [3.0, 3.0]
    n_eval = m.evaluations
    for k in range(3):
        assert fmi.do_step(0.1 * k, 0.1)
    assert m.evaluations == n_eval  # not read: not evaluated
    assert fmi.get_real([v["y"]]) == [pytest.approx(3.0 * math.exp(-0.6), rel=1e-12)]
    assert m.evaluations == n_eval + 1
    fmi.get_real([v["y"]])
    assert m.evaluations == n_eval + 1  # current: not evaluated again
    assert [c[2:] for c in m.calls] == [(1.0, False)] * 3  # steps may run to stopTime
    fmi.set_real([v["u"]], [0.0])  # the value it has: no change
    fmi.set_real([v["a"], v["u"]], [1.0, 0.5])
    fmi.do_step(0.3, 0.1)
    assert m.calls[-1][2:] == (pytest.approx(0.4), True)  # after a change: a restart, stopping at the point
    fmi.do_step(0.4, 0.1)
    assert m.calls[-1][3] is False and fmi.get_integer([v["n"]]) == [5]
    for vr, value, words in ((v["x0"], 2.0, "`x0` is fixed"), (v["y"], 1.0, "`y`"), (99, 1.0, "99 is unknown"),
                             (v["u"], math.nan, "input `u` = nan"), (v["a"], -1.0, "`a` = -1.0")):
        fmi.set_real([vr], [value])
        assert words in errors(host)[-1]
    assert fmi.get_real([v["a"], v["u"], v["x0"]]) == [1.0, 0.5, 3.0]  # nothing changed
    fmi.get_integer([v["y"]])
    assert "is of type Real, not Integer" in errors(host)[-1]


def test_fmu_state_through_bytes(toy):
    host, fmi, m = toy
    v = m.vr
    fmi.setup_experiment(0.0)
    fmi.enter_initialization_mode()
    fmi.exit_initialization_mode()
    fmi.do_step(0.0, 0.1)
    blob = fmi2.state_to_bytes(fmi._get_fmu_state())
    fmi.set_real([v["u"]], [1.0])
    fmi.do_step(0.1, 0.2)
    after = fmi.get_real([v["y"]])
    fmi._set_fmu_state(fmi2.state_from_bytes(blob))
    assert fmi.get_real([v["u"]]) == [0.0]
    fmi.set_real([v["u"]], [1.0])
    fmi.do_step(0.1, 0.2)
    assert fmi.get_real([v["y"]]) == after and m.calls[-1][3] is True
    fmi._set_fmu_state({"version": 0})
    assert "not from this FMU" in errors(host)[-1]
