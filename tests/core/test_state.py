"""The school's state (core/state.py): one array of the sampled rows whose named fields
are views, and the start poses (given and checked, or drawn per fish)."""

import math

import numpy as np
import pytest

from lifefish_addon.core import rng
from lifefish_addon.core.params import ParamError, load_preset
from lifefish_addon.core.state import CRUISE, MODE_ROW, MODULE_ROW, School, new_school
from lifefish_addon.core.traits import per_fish
from tests.simulation import TANK, run


def test_the_named_fields_are_views_of_the_sampled_rows():
    s = School(4, 0)
    s.speed[:] = 0.3
    s.pos[2] = -0.1
    s.fear[1] = 1.0
    assert np.all(s.X[6] == 0.3) and np.all(s.X[5] == -0.1) and s.X[9, 1] == 1.0
    s.motion[1] = 2.0  # the yaw rate, through the motion rows
    assert np.all(s.w_yaw == 2.0)
    assert s.module.tolist() == [CRUISE] * 4 and not s.mode.any()
    assert MODULE_ROW < MODE_ROW < s.X.shape[0]


def test_drawn_start_poses_lie_inside_the_tank_margin_and_are_per_fish():
    fp = load_preset("sapphire_devil")
    keys = rng.fish_keys(1, np.arange(50))
    P = per_fish([fp] * 50, keys)
    margin = P.fin.body_length / 2
    s = new_school(keys, P, TANK, margin, 0)
    local = TANK.to_local(s.pos.T)
    assert np.all(np.abs(local) <= TANK.size / 2 - margin[:, None])
    assert np.all(np.abs(s.yaw) <= math.pi) and np.all(s.pitch == 0.0)
    assert np.all((s.speed >= 0) & (s.speed <= 0.3 * P.actuator.max_speed))
    few = new_school(keys[:5], P.subset(slice(0, 5)), TANK, margin[:5], 0)
    np.testing.assert_array_equal(few.pos, s.pos[:, :5])  # fish i's pose is its own
    with pytest.raises(ParamError, match="starts outside the tank"):
        new_school(keys[:1], P.subset(slice(0, 1)), TANK, margin[:1], 0,
                   initial_position=[[0.5, 0.0, 0.0]])


def test_bad_start_pose_is_a_clear_error():
    with pytest.raises(ParamError, match="initial positions must be finite"):
        run(n=1, initial_position=[[math.nan, 0, 0]])
    with pytest.raises(ParamError, match="initial yaw: need"):
        run(n=2, initial_yaw=[0.0])
    with pytest.raises(ParamError, match="initial pitch must be finite"):
        run(n=1, initial_pitch=[math.inf])
