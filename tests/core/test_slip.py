"""C7 (core/slip.py): a fish that a hard constraint pushes turns toward where it goes
(issue 19); the slide bounds over whole runs are in tests/validation/test_heading.py."""

import math

import numpy as np
import pytest

from lifefish_addon.core import slip
from tests.simulation import pushed_school

DEG = math.pi / 180.0


def test_a_sideways_push_turns_the_axis_to_the_limit_and_no_further():
    fwd = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])  # two fish, (3, n): +X and +Z
    motion = np.array([[0.0, 1e-4], [0.01, 0.0], [0.0, 0.0]])  # +Y, 90 degrees off; tiny
    alpha = 15 * DEG
    out, turned = slip.follow(fwd, motion, np.full(2, 1e-3), np.full(2, math.cos(alpha)),
                              cap=math.pi)
    assert turned.tolist() == [True, False]  # fish 1 moved less than its least
    u = motion[:, 0] / np.linalg.norm(motion[:, 0])
    assert np.degrees(math.acos(out[:, 0] @ u)) == pytest.approx(15.0, abs=1e-9)
    assert out[0, 0] > 0  # turned toward the motion from its own side
    np.testing.assert_allclose(np.linalg.norm(out, axis=0), 1.0, atol=1e-12)
    capped, _ = slip.follow(fwd, motion, np.full(2, 1e-3), np.full(2, math.cos(alpha)),
                            cap=10 * DEG)
    assert np.degrees(math.acos(capped[:, 0] @ u)) == pytest.approx(80.0, abs=1e-9)


def test_angles_stay_continuous_and_within_the_pitch_limit():
    fwd = np.array([[-1.0, 0.5], [-1e-9, 0.0], [0.0, math.sqrt(0.75)]])
    yaw, pitch = slip.angles(fwd, np.array([3.1 + 4 * math.pi, 0.0]), np.full(2, 30 * DEG))
    assert yaw[0] == pytest.approx(-math.pi + 4 * math.pi + 2 * math.pi, abs=1e-6)
    assert pitch.tolist() == pytest.approx([0.0, 30 * DEG])


def test_off_at_zero_the_constraints_slide_fish_as_before():
    on = pushed_school("neon_tetra", 12, (0.3, 0.15, 0.15), 5)
    off = pushed_school("neon_tetra", 12, (0.3, 0.15, 0.15), 5, max_slip=0.0)
    assert not np.allclose(on.yaw, off.yaw)  # a crowded box: pushes happen, turns too


def test_reachable_motion_climbs_no_steeper_than_the_pitch_limit():
    motion = np.array([[0.01, 0.01, 0.0], [0.0, 0.0, 0.0], [0.05, -0.001, 0.02]])
    out = slip.reachable(motion, np.full(3, 30 * DEG))
    np.testing.assert_allclose(out[:, 0], [0.01, 0.0, 0.01 * math.tan(30 * DEG)])
    np.testing.assert_allclose(out[:, 1], motion[:, 1])  # within the limit: kept
    np.testing.assert_allclose(out[:, 2], 0.0)  # straight up: no direction to point


def test_a_turn_rate_against_the_push_stops_and_one_with_it_goes_on():
    rate = np.array([2.0, -2.0, 2.0, -2.0])
    turn = np.array([-0.1, -0.1, 0.1, 0.1])
    slip.stop_opposed(rate, turn, np.array([True, True, True, False]))
    assert rate.tolist() == [0.0, -2.0, 2.0, -2.0]  # fish 3 was not turned
