"""Fixtures shared by the test files: the nominal scene and its result, the trivial pythonfmu FMU and the
short FMUs of the robustness and hard-case tests (each built once per session)."""
from __future__ import annotations

from pathlib import Path

import pytest

from miura_fmu.scenes import load_scene
from miura_fmu.simulate import simulate


@pytest.fixture(scope="session")
def nominal_scene():
    return load_scene("paper-nominal")


@pytest.fixture(scope="session")
def nominal_result(nominal_scene):
    return simulate(nominal_scene)


@pytest.fixture(scope="session")
def trivial_fmu(tmp_path_factory):
    """A trivial pythonfmu FMU, the floor of any pythonfmu FMU (the FMU test helpers are in
    tests/fmu_helpers.py, which the robustness tests' child processes import as well)."""
    from fmu_helpers import TRIVIAL, build_script_fmu

    return build_script_fmu(tmp_path_factory.mktemp("trivial"), "trivial_slave", TRIVIAL)


@pytest.fixture(scope="session")
def short_fmus(tmp_path_factory) -> dict[str, Path]:
    """FMUs of 1 s (0.2 s with a tip load) of the robustness and hard-case tests, built once."""
    import dataclasses

    from miura_fmu.fmu.builder import build_fmu
    from miura_fmu.scenes import load_scene

    d = tmp_path_factory.mktemp("robust")
    return {
        "nominal": build_fmu("paper-nominal", {"t_end": 1.0}, d / "nominal.fmu"),
        "contact": build_fmu("physical-deployment", {"t_end": 1.0}, d / "contact.fmu"),
        "boom": build_fmu("boom-on-spacecraft", {"t_end": 1.0}, d / "boom.fmu"),
        # paper-nominal with a tip load (0 in the scene: the build's reference run must succeed)
        "tip_load": build_fmu(dataclasses.replace(load_scene("paper-nominal"), t_end=0.2,
                                                  effects=("transverse", "damping", "tip_load"),
                                                  inputs={"tip_force_x": ((0.0, 0.0),)}), output=d / "push.fmu"),
    }


@pytest.fixture(scope="session")
def native_fmus(tmp_path_factory) -> dict[str, Path]:
    """The native FMUs (the FMU engine in C, no Python at run time) of the short nominal and boom scenes."""
    from miura_fmu.fmu.builder import build_fmu

    d = tmp_path_factory.mktemp("native")
    return {"nominal": build_fmu("paper-nominal", {"t_end": 1.0}, d / "nominal.fmu", native=True),
            "boom": build_fmu("boom-on-spacecraft", {"t_end": 1.0}, d / "boom.fmu", native=True)}
