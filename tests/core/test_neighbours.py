"""Neighbour queries for big schools against brute force."""

import numpy as np
import pytest

from lifefish_addon.core.neighbours import close_pairs, k_nearest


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
    i, j = close_pairs(p.T, radius)
    assert len(i) == len(set(zip(i.tolist(), j.tolist())))  # no pair twice
    assert set(zip(i.tolist(), j.tolist())) == brute_pairs(p, radius)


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
    idx, dist = k_nearest(p.T, k)
    ref_idx, ref_dist = brute_knn(p, k)
    np.testing.assert_array_equal(idx, ref_idx)
    np.testing.assert_array_equal(dist, ref_dist)
    assert idx.shape == (len(p), k) and idx.dtype == np.int64


def test_k_nearest_pads_small_schools_and_respects_the_range():
    for n in (1, 2, 5):
        p = np.random.default_rng(n).uniform(0, 1, (n, 3))
        idx, dist = k_nearest(p.T, 7)
        assert np.all(idx[:, n - 1:] == -1) and np.all(np.isinf(dist[:, n - 1:]))
        assert np.all(idx[:, :n - 1] >= 0)
    p = _schools()["cluster"]
    idx, dist = k_nearest(p.T, 7, max_range=0.03)
    ref_idx, ref_dist = brute_knn(p, 7, max_range=0.03)
    np.testing.assert_array_equal(idx, ref_idx)
    np.testing.assert_array_equal(dist, ref_dist)
    assert (idx == -1).any() and (idx >= 0).any()
    assert np.all(k_nearest(p.T, 0)[0].shape == (500, 0))


def test_k_nearest_is_deterministic_and_follows_fish_order():
    p = _schools()["duplicates"]
    a = k_nearest(p.T, 7)
    b = k_nearest(p.T.copy(), 7)
    np.testing.assert_array_equal(a[0], b[0])
    perm = np.random.default_rng(3).permutation(len(p))
    idx, dist = k_nearest(p[perm].T, 7)
    np.testing.assert_array_equal(dist, a[1][perm])
