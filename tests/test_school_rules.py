"""Issue 11's school rules against their references: the topological rule with every
other fish as a neighbour is the metric rule; avoidance over given pairs is the grid's."""

import numpy as np

from lifefish_addon.core import collision
from lifefish_addon.core.behaviours import social_direction, social_topological
from lifefish_addon.core.neighbours import k_nearest
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.traits import per_fish


def school(n=30, seed=1):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-0.1, 0.1, (n, 3))
    fwd = rng.normal(size=(n, 3))
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    P = per_fish([load_preset("neon_tetra")] * n, np.arange(n, dtype=np.uint64))
    return pos, fwd, P


def test_topological_rule_with_every_fish_picked_is_the_metric_rule():
    pos, fwd, P = school()
    n = len(pos)
    cos_fov = np.cos(P.senses.fov / 2.0)  # radians in the run context
    see_all = P.senses.fov >= np.radians(360.0)
    picked, _ = k_nearest(pos, n - 1)
    assert (picked >= 0).all()
    metric = social_direction(pos, fwd, P, cos_fov, see_all)
    topo = social_topological(pos, fwd, P, cos_fov, see_all, picked)
    assert np.abs(metric).max() > 0.1
    np.testing.assert_allclose(topo, metric, rtol=1e-9, atol=1e-12)


def test_topological_rule_heeds_only_the_k_nearest():
    pos, fwd, P = school()
    cos_fov, see_all = np.full(len(pos), -1.0), np.ones(len(pos), bool)
    picked, _ = k_nearest(pos, 3)
    far = picked.copy()
    far[:, 2] = -1  # forget the third nearest: the result must change
    a = social_topological(pos, fwd, P, cos_fov, see_all, picked)
    b = social_topological(pos, fwd, P, cos_fov, see_all, far)
    assert not np.allclose(a, b)


def test_avoidance_over_all_pairs_given_is_the_grid_search():
    pos, fwd, _ = school(n=40, seed=2)
    n = len(pos)
    L, th = np.full(n, 0.03), np.full(n, 0.2)
    args = (pos, fwd, np.full(n, 0.1), L, th, np.full(n, 0.06), np.ones(n), np.zeros(n))
    i, j = np.nonzero(~np.eye(n, dtype=bool))
    d0, w0 = collision.avoidance(*args)
    d1, w1 = collision.avoidance(*args, pairs=(i, j))
    assert (w0 > 0).sum() >= 5
    np.testing.assert_allclose(w1, w0, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(d1, d0, rtol=1e-9, atol=1e-12)
