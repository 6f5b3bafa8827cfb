"""Behaviours beyond the paper (core/behaviours.py): separation, alignment and
attraction, measured on whole runs; the metric and topological rules against their
references; blocked and grid computations against dense ones. The core's arrays are
(3, n) columns, one per fish."""

import numpy as np
import pytest

from lifefish_addon.core import behaviours
from lifefish_addon.core.behaviours import social_direction, social_topological
from lifefish_addon.core.neighbours import k_nearest
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.traits import per_fish
from tests.simulation import run
from tests.simulation import tetra_school as school


def pair_min_distance(position):
    d = np.linalg.norm(position[:, :, None, :] - position[:, None, :, :], axis=3)
    n = position.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return d.min()


def test_separation_keeps_fish_apart_and_school_is_tighter():
    tetra = load_preset("neon_tetra")
    res = run(tetra, 25, 30)
    min_d = pair_min_distance(res.position)
    assert min_d >= 0.5 * tetra.fin.body_length  # enforced 0.6 BL, body width ~0.2 BL
    loose = tetra.replace("schooling", separation=0.0, alignment=0.0, attraction=0.0)
    res_loose = run(loose, 25, 30)
    spread = res.position[-240:].std(axis=1).mean()
    spread_loose = res_loose.position[-240:].std(axis=1).mean()
    assert spread < 0.8 * spread_loose
    # Alignment: headings agree more in the school.
    def polarisation(r):
        f = np.stack([np.cos(r.yaw), np.sin(r.yaw)], -1)[-240:]
        return np.linalg.norm(f.mean(axis=1), axis=-1).mean()
    assert polarisation(res) > polarisation(res_loose) + 0.1



def test_topological_rule_with_every_fish_picked_is_the_metric_rule():
    pos, fwd, P = school()
    n = pos.shape[1]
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
    cos_fov, see_all = np.full(pos.shape[1], -1.0), np.ones(pos.shape[1], bool)
    picked, _ = k_nearest(pos, 3)
    far = picked.copy()
    far[:, 2] = -1  # forget the third nearest: the result must change
    a = social_topological(pos, fwd, P, cos_fov, see_all, picked)
    b = social_topological(pos, fwd, P, cos_fov, see_all, far)
    assert not np.allclose(a, b)


def test_social_direction_blocks_give_the_same_answer(monkeypatch):
    rng = np.random.default_rng(5)
    n = 300
    pos = np.ascontiguousarray(rng.normal(0, 0.1, (n, 3)).T)
    fwd = np.ascontiguousarray(rng.normal(size=(n, 3)).T)
    fwd /= np.linalg.norm(fwd, axis=0, keepdims=True)
    P, cos_half, see_all = _school_params(n)
    whole = behaviours.social_direction(pos, fwd, P, cos_half, see_all, block=n)
    assert np.abs(whole).max() > 0.5
    for block in (1, 7, 128):
        got = behaviours.social_direction(pos, fwd, P, cos_half, see_all, block=block)
        np.testing.assert_allclose(got, whole, atol=1e-12)
    assert n > behaviours.GRID_ABOVE  # separation came from grid pairs: same as dense
    near = 2 * P.schooling.min_distance * P.fin.body_length
    assert np.count_nonzero(behaviours._away(pos, fwd, P, cos_half, see_all, near).any(0)) > 20
    monkeypatch.setattr(behaviours, "GRID_ABOVE", 10 ** 9)
    dense = behaviours.social_direction(pos, fwd, P, cos_half, see_all)
    np.testing.assert_allclose(dense, whole, atol=1e-12)
    # Against the direct sums for one fish: sum_j w_ij (p_j - p_i) over the fish it sees,
    # written with rows (n, 3).
    pos, fwd, i = pos.T, fwd.T, 0
    rel = pos - pos[i]
    d = np.linalg.norm(rel, axis=1)
    d[i] = np.inf
    seen = (d < P.schooling.neighbour_range[i]) & (see_all[i] | (rel @ fwd[i] / d > cos_half[i]))
    assert seen.sum() > 5
    centre = rel[seen].mean(axis=0)
    heading = fwd[seen].mean(axis=0)
    close = seen & (d < 2 * P.schooling.min_distance[i] * P.fin.body_length[i])
    away = -(rel[close] / d[close, None] ** 2).sum(axis=0)
    unit = behaviours.unit
    expect = (P.schooling.separation[i] * unit(away) + P.schooling.alignment[i] * unit(heading)
              + P.schooling.attraction[i] * unit(centre))
    np.testing.assert_allclose(whole[:, i], expect, atol=1e-12)


def _school_params(n):
    fp = load_preset("neon_tetra")
    from lifefish_addon.core import rng
    P = per_fish([fp] * n, rng.fish_keys(0, np.arange(n)))
    cos_half = np.cos(P.senses.fov / 2)  # radians in the run context
    return P, cos_half, P.senses.fov >= np.radians(360)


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
    moved, pushed = behaviours.separate(np.ascontiguousarray(pos.T), md)
    moved = moved.T  # against the reference's rows
    ref, ref_pushed = _dense_separate(pos, md)
    assert ref_pushed.sum() > 10 and pushed[0] and pushed[1]
    np.testing.assert_array_equal(pushed, ref_pushed)
    np.testing.assert_allclose(moved, ref, atol=1e-12)


def test_with_velocities_the_fish_that_swam_in_takes_the_minimum_distance_push():
    """C6b on the minimum distance: fish 0 swims at 0.1 m/s into still fish 1; it is
    pushed back by almost the whole deficit (the still fish by the floor share)."""
    pos = np.array([[0.0, 0.015], [0.0, 0.0], [0.0, 0.0]])  # 1.5 cm apart along x
    md = np.full(2, 0.02)
    vel = np.array([[0.1, 0.0], [0.0, 0.0], [0.0, 0.0]])
    moved, pushed = behaviours.separate(pos, md, vel)
    assert pushed.all()
    back, aside = pos[0, 0] - moved[0, 0], moved[0, 1] - pos[0, 1]
    assert back + aside == pytest.approx(0.005)  # the deficit, all of it (one pair)
    assert back > 0.9 * 0.005 and aside < 0.1 * 0.005
    half, _ = behaviours.separate(pos, md)
    np.testing.assert_allclose(pos[0, 0] - half[0, 0], 0.0025)
