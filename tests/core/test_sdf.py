"""Signed-distance grids for obstacles (core/sdf.py): the grid's layout within a point
budget, inside from ray crossings, and the sign."""

import numpy as np


def test_sdf_grid_layout_parity_and_sign():
    from lifefish_addon.core import sdf
    origin, h, shape = sdf.grid_layout([0, 0, 0], [0.9, 0.45, 0.45], 0.01, 200_000)
    assert h == 0.01 and shape == (91, 46, 46) and np.all(origin == 0)
    origin2, h2, shape2 = sdf.grid_layout([0, 0, 0], [2, 2, 2], 0.01, 200_000)
    assert h2 > 0.01 and np.prod(shape2) <= 200_000
    assert origin2[0] + h2 * (shape2[0] - 1) >= 2  # still covers the box
    # A unit-ish sphere: parity from analytic crossings gives the inside exactly.
    origin, h, shape = sdf.grid_layout([-1, -1, -1], [1, 1, 1], 0.1, 100_000)
    ys, zs = sdf.line_coords(origin, h, shape)
    r = 0.75
    cross = [(-np.sqrt(r * r - y * y - z * z), np.sqrt(r * r - y * y - z * z))
             if y * y + z * z < r * r else () for y, z in zip(ys, zs)]
    xs = origin[0] + h * np.arange(shape[0])
    inside = sdf.inside_from_crossings(xs, cross, shape)
    pts = sdf.grid_points(origin, h, shape)
    expect = np.linalg.norm(pts, axis=1) < r
    assert np.mean(inside == expect) > 0.999
    d = np.abs(np.linalg.norm(pts, axis=1) - r)
    np.testing.assert_allclose(sdf.signed(d, inside)[expect], -d[expect])
