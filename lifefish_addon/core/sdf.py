"""Signed-distance grids for obstacles: the numpy side (no bpy).

The Blender layer samples distances (a BVH tree's nearest point) and ray crossings on
the grid these helpers lay out, and assembles them into ``simulate.SdfGrid`` values.
Grid order is C order over (i, j, k): x slowest, z fastest. The nodes are (n, 3) rows,
one point per row as the Blender layer's BVH queries take them; the simulation samples
the finished grid (``SdfGrid.sample``) at (3, n) columns, its layout everywhere.
"""

from __future__ import annotations

import math

import numpy as np


def grid_layout(lo, hi, spacing: float, max_cells: int
                ) -> tuple[np.ndarray, float, tuple[int, int, int]]:
    """Origin, spacing and shape of a grid whose nodes cover [lo, hi].

    The spacing starts at ``spacing`` and grows until the grid has at most
    ``max_cells`` cells (each axis keeps at least 2).
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi >= lo)):
        raise ValueError("grid bounds must be finite with hi >= lo")
    if not (math.isfinite(spacing) and spacing > 0) or max_cells < 8:
        raise ValueError("spacing must be positive and max_cells at least 8")
    h = float(spacing)
    while True:
        shape = tuple(int(n) for n in np.maximum(np.ceil((hi - lo) / h - 1e-9) + 1, 2))
        cells = shape[0] * shape[1] * shape[2]
        if cells <= max_cells:
            return lo, h, shape
        h *= max(1.0 + 1e-3, (cells / max_cells) ** (1 / 3))


def grid_points(origin, spacing: float, shape) -> np.ndarray:
    """Every grid node (n, 3), C order."""
    axes = [origin[a] + spacing * np.arange(shape[a]) for a in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def line_coords(origin, spacing: float, shape) -> tuple[np.ndarray, np.ndarray]:
    """(y, z) of the grid lines along x, C order over (j, k)."""
    y = origin[1] + spacing * np.arange(shape[1])
    z = origin[2] + spacing * np.arange(shape[2])
    yy, zz = np.meshgrid(y, z, indexing="ij")
    return yy.ravel(), zz.ravel()


def inside_from_crossings(xs: np.ndarray, crossings, shape) -> np.ndarray:
    """Inside a closed surface by parity: (nx*ny*nz,) bool, C order.

    ``crossings[l]`` are the x positions where the line l = j * nz + k (from
    ``line_coords``) crosses the surface, coming from x = -inf; a node at x is inside
    when an odd number of crossings lie before it.
    """
    nx, ny, nz = shape
    out = np.zeros((nx, ny * nz), dtype=bool)
    xs = np.asarray(xs, float)
    for line, c in enumerate(crossings):
        if len(c) < 2:
            continue
        out[:, line] = np.searchsorted(np.sort(np.asarray(c, float)), xs) % 2 == 1
    return out.reshape(nx, ny, nz).ravel()


def signed(distance: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Unsigned distances made negative inside."""
    d = np.asarray(distance, float)
    return np.where(inside, -d, d)
