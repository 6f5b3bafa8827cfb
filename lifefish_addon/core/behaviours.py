"""Behaviours beyond the paper, as pure array functions the simulation loop calls.

They bias the two-stage core (force direction, module selection); they never replace
it. They run only when schooling is on. Neighbours are all pairs (every fish in range
counts, as the model says), computed with matrix products in blocks; overlapping pairs
of a big school are found on a grid (``neighbours.close_pairs``). Arrays are (3, n)
columns, one per fish (the simulation's layout), and per-fish (n,) values.
"""

from __future__ import annotations

import numpy as np

from .collision import closing_share
from .neighbours import close_pairs
from .traits import Traits

# Above these school sizes close pairs come from a grid rather than from all pairs:
# for the separation steering (inside the blocked neighbour sums) and for the hard
# minimum distance (pairs only, no matrices). Measured crossovers on the bench machine.
GRID_ABOVE = 256
SEPARATE_GRID_ABOVE = 64


def unit(v: np.ndarray, axis: int = 0) -> np.ndarray:
    """Vectors along ``axis`` of v (columns by default) scaled to length 1 (zero stays
    zero)."""
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    return v / np.maximum(n, 1e-12)


def social_direction(pos: np.ndarray, fwd: np.ndarray, P: Traits, cos_half_fov: np.ndarray,
                     see_all: np.ndarray, block: int = 512) -> np.ndarray:
    """Separation + alignment + attraction from the neighbours each fish sees (3, n).

    All pairs, ``block`` fish at a time against the whole school: distances and view
    angles come from matrix products (|p_j - p_i|^2 = |p_i|^2 + |p_j|^2 - 2 p_i.p_j),
    so the (n, n, 3) differences are never built and memory stays O(block * n).
    """
    n = pos.shape[1]
    out = np.zeros_like(pos)
    sq = np.einsum("ij,ij->j", pos, pos)
    own = np.einsum("ij,ij->j", pos, fwd)  # p_i . f_i
    near_close = 2.0 * P.schooling.min_distance * P.fin.body_length
    sparse = n > GRID_ABOVE  # separation from the few close pairs, found on a grid
    if sparse:
        out += P.schooling.separation * unit(_away(pos, fwd, P, cos_half_fov, see_all,
                                                   near_close))
    for a in range(0, n, block):
        b = min(n, a + block)
        p_i, rows = pos[:, a:b], np.arange(b - a)
        d = p_i.T @ pos  # becomes the distance matrix, in place
        d *= -2.0
        d += sq[a:b, None]
        d += sq[None, :]
        np.maximum(d, 1e-24, out=d)
        np.sqrt(d, out=d)
        d[rows, a + rows] = np.inf
        ahead = fwd[:, a:b].T @ pos  # becomes the cosine of the angle off the heading
        ahead -= own[a:b, None]
        ahead /= d
        seen = ahead > cos_half_fov[a:b, None]
        seen |= see_all[a:b, None]
        seen &= d < P.schooling.neighbour_range[a:b, None]
        count = np.count_nonzero(seen, axis=1)
        has = count > 0
        if not has.any():
            continue
        inv = 1.0 / np.maximum(count, 1)
        w = seen.astype(np.float64)
        # sum_j w_ij (p_j - p_i) / count and the mean heading, as products with the school.
        centre = (pos @ w.T) * inv - has * p_i
        heading = (fwd @ w.T) * inv
        part = (P.schooling.alignment[a:b] * unit(heading) * has
                + P.schooling.attraction[a:b] * unit(centre) * has)
        if not sparse:
            c = seen & (d < near_close[a:b, None])
            c = np.divide(c, d * d, out=np.zeros_like(d), where=c)
            away = -(pos @ c.T - c.sum(axis=1) * p_i)  # -sum_j c_ij (p_j - p_i)
            part += P.schooling.separation[a:b] * unit(away)
        out[:, a:b] += part
    return out


def social_topological(pos: np.ndarray, fwd: np.ndarray, P: Traits, cos_half_fov: np.ndarray,
                       see_all: np.ndarray, picked: np.ndarray) -> np.ndarray:
    """``social_direction`` over each fish's k nearest only (topological rule), (3, n).

    ``picked`` (n, k) are the neighbours' indices, -1 padded (``neighbours.k_nearest``);
    of them count those within range and in view, as the metric rule does: O(n k).
    """
    valid = picked >= 0
    j = np.where(valid, picked, 0)
    rel = pos.take(j, 1) - pos[:, :, None]  # p_j - p_i, (3, n, k)
    d = np.sqrt(np.maximum(np.einsum("cnk,cnk->nk", rel, rel), 1e-24))
    seen = valid & (d < P.schooling.neighbour_range[:, None])
    seen &= see_all[:, None] | (np.einsum("cnk,cn->nk", rel, fwd) / d > cos_half_fov[:, None])
    count = np.count_nonzero(seen, axis=1)
    has = count > 0
    w = seen / np.maximum(count, 1)[:, None]
    centre = np.einsum("nk,cnk->cn", w, rel)
    heading = np.einsum("nk,cnk->cn", w, fwd.take(j, 1))
    near_close = 2.0 * P.schooling.min_distance * P.fin.body_length
    c = (seen & (d < near_close[:, None])) / (d * d)
    away = -np.einsum("nk,cnk->cn", c, rel)
    return (P.schooling.separation * unit(away)
            + P.schooling.alignment * unit(heading) * has
            + P.schooling.attraction * unit(centre) * has)


def _away(pos, fwd, P, cos_half_fov, see_all, near_close) -> np.ndarray:
    """-sum_j (p_j - p_i) / d_ij^2 over the seen neighbours closer than ``near_close``."""
    n = pos.shape[1]
    i, j = close_pairs(pos, float(near_close.max()))
    rel = pos.take(j, 1) - pos.take(i, 1)
    d = np.sqrt(np.maximum(np.einsum("ij,ij->j", rel, rel), 1e-24))
    ok = (d < near_close[i]) & (d < P.schooling.neighbour_range[i]) & (
        see_all[i] | (np.einsum("ij,ij->j", rel, fwd.take(i, 1)) / d > cos_half_fov[i]))
    i, rel, d = i[ok], rel.compress(ok, 1), d[ok]
    wgt = -1.0 / (d * d)
    return np.stack([np.bincount(i, weights=wgt * rel[k], minlength=n) for k in range(3)])


def separate(pos: np.ndarray, min_dist: np.ndarray, vel: np.ndarray | None = None,
             most: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Push apart every pair closer than the larger of their minimum distances: half
    the deficit each, or with ``vel`` (3, n) shared by who closed the gap (C6b, as the
    bodies' push: the fish that swam in is pushed back). ``most`` (n,): the longest push
    a fish takes in one call (the rest waits for the next step; the bodies' own
    constraint, C6, is not limited).

    Returns the new positions (3, n) and, per fish, whether it was pushed.
    """
    n = pos.shape[1]
    if n > SEPARATE_GRID_ABOVE:
        i, j = close_pairs(pos, float(min_dist.max()))
    else:
        i, j = (a.ravel() for a in np.nonzero(~np.eye(n, dtype=bool)))
    rel = pos.take(i, 1) - pos.take(j, 1)  # p_i - p_j
    d = np.linalg.norm(rel, axis=0)
    need = np.maximum(min_dist[i], min_dist[j])
    hit = d < need
    if not hit.any():
        return pos, np.zeros(n, dtype=bool)
    i, j, rel, d = i[hit], j[hit], rel.compress(hit, 1), d[hit]
    deficit = need[hit] - d
    # Coincident fish: separate along a fixed axis so the result stays deterministic.
    dirs = np.where(d > 1e-12, rel / np.maximum(d, 1e-12),
                    np.sign(i - j) * np.array([[0.0], [0.0], [1.0]]))
    # Each fish's share of the deficit, scaled down by its number of overlaps so that
    # pushes don't pile up.
    share = 0.5 if vel is None else closing_share(vel, i, j, dirs)
    k = np.bincount(i, minlength=n)
    push = np.stack([np.bincount(i, weights=share * deficit * dirs[c], minlength=n)
                     for c in range(3)]) / np.sqrt(np.maximum(k, 1))
    if most is not None:
        size = np.sqrt(np.einsum("ij,ij->j", push, push))
        push *= np.minimum(1.0, most / np.maximum(size, 1e-300))
    return pos + push, k > 0

