"""Close pairs in a big school on a uniform grid (cell lists), vectorised: no Python
loop over fish or cells, and time proportional to the school, not its square."""

from __future__ import annotations

import numpy as np

# Half of the 26 neighbour cells (the other half are their mirror images) and the cell
# itself: each pair of distinct cells is visited once.
_HALF = np.array([(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)
                  if (x, y, z) > (0, 0, 0)], dtype=np.int64)
_OFFSETS = np.concatenate([np.zeros((1, 3), np.int64), _HALF])


def close_pairs(pos: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Every ordered pair (i, j), i != j, with |pos[j] - pos[i]| < radius.

    Cells of side ``radius``: a pair that close lies in the same or an adjacent cell, so
    only the cells around each point are searched (13 neighbours and its own; the
    mirror pairs are added at the end).
    """
    n = len(pos)
    if n < 2 or not radius > 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    cell = np.floor((pos - pos.min(axis=0)) / radius).astype(np.int64)
    dims = cell.max(axis=0) + 1
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    order = np.argsort(key, kind="stable")
    occupied, first_of, size = np.unique(key[order], return_index=True, return_counts=True)
    near = cell[None, :, :] + _OFFSETS[:, None, :]  # (14, n, 3)
    valid = np.all((near >= 0) & (near < dims), axis=2)
    near_key = (near[..., 0] * dims[1] + near[..., 1]) * dims[2] + near[..., 2]
    slot = np.minimum(np.searchsorted(occupied, near_key), len(occupied) - 1)
    found = valid & (occupied[slot] == near_key)
    count = np.where(found, size[slot], 0).ravel()
    start = first_of[slot].ravel()
    total = int(count.sum())
    i = np.repeat(np.tile(np.arange(n), len(_OFFSETS)), count)
    j = order[np.repeat(start - (np.cumsum(count) - count), count) + np.arange(total)]
    same_cell = np.arange(total) < int(count[:n].sum())  # offset (0, 0, 0) comes first
    keep = (i != j) & ((((pos[j] - pos[i]) ** 2).sum(axis=1)) < radius * radius)
    i, j, same_cell = i[keep], j[keep], same_cell[keep]
    other = ~same_cell  # pairs across cells were found one way round: add the mirror
    return np.concatenate([i, j[other]]), np.concatenate([j, i[other]])
