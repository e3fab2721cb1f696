"""The scenarios of a design on separate cores (miura_fmu.studies.design.scenarios): answers in scenario
order from this process and a forked worker, a failed run in a worker reported as the run's error, a dead
worker named, and the `workers` setting checked. That the design does not depend on the number of
workers is tested on a robust design in test_design.py."""
from __future__ import annotations

import numpy as np
import pytest

from miura_fmu.cli import main
from miura_fmu.studies.design.optimize import DesignSettings


class _FakeFg:
    """A scenario's (J, limit) of w for the worker tests: fails as the compiled runs do, or kills its process."""

    def __call__(self, w):
        if w[0] < 0:
            raise RuntimeError("the compiled design run failed: too many steps")
        if w[0] > 1e6:
            import multiprocessing
            import os

            if multiprocessing.parent_process() is not None:  # in the worker only
                os._exit(3)
            return [0.0, 0.0]
        return [float(w @ w), float(w[0])]

    def jacobian(self):
        return lambda w, J, g: [2 * w.reshape(1, -1), np.eye(1, w.size)]


class _FakeProblem:
    limits = [("overshoot", None, 1.0)]

    def __init__(self, k):
        self.fg, self.integrator = _FakeFg(), type("I", (), {"work": {"forward_runs": k}})()


def test_scenario_workers_answer_in_scenario_order_and_report_failures():
    from miura_fmu.studies.design.scenarios import Scenarios

    w = np.array([1.0, 2.0])
    with Scenarios([_FakeProblem(k) for k in range(3)], workers=2) as sc:
        assert sc.slots == [[0, 2], [1]]
        assert sc.values(w) == [5.0, 5.0, 5.0, 1.0, 1.0, 1.0]
        jac = sc.jacobian(w)
        assert len(jac) == 6 and np.array_equal(jac[1], [[2.0, 4.0]]) and np.array_equal(jac[4], [[1.0, 0.0]])
        assert [wk["forward_runs"] for wk in sc.work()] == [0, 1, 2]
        with pytest.raises(RuntimeError, match="too many steps"):  # a failed run in a worker: the run's error
            sc.values(-w)
        assert sc.values(w)[0] == 5.0  # and the worker goes on
        with pytest.raises(RuntimeError, match="worker process 1 .* died"):
            sc.values(np.array([1e7, 0.0]))


def test_design_workers_setting_is_checked(capsys):
    with pytest.raises(ValueError, match="`workers` = 0"):
        DesignSettings(workers=0)
    with pytest.raises(TypeError, match="`workers`"):
        DesignSettings(workers=1.5)
    assert main(["optimize-damping", "--set", "N=1", "--workers", "0"]) == 2
    assert "`workers` = 0" in capsys.readouterr().err
