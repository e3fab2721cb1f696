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
