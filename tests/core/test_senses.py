"""Layer 1, vision (core/senses.py): walls of a box and of a cylinder, food in range and
in the field of view, eating on contact, a predator within the startle distance, the
goal's pull, and sensing less often than every step."""

import math

import numpy as np

from lifefish_addon.core import rng, senses
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.simulate import Food, Points, SimConfig
from lifefish_addon.core.state import School
from lifefish_addon.core.traits import per_fish
from tests.simulation import TANK, R, cylinder, ones, run


def _looking(pos, fwd, cfg=None, **groups):
    """Senses and a school of fish at ``pos`` heading ``fwd`` (rows (n, 3)) in the
    sample tank (at the origin, unrotated), of sapphire_devil without variety, without
    wall-following, with the groups' fields replaced (``senses={"fov": 90.0}``)."""
    fp = load_preset("sapphire_devil").replace("individual", variety=0.0).replace(
        "habitat", wall_distance=0.0)
    for group, fields in groups.items():
        fp = fp.replace(group, **fields)
    n = len(pos)
    P = per_fish([fp] * n, rng.fish_keys(0, np.arange(n)))
    cfg = cfg or SimConfig(tank=TANK, fps=10, n_frames=2)
    sn = senses.Senses(P, cfg, n)
    s = School(n, sn.m_food)
    s.pos[:] = np.asarray(pos, float).T
    s.local[:] = s.pos
    fwd = np.asarray(fwd, float)
    np.copyto(s.fwd, (fwd / np.linalg.norm(fwd, axis=1, keepdims=True)).T)
    return sn, s, fp


def test_a_box_wall_ahead_is_seen_within_the_view_range_and_steered_from():
    """View 15 cm, the +x glass at 0.45 m: 5 cm ahead it is seen and the steer turns
    inward; heading away from it, or 20 cm from it, it is not."""
    sn, s, fp = _looking([[0.40, 0, 0], [0.40, 0, 0], [0.25, 0, 0]],
                         [[1, 0, 0], [-1, 0, 0], [1, 0, 0]])
    assert fp.senses.view_range == 0.15
    seen, steer = sn.walls(s)
    assert seen.tolist() == [True, False, False]
    assert steer[0, 0] < 0 and abs(steer[1, 0]) < 1e-12  # inward, along y nothing


def test_food_is_seen_in_range_and_in_the_field_of_view_and_eaten_on_contact():
    """Fish 0 has the item 10 cm ahead (seen), fish 1 has it behind a 90 degree field of
    view (not seen), fish 2 20 cm ahead (beyond its 15 cm view). An item within the eat
    distance of a head is eaten at once, by that fish, for everyone."""
    food = Food(np.zeros(1), np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.1]]))
    cfg = SimConfig(tank=TANK, fps=10, n_frames=2, food=food)
    L = 0.065
    pos = [[-0.1 - L / 2, 0, 0], [0.1, 0, 0], [-0.2 - L / 2, 0.0, 0.0],
           [0.3 - L / 2 - 0.01, 0.0, 0.1]]
    sn, s, _ = _looking(pos, [[1, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0]], cfg,
                        senses={"fov": 90.0})
    assert sn.food_contact(s, 2.5)
    assert s.eaten_by.tolist() == [-1, 3] and s.eaten_time[1] == 2.5
    assert s.alive.tolist() == [True, False]
    sees, nearest = sn.food_seen(s)
    assert sees.tolist() == [True, False, False, False] and nearest[0] == 0
    s.alive[:] = False
    assert not sn.food_contact(s, 3.0)  # nothing left to see


def test_a_predator_within_the_startle_distance_is_near_and_the_way_away_points_off_it():
    predator = Points(np.zeros(1), np.array([[0.0, 0.0, 0.0]]))
    cfg = SimConfig(tank=TANK, fps=10, n_frames=2, predator=predator)
    sn, s, _ = _looking([[0.05, 0, 0], [0, -0.09, 0], [0.2, 0, 0]],
                        [[1, 0, 0]] * 3, cfg, startle={"distance": 0.1})
    assert sn.startle_on
    near, away = sn.predator_near(s, 0.0)
    assert near.tolist() == [True, True, False]
    np.testing.assert_allclose(away[:, :2].T, [[0.05, 0, 0], [0, -0.09, 0]], atol=1e-15)


def test_food_in_view_is_reached_and_eaten():
    eaten = 0
    for seed in range(10):
        start = np.array([[-0.2, 0.0, 0.2]])
        food = Food(np.zeros(1), np.array([[-0.1, 0.02, 0.22]]))
        res = run("sapphire_devil", n=1, seconds=10, seed=seed, food=food,
                  initial_position=start, initial_yaw=[0.0])
        if np.isfinite(res.food_eaten_time[0]):
            eaten += 1
            assert res.food_eaten_time[0] < 10
            assert res.food_eaten_by[0] == 0
    assert eaten >= 8


def test_eaten_food_disappears_for_everyone():
    start = np.array([[-0.2, 0.0, 0.2], [-0.2, 0.05, 0.2]])
    food = Food(np.zeros(1), np.array([[-0.1, 0.02, 0.22]]))
    res = run("sapphire_devil", n=2, seconds=10, food=food, initial_position=start,
              initial_yaw=[0.0, 0.0])
    assert np.isfinite(res.food_eaten_time[0]) and res.food_eaten_by[0] in (0, 1)


def test_moving_food_is_followed():
    times = np.array([0.0, 10.0])
    pos = np.array([[[0.2, 0.0, 0.05]], [[-0.2, 0.1, -0.05]]])
    res = run("sapphire_devil", n=1, seconds=10, food=Food(times, pos),
              initial_position=[[0.0, 0.0, 0.05]], initial_yaw=[0.0])
    assert np.isfinite(res.food_eaten_time[0])


def test_sensing_interval_keeps_the_motion_and_still_eats():
    """Looking every 50 ms instead of every step: same kind of motion, food still eaten."""
    stats = []
    for interval in (0.0, 0.05):
        res = run("sapphire_devil", n=20, seconds=30, sense_interval=interval)
        steps = 30 * 60 + 1
        stats.append((res.speed.mean(), res.angular_speed.mean(),
                      res.contained_count.sum() / (20 * steps)))
    (u0, w0, c0), (u1, w1, c1) = stats
    assert abs(u1 - u0) < 0.05 * u0
    assert abs(w1 - w0) < 0.10 * w0
    assert c0 < 0.01 and c1 < 0.01
    eaten = 0
    for seed in range(10):
        food = Food(np.zeros(1), np.array([[-0.1, 0.02, 0.22]]))
        res = run("sapphire_devil", n=1, seconds=10, seed=seed, food=food,
                  initial_position=[[-0.2, 0.0, 0.2]], initial_yaw=[0.0],
                  sense_interval=0.1)
        eaten += bool(np.isfinite(res.food_eaten_time[0]))
    assert eaten >= 7


def test_goal_draws_the_school():
    fp = load_preset("sapphire_devil").replace("goal", weight=0.6, radius=0.05)
    goal = np.array([0.25, 0.05, 0.0])
    res = run(fp, 12, 40, goal=Points(np.zeros(1), goal[None]))
    d = np.linalg.norm(res.position - goal, axis=2).mean(axis=1)
    free = run(fp.replace("goal", weight=0.0), 12, 40)
    d_free = np.linalg.norm(free.position - goal, axis=2).mean(axis=1)
    assert d[-240:].mean() < 0.7 * d[:24].mean()
    assert d[-240:].mean() < 0.7 * d_free[-240:].mean()
    # Intermittency survives: accelerate, glide and brake all still occur.
    assert set(np.unique(res.module)) == {0, 1, 2, 3}


def test_round_wall_sensing_distance_known_answer():
    """The face ahead is the glass's tangent plane where the heading meets it: its
    distance and the cosine toward its normal. Heading out along a radius: R - r,
    cosine 1. Along the glass 3 cm in from it (r = 0.12 m, R = 0.15 m): the heading meets
    it 9 cm on (3-4-5), where the normal is (0.6, 0.8), so cosine 0.6 and distance
    0.09 x 0.6. Heading across the axis: the far side. Heading straight up: no glass."""
    local = np.array([[0.10, 0.0, 0.0, 0.05], [0.0, 0.12, -0.05, 0.0], [0.0, 0.0, 0.0, 0.0]])
    ft = np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    dist, facing, sgn = np.zeros((3, 4)), np.zeros((3, 4)), np.zeros((3, 4))
    normal = senses.round_wall(local, ft, R, dist, facing, sgn)
    np.testing.assert_allclose(dist[0], [R - 0.10, 0.09 * 0.6, 0.05 + R, R], atol=1e-12)
    np.testing.assert_allclose(facing[0], [1.0, 0.6, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(normal[:, :3], [[1.0, 0.6, 0.0], [0.0, 0.8, 1.0]], atol=1e-12)
    assert np.all(facing[1] == 0.0)  # the y row is no wall


def test_round_wall_seen_ahead_and_steered_from():
    """Through the walls sense: a fish 2 cm from the glass heading out sees it and steers
    inward; heading in, or 10 cm from it with a 5 cm view, it sees nothing."""
    from lifefish_addon.core.simulate import _checked
    from lifefish_addon.core.state import new_school

    tank = cylinder()
    p = load_preset("zebrafish").replace("senses", view_range=0.05).replace(
        "habitat", wall_distance=0.0)
    cfg = SimConfig(tank=tank, fps=10, n_frames=2)
    _, keys, P = _checked([p] * 3, cfg, None)
    pos = np.array([[0.0, R - 0.02, 0.0], [0.0, R - 0.02, 0.0], [R - 0.10, 0.0, 0.0]])
    s = new_school(keys, P, tank, ones(3, 0.0), 0, initial_position=pos,
                   initial_yaw=[math.pi / 2, -math.pi / 2, 0.0])
    sn = senses.Senses(P, cfg, 3)
    s.local[:] = s.pos  # the tank sits at the origin unrotated
    np.copyto(s.fwd, [[0.0, 0.0, 1.0], [1.0, -1.0, 0.0], [0.0, 0.0, 0.0]])
    seen, steer = sn.walls(s)
    assert seen.tolist() == [True, False, False]
    assert steer[1, 0] < 0  # inward, away from the glass at +y
