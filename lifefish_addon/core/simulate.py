"""The virtual fish school: the paper's five layers, vectorised over N fish.

Body frame: forward +X, left +Y, up +Z (right-handed, world Z up). The paper's frame is
left-handed (x right, y up, z forward); its force components map as
forward = z, up = y, right = x. The balance sense keeps the body upright (no roll
torque exists in eq. 9), so the attitude is a heading (yaw about world Z) and a pitch.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import rng
from .behaviours import separate, social_direction, unit
from .params import GROUPS, FishParams, ParamError

DEG = math.pi / 180.0
HALF_PI = math.pi / 2.0
MAX_OFF = 89.0 * DEG  # theta and phi stay within 90 +- 89 degrees
ACCELERATE, GLIDE, CRUISE, BRAKE = range(4)
FREE, TARGET = range(2)
_VARIETY_COUNTER = 1 << 40  # counters reserved for per-fish variety factors
_INIT_COUNTER = (1 << 40) + 64  # counters reserved for default initial states
# Rows of the simulation state: yaw, pitch, fin phase and position (3) are interpolated
# between steps when sampled; speed, turn rates, fear, module and mode are held.
_ROWS, _LERP, _MODULE, _MODE = 12, 6, 10, 11


class SimCancelled(Exception):
    """The progress callback asked the simulation to stop."""


@dataclass(frozen=True)
class Tank:
    """A box: rigid frame ``matrix`` (tank to world) and inner edge lengths ``size``."""

    matrix: np.ndarray
    size: np.ndarray

    def __post_init__(self) -> None:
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
        object.__setattr__(self, "matrix", m)
        object.__setattr__(self, "size", s)

    @classmethod
    def from_box(cls, matrix_world, local_min, local_max) -> Tank:
        """The tank of a box with local bounds under any rotation, scale or mirror."""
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
        return cls(rigid, edge)

    def to_local(self, world: np.ndarray) -> np.ndarray:
        """World points (..., 3) into tank coordinates."""
        return (world - self.matrix[:3, 3]) @ self.matrix[:3, :3]


@dataclass(frozen=True)
class Points:
    """Points, optionally moving: ``positions[k]`` at ``times[k]`` (linear between).

    Used for food, predators and goals.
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

    @property
    def count(self) -> int:
        return self.positions.shape[1]

    def at(self, t: float) -> np.ndarray:
        """Positions (M, 3) at time t."""
        ts = self.times
        if t <= ts[0] or len(ts) == 1:
            return self.positions[0]
        if t >= ts[-1]:
            return self.positions[-1]
        k = int(np.searchsorted(ts, t, side="right")) - 1
        w = (t - ts[k]) / (ts[k + 1] - ts[k])
        return self.positions[k] * (1 - w) + self.positions[k + 1] * w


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
        object.__setattr__(self, "grad", np.stack(np.gradient(v, float(self.spacing)), -1))

    def sample(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trilinear distance (n,) and unit gradient (n, 3) at world points (n, 3).

        The eight corners of every point's cell at once: one gather of values and
        gradients, weights as products of the per-axis fractions.
        """
        v = self.values
        hi = np.array(v.shape) - 1
        g = np.minimum(np.maximum((points - self.origin) / self.spacing, 0.0), hi)
        i0 = np.minimum(g.astype(np.int64), hi - 1)  # floor, as g >= 0
        f = g - i0
        _, ny, nz = v.shape
        idx = ((i0[:, 0] * ny + i0[:, 1]) * nz + i0[:, 2])[:, None] + (
            (_CORNERS[:, 0] * ny + _CORNERS[:, 1]) * nz + _CORNERS[:, 2])[None, :]
        both = np.stack([1.0 - f, f], axis=2)  # (n, axis, 0 or 1)
        w = both[:, 0, _CORNERS[:, 0]] * both[:, 1, _CORNERS[:, 1]] * both[:, 2, _CORNERS[:, 2]]
        d = np.einsum("nc,nc->n", w, v.reshape(-1)[idx])
        grad = np.einsum("nc,nck->nk", w, self.grad.reshape(-1, 3)[idx])
        grad /= np.maximum(np.linalg.norm(grad, axis=1), 1e-12)[:, None]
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


def _unique(fish: list[FishParams]) -> tuple[list[FishParams], np.ndarray]:
    """Distinct parameter sets and, per fish, the index of its set."""
    index: dict[FishParams, int] = {}
    which = np.array([index.setdefault(f, len(index)) for f in fish], dtype=np.int64)
    return list(index), which


def _stack(fish: list[FishParams], keys: np.ndarray) -> dict[str, np.ndarray]:
    """Per-fish parameter arrays, with each fish's individual variety applied."""
    unique, which = _unique(fish)
    cols: dict[str, list] = {}
    for fp in unique:
        for gname in GROUPS:
            for k, v in vars(getattr(fp, gname)).items():
                cols.setdefault(k, []).append(v)
    assert all(len(v) == len(unique) for v in cols.values()), "field names must be unique"
    a = {k: np.asarray(v, dtype=np.float64)[which] for k, v in cols.items()}
    var = a["variety"]
    for slot, name in enumerate(("force", "mass", "max_speed", "max_angular_speed",
                                 "a_phi", "body_length")):
        a[name] = a[name] * (1.0 + var * rng.symmetric(keys, _VARIETY_COUNTER, slot))
    a["a_phi"] = np.minimum(a["a_phi"], 89.0)
    # Cumulative rows for the Markov draws: (N, mode, from, to).
    mats = np.stack([a["free_matrix"], a["target_matrix"]], axis=1)
    a["cum"] = np.cumsum(mats, axis=3)
    return a


def body_quaternion(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray | float = 0.0
                    ) -> np.ndarray:
    """w, x, y, z of Rz(yaw) * Ry(-pitch) * Rx(roll); continuous in unwrapped yaw."""
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    cp, sp = np.cos(-pitch / 2), np.sin(-pitch / 2)
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    w = cy * cp * cr + sy * sp * sr
    x = cy * cp * sr - sy * sp * cr
    y = cy * sp * cr + sy * cp * sr
    z = sy * cp * cr - cy * sp * sr
    return np.stack(np.broadcast_arrays(w, x, y, z), axis=-1)


def _floats(value, shape: tuple, what: str) -> np.ndarray:
    """A finite float array of the given shape, or a ParamError naming ``what``."""
    try:
        a = np.array(value, dtype=np.float64).reshape(shape)
    except (TypeError, ValueError):
        raise ParamError(f"{what}: need {shape} numbers, one row per fish") from None
    if not np.all(np.isfinite(a)):
        raise ParamError(f"{what} must be finite numbers")
    return a


def _start_pose(keys, tank: Tank, margin, initial_position, initial_yaw, initial_pitch):
    """Start positions, headings and pitches: the given ones (checked) or drawn per fish."""
    n = len(keys)
    lim = tank.size / 2.0 - margin[:, None]
    R, centre = tank.matrix[:3, :3], tank.matrix[:3, 3]
    if initial_position is None:
        u3 = np.stack([rng.symmetric(keys, _INIT_COUNTER, k) for k in range(3)], axis=1)
        pos = centre + (u3 * lim * 0.8) @ R.T
    else:
        pos = _floats(initial_position, (n, 3), "initial positions")
        local = tank.to_local(pos)
        out = np.any(np.abs(local) > tank.size / 2.0 + 1e-9, axis=1)
        if np.any(out):
            i = int(np.argmax(out))
            raise ParamError(f"fish {i} starts outside the tank at "
                             f"{np.round(pos[i], 4).tolist()}: move it inside the tank object")
        pos = centre + np.clip(local, -lim, lim) @ R.T
    yaw = (rng.symmetric(keys, _INIT_COUNTER, 3) * math.pi if initial_yaw is None
           else _floats(initial_yaw, (n,), "initial yaw"))
    pitch = np.zeros(n) if initial_pitch is None else _floats(initial_pitch, (n,),
                                                               "initial pitch")
    return pos, yaw, pitch


def _sample_plan(fps: float, n_frames: int, rate: float):
    """Internal step index and fraction for each output sample (exact for shared times)."""
    t = np.arange(n_frames, dtype=np.float64) / fps
    s = t * rate
    step = np.floor(s + 1e-9).astype(np.int64)
    frac = np.clip(s - step, 0.0, 1.0)
    return t, step, frac


def simulate(fish: list[FishParams], config: SimConfig, *, fish_seeds=None,
             initial_position=None, initial_yaw=None, initial_pitch=None,
             progress: Callable[[float], bool] | None = None) -> SimResult:
    """Run the school for ``config.n_frames`` samples at ``config.fps``."""
    if not fish:
        raise ParamError("nothing to simulate: the school has no fish")
    if not all(isinstance(f, FishParams) for f in fish):
        raise ParamError("fish: every entry must be a FishParams")
    n = len(fish)
    seeds = np.arange(n) if fish_seeds is None else np.asarray(fish_seeds, dtype=np.int64)
    if seeds.shape != (n,):
        raise ParamError(f"fish_seeds: need one seed per fish ({n}), got {seeds.shape}")
    dt = float(config.dt)
    keys = rng.fish_keys(config.seed, seeds)
    P = _stack(fish, keys)
    for i, f in enumerate(fish):
        if f.selection.decision_interval < dt - 1e-12:
            raise ParamError(f"fish {i} ({f.name}): selection.decision_interval = "
                             f"{f.selection.decision_interval:g} s is shorter than the "
                             f"simulation step {dt:g} s; raise it or lower the step")
    tank = config.tank
    half = tank.size / 2.0
    margin = np.minimum(P["body_length"] / 2.0, 0.45 * half.min())
    if np.any(P["body_length"] >= tank.size.min()):
        i = int(np.argmax(P["body_length"] >= tank.size.min()))
        raise ParamError(f"fish {i} ({fish[i].name}) is {P['body_length'][i]:.3g} m long, "
                         f"larger than the tank's smallest edge {tank.size.min():.3g} m: "
                         "make the tank bigger or the fish smaller")
    R = tank.matrix[:3, :3]
    centre = tank.matrix[:3, 3]

    # ---- initial state -------------------------------------------------------------
    # Vectors are (3, n), one contiguous row per axis, and the state the output samples
    # is one (12, n) array X, so most lines below are one numpy call over the school.
    pos0, yaw0, pitch0 = _start_pose(keys, tank, margin, initial_position, initial_yaw,
                                     initial_pitch)
    max_pitch = P["max_pitch"] * DEG
    X = np.zeros((_ROWS, n))
    yaw, pitch, fin_phase, pos = X[0], X[1], X[2], X[3:6]
    speed, w_yaw, w_pitch, fear = X[6], X[7], X[8], X[9]
    angles, moved_rows, motion, w = X[0:2], X[2:6], X[6:9], X[7:9]
    pos[:] = pos0.T
    yaw[:] = yaw0
    np.clip(pitch0, -max_pitch, max_pitch, out=pitch)
    speed[:] = 0.3 * P["max_speed"] * rng.uniform(keys, _INIT_COUNTER, 4)
    fin_phase[:] = 2 * math.pi * rng.uniform(keys, _INIT_COUNTER, 5)
    module = np.full(n, CRUISE, dtype=np.int64)
    decision_count = np.zeros(n, dtype=np.int64)
    interval_steps = np.maximum(1, np.round(P["decision_interval"] / dt)).astype(np.int64)
    next_decision = np.zeros(n, dtype=np.int64)
    next_due = 0  # the earliest next_decision, a Python int: no array test per step
    r_theta = np.zeros(n)
    r_phi = np.zeros(n)
    wall_until = np.full(n, -np.inf)
    wall_dir = np.zeros((3, n))
    food_until = np.full(n, -np.inf)
    food_idx = np.zeros(n, dtype=np.int64)
    contained = np.zeros(n, dtype=np.int64)
    separated = np.zeros(n, dtype=np.int64)
    counts = np.zeros((2, 4, 4), dtype=np.int64)
    food = config.food
    m_food = food.count if food is not None else 0
    eaten_time = np.full(m_food, np.nan)
    eaten_by = np.full(m_food, -1, dtype=np.int64)
    alive = np.ones(m_food, dtype=bool)
    burst = np.zeros(n, dtype=bool)
    obstacles, predator, goal = config.obstacles, config.predator, config.goal

    # Derived per-fish constants.
    inertia = P["mass"] * P["body_radius"] ** 2
    drag_v = P["c_d"] * P["rho"] * P["area_v"] / 2.0
    drag_w = P["c_d"] * P["rho"] * P["area_w"] / 2.0
    cos_half_fov = np.cos(np.minimum(P["fov"], 360.0) * DEG / 2.0)
    see_all = P["fov"] >= 360.0
    view = P["view_range"]
    memory = P["memory_time"]
    max_steer = P["max_steer"] * DEG
    a_theta, a_phi = P["a_theta"] * DEG, P["a_phi"] * DEG
    lead = P["steer_lead"]
    half_len = P["body_length"] / 2.0
    rows = np.arange(n)
    posture_bias = P["posture_bias"]  # deg per deg: the same factor in radians
    force = P["force"]
    boost = P["boost"] - 1.0
    speed_boost = P["speed_boost"] - 1.0
    max_speed = P["max_speed"]
    max_w = np.maximum(P["max_angular_speed"], 1e-300)
    # Drag factor per module (accelerate, glide, cruise, brake), times dt: eqs. 12-16.
    zero = np.zeros(n)
    bv_table = np.stack([zero, drag_v, zero, P["b_v"] * drag_v], axis=1) * dt
    bw_table = np.stack([zero, drag_w, drag_w, P["b_w"] * drag_w], axis=1) * dt
    gain_v = dt / P["mass"]  # eqs. 8 and 10: speed change per newton of thrust
    gain_w = dt / inertia  # eqs. 9 and 11: turn-rate change per newton
    schooling = bool(np.any(P["separation"] + P["alignment"] + P["attraction"] > 0))
    min_sep = P["min_distance"] * P["body_length"] * (P["separation"] > 0)
    separating = schooling and bool(np.any(min_sep > 0))
    startle_on = predator is not None and bool(np.any(P["distance"] > 0))
    goal_on = goal is not None and bool(np.any(P["weight"] > 0))
    obstacle_gap = P["clearance"] * P["body_length"]
    sense_steps = max(1, round(config.sense_interval / dt))
    calm_decay = np.exp(-dt * sense_steps / P["calm_time"])

    # ---- output buffer and sampling plan --------------------------------------------
    rate = 1.0 / dt
    times, s_step, s_frac = _sample_plan(float(config.fps), int(config.n_frames), rate)
    T = len(times)
    OUT = np.empty((T, _ROWS, n))
    total_steps = int(s_step[-1]) + 1
    bounds = np.searchsorted(s_step, np.arange(total_steps + 1), side="left").tolist()
    report_every = max(1, total_steps // 100)
    # Every decision's three draws (module, R(a_theta), R(a_phi)), made up front: a draw
    # depends only on the fish and its decision count, never on when it is taken.
    n_draws = int(total_steps // interval_steps.min()) + 2
    counter = np.arange(n_draws)[None, :]
    draws = np.stack([rng.uniform(keys[:, None], counter, 0),
                      rng.symmetric(keys[:, None], counter, 1),
                      rng.symmetric(keys[:, None], counter, 2)])  # (3, n, n_draws)

    # ---- per-step constants and scratch buffers -------------------------------------
    # Every constant is a full-size array and every result has a buffer (``out=``):
    # numpy charges about a microsecond per call for a Python scalar operand or a new
    # array, which at school sizes costs more than the arithmetic itself.
    aligned = bool(np.array_equal(R, np.eye(3)))
    RT = np.ascontiguousarray(R.T)

    def full(value, shape=(n,)) -> np.ndarray:
        return np.ascontiguousarray(np.broadcast_to(value, shape), dtype=np.float64)

    c3 = full(centre[:, None], (3, n))
    half3 = full(half[:, None], (3, n))
    lim3 = np.ascontiguousarray((half[None, :] - margin[:, None]).T)  # (3, n)
    neg_lim3 = -lim3
    view3 = full(view, (3, n))
    gain3 = full(-2.0 / np.maximum(view, 1e-9), (3, n))
    two3 = full(2.0, (3, n))
    # A wall is a target when it is within range and in view ahead (heading toward it).
    facing_min = np.maximum(np.where(see_all, -1.0, cos_half_fov), 0.0)
    fmin3 = full(facing_min, (3, n))
    one2, zero1 = full(1.0, (2, n)), np.zeros(n)
    dt1, dt2 = full(dt), full(dt, (2, n))
    max_off2, neg_max_off2, half_pi2 = full(MAX_OFF, (2, n)), full(-MAX_OFF, (2, n)), \
        full(HALF_PI, (2, n))
    lead2, steer2 = full(lead, (2, n)), full(max_steer, (2, n))
    neg_steer2 = -steer2
    neg_max_pitch = -max_pitch
    t_now = np.empty(n)
    acc = np.zeros(n, dtype=bool)
    tgt = np.zeros(n, dtype=bool)
    any_acc = False
    bvw = np.zeros((2, n))  # this module's drag factors (translation, rotation) x dt
    g_speed, g_pitch, g_yaw = np.zeros(n), np.zeros(n), np.zeros(n)
    d_speed = np.zeros(n)  # speed and turn-rate change of this step's force
    d_w = np.zeros((2, n))
    mode_b = np.zeros(n, dtype=bool)
    chasing = np.zeros(n, dtype=bool)  # fish aiming at a food item (not fleeing)
    target_dir = wall_dir
    bias = None
    sgn, dist, facing, tmp3, tmp3b, ftb = (np.empty((3, n)) for _ in range(6))
    seen, ahead_ok, out3 = (np.empty((3, n), dtype=bool) for _ in range(3))
    any_wall, bt1 = np.empty(n, dtype=bool), np.empty(n, dtype=bool)
    t1, t2, ta = np.empty(n), np.empty(n), np.empty(n)
    h, d_fwd, d_left, d_up = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    err, tmp2 = np.empty((2, n)), np.empty((2, n))
    sq = np.empty((3, n))
    prev = np.empty((_LERP, n))  # the interpolated rows at the start of the step
    OFF = np.empty((2, n))  # theta and phi offsets from 90 degrees (eqs. 3-4)
    trig = np.empty((2, n))
    kf = np.empty((4, n))  # fin phase rate per metre (eq. 17), then the forward axis
    kf[0] = 2 * math.pi / (P["stride"] * P["body_length"])
    fwd = kf[1:4]
    rates = np.empty((4, n))
    cos_a, sin_a = np.empty((2, n)), np.empty((2, n))  # of yaw and pitch
    local = np.empty((3, n))
    # Views, made once.
    X_lerp = X[:_LERP]
    fwd0, fwd1, fwd2 = fwd
    cos_y, cos_p = cos_a
    sin_y, sin_p = sin_a
    sq0, sq1, sq2, sq01 = sq[0], sq[1], sq[2], sq[0:2]
    off0, off1 = OFF
    trig0, trig1 = trig
    dw0, dw1 = d_w
    err0, err1 = err
    seen0, seen1, seen2 = seen
    mul, add, sub = np.multiply, np.add, np.subtract
    vmax, vmin, copyto = np.maximum, np.minimum, np.copyto
    nonzero = np.count_nonzero  # a test for any True, five times cheaper than .any()

    def attitude() -> None:
        """The forward axis, and cos/sin of yaw and pitch, from the current state."""
        np.cos(angles, out=cos_a)
        np.sin(angles, out=sin_a)
        mul(cos_p, cos_y, out=fwd0)
        mul(cos_p, sin_y, out=fwd1)
        copyto(fwd2, sin_p)

    def to_local() -> None:
        if aligned:
            sub(pos, c3, out=local)
        else:
            np.dot(RT, pos - c3, out=local)

    def aim(direction, share) -> None:
        """Shift phi and theta toward a world direction (3, n), ``share`` of the error.

        The error (in the body frame) is reduced by the turn rate times the steer lead
        to damp overshoot, and held within the max steer angle.
        """
        dx, dy, dz = direction
        mul(dx, cos_y, out=h)
        mul(dy, sin_y, out=ta)
        add(h, ta, out=h)
        mul(cos_p, h, out=d_fwd)
        mul(sin_p, dz, out=ta)
        add(d_fwd, ta, out=d_fwd)
        mul(dy, cos_y, out=d_left)
        mul(dx, sin_y, out=ta)
        sub(d_left, ta, out=d_left)
        mul(cos_p, dz, out=d_up)
        mul(sin_p, h, out=ta)
        sub(d_up, ta, out=d_up)
        np.arctan2(d_left, d_fwd, out=err0)
        np.hypot(d_fwd, d_left, out=ta)
        np.arctan2(d_up, ta, out=err1)
        mul(w, lead2, out=tmp2)
        sub(err, tmp2, out=err)
        vmax(err, neg_steer2, out=err)
        vmin(err, steer2, out=err)
        mul(err, share, out=err)
        add(off1, err0, out=off1)
        sub(off0, err1, out=off0)

    attitude()
    to_local()
    for step in range(total_steps):
        t = step * dt
        sense = step % sense_steps == 0
        if sense:
            t_now.fill(t)
            # -- layer 1-2: vision and sensory memory, every sensing interval ----------
            # Per axis only the wall ahead can be in view: distance to it and the cosine
            # between forward and its outward normal.
            ft = fwd if aligned else np.dot(RT, fwd, out=ftb)
            np.sign(ft, out=sgn)
            mul(sgn, local, out=dist)
            sub(half3, dist, out=dist)
            np.abs(ft, out=facing)
            np.less(dist, view3, out=seen)
            np.greater(facing, fmin3, out=ahead_ok)
            seen &= ahead_ok
            np.logical_or(seen0, seen1, out=any_wall)
            any_wall |= seen2
            if nonzero(any_wall):
                # Steer along the wall (drop the outward part of forward) and push
                # inward, harder the closer the wall.
                mul(dist, gain3, out=tmp3)
                tmp3 += two3
                tmp3 += facing
                tmp3 *= seen
                tmp3 *= sgn
                sub(fwd, tmp3 if aligned else R @ tmp3, out=tmp3b)
                copyto(wall_dir, tmp3b, where=any_wall)
                add(memory, t_now, out=t1)
                copyto(wall_until, t1, where=any_wall)
            if obstacles is not None:  # seen like walls: steer along, push away
                od, on = obstacles.sample(pos.T)
                on = on.T
                into = -(fwd * on).sum(axis=0)
                seen_o = (od < view) & (into > facing_min)
                if seen_o.any():
                    turn = (into + 2.0 + od * gain3[0]) * on
                    base = np.where(any_wall, wall_dir, fwd)
                    copyto(wall_dir, base + turn, where=seen_o)
                    copyto(wall_until, memory + t, where=seen_o)
            np.greater(wall_until, t_now, out=mode_b)
            target_dir = wall_dir
        if m_food and alive.any():  # eating is contact: checked every step
            fpos = food.at(t)
            head = (pos + fwd * half_len).T
            rel = fpos[None, :, :] - head[:, None, :]
            fd = np.linalg.norm(rel, axis=2)  # (n, m)
            eat = (fd < P["eat_distance"][:, None]) & alive[None, :]
            if eat.any():
                for j in np.flatnonzero(eat.any(axis=0)):
                    eaten_by[j] = int(np.argmax(eat[:, j]))
                    eaten_time[j] = t
                alive &= ~eat.any(axis=0)
            if not sense and chasing.any():  # the remembered food, seen from here
                target_dir = np.where(chasing, (fpos[food_idx] - head).T, target_dir)
        if sense:
            if m_food and alive.any():
                cosang = np.einsum("nmk,kn->nm", rel, fwd) / np.maximum(fd, 1e-12)
                vis = (alive[None, :] & (fd < view[:, None])
                       & (see_all[:, None] | (cosang > cos_half_fov[:, None])))
                sees_food = vis.any(axis=1)
                nearest = np.argmin(np.where(vis, fd, np.inf), axis=1)
                food_idx[sees_food] = nearest[sees_food]
                food_until[sees_food] = t + memory[sees_food]
                food_active = (food_until > t) & alive[food_idx]
                mode_b |= food_active
                chasing = food_active
                target_dir = np.where(food_active, (fpos[food_idx] - head).T, wall_dir)
            if startle_on:  # startle and flight: a fast-start burst away from the predator
                away = pos.T[:, None, :] - predator.at(t)[None, :, :]
                pd = np.linalg.norm(away, axis=2)
                k = np.argmin(pd, axis=1)
                near = pd[rows, k] < P["distance"]
                onset = near & (fear < 0.5)
                np.copyto(fear, np.where(near, 1.0, fear * calm_decay))
                if onset.any():
                    next_decision[onset] = step
                    next_due = step
                    burst |= onset
                fleeing = fear > 0.05
                chasing = chasing & ~fleeing
                flee = unit(away[rows, k]).T + (wall_until > t) * unit(wall_dir, axis=0)
                mode_b |= fleeing
                target_dir = np.where(fleeing, flee, target_dir)
            if schooling or goal_on:  # free swimming drifts with the school and the goal
                bias = np.zeros((3, n))
                if schooling:
                    bias += social_direction(pos.T, fwd.T, P, cos_half_fov, see_all).T
                if goal_on:
                    to_goal = goal.at(t)[0][:, None] - pos
                    far = np.sqrt((to_goal * to_goal).sum(axis=0)) > P["radius"]
                    bias += (P["weight"] * far) * unit(to_goal, axis=0)
            X[_MODE] = mode_b

        # -- layer 3, stage 1: Markov selection on the decision interval ---------------
        decided = step >= next_due
        if decided:
            idx = np.flatnonzero(next_decision == step)
            cd = decision_count[idx]
            if cd.max() < n_draws:
                u, s_theta, s_phi = draws[:, idx, cd]
            else:  # more decisions than planned (startles): draw these directly
                kd = keys[idx]
                u, s_theta, s_phi = (rng.uniform(kd, cd, 0), rng.symmetric(kd, cd, 1),
                                     rng.symmetric(kd, cd, 2))
            mode_i = mode_b[idx].astype(np.int64)
            cum = P["cum"][idx, mode_i, module[idx]]  # (k, 4)
            new = np.minimum((u[:, None] >= cum[:, :3]).sum(axis=1), 3)
            b = burst[idx]
            new = np.where(b, ACCELERATE, new)  # a startle forces the burst
            np.add.at(counts, (mode_i[~b], module[idx][~b], new[~b]), 1)
            module[idx] = new
            burst[idx] = False
            # -- stage 2: the module's random draws, held until the next selection ----
            r_theta[idx] = a_theta[idx] * s_theta
            r_phi[idx] = a_phi[idx] * s_phi
            decision_count[idx] += 1
            next_decision[idx] += interval_steps[idx]
            next_due = int(next_decision.min())
            X[_MODULE] = module
            np.equal(module, ACCELERATE, out=acc)
            any_acc = bool(nonzero(acc))
            mul(acc, gain_v, out=g_speed)
            mul(acc, gain_w, out=g_pitch)
            np.negative(g_pitch, out=g_yaw)
            bvw[0] = bv_table[rows, module]
            bvw[1] = bw_table[rows, module]

        # -- layer 3-4: motion generation and actuator --------------------------------
        if any_acc:
            # Posture control bias (balance sense) and target aiming shift theta/phi.
            mul(posture_bias, pitch, out=off0)
            off0 += r_theta
            copyto(off1, r_phi)
            np.logical_and(acc, mode_b, out=tgt)
            if nonzero(tgt):
                aim(target_dir, tgt)
            if bias is not None:
                share = (acc & ~tgt) * np.minimum(np.sqrt((bias * bias).sum(axis=0)), 1.0)
                aim(bias, share)
            vmax(OFF, neg_max_off2, out=OFF)
            vmin(OFF, max_off2, out=OFF)
            OFF += half_pi2  # theta and phi, eqs. 3-4
            f_now = force * (1.0 + boost * fear) if startle_on else force
            np.cos(OFF, out=trig)  # cos theta, cos phi
            np.sin(OFF, out=OFF)  # sin theta, sin phi
            # eq. 6: paper y (up) pitches the fish (eqs. 9, 11).
            mul(trig0, f_now, out=dw1)
            dw1 *= g_pitch
            # eq. 5: paper x (right) yaws the fish to the right.
            mul(off0, f_now, out=t2)  # |F| sin theta
            mul(t2, trig1, out=dw0)
            dw0 *= g_yaw
            # eq. 7: paper z, thrust along the body axis (eqs. 8, 10).
            mul(t2, off1, out=d_speed)
            d_speed *= g_speed
            speed += d_speed
            w += d_w
        # Glide, cruise and brake: drag D = C_D rho u^2 S / 2 (eqs. 12-16) on speed and
        # on angular speed. Coefficients are >= 0 by validation, so only the bound
        # D dt <= 1 is needed.
        mul(motion, motion, out=sq)
        sq1 += sq2
        sq01 *= bvw
        vmin(sq01, one2, out=sq01)
        sub(one2, sq01, out=sq01)
        speed *= sq0
        w *= sq1
        # Physical constraints: maximum speed and angular speed.
        cap = max_speed * (1.0 + speed_boost * fear) if startle_on else max_speed
        vmax(speed, zero1, out=speed)
        vmin(speed, cap, out=speed)
        np.hypot(w_yaw, w_pitch, out=t1)
        vmax(t1, max_w, out=t1)
        np.divide(max_w, t1, out=t1)
        w *= t1

        # -- layer 5: move the body and beat the fin (eqs. 17-18) ----------------------
        copyto(prev, X_lerp)
        mul(w, dt2, out=trig)
        angles += trig
        np.abs(pitch, out=t1)
        np.greater(t1, max_pitch, out=bt1)
        copyto(w_pitch, zero1, where=bt1)
        vmax(pitch, neg_max_pitch, out=pitch)
        vmin(pitch, max_pitch, out=pitch)
        attitude()
        mul(speed, dt1, out=t1)
        mul(kf, t1, out=rates)  # fin phase (eq. 17) and position
        moved_rows += rates
        # Hard constraints where the soft steering failed: no two fish interpenetrate,
        # no fish enters an obstacle or leaves the tank. Each use is counted.
        if separating:
            moved, pushed = separate(pos.T, min_sep)
            pos[:] = moved.T
            separated += pushed
        if obstacles is not None:
            od, on = obstacles.sample(pos.T)
            inside = od < obstacle_gap
            if inside.any():
                contained += inside
                pos += (np.maximum(obstacle_gap - od, 0.0) * inside) * on.T
        to_local()
        np.abs(local, out=tmp3)
        np.greater(tmp3, lim3, out=out3)
        if nonzero(out3):
            outside = out3.any(axis=0)
            contained += outside
            vmax(local, neg_lim3, out=local)
            vmin(local, lim3, out=local)
            copyto(pos, local + c3 if aligned else R @ local + c3, where=outside)

        # -- sample the output instants that fall in [t, t + dt] -----------------------
        j0, j1 = bounds[step], bounds[step + 1]
        if j1 > j0:
            if j1 == j0 + 1:
                o = OUT[j0]
                o_lerp = o[:_LERP]
                sub(X_lerp, prev, out=o_lerp)
                o_lerp *= s_frac[j0]
                o_lerp += prev
                o[_LERP:] = X[_LERP:]
            else:
                fr = s_frac[j0:j1][:, None, None]
                OUT[j0:j1, :_LERP] = prev + (X_lerp - prev) * fr
                OUT[j0:j1, _LERP:] = X[_LERP:]
        if progress is not None and step % report_every == 0:
            if progress(step / total_steps) is False:
                raise SimCancelled("simulation cancelled")

    from .body import body_pose

    out_pos = np.ascontiguousarray(OUT[:, 3:6].transpose(0, 2, 1))
    out_yaw, out_pitch, out_phase, out_speed, out_wyaw, out_fear = (
        np.ascontiguousarray(OUT[:, r]) for r in (0, 1, 2, 6, 7, 9))
    out_w = np.hypot(OUT[:, 8], out_wyaw)
    out_module = OUT[:, _MODULE].astype(np.int8)
    out_mode = OUT[:, _MODE].astype(np.int8)
    del OUT

    pose = body_pose(out_phase, out_wyaw, out_speed, out_module, float(config.fps), P)
    quat = body_quaternion(out_yaw, out_pitch, pose["roll"])
    fin_max = np.array([f.fin.fin_max_angle for f in fish]) * DEG
    unique, which = _unique(fish)
    params = json.dumps({"presets": [f.to_dict() for f in unique],
                         "fish_preset": which.tolist(),
                         "config": {"fps": config.fps, "n_frames": config.n_frames,
                                    "seed": config.seed, "dt": dt,
                                    "sense_interval": config.sense_interval,
                                    "fish_seeds": seeds.tolist()}})
    return SimResult(
        time=times, position=out_pos, quaternion=quat, speed=out_speed,
        module=out_module, mode=out_mode,
        fin_angle=fin_max[None, :] * np.sin(out_phase), fin_phase=out_phase,
        yaw=out_yaw, pitch=out_pitch, angular_speed=out_w, body_length=P["body_length"],
        contained_count=contained, transition_counts=counts,
        food_eaten_time=eaten_time, food_eaten_by=eaten_by,
        tank_matrix=tank.matrix.copy(), tank_size=tank.size.copy(),
        fps=float(config.fps), params=params,
        extra={"yaw_rate": out_wyaw, "fear": out_fear, "separated_count": separated,
               **pose})
