"""Hard constraints (core/constraints.py): no fish leaves the tank, box or cylinder,
rotated or not, nor enters an obstacle, however long the run."""

import math

import numpy as np
import pytest

from lifefish_addon.core import collision
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.simulate import SdfGrid, SimConfig, Tank, simulate
from tests.simulation import L, R, cylinder, run


def test_rotated_offset_tank_contains_fish():
    ang = 0.7
    m = np.eye(4)
    m[:3, :3] = [[math.cos(ang), -math.sin(ang), 0], [math.sin(ang), math.cos(ang), 0], [0, 0, 1]]
    m[:3, 3] = [3.0, -2.0, 1.0]
    tank = Tank(m, np.array([0.6, 0.3, 0.3]))
    res = run(n=8, seconds=60, tank=tank)
    assert np.all(np.abs(tank.to_local(res.position)) <= tank.size / 2)


def _sphere_grid(c, radius, lo, hi, h=0.01):
    axes = [np.arange(lo[i], hi[i] + h, h) for i in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    return SdfGrid(np.array(lo, float), h, np.linalg.norm(g - c, axis=-1) - radius)


def test_obstacle_is_never_entered():
    c, radius = np.array([0.0, 0.0, 0.0]), 0.08
    grid = _sphere_grid(c, radius, [-0.45, -0.225, -0.225], [0.45, 0.225, 0.225])
    fp = load_preset("sapphire_devil")
    res = run(fp, 20, 60, obstacles=grid)
    d = np.linalg.norm(res.position - c, axis=2) - radius
    assert d.min() > 0.0  # no sample inside the rock
    # ... and the fish do swim close to it, so the check is not vacuous.
    assert d.min() < 0.05


@pytest.mark.parametrize("rot", [False, True])
def test_fish_stay_inside_a_cylinder_over_a_long_run(rot):
    """Eight fish for 90 s: every sample inside the cylinder within each fish's margin
    (half its body length), and the walls are seen: the hard containment holds a fish
    on under 5% of its steps, against most of them when the fish look only 2 cm ahead
    and do not brake at the glass."""
    tank = cylinder(height=0.3, rot=rot)
    p = load_preset("zebrafish")
    cfg = SimConfig(tank=tank, fps=10, n_frames=901, seed=2)
    res = simulate([p] * 8, cfg)
    local = (res.position - tank.matrix[:3, 3]) @ tank.matrix[:3, :3]
    margin = np.minimum(res.body_length / 2, 0.45 * tank.size.min() / 2)
    r = np.hypot(local[..., 0], local[..., 1])
    assert np.all(r <= R - margin + 1e-9)
    assert np.all(np.abs(local[..., 2]) <= 0.15 - margin + 1e-9)
    assert r.max() > R - margin.max() - L  # they do reach the glass
    steps = 8 * 90 * 60
    seen = res.contained_count.sum() / steps
    assert seen < 0.05
    blind = p.replace("senses", view_range=0.02).replace("habitat", wall_brake=0.0)
    held = simulate([blind] * 8, SimConfig(tank=tank, fps=10, n_frames=301, seed=2))
    assert held.contained_count.sum() / (8 * 30 * 60) > 0.5
    assert str(res.extra["tank_shape"]) == "cylinder"


def test_fish_placed_inside_each_other_are_apart_at_the_first_frame():
    """C6 at the start: two fish placed 1 mm apart side by side are pushed apart before
    the first frame (their capsules clear), so the first frame-to-frame step is a swim,
    not a jump."""
    fp = load_preset("sapphire_devil")
    start = np.array([[0.0, 0.0, 0.1], [0.0, 0.001, 0.1]])
    res = simulate([fp] * 2, SimConfig(tank=Tank(np.eye(4), np.array([0.6, 0.3, 0.3])),
                                       fps=24, n_frames=3),
                   fish_seeds=[0, 1], initial_position=start, initial_yaw=[0.0, 0.0])
    yaw, pitch = res.yaw[0], res.pitch[0]
    fwd = np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)])
    a, b, r = collision.capsules(np.ascontiguousarray(res.position[0].T), fwd,
                                 res.body_length, np.full(2, fp.collision.thickness))
    assert collision.gaps(a, b, r, np.array([0]), np.array([1]))[0][0] > 0.0
    step = np.linalg.norm(res.position[1] - res.position[0], axis=1) * res.fps
    assert step.max() < fp.actuator.max_speed
