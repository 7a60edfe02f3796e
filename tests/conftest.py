import math

import pytest

from gsfmu.trim import TABLE_I_POINTS, trim_helix
from gsfmu.vehicle import Vehicle


@pytest.fixture(scope="session")
def vehicle():
    return Vehicle()


@pytest.fixture(scope="session")
def table_i_trims(vehicle):
    """The six design trims of the paper, keyed by (V, yaw rate deg/s, gamma deg)."""
    return {pt: trim_helix(pt[0], math.radians(pt[1]), math.radians(pt[2]), vehicle) for pt in TABLE_I_POINTS}
