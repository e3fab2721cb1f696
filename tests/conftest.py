import pytest

from miura_fmu.scenes import load_scene
from miura_fmu.simulate import simulate


@pytest.fixture(scope="session")
def nominal_scene():
    return load_scene("paper-nominal")


@pytest.fixture(scope="session")
def nominal_result(nominal_scene):
    return simulate(nominal_scene)
