"""Map the simulator's body frame onto a model's own axes and its parent's space.

The simulator's body frame is forward +X, left +Y, up +Z. A model may face any axis
(say -Y, up +Z); its object rotation is then ``q_body * q_model`` where ``q_model`` turns
the model's axes onto the body frame. Quaternions are (w, x, y, z) arrays (..., 4).
No bpy here: the Blender layer passes plain matrices in.
"""

from __future__ import annotations

import numpy as np

AXES: dict[str, tuple[float, float, float]] = {
    "POS_X": (1.0, 0.0, 0.0), "NEG_X": (-1.0, 0.0, 0.0),
    "POS_Y": (0.0, 1.0, 0.0), "NEG_Y": (0.0, -1.0, 0.0),
    "POS_Z": (0.0, 0.0, 1.0), "NEG_Z": (0.0, 0.0, -1.0),
}


def axis_vector(name: str) -> np.ndarray:
    """The unit vector of an axis name such as ``'NEG_Y'``."""
    try:
        return np.array(AXES[name])
    except KeyError:
        raise ValueError(f"unknown axis {name!r}; use one of {', '.join(AXES)}") from None


def model_basis(forward: str, up: str) -> np.ndarray:
    """3x3 matrix whose columns are the model's forward, left and up axes (model space).

    It maps body-frame vectors into the model's local space.
    """
    f, u = axis_vector(forward), axis_vector(up)
    if abs(f @ u) > 1e-9:
        raise ValueError(f"forward {forward} and up {up} must be perpendicular axes")
    return np.column_stack([f, np.cross(u, f), u])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b, broadcasting over leading axes."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    q = np.asarray(q, float)
    w, x, y, z = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=-2)


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) of rotation matrices (..., 3, 3) (Shepperd's method)."""
    m = np.asarray(m, float)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    out = np.empty((len(m), 4))
    tr = np.trace(m, axis1=1, axis2=2)
    diag = np.diagonal(m, axis1=1, axis2=2)
    pick = np.argmax(np.column_stack([tr, diag]), axis=1)
    for k in range(4):
        s = pick == k
        if not s.any():
            continue
        r = m[s]
        if k == 0:
            t = np.sqrt(1.0 + tr[s]) * 2
            q = [0.25 * t, (r[:, 2, 1] - r[:, 1, 2]) / t, (r[:, 0, 2] - r[:, 2, 0]) / t,
                 (r[:, 1, 0] - r[:, 0, 1]) / t]
        else:
            i = k - 1
            j, n = (i + 1) % 3, (i + 2) % 3
            t = np.sqrt(1.0 + r[:, i, i] - r[:, j, j] - r[:, n, n]) * 2
            q = [None] * 4
            q[0] = (r[:, n, j] - r[:, j, n]) / t
            q[1 + i] = 0.25 * t
            q[1 + j] = (r[:, j, i] + r[:, i, j]) / t
            q[1 + n] = (r[:, n, i] + r[:, i, n]) / t
        out[s] = np.column_stack(q)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out.reshape(*shape, 4)


def quat_continuous(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip signs along ``axis`` (time) so consecutive quaternions never jump to -q."""
    q = np.moveaxis(np.array(q, float), axis, 0)
    if len(q) > 1:
        # s_i = s_{i-1} * sign(q_i . q_{i-1}): a running product of the sign changes.
        step = np.where(np.sum(q[1:] * q[:-1], axis=-1) < 0, -1.0, 1.0)
        q[1:] *= np.cumprod(step, axis=0)[..., None]
    return np.moveaxis(q, 0, axis)


def body_to_model(quaternion: np.ndarray, forward: str = "POS_X",
                  up: str = "POS_Z") -> np.ndarray:
    """World rotation of a model whose local forward/up axes are given.

    ``quaternion`` rotates the body frame into the world; the result rotates the
    model's local space into the world so that its forward and up axes follow the body.
    """
    q_model = matrix_to_quat(model_basis(forward, up).T)
    return quat_continuous(quat_multiply(quaternion, q_model))


def polar_rotation(m: np.ndarray) -> np.ndarray:
    """The rotation nearest to each 3x3 matrix (drops scale and shear)."""
    u, _, vt = np.linalg.svd(np.asarray(m, float))
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, -1] *= d[..., None]
    return u @ vt


def world_to_parent(position: np.ndarray, quaternion: np.ndarray,
                    parent: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Location and rotation in a parent's space that give this world motion.

    ``position`` (T, 3) and ``quaternion`` (T, 4) are world values; ``parent`` is the
    parent's space, ``parent.matrix_world @ matrix_parent_inverse``, (4, 4) or per
    sample (T, 4, 4), or None for no parent. Exact for rigid parents with any uniform
    scale; with non-uniform scale the rotation is the nearest one.
    """
    position = np.asarray(position, float)
    quaternion = np.asarray(quaternion, float)
    if parent is None:
        return position.copy(), quat_continuous(quaternion)
    inv = np.linalg.inv(np.broadcast_to(np.asarray(parent, float), (len(position), 4, 4)))
    loc = np.einsum("tij,tj->ti", inv[:, :3, :3], position) + inv[:, :3, 3]
    rot = polar_rotation(inv[:, :3, :3] @ quat_to_matrix(quaternion))
    q = matrix_to_quat(rot)
    # Keep the hemisphere of the world quaternion where possible, then make continuous.
    if len(q):
        if np.sum(q[0] * quaternion[0]) < 0:
            q[0] *= -1
    return loc, quat_continuous(q)


def forward_yaw_pitch(vector: np.ndarray) -> tuple[float, float]:
    """Heading about world Z and pitch (radians, nose up positive) of a forward vector."""
    v = np.asarray(vector, float)
    v = v / np.linalg.norm(v)
    return float(np.arctan2(v[1], v[0])), float(np.arcsin(np.clip(v[2], -1.0, 1.0)))


def fin_axis(bone_matrix: np.ndarray, forward: str = "POS_X",
             up: str = "POS_Z") -> tuple[int, float]:
    """Bone-local Euler index and sign for the fin's side-to-side swing.

    ``bone_matrix`` is the bone's rest matrix in armature space (3x3 or 4x4; columns
    are the bone's X, Y (along the bone), Z). The swing axis is the bone axis best
    aligned with the model's up axis; the sign makes a positive fin angle move the bone's
    tip to the fish's left.
    """
    b = np.asarray(bone_matrix, float)[:3, :3]
    b = b / np.linalg.norm(b, axis=0)
    basis = model_basis(forward, up)
    left, upv = basis[:, 1], basis[:, 2]
    index = int(np.argmax(np.abs(upv @ b)))
    swing = np.cross(b[:, index], b[:, 1])  # where the tip moves for a positive rotation
    return index, float(np.sign(swing @ left)) or 1.0


def to_metres(matrix: np.ndarray, unit_scale: float) -> np.ndarray:
    """A Blender-unit world matrix expressed in metres (scene unit scale applied)."""
    s = np.diag([unit_scale, unit_scale, unit_scale, 1.0])
    return s @ np.asarray(matrix, float)


def spine_columns(count: int, columns: int = 3) -> list[int]:
    """Which of the simulator's ``columns`` spine angles each of ``count`` bones gets.

    Bones are front to rear; with fewer bones than columns each takes the column at
    its place along the body (one bone: the middle one; two: front and rear).
    """
    return [min(columns - 1, int((j + 0.5) * columns / count)) for j in range(count)] \
        if count <= columns else list(range(columns))


def yaw_axis(bone_matrix: np.ndarray, forward: str = "POS_X",
             up: str = "POS_Z") -> tuple[int, float]:
    """Bone-local Euler index and sign for a yaw: a positive angle turns the bone
    counter-clockwise seen from above (about the model's up axis; the nose to the left).

    The axis is the bone's X or Z (never its length axis Y) best aligned with up.
    """
    b = np.asarray(bone_matrix, float)[:3, :3]
    b = b / np.linalg.norm(b, axis=0)
    upv = model_basis(forward, up)[:, 2]
    index = max((0, 2), key=lambda i: abs(upv @ b[:, i]))
    return index, float(np.sign(upv @ b[:, index])) or 1.0


def pectoral_axis(bone_matrix: np.ndarray, forward: str = "POS_X", up: str = "POS_Z",
                  side: int = 1) -> tuple[int, float]:
    """Bone-local Euler index and sign that spread a pectoral fin away from the body.

    ``side`` is +1 for the left fin, -1 for the right. Of the bone's X and Z axes (its
    length axis Y only twists the fin) the one whose rotation moves the tip most
    sideways is used, signed so that a positive angle moves the tip outward, away from
    the body's mid-plane.
    """
    b = np.asarray(bone_matrix, float)[:3, :3]
    b = b / np.linalg.norm(b, axis=0)
    left = model_basis(forward, up)[:, 1]
    swing = {i: np.cross(b[:, i], b[:, 1]) @ left for i in (0, 2)}
    index = max(swing, key=lambda i: abs(swing[i]))
    return index, float(np.sign(swing[index] * side)) or 1.0


def chain_order(edges: np.ndarray, count: int) -> np.ndarray:
    """Vertex order along a chain of edges (a polyline), from one end.

    Vertices not on the chain follow in index order; a closed loop starts at its
    lowest vertex.
    """
    nbrs: list[list[int]] = [[] for _ in range(count)]
    for a, b in np.asarray(edges, dtype=np.int64).reshape(-1, 2):
        nbrs[a].append(int(b))
        nbrs[b].append(int(a))
    ends = [v for v in range(count) if len(nbrs[v]) == 1]
    start = ends[0] if ends else 0
    order, seen, prev, cur = [], set(), -1, start
    while cur is not None and cur not in seen:
        order.append(cur)
        seen.add(cur)
        nxt = [v for v in nbrs[cur] if v != prev and v not in seen]
        prev, cur = cur, (nxt[0] if nxt else None)
    order += [v for v in range(count) if v not in seen]
    return np.array(order, dtype=np.int64)


def polyline_positions(points: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points (len(fractions), 3) at arc-length fractions 0..1 along a polyline."""
    p = np.asarray(points, float).reshape(-1, 3)
    u = np.clip(np.asarray(fractions, float), 0.0, 1.0)
    if len(p) == 1:
        return np.repeat(p, len(u), axis=0)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return np.repeat(p[:1], len(u), axis=0)
    target = u * s[-1]
    return np.stack([np.interp(target, s, p[:, a]) for a in range(3)], axis=1)
