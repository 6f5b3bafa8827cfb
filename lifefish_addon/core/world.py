"""The world a school swims in: tank, moving points, obstacles, settings, and the result.

Plain data types, checked when made; the layers read them and never change them. What
the step calls takes and gives the simulation's (3, n) columns, one per point
(``Tank.clamp``, ``SdfGrid.sample``, ``Points.at``); the checks of the user's input
(``Tank.inside``, ``Tank.to_local``) and the stored tables (``Points.positions``
(K, M, 3), ``SimResult`` (T, N, ...)) keep rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .params import ParamError


class SimCancelled(Exception):
    """The progress callback asked the simulation to stop."""


SHAPES = ("box", "cylinder")


@dataclass(frozen=True)
class Tank:
    """A box or an upright cylinder: rigid frame ``matrix`` (tank to world, origin at the
    centre, z up) and the inner extent ``size``: a box's edge lengths, or a cylinder's
    diameter twice (x, y) and its height (z)."""

    matrix: np.ndarray
    size: np.ndarray
    shape: str = "box"

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise ParamError(f"tank shape {self.shape!r}: must be one of {', '.join(SHAPES)}")
        m = np.asarray(self.matrix, dtype=np.float64)
        s = np.asarray(self.size, dtype=np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ParamError("tank matrix: must be a finite 4x4 matrix")
        r = m[:3, :3]
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise ParamError("tank matrix: must be a rotation and translation only "
                             "(use Tank.from_box for scaled or mirrored objects)")
        if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise ParamError(f"tank size {s.tolist()}: every edge must be a positive "
                             "length in metres; give the tank object a real volume")
        if self.shape == "cylinder" and not math.isclose(s[0], s[1], rel_tol=1e-9):
            raise ParamError(f"cylinder tank size {s.tolist()}: x and y are its diameter "
                             "and must be equal (use Tank.cylinder(matrix, radius, height))")
        object.__setattr__(self, "matrix", m)
        object.__setattr__(self, "size", s)

    @classmethod
    def cylinder(cls, matrix, radius: float, height: float) -> Tank:
        """An upright cylinder of ``radius`` and ``height`` (m) centred on ``matrix``."""
        return cls(matrix, np.array([2.0 * radius, 2.0 * radius, height], dtype=float),
                   "cylinder")

    @property
    def round(self) -> bool:
        return self.shape == "cylinder"

    @cached_property
    def rotation(self) -> np.ndarray:
        """R (3, 3): tank axes in world space (tank to world)."""
        return np.ascontiguousarray(self.matrix[:3, :3])

    @cached_property
    def inverse(self) -> np.ndarray:
        """R^T (3, 3): world directions into the tank frame."""
        return np.ascontiguousarray(self.rotation.T)

    @cached_property
    def aligned(self) -> bool:
        """Whether the tank's axes are the world's (R = I: every rotation is skipped)."""
        return bool(np.array_equal(self.rotation, np.eye(3)))

    @property
    def radius(self) -> float:
        """A cylinder's radius (m); for a box, half its shorter side."""
        return float(self.size[:2].min()) / 2.0

    def inside(self, local: np.ndarray, margin=0.0, tol: float = 0.0) -> np.ndarray:
        """Whether tank-frame points (n, 3) are inside, ``margin`` (scalar or (n,)) in
        from every wall, with ``tol`` slack."""
        m = np.asarray(margin, dtype=float).reshape(-1, 1)
        lim = self.size / 2.0 - m + tol
        if not self.round:
            return np.all(np.abs(local) <= lim, axis=1)
        r = np.hypot(local[:, 0], local[:, 1])
        return (r <= lim[:, 0]) & (np.abs(local[:, 2]) <= lim[:, 2])

    def clamp(self, local: np.ndarray, lim: np.ndarray) -> np.ndarray:
        """Tank-frame points (3, n) held within ``lim`` (3, n) of the centre: per axis in
        a box; radially (lim x) and in height (lim z) in a cylinder."""
        if not self.round:
            return np.clip(local, -lim, lim)
        return clamp_round(local, lim[0], lim[2])

    @classmethod
    def from_box(cls, matrix_world, local_min, local_max, shape: str = "box") -> Tank:
        """The tank of a box (or of the upright cylinder filling it, ``shape``
        "cylinder") with local bounds under any rotation, scale or mirror."""
        m = np.asarray(matrix_world, dtype=np.float64)
        lo, hi = np.asarray(local_min, float), np.asarray(local_max, float)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ParamError("tank matrix: must be a finite 4x4 matrix")
        cols = m[:3, :3]
        scale = np.linalg.norm(cols, axis=0)
        edge = (hi - lo) * scale
        if np.any(edge <= 1e-9) or not np.all(np.isfinite(edge)):
            raise ParamError(f"tank has zero or negative size {np.round(edge, 6).tolist()} m: "
                             "give the tank object a volume (check its scale and mesh)")
        axes = cols / scale
        if not np.allclose(axes.T @ axes, np.eye(3), atol=1e-4):
            raise ParamError("tank is sheared (non-uniform scale under a rotated parent): "
                             "apply the transform or unparent the tank")
        if np.linalg.det(axes) < 0:  # mirrored: a box is symmetric, flip one axis back
            axes[:, 2] = -axes[:, 2]
        centre = m[:3, :3] @ ((lo + hi) / 2) + m[:3, 3]
        rigid = np.eye(4)
        rigid[:3, :3], rigid[:3, 3] = axes, centre
        if shape == "cylinder":
            if not math.isclose(edge[0], edge[1], rel_tol=0.02):
                raise ParamError(f"a cylinder tank needs equal x and y sizes, got "
                                 f"{edge[0]:.4g} and {edge[1]:.4g} m: scale it equally in "
                                 "x and y, or choose the Box shape")
            return cls.cylinder(rigid, float(edge[:2].mean()) / 2.0, float(edge[2]))
        return cls(rigid, edge, shape)

    def to_local(self, world: np.ndarray) -> np.ndarray:
        """World points (..., 3) into tank coordinates."""
        return (world - self.matrix[:3, 3]) @ self.rotation


def clamp_round(local: np.ndarray, r_lim, z_lim) -> np.ndarray:
    """Points (3, n) pulled radially within ``r_lim`` of the axis and within ``z_lim`` of
    mid-height (each (n,) or scalar)."""
    out = np.array(local, dtype=float)
    r = np.hypot(out[0], out[1])
    out[:2] *= np.where(r > r_lim, r_lim / np.maximum(r, 1e-300), 1.0)
    out[2] = np.clip(out[2], -z_lim, z_lim)
    return out


@dataclass(frozen=True)
class Points:
    """Points, optionally moving: ``positions[k]`` (M, 3) at ``times[k]`` (linear between).

    Used for food, predators and goals. ``at`` gives them as (3, M) columns, the
    simulation's layout.
    """

    times: np.ndarray
    positions: np.ndarray

    def __post_init__(self) -> None:
        t = np.atleast_1d(np.asarray(self.times, dtype=np.float64))
        pos = np.asarray(self.positions, dtype=np.float64)
        if pos.ndim == 2:
            pos = pos[None]
        if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] != t.shape[0]:
            raise ParamError("points: positions must be (K, M, 3) for K times")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(pos))):
            raise ParamError("points: times and positions must be finite")
        if np.any(np.diff(t) <= 0):
            raise ParamError("points: times must increase")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "_columns", np.ascontiguousarray(pos.transpose(0, 2, 1)))

    @property
    def count(self) -> int:
        return self.positions.shape[1]

    def at(self, t: float) -> np.ndarray:
        """Positions (3, M) at time t, one column per point."""
        ts, cols = self.times, self._columns
        if t <= ts[0] or len(ts) == 1:
            return cols[0]
        if t >= ts[-1]:
            return cols[-1]
        k = int(np.searchsorted(ts, t, side="right")) - 1
        w = (t - ts[k]) / (ts[k + 1] - ts[k])
        return cols[k] * (1 - w) + cols[k + 1] * w


Food = Points


@dataclass(frozen=True)
class SdfGrid:
    """Signed distance to obstacles on a regular grid (negative inside an obstacle).

    ``values[i, j, k]`` is the distance at ``origin + (i, j, k) * spacing`` (world metres).
    Outside the grid the nearest grid value is used.
    """

    origin: np.ndarray
    spacing: float
    values: np.ndarray

    def __post_init__(self) -> None:
        o = np.asarray(self.origin, dtype=np.float64)
        v = np.asarray(self.values, dtype=np.float64)
        if o.shape != (3,) or v.ndim != 3 or min(v.shape) < 2:
            raise ParamError("obstacles: need an origin (3,) and a 3-D grid at least 2 "
                             "cells along each axis")
        if not (math.isfinite(self.spacing) and self.spacing > 0):
            raise ParamError(f"obstacles: spacing {self.spacing!r} must be positive")
        if not (np.all(np.isfinite(o)) and np.all(np.isfinite(v))):
            raise ParamError("obstacles: the distance grid must be finite")
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "grad", np.stack(np.gradient(v, float(self.spacing))))

    def sample(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trilinear distance (n,) and unit gradient (3, n) at world points (3, n), one
        column per point (the simulation's layout).

        The eight corners of every point's cell at once: one gather of values and
        gradients, weights as products of the per-axis fractions.
        """
        v = self.values
        hi = np.array(v.shape)[:, None] - 1
        g = np.minimum(np.maximum((points - self.origin[:, None]) / self.spacing, 0.0), hi)
        i0 = np.minimum(g.astype(np.int64), hi - 1)  # floor, as g >= 0
        f = g - i0
        _, ny, nz = v.shape
        idx = ((i0[0] * ny + i0[1]) * nz + i0[2])[:, None] + (
            (_CORNERS[:, 0] * ny + _CORNERS[:, 1]) * nz + _CORNERS[:, 2])[None, :]
        both = np.stack([1.0 - f, f], axis=2)  # (axis, n, 0 or 1)
        w = both[0][:, _CORNERS[:, 0]] * both[1][:, _CORNERS[:, 1]] * both[2][:, _CORNERS[:, 2]]
        d = np.einsum("nc,nc->n", w, v.reshape(-1)[idx])
        grad = np.einsum("nc,knc->kn", w, self.grad.reshape(3, -1).take(idx, 1))
        grad /= np.maximum(np.linalg.norm(grad, axis=0), 1e-12)
        return d, grad


_CORNERS = np.array([[(c >> a) & 1 for a in range(3)] for c in range(8)], dtype=np.int64)


@dataclass(frozen=True)
class SimConfig:
    """The scene-level settings of one simulation run.

    ``dt`` is the integration step (s). ``sense_interval`` (s, 0: every step) is how
    often the senses look (walls, obstacles, food, predator, neighbours, goal); the
    steering, the physics, eating and the hard constraints run every step. Looking less
    often is faster for big schools and reacts up to one interval later.
    """

    tank: Tank
    fps: float = 24.0
    n_frames: int = 241
    seed: int = 0
    dt: float = 1.0 / 60.0
    sense_interval: float = 0.0
    food: Points | None = None
    obstacles: SdfGrid | None = None
    predator: Points | None = None
    goal: Points | None = None

    def __post_init__(self) -> None:
        for name, cls in (("food", Points), ("obstacles", SdfGrid), ("predator", Points),
                          ("goal", Points)):
            v = getattr(self, name)
            if v is not None and not isinstance(v, cls):
                raise ParamError(f"{name}: must be a {cls.__name__} or None")
        if not isinstance(self.tank, Tank):
            raise ParamError("tank: a Tank is required")
        for name, lo, hi in (("fps", 1e-3, 1000.0), ("dt", 1e-4, 0.1),
                             ("sense_interval", 0.0, 1.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and lo <= v <= hi):
                raise ParamError(f"{name} = {v!r}: must be a number in [{lo:g}, {hi:g}]")
        if isinstance(self.n_frames, bool) or not isinstance(self.n_frames, (int, np.integer)) \
                or self.n_frames < 1:
            raise ParamError(f"n_frames = {self.n_frames!r}: must be a whole number >= 1 "
                             "(is the frame range's end before its start?)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ParamError(f"seed = {self.seed!r}: must be a whole number")


@dataclass
class SimResult:
    """Sampled output of one run: arrays (T, N, ...) at the output frame rate."""

    time: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    speed: np.ndarray
    module: np.ndarray
    mode: np.ndarray
    fin_angle: np.ndarray
    fin_phase: np.ndarray
    yaw: np.ndarray
    pitch: np.ndarray
    angular_speed: np.ndarray
    body_length: np.ndarray
    contained_count: np.ndarray
    transition_counts: np.ndarray
    food_eaten_time: np.ndarray
    food_eaten_by: np.ndarray
    tank_matrix: np.ndarray
    tank_size: np.ndarray
    fps: float
    params: str
    extra: dict = field(default_factory=dict)

    def arrays(self) -> dict:
        """Every field as a name -> array dict (the npz layout)."""
        out = {k: np.asarray(v) for k, v in vars(self).items() if k != "extra"}
        out.update(self.extra)
        return out

    def save_npz(self, path) -> None:
        np.savez_compressed(path, **self.arrays())
