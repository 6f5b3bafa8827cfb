"""The pure axis and parent-space maths of the bake (no bpy)."""

import math

import numpy as np
import pytest

from lifefish_addon.core import mapping as mp


def rot_z(a):
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def random_quats(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_matrix_quat_round_trip():
    q = random_quats(200)
    q2 = mp.matrix_to_quat(mp.quat_to_matrix(q))
    assert np.allclose(np.abs(np.sum(q * q2, axis=1)), 1.0, atol=1e-12)


def test_quat_multiply_matches_matrices():
    a, b = random_quats(50, 1), random_quats(50, 2)
    m = mp.quat_to_matrix(mp.quat_multiply(a, b))
    assert np.allclose(m, mp.quat_to_matrix(a) @ mp.quat_to_matrix(b), atol=1e-12)


@pytest.mark.parametrize("forward,up", [("POS_X", "POS_Z"), ("NEG_Y", "POS_Z"),
                                         ("POS_Y", "POS_Z"), ("POS_Z", "NEG_Y"),
                                         ("NEG_X", "POS_Y")])
def test_body_to_model_puts_model_axes_on_body_axes(forward, up):
    q_body = random_quats(20, 3)
    q = mp.body_to_model(q_body, forward, up)
    rb, rm = mp.quat_to_matrix(q_body), mp.quat_to_matrix(q)
    f, u = mp.axis_vector(forward), mp.axis_vector(up)
    assert np.allclose(rm @ f, rb[:, :, 0], atol=1e-12)  # model forward = body +X
    assert np.allclose(rm @ u, rb[:, :, 2], atol=1e-12)  # model up = body +Z


def test_identity_axes_keep_quaternion():
    q = mp.quat_continuous(random_quats(10, 4))
    assert np.allclose(mp.body_to_model(q), q)


def test_axes_must_be_perpendicular():
    with pytest.raises(ValueError, match="perpendicular"):
        mp.model_basis("POS_X", "NEG_X")
    with pytest.raises(ValueError, match="unknown axis"):
        mp.axis_vector("W")


def test_continuity_removes_sign_flips():
    yaw = np.linspace(0, 6 * math.pi, 400)
    q = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], 1)
    q[::3] *= -1
    c = mp.quat_continuous(q)
    assert np.all(np.sum(c[1:] * c[:-1], axis=1) > 0)
    assert np.allclose(np.abs(np.sum(c * q, axis=1)), 1)


def test_world_to_parent_reproduces_world_motion():
    rng = np.random.default_rng(5)
    t = 30
    pos = rng.normal(size=(t, 3))
    q = mp.quat_continuous(random_quats(t, 6))
    parents = np.tile(np.eye(4), (t, 1, 1))
    for i in range(t):  # a moving, rotating, uniformly scaled parent
        parents[i, :3, :3] = rot_z(0.1 * i) * 2.5
        parents[i, :3, 3] = [i * 0.1, -1, 3]
    loc, ql = mp.world_to_parent(pos, q, parents)
    world = np.einsum("tij,tj->ti", parents[:, :3, :3], loc) + parents[:, :3, 3]
    assert np.allclose(world, pos)
    rw = parents[:, :3, :3] / 2.5 @ mp.quat_to_matrix(ql)
    assert np.allclose(rw, mp.quat_to_matrix(q), atol=1e-10)
    assert np.all(np.sum(ql[1:] * ql[:-1], axis=1) > 0)


def test_world_to_parent_without_parent_is_identity():
    pos, q = np.ones((3, 3)), random_quats(3)
    loc, ql = mp.world_to_parent(pos, q, None)
    assert np.array_equal(loc, pos)


def test_forward_yaw_pitch():
    yaw, pitch = mp.forward_yaw_pitch([0, 2, 0])
    assert yaw == pytest.approx(math.pi / 2) and pitch == pytest.approx(0)
    assert mp.forward_yaw_pitch([1, 0, 1])[1] == pytest.approx(math.pi / 4)


def test_fin_axis_for_backward_bone():
    # Bone pointing backwards (-X) in a +X-facing fish: bone Y = -X, bone Z = +Z.
    bone = np.column_stack([[0, 1, 0], [-1, 0, 0], [0, 0, 1]])
    index, sign = mp.fin_axis(bone)
    assert index == 2
    # A rotation of +sign about bone Z moves the tip (bone Y) to the fish's left (+Y).
    tip = rot_z(0.1 * sign) @ np.array([-1.0, 0, 0])
    assert tip[1] > 0


def test_fin_axis_other_model_axes():
    # Fish facing -Y, up +Z, tail bone pointing +Y with bone X = +Z (rolled bone).
    bone = np.column_stack([[0, 0, 1], [0, 1, 0], [1, 0, 0]])
    index, sign = mp.fin_axis(bone, "NEG_Y", "POS_Z")
    assert index == 0
    left = np.cross([0, 0, 1], [0, -1, 0])
    swing = np.cross(bone[:, 0] * sign, bone[:, 1])
    assert swing @ left > 0


def test_to_metres():
    m = np.eye(4)
    m[:3, 3] = [10, 0, 0]
    assert np.allclose(mp.to_metres(m, 0.01)[:3, 3], [0.1, 0, 0])
    assert np.allclose(mp.to_metres(m, 0.01)[:3, :3], np.eye(3) * 0.01)


# --- body bone axes, paths and obstacle grids (issue 6) --------------------------------

def test_spine_columns_spread_over_the_body():
    from lifefish_addon.core.mapping import spine_columns
    assert spine_columns(1) == [1]
    assert spine_columns(2) == [0, 2]
    assert spine_columns(3) == [0, 1, 2]


def test_yaw_and_pectoral_axes():
    from lifefish_addon.core.mapping import pectoral_axis, yaw_axis
    # A bone pointing backward (-X), roll up: bone X = +Y (left)... build it explicitly.
    y = np.array([-1.0, 0, 0])
    z = np.array([0, 0, 1.0])
    m = np.column_stack([np.cross(y, z), y, z])
    index, sign = yaw_axis(m)
    assert index == 2 and sign == 1.0
    # Pectoral fin folded back along the left flank: spreading = about the up axis,
    # positive moves the tip to the left (outward); mirrored for the right fin.
    yl = np.array([-0.9, 0.39, -0.2])
    yl /= np.linalg.norm(yl)
    xl = np.cross(yl, z)
    xl /= np.linalg.norm(xl)
    ml = np.column_stack([xl, yl, np.cross(xl, yl)])
    i, s = pectoral_axis(ml, side=1)
    assert i == 2
    c, sn = np.cos(0.3 * s), np.sin(0.3 * s)  # rotate the tip about the bone's axis i
    rot = ml @ np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1]]) @ ml.T
    assert (rot @ yl)[1] > yl[1]  # further out to the left
    mr = ml * np.array([1, -1, 1])[:, None]  # mirror across the mid-plane
    mr[:, 0] *= -1  # keep it right-handed
    i, s = pectoral_axis(mr, side=-1)
    c, sn = np.cos(0.3 * s), np.sin(0.3 * s)
    rot = mr @ np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1]]) @ mr.T
    assert (rot @ mr[:, 1])[1] < mr[1, 1]  # further out to the right


def test_polyline_and_chain_order():
    from lifefish_addon.core.mapping import chain_order, polyline_positions
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.0]])
    got = polyline_positions(pts, np.array([0, 0.25, 0.5, 0.75, 1]))
    np.testing.assert_allclose(got, [[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [1, 0.5, 0],
                                     [1, 1, 0]])
    assert chain_order(np.array([[2, 1], [1, 0]]), 3).tolist() in ([0, 1, 2], [2, 1, 0])
    assert chain_order(np.array([[0, 2], [2, 1]]), 3).tolist() == [0, 2, 1]
