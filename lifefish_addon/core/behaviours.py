"""Behaviours beyond the paper, as pure array functions the simulation loop calls.

They bias the two-stage core (force direction, module selection); they never replace
it. Neighbour queries are all-pairs, O(N^2) per step, and run only when schooling is on.
"""

from __future__ import annotations

import numpy as np


def unit(v: np.ndarray) -> np.ndarray:
    """Rows of v scaled to length 1 (zero rows stay zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def social_direction(pos: np.ndarray, fwd: np.ndarray, P: dict, cos_half_fov: np.ndarray,
                     see_all: np.ndarray) -> np.ndarray:
    """Separation + alignment + attraction from the neighbours each fish sees (n, 3)."""
    rel = pos[None, :, :] - pos[:, None, :]  # rel[i, j] = p_j - p_i
    d = np.linalg.norm(rel, axis=2)
    np.fill_diagonal(d, np.inf)
    cosang = np.einsum("ijk,ik->ij", rel, fwd) / np.maximum(d, 1e-12)
    seen = (d < P["neighbour_range"][:, None]) & (see_all[:, None]
                                                  | (cosang > cos_half_fov[:, None]))
    count = seen.sum(axis=1)
    has = count > 0
    out = np.zeros_like(pos)
    if not has.any():
        return out
    w = seen / np.maximum(count, 1)[:, None]
    close = seen & (d < 2.0 * P["min_distance"][:, None] * P["body_length"][:, None])
    away = -np.einsum("ij,ijk->ik", close / np.maximum(d, 1e-12) ** 2, rel)
    out += P["separation"][:, None] * unit(away)
    out += P["alignment"][:, None] * unit(w @ fwd) * has[:, None]
    centre = w @ pos
    out += P["attraction"][:, None] * unit(centre - pos) * has[:, None]
    return out


def separate(pos: np.ndarray, min_dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Push apart every pair closer than the larger of their minimum distances.

    Returns the new positions and, per fish, whether it was pushed.
    """
    rel = pos[:, None, :] - pos[None, :, :]  # rel[i, j] = p_i - p_j
    d = np.linalg.norm(rel, axis=2)
    need = np.maximum(min_dist[:, None], min_dist[None, :])
    np.fill_diagonal(d, np.inf)
    deficit = np.where(d < need, need - d, 0.0)
    if not deficit.any():
        return pos, np.zeros(len(pos), dtype=bool)
    # Coincident fish: separate along a fixed axis so the result stays deterministic.
    dirs = np.where(d[:, :, None] > 1e-12, rel / np.maximum(d, 1e-12)[:, :, None],
                    np.sign(np.arange(len(pos))[:, None] - np.arange(len(pos))[None, :]
                            )[:, :, None] * np.array([0.0, 0.0, 1.0]))
    # Half the deficit each, scaled down by the number of overlaps so pushes don't pile up.
    k = np.maximum((deficit > 0).sum(axis=1), 1)[:, None]
    push = np.einsum("ij,ijk->ik", deficit * 0.5, dirs) / np.sqrt(k)
    return pos + push, deficit.any(axis=1)
