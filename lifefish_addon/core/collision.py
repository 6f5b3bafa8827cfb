"""Beyond the paper: fish bodies as capsules that others steer around and never enter.

Arrays are (3, n) columns of the whole school, one per fish (the simulation's layout,
as ``state.School`` holds them; (3, m) per pair), and per-fish (n,) values; pairs come
from the grid (``neighbours.close_pairs``; all pairs below 65 fish, where that is
cheaper), so the cost grows with the school, not its square. The equations:

- C1, the body: a capsule around the axis segment a..b, a, b = p -+ h f, radius
  r = tau L / 2 (tau the thickness in body lengths), h = L / 2 - r: tip to tip it is
  the fish's own length L.
- C2, the gap between two bodies: g_ij = |c_i - c_j| - r_i - r_j, with c_i, c_j the
  closest points of the two axis segments; g < 0 means the bodies intersect.
- C3, a body is avoided when it is ahead (c_j - p_i in the forward cone cos_view),
  closer than the reach, and the relative motion v_i - v_j closes the gap
  ((c_i - c_j) . (v_i - v_j) < -CLOSING_TOL |c_i - c_j| (u_i + u_j), faster than
  rounding: a pair C6 holds at the skin moves together), or when it already touches.
- C4, the side to pass on: s_ij, the part of c_i - c_j perpendicular to the relative
  motion (beside, above or below, whichever the body is not on); on a dead-centre
  course the fish keeps right of it (both fish of a head-on pair do, so they pass).
- C5, urgency w_ij = (1 - g_ij / reach_i)^2 in [0, 1]; the steering is
  D_i = unit(f_i + sum_j w_ij s_ij) (toward the freer side: bodies on both sides
  cancel), with weight min(1, gain_i max_j w_ij).
- C6, the hard constraint, like the tank's: each pair closer than the skin gap
  SKIN (r_i + r_j) is pushed apart along c_i - c_j, half each, to that gap. The skin is
  the contact (a resolved pair touches neither at the next step nor in the output
  frames interpolated between two steps), so a pair is pushed only by what it closed
  in the step; a fish in several contacts moves by the sum, and the pass repeats until
  no pair is closer (at most ``iterations`` passes).
- C6b, with C7 on (``slip.py``): the push is shared by who closed the gap (the
  fish's velocities along c_i - c_j, ``closing_share``), so that a fish swimming into a
  slower one is pushed back rather than pushing it aside, and the skin is
  ``slip.SKIN``; after C7's turns the turned fish take the push (``movers``).

Equation codes (R, C, H): docs/MODEL.md#equation-codes.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .neighbours import close_pairs

try:  # np.einsum without its Python wrapper, which only passes the call on to it
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # numpy 1.x
    from numpy.core.multiarray import c_einsum as _einsum

# Columns are gathered with ``take`` and ``compress`` along axis 1, several times faster
# than ``a[:, i]`` and ``a[:, mask]`` (measured; the same values).
_EPS = 1e-12
_UP = np.array([0.0, 0.0, 1.0])
_X = np.array([1.0, 0.0, 0.0])
SKIN = 0.3  # gap left between pushed-apart bodies, as a share of r_i + r_j (C6); it
# also covers the output frames interpolated between two resolved steps
CLOSING_TOL = 1e-9  # share of the pair's speeds above which it closes (C3): below, it moves
# together (a pair C6 holds at the skin), and the sign of its closing speed is rounding
TOUCH = 1e-6  # a pair within this share of r_i + r_j of the skin gap is at it (C6): a
# resolved pair, at the gap up to rounding, is not pushed again
SHARE_FLOOR = 0.1  # share of the mean speed that splits a push when neither fish
# closes the gap (C6b)
GRID_ABOVE = 64  # smaller schools find candidate pairs from all pairs, not the grid


def _unit(v: np.ndarray) -> np.ndarray:
    """Columns of v (3, m) at length 1 (zero columns stay zero)."""
    return v / np.maximum(np.sqrt(_einsum("ij,ij->j", v, v)), _EPS)


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Column by column dot products (m,) of u and v (3, m)."""
    return _einsum("ij,ij->j", u, v)


def capsules(pos: np.ndarray, fwd: np.ndarray, length: np.ndarray, thickness: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tail end a (3, n), head end b (3, n) of each body axis and its radius r (n,) (C1).

    ``fwd`` are unit forward axes (3, n), ``thickness`` the diameter in body lengths.
    """
    h, r = _half_axes(fwd, length, thickness)
    return pos - h, pos + h, r


def _half_axes(fwd: np.ndarray, length: np.ndarray, thickness: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """The half axes h f (3, n) and radii r (n,) of the capsules (C1)."""
    r = 0.5 * np.asarray(thickness, float) * length
    return (0.5 * np.asarray(length, float) - r) * fwd, r


def segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest distance (m,) and points c1, c2 (3, m) of segments p1..q1 and p2..q2.

    The closest points are p1 + s d1 and p2 + t d2 with s, t in [0, 1]: s from the
    unclamped normal equations, t from s, then each clamped to the segment and the
    other recomputed. Points (zero-length segments) and parallel segments included.
    """
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, b = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2)
    c, f = _dot(d1, r), _dot(d2, r)
    points = bool((np.minimum(a, e) <= _EPS).any())  # bodies are segments: the
    a_, e_ = a, e  # where()s of points only where there are any
    if points:
        pt1, pt2 = a <= _EPS, e <= _EPS
        a_, e_ = np.where(pt1, 1.0, a), np.where(pt2, 1.0, e)
    ae = a * e
    denom = ae - b * b
    par = denom <= _EPS * np.maximum(ae, _EPS)  # parallel: any s, take 0
    if par.any():
        s = np.where(par, 0.0, np.clip((b * f - c * e) / np.where(par, 1.0, denom), 0.0, 1.0))
    else:
        s = np.clip((b * f - c * e) / denom, 0.0, 1.0)
    if points:
        s = np.where(pt1, 0.0, np.where(pt2, np.clip(-c / a_, 0.0, 1.0), s))
        t = np.where(pt2, 0.0, (b * s + f) / e_)
    else:
        t = (b * s + f) / e_
    low, high = t < 0.0, t > 1.0
    t = np.clip(t, 0.0, 1.0)
    s_low, s_high = np.clip(-c / a_, 0.0, 1.0), np.clip((b - c) / a_, 0.0, 1.0)
    s = np.where(low, s_low, np.where(high, s_high, s))
    if points:
        s = np.where(pt1, 0.0, s)
    c1 = p1 + s * d1
    c2 = p2 + t * d2
    diff = c1 - c2
    return np.sqrt(_dot(diff, diff)), c1, c2


def gaps(a: np.ndarray, b: np.ndarray, r: np.ndarray, i: np.ndarray, j: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Surface gap g (m,) and closest axis points c_i, c_j (3, m) of the pairs (C2)."""
    d, ci, cj = segment_distance(a.take(i, 1), b.take(i, 1), a.take(j, 1), b.take(j, 1))
    return d - r[i] - r[j], ci, cj


def near_pairs(pos: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Ordered pairs (i, j), i != j, closer than ``radius``: the grid for big schools
    (``neighbours.close_pairs``), all pairs for small ones (the same set)."""
    n = pos.shape[1]
    if n > GRID_ABOVE:
        return close_pairs(pos, radius)
    rel = pos[:, None, :] - pos[:, :, None]  # rel[:, i, j] = p_j - p_i
    d2 = np.einsum("kij,kij->ij", rel, rel)
    np.fill_diagonal(d2, np.inf)
    i, j = np.nonzero(d2 < radius * radius)
    return i, j


def _perpendicular(u: np.ndarray) -> np.ndarray:
    """A unit vector (3, m) perpendicular to unit columns u: horizontal where possible."""
    side = np.cross(u, _UP, axisa=0, axisc=0)
    flat = _dot(side, side) < 1e-12
    side[:, flat] = np.cross(u[:, flat], _X, axisa=0, axisc=0)
    return _unit(side)


def avoidance(pos: np.ndarray, fwd: np.ndarray, speed: np.ndarray, length: np.ndarray,
              thickness: np.ndarray, reach: np.ndarray, gain: np.ndarray,
              cos_view: np.ndarray, pairs: tuple[np.ndarray, np.ndarray] | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Steering past the bodies ahead: a world heading (3, n) and a weight (n,) (C3-C5).

    ``reach`` (n,) is the surface-to-surface range in metres (the caller caps it by
    the view range), ``gain`` the avoidance weight, ``cos_view`` (n,) the cosine of the
    half-angle of the cone ahead in which bodies count (0: the front half). Fish with
    nothing to avoid get their own forward axis and weight 0. ``pairs`` (ordered i, j)
    are the bodies each fish watches, e.g. its k nearest; None: all within reach (grid).
    """
    n = pos.shape[1]
    direction, weight = np.array(fwd, dtype=float), np.zeros(n)
    live = (gain > 0) & (reach > 0) & (thickness > 0)
    if n < 2 or not live.any():
        return direction, weight
    i, j = near_pairs(pos, float(reach[live].max() + length.max())) if pairs is None \
        else pairs
    if not (live.all() and np.all(thickness > 0)):  # else every pair is kept
        keep = live[i] & (thickness[j] > 0)
        i, j = i[keep], j[keep]
    a, b, r = capsules(pos, fwd, length, thickness)
    i, j = _maybe_ahead(pos, fwd, i, j, 0.5 * length - r, cos_view, r, reach)
    g, ci, cj = gaps(a, b, r, i, j)
    fwd_i = fwd.take(i, 1)
    to_j = cj - pos.take(i, 1)
    ahead = _dot(to_j, fwd_i) > cos_view[i] * np.sqrt(_dot(to_j, to_j))
    vel = speed * fwd
    rel = vel.take(i, 1) - vel.take(j, 1)
    e = ci - cj
    # closing faster than rounding: a pair held at the skin by C6 moves together, and
    # the sign of its closing speed is noise
    both = speed.take(i) + speed.take(j)
    closing = -_dot(e, rel) > CLOSING_TOL * np.sqrt(_dot(e, e)) * both
    seen = ahead & (g < reach[i]) & (closing | (g <= 0.0))
    i, j, g, e, rel = i[seen], j[seen], g[seen], e.compress(seen, 1), rel.compress(seen, 1)
    if len(i) == 0:
        return direction, weight
    moving = _dot(rel, rel) > _EPS
    u = np.where(moving, _unit(rel), fwd_i.compress(seen, 1))
    side = e - _dot(e, u) * u
    dead_centre = _dot(side, side) < (1e-6 * length[i]) ** 2
    side = _unit(side)
    if dead_centre.any():
        side[:, dead_centre] = _perpendicular(u[:, dead_centre])
    w = (1.0 - np.clip(g / reach[i], 0.0, 1.0)) ** 2
    push = np.stack([np.bincount(i, weights=w * side[k], minlength=n) for k in range(3)])
    urgent = np.zeros(n)
    np.maximum.at(urgent, i, w)
    turned = _unit(fwd + push)
    ok = _dot(turned, turned) > 0.5  # push exactly against forward: keep the heading
    direction[:, ok] = turned[:, ok]
    weight = np.minimum(1.0, gain * urgent) * ok
    return direction, weight


def _maybe_ahead(pos: np.ndarray, fwd: np.ndarray, i: np.ndarray, j: np.ndarray,
                 half_axis: np.ndarray, cos_view: np.ndarray, r: np.ndarray,
                 reach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pairs whose body j can be ahead of fish i and within its reach (C3), from
    the centres only.

    Any axis point c_j lies within h_j of p_j, so (c_j - p_i) . f_i > cos |c_j - p_i|
    needs (p_j - p_i) . f_i > cos |p_j - p_i| - h_j (1 + cos); and the gap (C2) is at
    least |p_j - p_i| - |h_i| - r_i - |h_j| - r_j, so g < reach_i needs the centres
    closer than reach_i + |h_i| + r_i + |h_j| + r_j. The pairs failing either are
    dropped before the (costlier) closest points.
    """
    fwd_i = fwd.take(i, 1)
    rel = pos.take(j, 1) - pos.take(i, 1)
    c = cos_view[i]
    d = np.sqrt(_dot(rel, rel))
    bound = c * d - half_axis[j] * (1.0 + c) - 1e-12
    ball = np.abs(half_axis) + r
    keep = (_dot(rel, fwd_i) > bound) & (d < (reach[i] + ball[i] + ball[j]) * (1.0 + 1e-9))
    return i[keep], j[keep]


def resolve(pos: np.ndarray, fwd: np.ndarray, length: np.ndarray, thickness: np.ndarray,
            iterations: int = 8, pairs: tuple[np.ndarray, np.ndarray] | None = None,
            inside: Callable[[np.ndarray], np.ndarray] | None = None,
            vel: np.ndarray | None = None, skin: float = SKIN,
            movers: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Push bodies closer than the skin apart (C6): new positions (3, n), contacts per
    fish (n,).

    The count is each fish's number of bodies closer than the skin before the push (the
    uses of the constraint); ``iterations`` passes resolve chains of overlaps. Positions
    without an overlap are returned unchanged (the same array when there is none).
    ``pairs`` (i < j), e.g. from ``pair_list``, replace the grid search while valid;
    only pairs whose centres are closer than half their lengths summed plus the skin
    gap (``_reach``) are measured.
    ``inside`` maps positions (3, n) back into the tank after every pass (the tank's
    containment), so that a push never leaves a fish outside it. ``vel`` (3, n), the
    fish's velocities, shares each push by who closed the gap (C6b); None: half each.
    ``skin`` is the gap kept, as a share of r_i + r_j; ``movers`` (n,) bool, the fish
    that take the push (half each where both or neither are; replaces ``vel``).
    """
    n = pos.shape[1]
    hits = np.zeros(n, dtype=np.int64)
    if n < 2 or not np.any(thickness > 0):
        return pos, hits
    h, r = _half_axes(fwd, length, thickness)
    reach2 = None if pairs is None else _reach(length, r, skin, *pairs) ** 2
    for it in range(iterations):
        i, j = pair_list(pos, 2.0 * skin * float(r.max()), length) if pairs is None else pairs
        rel = pos.take(i, 1) - pos.take(j, 1)
        near = _dot(rel, rel) < (_reach(length, r, skin, i, j) ** 2 if reach2 is None
                                 else reach2)
        if not near.any():
            break
        i, j = i[near], j[near]
        a, b = pos - h, pos + h  # the capsules (C1)
        may = _may_touch(rel.compress(near, 1), fwd, 0.5 * length - r, (1.0 + skin) * r, i, j)
        if not may.any():
            break
        i, j = i[may], j[may]
        g, ci, cj = gaps(a, b, r, i, j)
        deficit = skin * (r[i] + r[j]) - g
        hit = deficit > TOUCH * (r[i] + r[j])
        if not hit.any():
            break
        i, j, e = i[hit], j[hit], ci.compress(hit, 1) - cj.compress(hit, 1)
        deficit = deficit[hit]
        if it == 0:
            hits = np.bincount(i, minlength=n) + np.bincount(j, minlength=n)
        if movers is not None:  # the fish that moved take the push, half each if both
            share = np.where(movers[i] == movers[j], 0.5, movers[i].astype(float))
        else:
            share = 0.5 if vel is None else closing_share(vel, i, j, e)
        pos = pos + _pushes(i, j, deficit, e, fwd, length, n, share)
        if inside is not None:
            pos = inside(pos)
    return pos, hits


def _reach(length: np.ndarray, r: np.ndarray, skin: float, i: np.ndarray, j: np.ndarray
           ) -> np.ndarray:
    """The centre distance (m,) beyond which bodies i, j are farther apart than the skin:
    half their lengths summed (tip to tip, end on) plus the skin gap."""
    return 0.5 * (length[i] + length[j]) + skin * (r[i] + r[j])


def _may_touch(rel: np.ndarray, fwd: np.ndarray, half_axis: np.ndarray, r: np.ndarray,
               i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """The pairs whose bodies can touch (C6), from the centres' offset rel = p_i - p_j.

    Along n = rel / |rel| the axis points lie within |h| |f . n| of their centres, so
    the axes are at least |rel| - |h_i| |f_i . n| - |h_j| |f_j . n| apart; the pairs
    where that is more than r_i + r_j (by far more than rounding) cannot intersect
    and need no closest points. Compared times |rel|, without a division.
    """
    d2 = _dot(rel, rel)
    bound = (d2 - np.abs(half_axis[i] * _dot(fwd.take(i, 1), rel))
             - np.abs(half_axis[j] * _dot(fwd.take(j, 1), rel)))
    return bound <= (1.0 + 1e-6) * (r[i] + r[j]) * np.sqrt(d2) + 1e-15


def pair_list(pos: np.ndarray, skin: float, length: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """Pairs i < j whose centres are closer than max(L) + skin (a Verlet list).

    Valid for ``resolve`` until some fish has moved ``skin / 2`` from where it was
    when the list was made (``list_stale``): the step can then skip the grid.
    """
    i, j = near_pairs(pos, float(length.max()) + float(skin))
    return i[i < j], j[i < j]


def list_stale(pos: np.ndarray, built: np.ndarray, skin: float) -> bool:
    """Whether a pair list made at positions ``built`` (3, n) with ``skin`` is stale."""
    moved = pos - built
    return bool(_dot(moved, moved).max(initial=0.0) > (0.5 * skin) ** 2)


def closing_share(vel: np.ndarray, i: np.ndarray, j: np.ndarray, e: np.ndarray
                  ) -> np.ndarray:
    """C6b: fish i's share (m,) of pair i, j's push, by how fast each closed the gap.

    Along n = unit(c_i - c_j) fish i closes at k_i = max(0, -v_i . n) and j at
    k_j = max(0, v_j . n); i takes (k_i + q) / (k_i + k_j + 2 q), q = SHARE_FLOOR
    (|v_i| + |v_j|) / 2: a fish that swims into a slower one is pushed back rather than
    pushing it aside; two fish that drift together share alike.
    """
    u = _unit(e)
    vi, vj = vel.take(i, 1), vel.take(j, 1)
    ki = np.maximum(-_dot(vi, u), 0.0)
    kj = np.maximum(_dot(vj, u), 0.0)
    q = SHARE_FLOOR * 0.5 * (np.sqrt(_dot(vi, vi)) + np.sqrt(_dot(vj, vj)))
    q = q + _EPS
    return (ki + q) / (ki + kj + 2.0 * q)


def _pushes(i: np.ndarray, j: np.ndarray, deficit: np.ndarray, e: np.ndarray,
            fwd: np.ndarray, length: np.ndarray, n: int, share=0.5) -> np.ndarray:
    """Displacements (3, n): the deficit along e = c_i - c_j, i away from j, fish i
    taking ``share`` (half, or per pair, C6b) and j the rest.

    Crossing axes (e = 0) separate along f_i x f_j, or, when parallel too, along a
    horizontal perpendicular of f_i: deterministic either way. A fish in several
    overlaps moves by the sum of its pushes.
    """
    flat = _dot(e, e) < (1e-9 * length[i]) ** 2
    d = _unit(e)
    if flat.any():  # crossing axes (rare): the fallback directions only then
        fwd_i = fwd.take(i, 1)
        cross = np.cross(fwd_i, fwd.take(j, 1), axis=0)
        parallel = _dot(cross, cross) < 1e-12
        fallback = np.where(parallel, _perpendicular(fwd_i), _unit(cross))
        d = np.where(flat, fallback, d)
    step_i, step_j = share * deficit, (1.0 - share) * deficit
    both = np.concatenate([i, j])
    move = np.concatenate([step_i * d, -step_j * d], axis=1)
    return np.stack([np.bincount(both, weights=move[c], minlength=n) for c in range(3)])


def intersecting(pos: np.ndarray, fwd: np.ndarray, length: np.ndarray,
                 thickness: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs i < j of intersecting bodies and their gaps (< 0), found on the grid."""
    i, j = pair_list(pos, 0.0, length)
    a, b, r = capsules(pos, fwd, length, thickness)
    g, _, _ = gaps(a, b, r, i, j)
    hit = g < 0.0
    return i[hit], j[hit], g[hit]
