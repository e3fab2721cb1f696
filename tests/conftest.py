"""Fixtures shared by the test files: the nominal scene and its result, the trivial pythonfmu FMU and the
short FMUs of the robustness and hard-case tests (each built once per session).

MIURA_TEST_FMU_OPTIONS=platforms,sources runs every test on native FMUs built with the options of the source and
aarch64 FMU as well (`build_fmu`'s `sources=True`, aarch64-linux added to `platforms`): those FMUs must pass
every test the FMUs built without them pass."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from miura_fmu.scenes import load_scene
from miura_fmu.simulate import simulate


def _with_options(build, options: set[str]):
    def build_fmu(*args, **kwargs):
        if kwargs.get("native"):
            if "sources" in options:
                kwargs.setdefault("sources", True)
            if "platforms" in options:
                kwargs["platforms"] = (*kwargs.get("platforms", ("linux64",)), "aarch64-linux")
        return build(*args, **kwargs)

    return build_fmu


if os.environ.get("MIURA_TEST_FMU_OPTIONS"):
    from miura_fmu.fmu import builder as _builder

    _options = set(os.environ["MIURA_TEST_FMU_OPTIONS"].split(","))
    if not _options <= {"platforms", "sources"}:
        raise ValueError(f"MIURA_TEST_FMU_OPTIONS={os.environ['MIURA_TEST_FMU_OPTIONS']!r}: give platforms, sources or both")
    _builder.build_fmu = _with_options(_builder.build_fmu, _options)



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
