"""Neighbour queries for big schools against brute force."""

import numpy as np
import pytest

from lifefish_addon.core import behaviours
from lifefish_addon.core.neighbours import close_pairs, k_nearest
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.traits import per_fish


def brute_pairs(p, r):
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return set(zip(*(a.tolist() for a in np.nonzero(d < r))))


@pytest.mark.parametrize("n, radius", [(2, 0.5), (60, 0.2), (400, 0.05), (1000, 0.02),
                                       (300, 1.5)])
def test_close_pairs_are_exactly_the_pairs_in_range(n, radius):
    rng = np.random.default_rng(n)
    p = rng.uniform(0, 1, (n, 3))
    p[n // 2:] = p[:n - n // 2] * 0.1  # a dense cluster as well
    p[-1] = p[0]  # and two fish at the same point
    i, j = close_pairs(p, radius)
    assert len(i) == len(set(zip(i.tolist(), j.tolist())))  # no pair twice
    assert set(zip(i.tolist(), j.tolist())) == brute_pairs(p, radius)


def test_social_direction_blocks_give_the_same_answer(monkeypatch):
    rng = np.random.default_rng(5)
    n = 300
    pos = rng.normal(0, 0.1, (n, 3))
    fwd = rng.normal(size=(n, 3))
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    P, cos_half, see_all = _school_params(n)
    whole = behaviours.social_direction(pos, fwd, P, cos_half, see_all, block=n)
    assert np.abs(whole).max() > 0.5
    for block in (1, 7, 128):
        got = behaviours.social_direction(pos, fwd, P, cos_half, see_all, block=block)
        np.testing.assert_allclose(got, whole, atol=1e-12)
    assert n > behaviours.GRID_ABOVE  # separation came from grid pairs: same as dense
    near = 2 * P["min_distance"] * P["body_length"]
    assert np.count_nonzero(behaviours._away(pos, fwd, P, cos_half, see_all, near).any(1)) > 20
    monkeypatch.setattr(behaviours, "GRID_ABOVE", 10 ** 9)
    dense = behaviours.social_direction(pos, fwd, P, cos_half, see_all)
    np.testing.assert_allclose(dense, whole, atol=1e-12)
    # Against the direct sums for one fish: sum_j w_ij (p_j - p_i) over the fish it sees.
    i = 0
    rel = pos - pos[i]
    d = np.linalg.norm(rel, axis=1)
    d[i] = np.inf
    seen = (d < P["neighbour_range"][i]) & (see_all[i] | (rel @ fwd[i] / d > cos_half[i]))
    assert seen.sum() > 5
    centre = rel[seen].mean(axis=0)
    heading = fwd[seen].mean(axis=0)
    close = seen & (d < 2 * P["min_distance"][i] * P["body_length"][i])
    away = -(rel[close] / d[close, None] ** 2).sum(axis=0)
    unit = behaviours.unit
    expect = (P["separation"][i] * unit(away) + P["alignment"][i] * unit(heading)
              + P["attraction"][i] * unit(centre))
    np.testing.assert_allclose(whole[i], expect, atol=1e-12)


def _school_params(n):
    fp = load_preset("neon_tetra")
    from lifefish_addon.core import rng
    P = per_fish([fp] * n, rng.fish_keys(0, np.arange(n)))
    cos_half = np.cos(np.radians(P["fov"]) / 2)
    return P, cos_half, P["fov"] >= 360


def _dense_separate(pos, min_dist):
    """The minimum-distance push written out with (n, n) arrays, as a reference."""
    rel = pos[:, None, :] - pos[None, :, :]  # rel[i, j] = p_i - p_j
    d = np.linalg.norm(rel, axis=2)
    need = np.maximum(min_dist[:, None], min_dist[None, :])
    np.fill_diagonal(d, np.inf)
    deficit = np.where(d < need, need - d, 0.0)
    dirs = np.where(d[:, :, None] > 1e-12, rel / np.maximum(d, 1e-12)[:, :, None],
                    np.sign(np.arange(len(pos))[:, None] - np.arange(len(pos))[None, :]
                            )[:, :, None] * np.array([0.0, 0.0, 1.0]))
    k = np.maximum((deficit > 0).sum(axis=1), 1)[:, None]
    push = np.einsum("ij,ijk->ik", deficit * 0.5, dirs) / np.sqrt(k)
    return pos + push, deficit.any(axis=1)


@pytest.mark.parametrize("grid", [True, False])
def test_separate_matches_the_dense_reference(monkeypatch, grid):
    rng = np.random.default_rng(7)
    n = behaviours.SEPARATE_GRID_ABOVE + 300
    if not grid:  # every pair as a candidate instead of the grid's
        monkeypatch.setattr(behaviours, "SEPARATE_GRID_ABOVE", 10 ** 9)
    pos = rng.uniform(0, 0.3, (n, 3))
    pos[1] = pos[0]  # coincident fish are pushed apart along a fixed axis
    md = rng.uniform(0.01, 0.02, n)
    moved, pushed = behaviours.separate(pos, md)
    ref, ref_pushed = _dense_separate(pos, md)
    assert ref_pushed.sum() > 10 and pushed[0] and pushed[1]
    np.testing.assert_array_equal(pushed, ref_pushed)
    np.testing.assert_allclose(moved, ref, atol=1e-12)


def brute_knn(p, k, max_range=np.inf):
    """k nearest by (distance, index) from the full distance matrix, -1 / inf padded."""
    n = len(p)
    rel = p[None, :, :] - p[:, None, :]  # rel[i, j] = p_j - p_i
    d2 = rel[..., 0] * rel[..., 0] + rel[..., 1] * rel[..., 1] + rel[..., 2] * rel[..., 2]
    np.fill_diagonal(d2, np.inf)
    order = np.lexsort((np.broadcast_to(np.arange(n), (n, n)), d2), axis=1)
    kk = min(k, n - 1)
    idx, dist = np.full((n, k), -1), np.full((n, k), np.inf)
    near = np.take_along_axis(d2, order[:, :kk], axis=1)
    ok = near < max_range * max_range
    idx[:, :kk] = np.where(ok, order[:, :kk], -1)
    dist[:, :kk] = np.where(ok, np.sqrt(near), np.inf)
    return idx, dist


def _schools():
    rng = np.random.default_rng(11)
    cluster = rng.uniform(0, 1, (500, 3))
    cluster[250:] = cluster[:250] * 0.05  # dense cluster inside a sparse school
    dup = rng.uniform(0, 1, (200, 3))
    dup[100:] = dup[:100]  # every fish has a twin at the same point
    lattice = np.stack(np.meshgrid(*[np.arange(6.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    flat = rng.uniform(0, 1, (300, 3))
    flat[:, 2] = 0.25  # a school in one plane
    line = np.zeros((50, 3))
    line[:, 0] = np.arange(50) * 0.1  # evenly spaced: ties everywhere
    return {"cluster": cluster, "duplicates": dup, "lattice": lattice * 0.1, "flat": flat,
            "line": line, "same point": np.ones((12, 3))}


@pytest.mark.parametrize("name", list(_schools()))
@pytest.mark.parametrize("k", [1, 7, 20])
def test_k_nearest_matches_brute_force_including_ties(name, k):
    p = _schools()[name]
    idx, dist = k_nearest(p, k)
    ref_idx, ref_dist = brute_knn(p, k)
    np.testing.assert_array_equal(idx, ref_idx)
    np.testing.assert_array_equal(dist, ref_dist)
    assert idx.shape == (len(p), k) and idx.dtype == np.int64


def test_k_nearest_pads_small_schools_and_respects_the_range():
    for n in (1, 2, 5):
        p = np.random.default_rng(n).uniform(0, 1, (n, 3))
        idx, dist = k_nearest(p, 7)
        assert np.all(idx[:, n - 1:] == -1) and np.all(np.isinf(dist[:, n - 1:]))
        assert np.all(idx[:, :n - 1] >= 0)
    p = _schools()["cluster"]
    idx, dist = k_nearest(p, 7, max_range=0.03)
    ref_idx, ref_dist = brute_knn(p, 7, max_range=0.03)
    np.testing.assert_array_equal(idx, ref_idx)
    np.testing.assert_array_equal(dist, ref_dist)
    assert (idx == -1).any() and (idx >= 0).any()
    assert np.all(k_nearest(p, 0)[0].shape == (500, 0))


def test_k_nearest_is_deterministic_and_follows_fish_order():
    p = _schools()["duplicates"]
    a = k_nearest(p, 7)
    b = k_nearest(p.copy(), 7)
    np.testing.assert_array_equal(a[0], b[0])
    perm = np.random.default_rng(3).permutation(len(p))
    idx, dist = k_nearest(p[perm], 7)
    np.testing.assert_array_equal(dist, a[1][perm])
