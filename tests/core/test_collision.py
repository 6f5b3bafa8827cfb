"""Body capsules: segment distances, avoidance steering and the hard constraint.

The core's arrays are (3, n) columns, one per fish; ``cols`` writes a list of rows so."""

import numpy as np
import pytest

from lifefish_addon.core import collision as C
from tests.simulation import tetra_school


def unit_cols(v):
    return v / np.linalg.norm(v, axis=0, keepdims=True)


def cols(rows):
    """Rows (n, 3) as (3, n) columns, C-contiguous as the simulation holds them."""
    return np.ascontiguousarray(np.asarray(rows, float).T)


def school(n, box, seed, thickness=0.3):
    rng = np.random.default_rng(seed)
    pos = cols(rng.uniform(0, box, (n, 3)))
    fwd = unit_cols(cols(rng.normal(size=(n, 3))))
    length = rng.uniform(0.03, 0.06, n)
    return pos, fwd, length, np.full(n, thickness)


def brute_gaps(pos, fwd, length, thickness):
    """Every pair's surface gap by the same segment distance, (n, n) with inf diagonal."""
    n = pos.shape[1]
    a, b, r = C.capsules(pos, fwd, length, thickness)
    i, j = (x.ravel() for x in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    d, _, _ = C.segment_distance(a[:, i], b[:, i], a[:, j], b[:, j])
    g = (d - r[i] - r[j]).reshape(n, n)
    np.fill_diagonal(g, np.inf)
    return g


def test_capsule_spans_the_fish_tip_to_tip():
    pos, fwd, length, th = school(20, 1.0, 0)
    a, b, r = C.capsules(pos, fwd, length, th)
    np.testing.assert_allclose(np.linalg.norm(b - a, axis=0) + 2 * r, length)
    np.testing.assert_allclose((a + b) / 2, pos)
    np.testing.assert_allclose(2 * r, 0.3 * length)


def test_segment_distance_matches_dense_sampling():
    rng = np.random.default_rng(1)
    m = 300
    p1, q1, p2, q2 = (rng.normal(size=(m, 3)) for _ in range(4))
    q1[:30] = p1[:30]  # points
    q2[20:50] = p2[20:50]
    q2[60:90] = p2[60:90] + (q1[60:90] - p1[60:90]) * 0.7  # parallel
    d, c1, c2 = C.segment_distance(*(cols(v) for v in (p1, q1, p2, q2)))
    c1, c2 = c1.T, c2.T  # back to rows, as the dense sampling below has them
    s = np.linspace(0, 1, 301)[:, None]
    dense = np.array([np.linalg.norm((a + s * (b - a))[:, None] - (c + s * (e - c))[None],
                                     axis=2).min()
                      for a, b, c, e in zip(p1, q1, p2, q2)])
    assert np.all(d <= dense + 1e-12)
    np.testing.assert_allclose(d, dense, atol=2e-2)
    np.testing.assert_allclose(np.linalg.norm(c1 - c2, axis=1), d, atol=1e-12)
    # The closest points lie on their segments.
    for c, p, q in ((c1, p1, q1), (c2, p2, q2)):
        along = np.linalg.norm(c - p, axis=1) + np.linalg.norm(q - c, axis=1)
        np.testing.assert_allclose(along, np.linalg.norm(q - p, axis=1), atol=1e-9)


def test_segment_distance_of_crossing_and_skew_segments():
    p1, q1 = np.array([[-1.0, 0, 0]]), np.array([[1.0, 0, 0]])
    p2, q2 = np.array([[0.0, -1, 0.5]]), np.array([[0.0, 1, 0.5]])
    d, c1, c2 = C.segment_distance(*(cols(v) for v in (p1, q1, p2, q2)))
    assert d[0] == pytest.approx(0.5)
    np.testing.assert_allclose(c1[:, 0], [0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(c2[:, 0], [0, 0, 0.5], atol=1e-15)
    d, _, _ = C.segment_distance(cols(p1), cols(q1), cols(p2 - [[0, 0, 0.5]]),
                                 cols(q2 - [[0, 0, 0.5]]))
    assert d[0] == 0.0


def test_grid_finds_exactly_the_intersecting_pairs():
    pos, fwd, length, th = school(500, 0.4, 2)
    i, j, g = C.intersecting(pos, fwd, length, th)
    ref = brute_gaps(pos, fwd, length, th)
    bi, bj = np.nonzero(np.triu(ref < 0))
    assert len(bi) > 50
    assert set(zip(i.tolist(), j.tolist())) == set(zip(bi.tolist(), bj.tolist()))
    np.testing.assert_allclose(np.sort(g), np.sort(ref[bi, bj]), atol=1e-15)


def test_resolve_leaves_no_body_inside_another_and_counts_contacts():
    pos, fwd, length, th = school(400, 0.4, 3)
    ref = brute_gaps(pos, fwd, length, th)
    moved, hits = C.resolve(pos, fwd, length, th, iterations=16)
    assert hits.sum() > 100
    r = 0.5 * th * length
    np.testing.assert_array_equal(hits, (ref < C.SKIN * (r[:, None] + r[None, :])).sum(axis=1))
    assert brute_gaps(moved, fwd, length, th).min() >= 0.0
    untouched = hits == 0
    # Fish without an overlap only move when a chain of pushes reaches them.
    assert np.mean(np.all(moved[:, untouched] == pos[:, untouched], axis=0)) > 0.5
    # Dense chains may end a little inside the skin gap (never inside a body): a second
    # resolve only touches them up, by less than the skin gap.
    again, _ = C.resolve(moved, fwd, length, th)
    assert np.abs(again - moved).max() < C.SKIN * 2 * r.max()


def test_resolve_pair_exactly_and_deterministically():
    length, th = np.full(2, 0.05), np.full(2, 0.3)
    r = 0.5 * 0.3 * 0.05
    fwd = cols([[1.0, 0, 0], [1.0, 0, 0]])
    pos = cols([[0.0, 0, 0], [0.0, 0.01, 0]])  # side by side, 1 cm apart
    moved, hits = C.resolve(pos, fwd, length, th)
    np.testing.assert_array_equal(hits, [1, 1])
    gap = moved[1, 1] - moved[1, 0] - 2 * r
    assert gap == pytest.approx(C.SKIN * 2 * r)
    np.testing.assert_allclose(moved.mean(axis=1), pos.mean(axis=1), atol=1e-15)
    same = cols([[0.0, 0, 0], [0.0, 0, 0]])  # coincident: a fixed sideways axis
    m1, _ = C.resolve(same, fwd, length, th)
    m2, _ = C.resolve(same.copy(), fwd, length, th)
    np.testing.assert_array_equal(m1, m2)
    assert abs(m1[1, 0] - m1[1, 1]) == pytest.approx(2 * r * (1 + C.SKIN))
    assert m1[2, 0] == m1[2, 1] == 0.0  # beside, not above


def test_zero_thickness_is_no_body():
    pos, fwd, length, _ = school(100, 0.1, 4)
    zero = np.zeros(100)
    moved, hits = C.resolve(pos, fwd, length, zero)
    assert moved is pos and hits.sum() == 0
    d, w = C.avoidance(pos, fwd, np.full(100, 0.1), length, zero, np.full(100, 0.1),
                       np.ones(100), np.zeros(100))
    assert np.all(w == 0) and np.array_equal(d, fwd)


def two_fish(other, other_fwd=(1.0, 0, 0), speeds=(0.1, 0.0), gain=1.0, reach=0.1):
    pos = cols([[0.0, 0, 0], other])
    fwd = cols([[1.0, 0, 0], other_fwd])
    length, th = np.full(2, 0.05), np.full(2, 0.3)
    return C.avoidance(pos, fwd, np.array(speeds, float), length, th, np.full(2, reach),
                       np.full(2, gain), np.zeros(2))


def test_a_body_ahead_to_the_left_is_passed_on_the_right():
    d, w = two_fish((0.08, 0.01, 0.0), other_fwd=(0.0, 1.0, 0.0))
    assert 0 < w[0] <= 1 and d[1, 0] < -0.05 and d[0, 0] > 0  # right (-y), still forward
    np.testing.assert_allclose(np.linalg.norm(d, axis=0), 1.0)
    assert w[1] == 0  # the other fish does not move: nothing closes on it from ahead


def test_a_body_ahead_and_above_is_passed_below_closer_is_more_urgent():
    d_far, w_far = two_fish((0.10, 0.0, 0.004))
    d_near, w_near = two_fish((0.07, 0.0, 0.004))
    assert d_far[2, 0] < 0 and d_near[2, 0] < d_far[2, 0]
    assert 0 < w_far[0] < w_near[0]


def test_bodies_behind_beyond_reach_or_receding_are_ignored():
    for other, speeds in (((-0.08, 0.0, 0.0), (0.1, 0.0)),  # behind
                          ((0.30, 0.0, 0.0), (0.1, 0.0)),  # beyond reach
                          ((0.08, 0.0, 0.0), (0.1, 0.3))):  # ahead, swimming away faster
        d, w = two_fish(other, speeds=speeds)
        assert w[0] == 0 and np.array_equal(d[:, 0], [1.0, 0, 0])
    _, w = two_fish((0.08, 0.01, 0.0), gain=0.0)
    assert w[0] == 0


def test_head_on_fish_turn_to_opposite_sides_and_pass():
    d, w = two_fish((0.09, 0.0, 0.0), other_fwd=(-1.0, 0, 0), speeds=(0.1, 0.1))
    assert w[0] > 0 and w[1] > 0
    assert d[1, 0] * d[1, 1] < 0  # both turn to their own right: opposite world sides
    assert d[1, 0] < 0 and abs(d[2, 0]) < 1e-12  # beside, not above


def test_freer_side_between_bodies_left_and_right():
    pos = cols([[0.0, 0, 0], [0.08, 0.012, 0], [0.08, -0.012, 0], [0.08, -0.03, 0]])
    fwd = cols(np.tile([1.0, 0, 0], (4, 1)))
    n = 4
    d, w = C.avoidance(pos, fwd, np.array([0.1, 0, 0, 0]), np.full(n, 0.05),
                       np.full(n, 0.3), np.full(n, 0.1), np.ones(n), np.zeros(n))
    assert w[0] > 0 and d[1, 0] > 0  # two bodies to the right, one to the left: go left


def test_avoidance_is_deterministic_and_order_independent():
    pos, fwd, length, th = school(300, 0.3, 5)
    speed = np.linspace(0.0, 0.2, 300)
    args = (speed, length, th, np.full(300, 0.1), np.ones(300), np.full(300, 0.2))
    d, w = C.avoidance(pos, fwd, *args)
    assert (w > 0).sum() > 50
    d2, w2 = C.avoidance(pos.copy(), fwd.copy(), *args)
    np.testing.assert_array_equal(d, d2)
    np.testing.assert_array_equal(w, w2)
    perm = np.random.default_rng(0).permutation(300)
    dp, wp = C.avoidance(pos[:, perm], fwd[:, perm], *(a[perm] for a in args))
    np.testing.assert_allclose(dp, d[:, perm], atol=1e-12)
    np.testing.assert_allclose(wp, w[perm], atol=1e-12)


def test_every_preset_to_ship_has_a_body_and_avoids_others():
    from tools import make_presets

    for name, fp in make_presets.PRESETS.items():
        assert 0.15 <= fp.collision.thickness <= 0.4, name
        assert fp.collision.avoidance > 0 and fp.collision.avoid_reach > 0, name
        schooling = fp.schooling.alignment + fp.schooling.attraction > 0
        assert fp.schooling.topological_k == (7 if schooling else 0), name


def test_resolve_with_a_verlet_pair_list_is_the_same_while_valid():
    pos, fwd, length, th = school(300, 0.4, 8)
    skin = 0.02
    pairs = C.pair_list(pos, skin, length)
    moved = pos + np.random.default_rng(1).uniform(-1, 1, pos.shape) * 0.004  # < skin/2
    assert not C.list_stale(moved, pos, skin)
    a, ha = C.resolve(moved, fwd, length, th, pairs=pairs)
    b, hb = C.resolve(moved, fwd, length, th)
    assert ha.sum() > 20
    np.testing.assert_array_equal(ha, hb)
    np.testing.assert_allclose(a, b, atol=1e-15)
    assert C.list_stale(pos + [[0.0], [0.0], [0.011]], pos, skin)


def test_small_schools_find_the_same_pairs_without_the_grid():
    from lifefish_addon.core.neighbours import close_pairs

    for n in (2, 30, C.GRID_ABOVE):
        pos, *_ = school(n, 0.2, n)
        i, j = C.near_pairs(pos, 0.08)
        gi, gj = close_pairs(pos, 0.08)
        assert set(zip(i.tolist(), j.tolist())) == set(zip(gi.tolist(), gj.tolist()))


def test_resolve_inside_a_box_keeps_fish_in_and_apart():
    rng = np.random.default_rng(9)
    n = 40
    pos = cols(rng.uniform(-0.12, 0.12, (n, 3)))
    pos[2] = rng.uniform(-0.01, 0.01, n)  # crowded against a floor and a ceiling
    fwd = unit_cols(cols(np.column_stack([rng.normal(size=(n, 2)), np.zeros(n)])))
    length, th = np.full(n, 0.05), np.full(n, 0.25)

    def inside(p):
        return np.vstack([p[:2], np.clip(p[2], -0.02, 0.02)])

    moved, hits = C.resolve(pos, fwd, length, th, iterations=40, inside=inside)
    assert hits.sum() > 10
    assert np.all(np.abs(moved[2]) <= 0.02)
    assert brute_gaps(moved, fwd, length, th).min() >= 0.0
    free, _ = C.resolve(pos, fwd, length, th, iterations=40)
    assert np.abs(free[2]).max() > 0.02  # without the box some are pushed out of it


def test_avoidance_over_all_pairs_given_is_the_grid_search():
    pos, fwd, _ = tetra_school(n=40, seed=2)
    n = pos.shape[1]
    L, th = np.full(n, 0.03), np.full(n, 0.2)
    args = (pos, fwd, np.full(n, 0.1), L, th, np.full(n, 0.06), np.ones(n), np.zeros(n))
    i, j = np.nonzero(~np.eye(n, dtype=bool))
    d0, w0 = C.avoidance(*args)
    d1, w1 = C.avoidance(*args, pairs=(i, j))
    assert (w0 > 0).sum() >= 5
    np.testing.assert_allclose(w1, w0, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(d1, d0, rtol=1e-9, atol=1e-12)


def test_a_pair_closer_than_the_skin_is_pushed_by_what_it_closed_only():
    """C6: the skin is the contact. Side by side at 0.9 of the skin gap, the pair moves
    apart by the tenth it lacks (no jump to the skin from a touch); a pair just outside
    the skin is not moved at all."""
    length, th = np.full(2, 0.05), np.full(2, 0.3)
    r = 0.5 * 0.3 * 0.05
    fwd = cols([[1.0, 0, 0], [1.0, 0, 0]])
    skin_gap = C.SKIN * 2 * r
    pos = cols([[0.0, 0, 0], [0.0, 2 * r + 0.9 * skin_gap, 0]])
    moved, hits = C.resolve(pos, fwd, length, th)
    np.testing.assert_array_equal(hits, [1, 1])
    np.testing.assert_allclose(moved[1, 1] - moved[1, 0], 2 * r + skin_gap, rtol=1e-12)
    np.testing.assert_allclose(np.abs(moved - pos).max(), 0.05 * skin_gap, rtol=1e-9)
    apart = cols([[0.0, 0, 0], [0.0, 2 * r + 1.01 * skin_gap, 0]])
    same, none = C.resolve(apart, fwd, length, th)
    assert same is apart and none.sum() == 0


def test_end_on_pairs_within_the_skin_are_found():
    """Two fish nose to tail, their tips closer than the skin: the centres are farther
    apart than half the lengths summed, and the pair is still pushed (``_reach``)."""
    length, th = np.full(2, 0.05), np.full(2, 0.3)
    r = 0.5 * 0.3 * 0.05
    fwd = cols([[1.0, 0, 0], [1.0, 0, 0]])
    pos = cols([[0.0, 0, 0], [0.05 + 0.5 * C.SKIN * 2 * r, 0, 0]])
    moved, hits = C.resolve(pos, fwd, length, th)
    np.testing.assert_array_equal(hits, [1, 1])
    np.testing.assert_allclose(moved[0, 1] - moved[0, 0], 0.05 + C.SKIN * 2 * r, rtol=1e-12)


def test_movers_take_the_push():
    """After C7's turns the fish that turned takes the whole push; both: half each."""
    length, th = np.full(2, 0.05), np.full(2, 0.3)
    r = 0.5 * 0.3 * 0.05
    fwd = cols([[1.0, 0, 0], [1.0, 0, 0]])
    pos = cols([[0.0, 0, 0], [0.0, 2 * r, 0]])
    moved, _ = C.resolve(pos, fwd, length, th, movers=np.array([False, True]))
    np.testing.assert_array_equal(moved[:, 0], pos[:, 0])
    np.testing.assert_allclose(moved[1, 1] - pos[1, 1], C.SKIN * 2 * r, rtol=1e-12)
    both, _ = C.resolve(pos, fwd, length, th, movers=np.array([True, True]))
    np.testing.assert_allclose(both.mean(axis=1), pos.mean(axis=1), atol=1e-15)


def test_a_body_moving_with_the_fish_is_not_avoided_closing_is_faster_than_rounding():
    """C3: a fish following one just ahead at its speed (the two move together, as a
    pair C6 holds at the skin does) does not steer past it, whichever way the rounding
    of their speeds falls; a fish clearly gaining on it does."""
    ahead = (0.07, 0.0, 0.004)
    for gain in (1e-15, 0.0, -1e-15):
        _, w = two_fish(ahead, speeds=(0.1, 0.1 - gain))
        assert w[0] == 0.0, gain
    _, w = two_fish(ahead, speeds=(0.1, 0.05))
    assert w[0] > 0.0
