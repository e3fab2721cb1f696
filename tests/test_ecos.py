"""ecos (ecospy) runs the nominal FMU alone, the pythonfmu and the native one: its tip history equals
in-process `simulate` to 1e-9 m (the boom's SSP system in ecos: tests/test_ssp.py)."""
from __future__ import annotations

import numpy as np
import pytest

from miura_fmu.fmu.builder import build_fmu
from miura_fmu.fmu.ssp import import_ecospy
from miura_fmu.simulate import simulate

H = 1e-3  # s: the communication step


@pytest.mark.parametrize("native", [False, True], ids=["pythonfmu", "native"])
def test_ecos_runs_the_nominal_fmu_as_simulate(tmp_path, nominal_scene, native):
    """ecos's fixed 1 ms steps: the FMU steps continuously (dense output), so its tip at every
    communication point is in-process simulate()'s (the same solver steps, interpolated)."""
    fmu = build_fmu("paper-nominal", output=tmp_path / "MiuraTube.fmu", native=native)
    ecospy = import_ecospy()
    ecospy.EcosLib.set_log_level("warn")
    ref = simulate(nominal_scene, options=nominal_scene.fmu_solver)  # the FMU's own method, in process
    n = ref.t.size - 1
    with ecospy.EcosSimulationStructure() as ss:
        ss.add_model("tube", str(fmu))
        with ecospy.EcosSimulation(structure=ss, step_size=H) as sim:
            assert sim.init()
            t, tip = [], []
            for k in range(n + 1):
                if k:
                    sim.step()
                t.append(sim.get_time())
                tip.append((sim.get_real("tube::tip_x"), sim.get_real("tube::tip_y")))
            sim.terminate()
    tip = np.array(tip)
    assert n == 6000 and np.max(np.abs(np.array(t) - ref.t)) < 1e-9
    assert np.max(np.abs(tip[:, 0] - ref.tip_x)) < 1e-9  # m
    assert np.max(np.abs(tip[:, 1] - ref.tip_y)) < 1e-9
    assert np.ptp(ref.tip_x) > 0.1  # the tube deploys: 50 -> 300 mm


def test_ecos_runs_the_fmi3_fmu(tmp_path):
    """ecos loads the FMI 3.0 FMU (its FMI 3.0 co-simulation) and steps it at 1 ms: the tip follows FMPy's run of
    the same FMU to 1e-9 m (ecos adds the step sizes up, so its times drift by a few 1e-16 s)."""
    from fmpy import simulate_fmu

    fmu = build_fmu("paper-nominal", {"t_end": 1.0}, tmp_path / "MiuraTube3.fmu", native=True, fmi=3)
    ecospy = import_ecospy()
    ecospy.EcosLib.set_log_level("warn")
    ref = simulate_fmu(str(fmu), output_interval=H, output=["tip_x", "tip_y"])
    with ecospy.EcosSimulationStructure() as ss:
        ss.add_model("tube", str(fmu))
        with ecospy.EcosSimulation(structure=ss, step_size=H) as sim:
            assert sim.init()
            tip = []
            for k in range(ref.size):
                if k:
                    sim.step()
                tip.append((sim.get_real("tube::tip_x"), sim.get_real("tube::tip_y")))
            sim.terminate()
    tip = np.array(tip)
    assert np.max(np.abs(tip[:, 0] - ref["tip_x"])) < 1e-9 and np.max(np.abs(tip[:, 1] - ref["tip_y"])) < 1e-9
