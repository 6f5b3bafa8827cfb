"""The soak: fifty fish for ten minutes never leave the tank."""

import numpy as np
import pytest

from tests.simulation import TANK, run


@pytest.mark.slow
def test_fifty_fish_ten_minutes_never_leave_tank():
    res = run("sapphire_devil", n=50, seconds=600, fps=12)
    local = TANK.to_local(res.position)
    assert np.all(np.abs(local) <= TANK.size / 2)
    assert np.all(np.isfinite(res.position))
