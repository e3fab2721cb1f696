"""The FMI 3.0 FMU on every shipped scene with an FMU method (1 s of each): its description validates, its
co-simulation under FMPy at 1 ms equals the FMI 2.0 FMU's bit for bit (the tip and the angles), and its Model
Exchange runs under FMPy's CVode (the rigid-folding model's states are the scalars theta[1], omega[1]: a state in
FMI 3.0 is a whole variable)."""
from __future__ import annotations

import numpy as np
import pytest
from test_native_fmu import fmu_scenes

from miura_fmu.fmu.builder import build_fmu


@pytest.mark.parametrize("name", fmu_scenes())
def test_fmi3_equals_fmi2_on_every_shipped_scene(name, tmp_path):
    from fmpy import read_model_description, simulate_fmu
    from fmpy.validation import validate_fmu

    over = {"t_end": 1.0}
    fmu2 = build_fmu(name, over, tmp_path / "tube2.fmu", native=True)
    fmu3 = build_fmu(name, over, tmp_path / "tube3.fmu", native=True, fmi=3)
    assert validate_fmu(str(fmu3)) == [], name
    names3 = {v.name: v for v in read_model_description(str(fmu3)).modelVariables}
    theta3 = "theta" if "theta" in names3 else "theta[2]"
    r2 = simulate_fmu(str(fmu2), output_interval=1e-3, output=["tip_x", "tip_y", "theta[2]"])
    r3 = simulate_fmu(str(fmu3), output_interval=1e-3, output=["tip_x", "tip_y", theta3])
    assert np.array_equal(r2["tip_x"], r3["tip_x"]) and np.array_equal(r2["tip_y"], r3["tip_y"]), name
    th3 = r3[theta3][:, 1] if theta3 == "theta" else r3[theta3]
    assert np.array_equal(r2["theta[2]"], th3), name
    me = simulate_fmu(str(fmu3), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8, output_interval=1e-3,
                      output=["tip_x"])
    assert abs(me["tip_x"][-1] - r3["tip_x"][-1]) < 1e-5, name
