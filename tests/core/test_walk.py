"""The blind test's reference for power (core/walk.py): a correlated random walk with a
recording's speeds, kept in its arena."""

from __future__ import annotations

import numpy as np
import pytest

from lifefish_addon.core import analysis, walk

FPS = 32.0


def test_random_walk_has_the_recordings_speeds_and_stays_in_the_arena():
    rng = np.random.default_rng(5)
    arena = 10.0 * np.stack([np.cos(np.linspace(0, 2 * np.pi, 40, endpoint=False)),
                             np.sin(np.linspace(0, 2 * np.pi, 40, endpoint=False))], -1)
    speed = rng.gamma(2.0, 1.5, (1500, 4))  # a skewed speed distribution, BL/s
    heading = np.cumsum(rng.normal(0.0, 0.1, (1500, 4)), axis=0)
    step = speed[..., None] / FPS * np.stack([np.cos(heading), np.sin(heading)], -1)
    rec = np.cumsum(step, axis=0) * 0.05  # kept small: inside the arena
    w = walk.random_walk(rec, FPS, arena, 6, 2000, np.random.default_rng(6))
    assert w.shape == (2000, 6, 2)
    assert np.all(walk.inside(w.reshape(-1, 2), arena * 1.02))
    rk = analysis.topview_kinematics(rec, FPS)["speed"]
    wk = analysis.topview_kinematics(w, FPS)["speed"]
    for q in (10, 50, 90):
        assert np.nanpercentile(wk, q) == pytest.approx(np.nanpercentile(rk, q), rel=0.15)
    again = walk.random_walk(rec, FPS, arena, 6, 2000, np.random.default_rng(6))
    np.testing.assert_array_equal(w, again)


def test_inside_of_a_square():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    pts = np.array([[1.0, 1.0], [3.0, 1.0], [-0.5, 0.5], [1.9, 0.1]])
    assert walk.inside(pts, square).tolist() == [True, False, False, True]
