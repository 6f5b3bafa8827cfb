"""Close pairs in a big school on a uniform grid (cell lists), vectorised: no Python
loop over fish or cells, and time proportional to the school, not its square.

Arrays are (3, n) columns, one per fish (the simulation's layout: x, y, z rows); the
answers are index pairs (m,) and, per fish, (n, k) tables of neighbour indices."""

from __future__ import annotations

import numpy as np

# Half of the 26 neighbour cells (the other half are their mirror images) and the cell
# itself: each pair of distinct cells is visited once.
_HALF = np.array([(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)
                  if (x, y, z) > (0, 0, 0)], dtype=np.int64)
_OFFSETS = np.concatenate([np.zeros((1, 3), np.int64), _HALF]).T.copy()  # (3, 14)


def close_pairs(pos: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Every ordered pair (i, j), i != j, with |pos[:, j] - pos[:, i]| < radius.

    Cells of side ``radius``: a pair that close lies in the same or an adjacent cell, so
    only the cells around each point are searched (13 neighbours and its own; the
    mirror pairs are added at the end).
    """
    n = pos.shape[1]
    if n < 2 or not radius > 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    cell = np.floor((pos - pos.min(axis=1, keepdims=True)) / radius).astype(np.int64)
    dims = cell.max(axis=1) + 1
    key = (cell[0] * dims[1] + cell[1]) * dims[2] + cell[2]
    order = np.argsort(key, kind="stable")
    occupied, first_of, size = np.unique(key[order], return_index=True, return_counts=True)
    near = cell[:, None, :] + _OFFSETS[:, :, None]  # (3, 14, n)
    valid = np.all((near >= 0) & (near < dims[:, None, None]), axis=0)
    near_key = (near[0] * dims[1] + near[1]) * dims[2] + near[2]
    slot = np.minimum(np.searchsorted(occupied, near_key), len(occupied) - 1)
    found = valid & (occupied[slot] == near_key)
    count = np.where(found, size[slot], 0).ravel()
    start = first_of[slot].ravel()
    total = int(count.sum())
    i = np.repeat(np.tile(np.arange(n), _OFFSETS.shape[1]), count)
    j = order[np.repeat(start - (np.cumsum(count) - count), count) + np.arange(total)]
    same_cell = np.arange(total) < int(count[:n].sum())  # offset (0, 0, 0) comes first
    keep = (i != j) & ((((pos.take(j, 1) - pos.take(i, 1)) ** 2).sum(axis=0)) < radius * radius)
    i, j, same_cell = i[keep], j[keep], same_cell[keep]
    other = ~same_cell  # pairs across cells were found one way round: add the mirror
    return np.concatenate([i, j[other]]), np.concatenate([j, i[other]])


# --- k nearest neighbours (topological rule) ------------------------------------------

_PAD_LIMIT = 1 << 22  # most candidate slots (fish x candidates) padded at once
OCCUPANCY = 0.5  # mean fish per cell, per neighbour sought (k + 1)
REFINE = 1.5  # cells shrink while a fish's own cell holds more than this times that


def _cube(radius: int, dims: np.ndarray) -> np.ndarray:
    """Cell offsets (c, 3) of the cube of Chebyshev radius ``radius``, within the grid."""
    r = [np.arange(-m, m + 1) for m in np.minimum(radius, dims - 1)]
    return np.stack(np.meshgrid(*r, indexing="ij"), -1).reshape(-1, 3)


def _grid(pos: np.ndarray, h: float, per_cell: float) -> dict:
    """Cell lists of side h, refined until a fish's own cell holds about ``per_cell``.

    h starts from the bounding box and shrinks (up to three times) while the cells
    the fish are in hold on average more than 1.5 times that, so a dense school in a
    sparse tank gets small cells. ``occupied`` (sorted keys), ``first`` and ``size``
    locate each cell in the cell-sorted order; ``xyz`` (3, n + 1) are the coordinates
    in that order, one row per axis, and ``order`` (n + 1,) the fish, with a sentinel
    slot n at infinity (index -1) that pads candidate lists.
    """
    lo = pos.min(axis=1, keepdims=True)
    n = pos.shape[1]
    for _ in range(4):
        cell = np.floor((pos - lo) / h).astype(np.int64)
        dims = cell.max(axis=1) + 1
        key = (cell[0] * dims[1] + cell[1]) * dims[2] + cell[2]
        order = np.argsort(key, kind="stable")
        occupied, first, size = np.unique(key[order], return_index=True,
                                          return_counts=True)
        seen = float((size * size).sum()) / n  # mean count of a fish's own cell
        if seen <= REFINE * per_cell:
            break
        h *= (per_cell / seen) ** (1.0 / 3.0)
    xyz = np.full((3, n + 1), np.inf)
    xyz[:, :-1] = pos.take(order, 1)
    return {"h": h, "cell": cell, "dims": dims, "key": key, "occupied": occupied,
            "first": first, "size": size, "xyz": xyz, "order": np.append(order, -1),
            "inner": (pos - lo) / h - cell}


def _cell_candidates(g: dict, cells: np.ndarray, offsets: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Slots of every fish in the cells at ``offsets`` around each of the cells
    ``cells`` (keys): flat, each cell's contiguous, and the count per cell."""
    dims, occupied = g["dims"], g["occupied"]
    coord = np.stack([cells // (dims[1] * dims[2]), cells // dims[2] % dims[1],
                      cells % dims[2]], axis=1)
    valid = np.ones((len(cells), len(offsets)), dtype=bool)
    for a in range(3):
        c = coord[:, a:a + 1] + offsets[None, :, a]
        valid &= (c >= 0) & (c < dims[a])
    step = (offsets[:, 0] * dims[1] + offsets[:, 1]) * dims[2] + offsets[:, 2]
    key = cells[:, None] + step[None, :]
    slot = np.minimum(np.searchsorted(occupied, key), len(occupied) - 1)
    found = valid & (occupied[slot] == key)
    count = np.where(found, g["size"][slot], 0).ravel()
    start = g["first"][slot].ravel()
    total = int(count.sum())
    slots = np.repeat(start - (np.cumsum(count) - count), count) + np.arange(total)
    return slots, count.reshape(len(cells), -1).sum(axis=1)


def _padded(slots: np.ndarray, count: np.ndarray, pick: np.ndarray, width: int,
            pad: int) -> np.ndarray:
    """Rows ``pick`` of the flat per-cell lists as a (len(pick), width) array."""
    first = np.cumsum(count) - count
    c = count[pick]
    row = np.repeat(np.arange(len(pick)), c)
    col = np.arange(int(c.sum())) - (np.cumsum(c) - c)[row]
    out = np.full((len(pick), width), pad)
    out[row, col] = slots[first[pick][row] + col]
    return out


def _smallest(d2: np.ndarray, j: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k smallest (d2, j) of each row of padded (m, c) arrays, ordered by (d2, j).

    argpartition finds the k-th distance; where several candidates tie with it, the
    lowest indices are taken, so the answer never depends on candidate order.
    """
    m = len(d2)
    if d2.shape[1] > k:
        part = np.argpartition(d2, k - 1, axis=1)[:, :k]
        thr = d2[np.arange(m)[:, None], part].max(axis=1, keepdims=True)
        below = np.count_nonzero(d2 < thr, axis=1)
        tied = np.count_nonzero(d2 == thr, axis=1) > k - below
        if tied.any():
            key = np.where(d2 < thr, -1, np.where(d2 == thr, j, np.iinfo(np.int64).max))
            part[tied] = np.argpartition(key[tied], k - 1, axis=1)[:, :k]
        d2 = np.take_along_axis(d2, part, axis=1)
        j = np.take_along_axis(j, part, axis=1)
    order = np.lexsort((j, d2), axis=1)
    return np.take_along_axis(d2, order, axis=1), np.take_along_axis(j, order, axis=1)


def k_nearest(pos: np.ndarray, k: int, max_range: float = np.inf
              ) -> tuple[np.ndarray, np.ndarray]:
    """The k nearest other fish of each fish (3, n): indices (n, k) and distances (n, k).

    Ordered by distance, ties by index; -1 and inf pad the rows of fish with fewer
    than k others closer than ``max_range``. Cells hold about (k + 1) / 2 fish (where
    the fish are), and each fish looks in the 27 cells around its own: it is done once
    its k-th candidate is closer than the outside of that cube (nothing there can be
    closer). The fish not done look again on a grid of twice the cell size, and so on
    until the cube reaches ``max_range`` or covers the school; every level selects
    among the candidates with argpartition.
    """
    n = pos.shape[1]
    idx, dist = np.full((n, k), -1, dtype=np.int64), np.full((n, k), np.inf)
    kk = min(k, n - 1)
    if kk <= 0 or not max_range > 0:
        return idx, dist
    extent = pos.max(axis=1) - pos.min(axis=1)
    floor = max(float(extent.max()), 1e-9) * 1e-3
    volume = float(np.prod(np.maximum(extent, floor)))
    per_cell = OCCUPANCY * (kk + 1)
    h = (per_cell * volume / n) ** (1.0 / 3.0)
    todo = np.arange(n)
    level = 0
    while len(todo):
        g = _grid(pos, h, per_cell if level == 0 else np.inf)
        h = g["h"]
        offsets = _cube(1, g["dims"])
        last = h >= max_range or int(g["dims"].max()) <= 2
        wall = np.minimum(g["inner"], 1.0 - g["inner"]).min(axis=0) * h  # to a cell face
        per = max(1, _PAD_LIMIT // (len(offsets) * max(1, int(g["size"].max()))))
        left = []
        for a in range(0, len(todo), per):
            rows = todo[a:a + per]
            d2, j = _ring(pos, g, rows, offsets, kk)
            reach = (h + wall[rows]) * (1.0 - 1e-9)  # to the outside of the cube
            done = last | (d2[:, -1] <= reach * reach)
            good = done[:, None] & (d2 < max_range * max_range)
            idx[rows[done], :kk] = np.where(good, j, -1)[done]
            dist[rows[done], :kk] = np.where(good, np.sqrt(d2), np.inf)[done]
            left.append(rows[~done])
        todo = np.concatenate(left)
        h *= 2.0
        level += 1
    return idx, dist


def _ring(pos: np.ndarray, g: dict, rows: np.ndarray, offsets: np.ndarray, k: int
          ) -> tuple[np.ndarray, np.ndarray]:
    """Squared distances and indices (m, k) of the k nearest candidates of ``rows``.

    Fish in one cell share its candidate list, so the lists are made per cell; cells
    with about as many candidates (within a factor 2) are padded together, and the
    distances computed as whole arrays; padding slots lie at infinity.
    """
    cells, which = np.unique(g["key"][rows], return_inverse=True)
    slots, count = _cell_candidates(g, cells, offsets)
    size_class = np.ceil(np.log2(np.maximum(count, 1))).astype(np.int64)[which]
    d2_out, j_out = np.empty((len(rows), k)), np.empty((len(rows), k), dtype=np.int64)
    for c in np.unique(size_class):
        sel = np.flatnonzero(size_class == c)
        own_cells, at = np.unique(which[sel], return_inverse=True)
        width = max(k, int(count[own_cells].max()))
        lists = _padded(slots, count, own_cells, width, len(g["order"]) - 1)[at]
        d2 = np.zeros(lists.shape)
        for a in range(3):
            rel = g["xyz"][a][lists]
            rel -= pos[a, rows[sel]][:, None]
            rel *= rel
            d2 += rel
        j = g["order"][lists]
        d2[j == rows[sel][:, None]] = np.inf  # not its own neighbour
        d2_out[sel], j_out[sel] = _smallest(d2, j, k)
    return d2_out, j_out
