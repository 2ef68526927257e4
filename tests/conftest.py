import numpy as np
import pytest

from tsidedu.robots import PinRobot, Planar2R

# tests/adversarial holds the builders of hostile submissions, imported by the tests that grade them.
collect_ignore = ["adversarial"]


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


@pytest.fixture(scope="session")
def arm2r():
    """The 2R of the Module 7 simulation study, with its 2.5 kg payload."""
    return Planar2R(payload=2.5)


@pytest.fixture(scope="session")
def pin2r():
    return PinRobot.planar2r(payload=2.5)


@pytest.fixture(scope="session")
def ur5():
    return PinRobot.ur5()
