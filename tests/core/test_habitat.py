"""Habitat biases (core/habitat.py): wall-following (H1) at a box's glass and a
cylinder's, the depth band, bottom and cover affinity, and the glass brake (H4).

The core's arrays are (3, n) columns, one per fish; the tests write fish as rows and
pass them through ``cols``."""

import math
from pathlib import Path

import numpy as np
import pytest

from lifefish_addon.core import habitat
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.simulate import SdfGrid, SimConfig, Tank, simulate
from tests.simulation import L as ROUND_L
from tests.simulation import R, cylinder

L = 0.065
TANK = Tank(np.eye(4), np.array([0.9, 0.45, 0.45]))


def rotated_tank():
    a = 0.7
    m = np.eye(4)
    m[:3, :3] = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
    b = 0.3  # and tilted about x
    tilt = np.array([[1, 0, 0], [0, math.cos(b), -math.sin(b)], [0, math.sin(b), math.cos(b)]])
    m[:3, :3] = m[:3, :3] @ tilt
    m[:3, 3] = [1.0, -2.0, 0.5]
    return Tank(m, TANK.size)


def cols(rows):
    """Fish as rows (n, 3) to the core's (3, n) columns."""
    return np.ascontiguousarray(np.asarray(rows, float).T)


def unit_rows(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def world(tank, local_pos, local_fwd):
    """Tank-frame rows to world columns (3, n)."""
    R = tank.matrix[:3, :3]
    return R @ cols(local_pos) + tank.matrix[:3, 3:], R @ cols(local_fwd)


def to_local(tank, p):
    """World columns (3, n) in the tank frame."""
    return tank.matrix[:3, :3].T @ (p - tank.matrix[:3, 3:])


def ones(n, v=1.0):
    return np.full(n, v)


def follow(tank, p, f, steps=3000, dt=1 / 60, speed=0.1, fn="wall"):
    """A point that turns its heading toward the bias at a bounded rate (a toy fish)."""
    p, f = p.copy(), f.copy()
    n = p.shape[1]
    for _ in range(steps):
        if fn == "wall":
            d, w = habitat.wall_following(tank, p, f, ones(n, L), ones(n, 1.0), ones(n),
                                          ones(n, 0.15))
        else:
            d, w = habitat.depth_band(tank, p, f, ones(n, L), ones(n, 0.7), ones(n, 0.2),
                                      ones(n))
        f = habitat._unit(f + np.minimum(w, 1) * (d - f) * 4.0 * dt)
        p = p + speed * dt * f
    return p, f


@pytest.mark.parametrize("rot", [False, True])
def test_wall_follower_settles_along_the_glass_at_its_distance(rot):
    tank = rotated_tank() if rot else TANK
    # Four fish heading obliquely at the +y glass from 2 BL, plus one inside d*.
    lp = np.array([[x, 0.225 - 2 * L, 0.0] for x in (-0.4, -0.3, -0.2, -0.1)]
                  + [[-0.3, 0.225 - 0.3 * L, 0.0]])
    lf = unit_rows(np.array([[1.0, 0.6, 0.0]] * 4 + [[1.0, 0.1, 0.0]]))
    p, f = world(tank, lp, lf)
    p, f = follow(tank, p, f, steps=200)
    local = to_local(tank, p)
    lfwd = tank.matrix[:3, :3].T @ f
    np.testing.assert_allclose(tank.size[1] / 2 - local[1], L, atol=0.1 * L)  # corner too
    np.testing.assert_allclose(lfwd[0], 1.0, atol=0.01)  # along the pane
    assert np.all(np.abs(lfwd[2]) < 1e-9)  # level stays level


def test_wall_bias_direction_off_and_out_of_range():
    lp = np.array([[0.0, 0.225 - 2 * L, 0.0], [0.0, 0.225 - 0.5 * L, 0.0],
                   [0.0, 0.225 - L, 0.0], [0.0, 0.0, 0.0], [0.0, 0.225 - L, 0.0]])
    lf = np.array([[1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [0.0, 1.0, 0]])
    lp, lf = cols(lp), cols(lf)
    d, w = habitat.wall_following(TANK, lp, lf, ones(5, L), ones(5), ones(5, 0.5),
                                  ones(5, 0.15))
    assert d[1, 0] > 0.5 and d[1, 1] < -0.3  # too far: to the glass; too close: away
    np.testing.assert_allclose(d[:, 2], [1, 0, 0], atol=1e-12)  # at d*: along it
    assert abs(d[1, 4]) < 1e-12 and abs(d[0, 4]) == pytest.approx(1)  # facing it: turn along
    assert w[3] == 0 and np.all(w[[0, 1, 2, 4]] == 0.5)  # the centre fish sees no pane
    _, w0 = habitat.wall_following(TANK, lp, lf, ones(5, L), ones(5, 0.0), ones(5),
                                   ones(5, 0.3))
    assert np.all(w0 == 0)
    np.testing.assert_allclose(np.linalg.norm(d, axis=0), 1.0)


def test_wall_trigger_is_the_view_range_unless_following():
    wd = np.array([0.0, 1.0, 10.0])
    t = habitat.wall_trigger(ones(3, 0.15), wd, ones(3, L), ones(3, 0.1))
    np.testing.assert_allclose(t, [0.15, 0.75 * L, 0.15])
    head_on = habitat.wall_trigger(ones(3, 0.15), wd, ones(3, L), ones(3))
    np.testing.assert_allclose(head_on, 0.15)  # heading into the glass: as today
    per_axis = habitat.wall_trigger(ones(3, 0.15), wd, ones(3, L),
                                    np.array([[0.1] * 3, [0.9] * 3, [0.0] * 3]))
    assert per_axis.shape == (3, 3) and per_axis[1, 1] == pytest.approx(0.135)


@pytest.mark.parametrize("rot", [False, True])
def test_depth_band_climbs_dives_and_leaves_the_band_alone(rot):
    tank = rotated_tank() if rot else TANK
    H = tank.size[2]
    z = np.array([0.1, 0.7, 0.95, 0.58]) * H - H / 2  # below, inside, above, just below
    lp = np.stack([np.zeros(4), np.zeros(4), z], axis=1)
    lf = np.tile([1.0, 0.0, 0.0], (4, 1))
    p, f = world(tank, lp, lf)
    d, w = habitat.depth_band(tank, p, f, ones(4, L), ones(4, 0.7), ones(4, 0.2), ones(4))
    up = tank.matrix[:3, :3].T @ d
    assert up[2, 0] == pytest.approx(math.sqrt(0.5)) and w[0] == 1  # 45 deg climb
    assert w[1] == 0 and up[2, 2] < 0 and w[2] == 1
    assert 0 < w[3] < 1 and 0 < up[2, 3] < up[2, 0]
    _, off = habitat.depth_band(tank, p, f, ones(4, L), ones(4, 0.7), ones(4, 0.0), ones(4))
    assert np.all(off == 0)
    p2, _ = follow(tank, p, f, steps=600, fn="depth")
    share = to_local(tank, p2)[2] / H + 0.5
    assert np.all((share > 0.6 - 0.01) & (share < 0.8 + 0.01))


def test_bottom_affinity_dives_then_swims_one_body_length_above_the_sand():
    z = np.array([0.2, -0.225 + L, -0.225 + 0.5 * L])
    lp = np.stack([np.zeros(3), np.zeros(3), z], axis=1)
    lp, lf = cols(lp), cols(unit_rows(np.array([[1.0, 0, 0.3], [0.0, 1.0, 0], [1.0, 1.0, 0]])))
    d, w = habitat.bottom_affinity(TANK, lp, lf, ones(3, L), ones(3, 0.8))
    assert d[2, 0] == pytest.approx(-math.sqrt(0.5))
    np.testing.assert_allclose(d[:, 1], [0, 1, 0], atol=1e-12)
    assert d[2, 2] > 0 and np.all(w == 0.8)
    _, w0 = habitat.bottom_affinity(TANK, lp, lf, ones(3, L), ones(3, 0.0))
    assert np.all(w0 == 0)


def sphere_sdf(centre, radius, lo=-0.3, hi=0.3, h=0.01):
    ax = np.arange(lo, hi + h / 2, h)
    g = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1)
    return SdfGrid(np.full(3, lo), h, np.linalg.norm(g - centre, axis=-1) - radius)


def test_cover_affinity_approaches_and_circles_a_rock():
    rock = sphere_sdf(np.zeros(3), 0.05)
    p = cols([[0.2, 0.0, 0.0], [0.05 + L, 0.0, 0.0], [0.05 + 0.3 * L, 0.0, 0.0]])
    f = cols([[0.0, 1.0, 0.0]] * 3)
    d, w = habitat.cover_affinity(rock, p, f, ones(3, L), ones(3, 2.0))
    assert d[0, 0] < -0.99  # far: straight at the rock
    np.testing.assert_allclose(d[:, 1], [0, 1, 0], atol=0.02)  # at 1 BL: around it
    assert d[0, 2] > 0.5  # too close: away
    assert np.all(w == 2.0)
    _, w0 = habitat.cover_affinity(rock, p, f, ones(3, L), ones(3, 0.0))
    assert np.all(w0 == 0)


@pytest.mark.parametrize("rot", [False, True])
def test_glass_brake_limits_the_speed_toward_the_glass(rot):
    tank = rotated_tank() if rot else TANK
    gap = 0.05  # beyond the containment at L / 2
    lp = np.array([[0.05, 0.225 - L / 2 - gap, 0.0]] * 2 + [[-0.1, 0.225 - L / 2 - gap, 0.0],
                                                            [0.05, 0.01, 0.0]])
    lf = unit_rows(np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, 0.0, 0.0],
                             [0.0, 1.0, 0.0]]))
    p, f = world(tank, lp, lf)
    lim = habitat.glass_speed_limit(tank, p, f, ones(4, L), ones(4, 0.25))
    np.testing.assert_allclose(lim[:2], [gap / 0.25, gap / 0.25 / math.sqrt(0.5)])
    assert lim[2] == np.inf  # along the glass (away from the nearer end pane)
    assert lim[3] == pytest.approx((0.225 - L / 2 - 0.01) / 0.25)  # from the middle
    assert np.all(habitat.glass_speed_limit(tank, p, f, ones(4, L), ones(4, 0.0)) == np.inf)
    # A fish driven at the glass at 0.2 m/s with its speed so limited never reaches it.
    q = p[:, :1].copy()
    for _ in range(600):
        u = min(0.2, habitat.glass_speed_limit(tank, q, f[:, :1], ones(1, L),
                                               ones(1, 0.25))[0])
        q = q + u / 60.0 * f[:, :1]
    local = to_local(tank, q)
    assert 0 < 0.225 - L / 2 - local[1, 0] < 0.01 * gap


def test_wall_following_holds_the_preferred_distance_to_the_round_glass():
    """H1 in a cylinder: the bias points at the glass when far, away when close, along it
    at the preferred distance; and a toy fish turning toward it settles along the glass."""
    L = ROUND_L  # a zebrafish in the round tank
    tank = cylinder()
    pref = 1.0
    lp = np.array([[0.0, R - 1.9 * L, 0.0], [0.0, R - 0.3 * L, 0.0], [0.0, R - L, 0.0]])
    lp, lf = cols(lp), cols([[1.0, 0.0, 0.0]] * 3)
    d, w = habitat.wall_following(tank, lp, lf, ones(3, L), ones(3, pref), ones(3), ones(3, 0.1))
    assert np.all(w == 1.0)
    assert d[1, 0] > 0.5 and d[1, 1] < -0.5 and abs(d[1, 2]) < 1e-9 and d[0, 2] > 0.99
    far = habitat.wall_following(tank, np.zeros((3, 1)), lf[:, :1], ones(1, L), ones(1, pref),
                                 ones(1), ones(1, 0.05))[1]
    assert far[0] == 0.0  # out of range
    p, f = lp[:, :1].copy(), habitat._unit(cols([[1.0, 0.3, 0.0]]))
    for _ in range(1200):
        d, w = habitat.wall_following(tank, p, f, ones(1, L), ones(1, pref), ones(1),
                                      ones(1, 0.1))
        f = habitat._unit(f + np.minimum(w, 1) * (d - f) * 4.0 / 60)
        p = p + 0.05 / 60 * f
    r = math.hypot(p[0, 0], p[1, 0])
    assert R - r == pytest.approx(pref * L, abs=0.15 * L)
    assert abs(float(p[:2, 0] @ f[:2, 0])) / r < 0.1  # along the glass, not into it


def test_wall_following_keeps_simulated_fish_near_the_round_wall():
    """Eight zebrafish for 60 s in a cylinder 14 BL across: wall-following at 2 BL keeps
    them near that distance from the round glass (median within 1 BL of it, and over a
    BL nearer than with it off), most of the time within 3 BL (far more than off)."""
    tank = cylinder(radius=0.25, height=0.15)
    # a fixed zebrafish preset (the shipped one as fitted before round arenas), so that
    # the check does not move with the shipped fit
    p = load_preset(Path(__file__).parents[1] / "data" / "zebrafish_before_round_arenas.json"
                    ).replace("habitat", wall_weight=2.0, wall_brake=0.8)
    cfg = SimConfig(tank=tank, fps=10, n_frames=601, seed=3)
    out = {}
    for wd in (0.0, 2.0):
        res = simulate([p.replace("habitat", wall_distance=wd)] * 8, cfg)
        gap = (0.25 - np.hypot(res.position[..., 0], res.position[..., 1])) / res.body_length
        out[wd] = gap[100:]  # after the first 10 s
    assert abs(np.median(out[2.0]) - 2.0) < 1.0
    assert np.median(out[2.0]) < np.median(out[0.0]) - 1.0
    near = {k: float((v < 3.0).mean()) for k, v in out.items()}
    assert near[2.0] > 0.7 and near[2.0] > near[0.0] + 0.2


def test_glass_brake_at_the_round_glass_known_answer():
    L = ROUND_L  # a zebrafish in the round tank
    tank = cylinder()
    gap = 0.03
    lp = np.array([[R - L / 2 - gap, 0.0, 0.0], [R - L / 2 - gap, 0.0, 0.0],
                   [R - L / 2 - gap, 0.0, 0.0]])
    lf = unit_rows(np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]))
    lim = habitat.glass_speed_limit(tank, cols(lp), cols(lf), ones(3, L), ones(3, 0.25))
    np.testing.assert_allclose(lim[:2], [gap / 0.25, gap / 0.25 / math.sqrt(0.5)])
    assert lim[2] == np.inf
