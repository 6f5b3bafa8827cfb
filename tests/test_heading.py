"""A fish that a hard constraint pushes turns toward where it goes (C7, issue 19)."""

import math

import numpy as np
import pytest

from lifefish_addon.core import slip
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.simulate import SimConfig, Tank, simulate

DEG = math.pi / 180.0
SCHOOLS = [("neon_tetra", 40, (0.6, 0.3, 0.3)), ("sapphire_devil", 12, (0.6, 0.3, 0.35)),
           ("zebrafish", 15, (0.5, 0.3, 0.2))]


def slide_angles(res):
    """Degrees between body axis (mid-frame yaw, pitch) and motion (position difference
    at the output rate), in the fish-frames faster than one body length per second."""
    v = np.diff(res.position, axis=0) * res.fps
    speed = np.linalg.norm(v, axis=-1)
    yaw = 0.5 * (res.yaw[1:] + res.yaw[:-1])
    pitch = 0.5 * (res.pitch[1:] + res.pitch[:-1])
    f = np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)], -1)
    cos = np.sum(v * f, -1) / np.maximum(speed, 1e-12)
    fast = speed > res.body_length[None, :]
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))[fast]


def run(preset, n, size, seconds, max_slip=None):
    p = load_preset(preset)
    if max_slip is not None:
        p = p.replace("collision", max_slip=max_slip)
    cfg = SimConfig(tank=Tank(np.eye(4), np.array(size)), fps=24,
                    n_frames=int(24 * seconds) + 1)
    return simulate([p] * n, cfg, fish_seeds=list(range(n)))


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
    on = run("neon_tetra", 12, (0.3, 0.15, 0.15), 5)
    off = run("neon_tetra", 12, (0.3, 0.15, 0.15), 5, max_slip=0.0)
    assert not np.allclose(on.yaw, off.yaw)  # a crowded box: pushes happen, turns too


@pytest.mark.slow
@pytest.mark.parametrize("preset,n,size", SCHOOLS)
def test_pushed_fish_swim_head_first_99_percent_of_the_time(preset, n, size):
    """60 s at 24 fps (the issue's runs, with its pushes: bodies and glass)."""
    res = run(preset, n, size, 60)
    assert res.extra["collided_count"].sum() > 0  # the constraint was at work
    ang = slide_angles(res)
    assert np.percentile(ang, 99) < 20.0


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue 19: 11-19 fish-frames a minute still pass "
                   "45 degrees (13-131 without C7): a slow fish struck side-on")
@pytest.mark.parametrize("preset,n,size", SCHOOLS)
def test_no_frame_slides_past_45_degrees(preset, n, size):
    assert slide_angles(run(preset, n, size, 60)).max() < 45.0
