"""Layer 2, sensory memory and mode (core/memory.py): a wall or food item seen is
remembered for the memory time and makes the fish target-oriented meanwhile; fear of a
predator starts a burst and decays over the calm time."""

import math

import numpy as np

from lifefish_addon.core import rng
from lifefish_addon.core.memory import Memory
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.simulate import Points
from lifefish_addon.core.state import FLEEING, MODE_ROW, School
from lifefish_addon.core.traits import per_fish
from tests.simulation import run

DT = 1 / 60


def _remembering(n=3, sense_steps=1, **startle):
    """A Memory of sapphire_devil (memory time 1 s, calm time 2 s) and a fresh school."""
    fp = load_preset("sapphire_devil").replace("startle", **startle) if startle else \
        load_preset("sapphire_devil")
    P = per_fish([fp] * n, rng.fish_keys(0, np.arange(n)))
    return Memory(P, DT, sense_steps, n), School(n, 1), fp


def test_a_wall_seen_is_the_target_for_the_memory_time_then_the_fish_swims_free():
    memory, s, fp = _remembering()
    assert fp.senses.memory_time == 1.0
    steer = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    memory.look_at(2.0)
    memory.wall(s, np.array([True, True, False]), steer)
    memory.wall_mode(s)
    assert s.mode.tolist() == [True, True, False]
    np.testing.assert_array_equal(s.target_dir[:, :2], steer[:, :2])
    for t, expect in ((2.99, [True, True, False]), (3.01, [False, False, False])):
        memory.look_at(t)
        memory.wall(s, np.zeros(3, bool), steer)  # nothing seen since
        memory.wall_mode(s)
        assert s.mode.tolist() == expect, t
    memory.settle(s)
    assert s.X[MODE_ROW].tolist() == [0.0, 0.0, 0.0]


def test_a_food_item_seen_is_chased_while_remembered_and_there():
    memory, s, _ = _remembering(n=2)
    fpos, head = np.array([[0.1], [0.0], [0.0]]), np.zeros((3, 2))  # (3, m), (3, n)
    memory.look_at(0.0)
    memory.wall_mode(s)
    memory.food(s, 0.0, np.array([True, False]), np.zeros(2, np.int64), fpos, head)
    assert s.mode.tolist() == [True, False] and s.chasing.tolist() == [True, False]
    np.testing.assert_allclose(s.target_dir[:, 0], [0.1, 0.0, 0.0])
    memory.wall_mode(s)
    memory.food(s, 0.5, np.zeros(2, bool), np.zeros(2, np.int64), fpos, head)
    assert s.chasing.tolist() == [True, False]  # remembered, not seen again
    s.alive[0] = False  # eaten by another fish: no more chase
    memory.wall_mode(s)
    memory.food(s, 0.6, np.zeros(2, bool), np.zeros(2, np.int64), fpos, head)
    assert not s.chasing.any() and not s.mode.any()


def test_fear_starts_a_burst_now_and_decays_to_one_over_e_in_the_calm_time():
    memory, s, fp = _remembering(n=2, distance=0.1, calm_time=2.0)
    s.next_decision[:] = 99
    away = np.array([[1.0, 1.0], [0.0, 0.0], [0.0, 0.0]])  # (3, n): both away along +x
    memory.fear(s, 7, 0.0, np.array([True, False]), away)
    assert s.fear.tolist() == [1.0, 0.0]
    assert s.burst.tolist() == [True, False] and s.next_decision.tolist() == [7, 99]
    assert s.mode.tolist() == [True, False]  # fleeing is target-oriented
    np.testing.assert_allclose(s.target_dir[:, 0], [1.0, 0.0, 0.0])
    steps = round(2.0 / DT)
    for k in range(steps):
        memory.fear(s, 8 + k, (1 + k) * DT, np.zeros(2, bool), away)
    assert abs(s.fear[0] - math.exp(-1.0)) < 1e-9 and s.fear[1] == 0.0
    assert s.fear[0] > FLEEING  # still fleeing after 2 s, no longer after 7
    for k in range(steps, round(7.0 / DT)):
        memory.fear(s, 8 + k, (1 + k) * DT, np.zeros(2, bool), away)
    assert s.fear[0] < FLEEING


def test_startle_flight_then_calm():
    fp = load_preset("sapphire_devil").replace("startle", distance=0.12, calm_time=1.5)
    # A predator sweeps through the middle of the tank at t = 10 s, then leaves.
    times = np.array([0.0, 9.0, 11.0, 12.0, 40.0])
    path = np.array([[[1.5, 0, 0]], [[0.3, 0, 0]], [[-0.3, 0, 0]], [[-1.5, 0, 0]],
                     [[-1.5, 0, 0]]])
    res = run(fp, 30, 30, predator=Points(times, path))
    fps = 24
    startled = (res.extra["fear"][9 * fps:12 * fps] > 0.9).any(axis=0)
    assert startled.sum() >= 5
    spd = res.speed[:, startled]
    before = spd[6 * fps:9 * fps].mean()
    during = spd[int(9.5 * fps):12 * fps].mean()
    after = spd[20 * fps:].mean()
    assert during > 1.3 * before
    assert after < 0.8 * during
    assert res.extra["fear"][25 * fps:, startled].max() < 0.05  # calmed down
    ppos = np.array([Points(times, path).at(t)[:, 0] for t in res.time])
    dist = np.linalg.norm(res.position[:, startled] - ppos[:, None], axis=2)
    # Fish move away: distance rises during the flight, from its value at the startle.
    # Judged on the school (about 10 startled fish), not on a share of them: a 70% share
    # of 10 fish passes or fails with the CPU's last bits (7 of 10 with AVX2's kernels).
    onset = np.argmax(res.extra["fear"][:, startled] > 0.9, axis=0)
    later = np.minimum(onset + fps // 2, len(res.time) - 1)
    cols = np.arange(startled.sum())
    gain = dist[later, cols] / dist[onset, cols]
    assert np.mean(gain > 1.0) > 0.5 and np.median(gain) > 1.2
