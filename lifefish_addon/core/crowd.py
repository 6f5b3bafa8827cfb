"""An instanced school's pose cache: a simulation's poses packed as flat point arrays.

Pure numpy (the Blender layer writes the arrays into a mesh; ``blender/instances.py``).
A school of ``n`` fish over ``T`` frames is ``(T + 1) * n`` points, frame-major: block 0
holds each fish's constants (scale, colour random, 0) as its position; block ``1 + f``
holds frame ``f``: world position, rotation as a continuous XYZ Euler (Blender's
convention: ``Rz @ Ry @ Rx``) and the caudal fin's unwrapped phase (eq. 17), so that a
linear blend between two frames is the motion between them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MAX_POINTS = 2 ** 24  # a float32 index (Geometry Nodes' float math) is exact below this


@dataclass
class PoseCache:
    """The packed arrays of one instanced school (Blender units, radians)."""

    count: int  # fish
    frames: int  # T
    position: np.ndarray  # ((T + 1) n, 3) float32; block 0: (scale, random, 0)
    euler: np.ndarray  # ((T + 1) n, 3) float32; block 0: zeros
    phase: np.ndarray  # ((T + 1) n,) float32; block 0: zeros

    @property
    def points(self) -> int:
        return (self.frames + 1) * self.count


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """XYZ Euler angles (..., 3) of unit quaternions (..., 4) (w, x, y, z), with
    ``R = Rz(e[2]) @ Ry(e[1]) @ Rx(e[0])``; pitch near +-90 degrees is a gimbal lock."""
    w, x, y, z = (q[..., k] for k in range(4))  # five entries of the matrix, no more
    a = np.arctan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y))
    b = np.arcsin(np.clip(-2 * (x * z - w * y), -1.0, 1.0))
    c = np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))
    return np.stack([a, b, c], axis=-1)


def euler_to_matrix(e: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of XYZ Euler angles (..., 3) (``quat_to_euler``'s
    inverse)."""
    ca, cb, cc = (np.cos(e[..., k]) for k in range(3))
    sa, sb, sc = (np.sin(e[..., k]) for k in range(3))
    return np.stack([
        np.stack([cb * cc, sa * sb * cc - ca * sc, ca * sb * cc + sa * sc], -1),
        np.stack([cb * sc, sa * sb * sc + ca * cc, ca * sb * sc - sa * cc], -1),
        np.stack([-sb, sa * cb, ca * cb], -1)], -2)


def fish_random(fish_seeds: np.ndarray, scene_seed: int) -> np.ndarray:
    """A colour random in [0, 1) per fish from its seed and the scene's (splitmix64):
    the same fish keeps its colour whatever else is in the school."""
    with np.errstate(over="ignore"):
        z = np.asarray(fish_seeds, np.uint64) * np.uint64(0x9E3779B97F4A7C15)
        z = z + np.uint64(scene_seed & 0xFFFFFFFF) * np.uint64(0xBF58476D1CE4E5B9) \
            + np.uint64(0x632BE59BD9B14E5B)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(np.float64) / float(2 ** 53)


def pack(position: np.ndarray, quaternion: np.ndarray, fin_phase: np.ndarray,
         scale: np.ndarray, random: np.ndarray) -> PoseCache:
    """Pack one school's poses: ``position`` (T, n, 3) in Blender units, ``quaternion``
    (T, n, 4) rotating the body frame (+X forward, +Z up) into the world, ``fin_phase``
    (T, n) (eq. 17), ``scale`` and ``random`` (n,)."""
    t, n = fin_phase.shape
    if (t + 1) * n > MAX_POINTS:
        raise ValueError(f"{n} fish x {t} frames is over {MAX_POINTS} cached poses: "
                         "split the school (see ``chunks``)")
    euler = np.unwrap(quat_to_euler(quaternion), axis=0)
    phase = np.unwrap(fin_phase, axis=0)
    pos = np.empty((t + 1, n, 3), np.float32)
    pos[0] = np.stack([scale, random, np.zeros(n)], axis=-1)
    pos[1:] = position
    eul = np.zeros((t + 1, n, 3), np.float32)
    eul[1:] = euler
    ph = np.zeros((t + 1, n), np.float32)
    ph[1:] = phase
    return PoseCache(n, t, pos.reshape(-1, 3), eul.reshape(-1, 3), ph.reshape(-1))


def cached_frames(n_frames: int, step: int) -> np.ndarray:
    """The frame indices a cache keeps: every ``step``-th, evenly spaced; when the clip's
    length is not a multiple of ``step`` the last pose is the last frame's, so the final
    stretch blends toward the clip's end instead of running past it."""
    n = -(-(n_frames - 1) // step) + 1
    return np.minimum(np.arange(n) * step, n_frames - 1)


def chunks(n_fish: int, n_frames: int, limit: int = MAX_POINTS) -> list[range]:
    """Fish index ranges small enough for one cache each (``(T + 1) * n <= limit``)."""
    per = max(1, limit // (n_frames + 1))
    return [range(a, min(a + per, n_fish)) for a in range(0, n_fish, per)]


def pose_phases(count: int) -> np.ndarray:
    """The tail phases of the ``count`` pre-posed copies: 2 pi k / count."""
    return 2 * math.pi * np.arange(count) / count


def pose_index(phase: np.ndarray, count: int) -> np.ndarray:
    """The copy nearest each phase (what the node tree computes)."""
    return np.mod(np.floor(np.asarray(phase) * count / (2 * math.pi) + 0.5), count
                  ).astype(np.int64)


def bend(vertices: np.ndarray, phase: float, amplitude: float, wavelength: float = 1.0,
         extent: tuple[float, float] | None = None) -> np.ndarray:
    """The body bent by the travelling wave of its tail beat at ``phase``.

    ``vertices`` (V, 3) are in the body frame (+X forward, +Y left). With u the
    position along the body (0 tail, 1 head), each point moves sideways by
    ``amplitude (1 - u)^2 sin(phase + 2 pi u / wavelength)``: the head holds its line,
    the tail tip swings ``amplitude sin(phase)`` to the left (the fin's sign, eq. 18),
    and the wave runs from head to tail. ``extent`` is the (tail, head) x of the whole
    model (default: these vertices'), so that a model of several meshes bends as one.
    """
    v = np.array(vertices, dtype=np.float64)
    if len(v) == 0:
        return v
    x = v[:, 0]
    lo, hi = (float(x.min()), float(x.max())) if extent is None else extent
    u = (x - lo) / (hi - lo) if hi > lo else np.ones_like(x)
    v[:, 1] += amplitude * (1 - u) ** 2 * np.sin(phase + 2 * math.pi * u / wavelength)
    return v


def fill_spots(half: np.ndarray, spacing: float, rng: np.random.Generator,
               count: int = 0, density_cell: float = 0.0, inside=None,
               taken: np.ndarray | None = None) -> np.ndarray:
    """Spots at least ``spacing`` apart in the box ``|x| <= half`` (local coordinates).

    One spot per cell of a grid, jittered within its cell so that neighbours stay
    ``spacing`` apart and every spot is ``spacing / 2`` inside the box. The cell is
    ``density_cell`` (one fish per cell: a stated density) when given, else ``spacing``
    and ``count`` cells are drawn at random. ``inside(points) -> bool mask`` keeps the
    spots in a volume; cells next to a ``taken`` point are skipped. Vectorised: a
    reef's thousands in one call. Raises ValueError naming what does not fit.
    """
    half = np.asarray(half, float)
    cell = float(density_cell) if density_cell > 0 else float(spacing)
    if cell < spacing:
        raise ValueError(f"the density asks for one fish every {cell:.3g} units but the "
                         f"fish need {spacing:.3g}: lower the density")
    n = np.floor(2 * half / cell + 1e-9).astype(np.int64)
    if np.any(n < 1):
        raise ValueError("the volume is too small for one fish: make it bigger or the "
                         "fish smaller")
    grid = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 3)
    keep = np.ones(len(grid), bool)
    if taken is not None and len(taken):
        near = np.floor(np.asarray(taken, float) / cell + n / 2).astype(np.int64)
        blocked = np.zeros(tuple(n + 2), bool)  # padded: a taken point beside the box
        for d in np.ndindex(3, 3, 3):
            c = near + np.array(d)  # the cell itself and its neighbours (padded index)
            ok = np.all((c >= 0) & (c < n + 2), axis=1)
            blocked[tuple(c[ok].T)] = True
        keep &= ~blocked[tuple((grid + 1).T)]
    pts = (grid - (n - 1) / 2) * cell
    pts = pts + rng.uniform(-1.0, 1.0, pts.shape) * (cell - spacing) / 2
    if inside is not None:
        keep &= np.asarray(inside(pts), bool)
    pts = pts[keep]
    if density_cell > 0:
        return pts
    if count > len(pts):
        raise ValueError(f"only {len(pts)} fish fit without overlapping (asked for "
                         f"{count}): add fewer fish or enlarge the volume")
    return pts[np.sort(rng.choice(len(pts), size=count, replace=False))]
