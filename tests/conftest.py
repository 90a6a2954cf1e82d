import numpy as np
import pytest

from lanekeep.vehicle import VehicleParams


@pytest.fixture
def vehicle():
    return VehicleParams()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
