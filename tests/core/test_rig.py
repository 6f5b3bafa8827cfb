"""Reading a model's axes and size from its points, and the warnings (no bpy)."""

import math

import numpy as np
import pytest

from lifefish_addon.core import rig


def fish_points(length=0.08, width=0.01, height=0.016, forward=1, up=2, n=4000, seed=0):
    """A fish-like cloud in a box: a blunt, wide head at +``forward``, a body tapering
    to a thin, tall caudal fin at the other end."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-0.5, 0.5, n)  # along the length, head at +0.5
    taper = np.where(u > -0.3, 1.0, 0.15)  # the fin is thin sideways
    side = rng.uniform(-0.5, 0.5, n) * width * taper
    tall = rng.uniform(-0.5, 0.5, n) * height
    p = np.zeros((n, 3))
    p[:, forward] = u * length
    left = 3 - forward - up
    p[:, left], p[:, up] = side, tall
    return p


def bone(x, y, z):
    """A rest matrix with columns x, y (along the bone), z."""
    return np.column_stack([x, y, z]).astype(float)


def roll(degrees, along=(0, -1, 0), up=(0, 0, 1)):
    """A bone pointing ``along`` whose Z axis is rolled ``degrees`` off ``up``."""
    y = np.array(along, float)
    z0 = np.array(up, float)
    x0 = np.cross(y, z0)
    a = math.radians(degrees)
    z = math.cos(a) * z0 - math.sin(a) * x0
    return bone(np.cross(y, z), y, z)


def test_reads_a_plus_y_model_with_z_up():
    p = fish_points(forward=1, up=2)
    r = rig.read(p, tail=(0, -0.04, 0), world_up=(0, 0, 1))
    assert (r.forward, r.up, r.head_from, r.up_from) == ("POS_Y", "POS_Z", "fin", "pose")
    assert r.length == pytest.approx(0.08, rel=0.01)
    assert r.width == pytest.approx(0.01, rel=0.05)
    assert r.height == pytest.approx(0.016, rel=0.05)


def test_the_fin_tip_decides_the_head():
    p = fish_points(forward=1, up=2)
    assert rig.read(p, tail=(0, 0.04, 0), world_up=(0, 0, 1)).forward == "NEG_Y"
    assert rig.read(-p, tail=(0, 0.04, 0), world_up=(0, 0, -1)).forward == "NEG_Y"


def test_without_a_fin_the_wider_end_is_the_head():
    p = fish_points(forward=0, up=2)
    r = rig.read(p)
    assert (r.forward, r.head_from) == ("POS_X", "shape")
    assert rig.read(p * [-1, 1, 1]).forward == "NEG_X"


def test_a_plain_box_says_nothing_of_its_head():
    corners = np.array([(x, y, z) for x in (-0.04, 0.04) for y in (-0.005, 0.005)
                        for z in (-0.008, 0.008)])
    r = rig.read(corners)
    assert (r.forward, r.head_from) == ("POS_X", "none")
    assert (r.up, r.up_from) == ("POS_Z", "shape")  # the taller of the two others


def test_up_from_the_rest_pose_even_when_tilted():
    p = fish_points(forward=1, up=2)
    tilted = (0, 0, 1) + 0.6 * np.array([1.0, 0, 0])  # 31 degrees off
    assert rig.read(p, world_up=tilted).up == "POS_Z"
    assert rig.read(p, world_up=(0, 0, -1)).up == "NEG_Z"
    assert rig.read(p, world_up=(1, 0, 0)).up == "POS_X"  # lying on its side at rest
    standing = rig.read(p, world_up=(0, 1, 0))  # nose up: the shape decides
    assert (standing.up, standing.up_from) == ("POS_Z", "shape")


def test_too_few_points():
    with pytest.raises(ValueError, match="two points"):
        rig.read(np.zeros((1, 3)))


def test_swing_axis_and_tilt_follow_the_roll():
    for deg in (0, 20, 37, 44):
        index, sign, tilt = rig.swing(roll(deg), "POS_Y", "POS_Z")
        assert index == 2 and tilt == pytest.approx(deg, abs=1e-9)
    index, _sign, tilt = rig.swing(roll(60), "POS_Y", "POS_Z")
    assert index == 0 and tilt == pytest.approx(30, abs=1e-9)  # X is nearer up now
    assert rig.tilt(roll(37), 0, "POS_Y", "POS_Z") == pytest.approx(53, abs=1e-9)
    assert rig.tilt(roll(37), 1, "POS_Y", "POS_Z") == 90.0


def test_a_pitched_bone_is_not_tilted():
    y = np.array([0, -1.0, -0.4]) / math.hypot(1, 0.4)  # the fin bone points down a bit
    x = np.array([1.0, 0, 0])
    z = np.cross(x, y)
    assert rig.swing(bone(x, y, z), "POS_Y", "POS_Z")[2] == pytest.approx(0, abs=1e-9)


def test_problems_name_each_failure_and_its_fix():
    r = rig.read(fish_points(forward=1, up=2), tail=(0, -0.04, 0), world_up=(0, 0, 1))
    assert rig.problems(r, None, None) == []
    assert rig.problems(r, "POS_Y", "POS_Z") == []
    (side,) = rig.problems(r, "POS_X", None)
    assert "sideways" in side and "set Forward to +Y or Auto" in side
    (back,) = rig.problems(r, "NEG_Y", None)
    assert "tail first" in back and "set Forward to +Y" in back
    (lying,) = rig.problems(r, None, "POS_X")
    assert "on its side" in lying and "set Up to +Z" in lying
    (along,) = rig.problems(r, None, "NEG_Y")
    assert "along the model's length" in along
    (flipped,) = rig.problems(r, None, "NEG_Z")
    assert "upside down" in flipped and "set Up to +Z" in flipped
    boxy = rig.read(fish_points(forward=1, up=2))  # up from the shape: no sign to go by
    assert rig.problems(boxy, None, "NEG_Z") == []


def test_a_box_without_a_head_is_not_called_tail_first():
    corners = np.array([(x, y, z) for x in (-0.04, 0.04) for y in (-0.005, 0.005)
                        for z in (-0.008, 0.008)])
    assert rig.problems(rig.read(corners), "NEG_X", None) == []


def test_length_problem_beyond_ten_percent():
    assert rig.length_problem(0.075, 0.08) is None
    text = rig.length_problem(0.065, 0.08)
    assert "0.065" in text and "0.08 m long" in text and "-19%" in text
    assert "set Caudal Fin > Body Length to 0.08" in text
    assert rig.length_problem(0.1, 0.08) is not None


def test_tilt_problem():
    assert rig.tilt_problem("tail_ctrl", 5.0, False) is None
    text = rig.tilt_problem("tail_ctrl", 37.0, False)
    assert "'tail_ctrl'" in text and "tilted 37 degrees" in text and "roll the bone" in text
    assert "set Fin Axis to Auto" in rig.tilt_problem("tail_ctrl", 53.0, True)


def test_sized_fish_simulate_at_the_model_length_times_their_variety():
    from lifefish_addon.core import rng, traits
    from lifefish_addon.core.params import FishParams

    base = FishParams().replace("individual", variety=0.15)
    seeds = list(range(40))
    factors = rig.size_factors([base] * 40, 3, seeds)
    assert np.all(np.abs(factors - 1) <= 0.15) and np.ptp(factors) > 0.15
    lengths = np.linspace(0.05, 0.09, 40)  # each model its own size
    fish = [rig.sized(base, L, 0.3 * L) for L in lengths]
    drawn = traits.per_fish(fish, rng.fish_keys(3, np.array(seeds)))
    np.testing.assert_allclose(drawn.fin.body_length, lengths * factors, rtol=1e-12)
    np.testing.assert_allclose(drawn.collision.thickness, 0.3, rtol=1e-12)
    np.testing.assert_allclose(rig.size_factors(fish, 3, seeds), factors, rtol=1e-12)


def test_sized_refuses_a_length_out_of_range():
    from lifefish_addon.core.params import FishParams

    with pytest.raises(ValueError, match="12 m long"):
        rig.sized(FishParams(), 12.0, 1.0)
    assert rig.sized(FishParams(), 0.05, 0.2).collision.thickness == 1.0
