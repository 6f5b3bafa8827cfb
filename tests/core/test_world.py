"""The world's data types (core/world.py): a box or cylinder tank from its object's
matrix, checked when made, and points that move linearly between their times."""

import numpy as np
import pytest

from lifefish_addon.core.params import ParamError
from lifefish_addon.core.simulate import Points, Tank
from tests.simulation import R, cylinder


def test_tank_from_box_handles_scale_and_mirror():
    m = np.diag([2.0, -0.5, 1.5, 1.0])
    m[:3, 3] = [1, 2, 3]
    t = Tank.from_box(m, [-1, -1, -1], [1, 1, 1])
    assert np.allclose(t.size, [4.0, 1.0, 3.0]) and np.allclose(t.matrix[:3, 3], [1, 2, 3])
    assert np.linalg.det(t.matrix[:3, :3]) > 0
    with pytest.raises(ParamError, match="zero or negative size"):
        Tank.from_box(np.diag([1.0, 0.0, 1.0, 1.0]), [-1, -1, -1], [1, 1, 1])
    shear = np.eye(4)
    shear[0, 1] = 0.5
    with pytest.raises(ParamError, match="sheared"):
        Tank.from_box(shear, [-1, -1, -1], [1, 1, 1])


def test_cylinder_tank_is_checked_and_knows_inside():
    t = cylinder()
    assert t.shape == "cylinder" and t.radius == pytest.approx(R)
    np.testing.assert_allclose(t.size, [2 * R, 2 * R, 0.12])
    pts = np.array([[0.1, 0.1, 0.0], [0.1, 0.12, 0.0], [0.0, 0.0, 0.07], [0.14, 0.0, 0.0]])
    # the box of the same size holds the first two; the cylinder only r <= R
    assert t.inside(pts).tolist() == [True, False, False, True]
    assert t.inside(pts, margin=0.02).tolist() == [False, False, False, False]
    with pytest.raises(ParamError, match="diameter"):
        Tank(np.eye(4), np.array([0.3, 0.2, 0.1]), "cylinder")
    with pytest.raises(ParamError, match="shape"):
        Tank(np.eye(4), np.array([0.3, 0.3, 0.1]), "sphere")
    with pytest.raises(ParamError, match="equal x and y"):
        Tank.from_box(np.diag([1.0, 2.0, 1.0, 1.0]), -np.ones(3), np.ones(3), "cylinder")
    fb = Tank.from_box(np.diag([0.5, 0.5, 0.25, 1.0]), -np.ones(3), np.ones(3), "cylinder")
    assert fb.round and fb.radius == pytest.approx(0.5) and fb.size[2] == pytest.approx(0.5)


def test_points_move_linearly_between_their_times_and_hold_outside_them():
    p = Points(np.array([0.0, 2.0]), np.array([[[0.0, 0.0, 0.0]], [[2.0, -1.0, 0.5]]]))
    np.testing.assert_allclose(p.at(0.5), [[0.5], [-0.25], [0.125]], atol=1e-15)  # (3, M)
    np.testing.assert_allclose(p.at(-1.0), [[0.0], [0.0], [0.0]])
    np.testing.assert_allclose(p.at(9.0), [[2.0], [-1.0], [0.5]])
    assert p.count == 1
    with pytest.raises(ParamError, match="times must increase"):
        Points(np.array([1.0, 1.0]), np.zeros((2, 1, 3)))
    with pytest.raises(ParamError, match=r"\(K, M, 3\)"):
        Points(np.zeros(1), np.zeros((1, 2)))
