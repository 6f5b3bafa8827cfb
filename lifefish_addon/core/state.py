"""The school's state: one struct of arrays, made once and passed to every layer.

Vectors are (3, N), one contiguous row per axis. The rows that the output samples are
one (12, N) array ``X``; the named fields are views of it, so a layer that writes
``school.speed`` writes ``X``. No layer keeps a copy of any of this.
"""

from __future__ import annotations

import math

import numpy as np

from . import rng
from .params import ACCELERATE, BRAKE, CRUISE, FREE, GLIDE, TARGET, ParamError  # noqa: F401
from .traits import Traits
from .world import Tank

FLEEING = 0.05  # fear above which a fish flees (and brakes for nothing)
# Rows of X: yaw, pitch, fin phase, position (3), speed, turn rates (yaw, pitch) and fear
# are interpolated between steps when sampled (so every channel is sampled alike at any
# frame rate); module and mode are held.
ROWS, LERP, MODULE_ROW, MODE_ROW = 12, 10, 10, 11
_INIT_COUNTER = (1 << 40) + 64  # counters reserved for default initial states


class School:
    """Position, attitude (theta, phi live in the actuator), speed, turn rates, module,
    mode, memory timers, fin phase, fear and the counters, for N fish."""

    __slots__ = (
        "n", "X", "yaw", "pitch", "fin_phase", "pos", "speed", "w_yaw", "w_pitch", "fear",
        "angles", "moved", "motion", "w", "lerp_rows", "held_rows", "rate_rows", "fwd",
        "fwd_x", "fwd_y", "fwd_z",
        "cos_a", "sin_a", "cos_yaw", "cos_pitch", "sin_yaw", "sin_pitch", "local",
        "module", "mode", "acc", "any_acc", "decision_count", "next_decision", "next_due",
        "burst", "r_theta", "r_phi", "f_scale", "wall_until", "wall_dir", "food_until", "food_idx",
        "chasing", "target_dir", "bias", "alive", "eaten_time", "eaten_by", "contained",
        "separated", "collided", "avoid_dir", "avoid_w", "counts")

    def __init__(self, n: int, m_food: int) -> None:
        self.n = n
        X = self.X = np.zeros((ROWS, n))
        self.yaw, self.pitch, self.fin_phase, self.pos = X[0], X[1], X[2], X[3:6]
        self.speed, self.w_yaw, self.w_pitch, self.fear = X[6], X[7], X[8], X[9]
        self.angles, self.moved, self.motion, self.w = X[0:2], X[2:6], X[6:9], X[7:9]
        self.lerp_rows, self.held_rows = X[:LERP], X[LERP:]
        # Row 0: the fin's phase per metre swum, k of eq. 17 (set by the body); rows 1-3:
        # the forward axis. One product with speed dt advances fin phase and position.
        self.rate_rows = np.zeros((4, n))
        self.fwd = self.rate_rows[1:4]
        self.fwd_x, self.fwd_y, self.fwd_z = self.fwd
        self.cos_a, self.sin_a = np.empty((2, n)), np.empty((2, n))  # of yaw and pitch
        self.cos_yaw, self.cos_pitch = self.cos_a
        self.sin_yaw, self.sin_pitch = self.sin_a
        self.local = np.empty((3, n))  # position in tank coordinates
        self.module = np.full(n, CRUISE, dtype=np.int64)
        self.mode = np.zeros(n, dtype=bool)  # True: target-oriented
        self.acc = np.zeros(n, dtype=bool)  # module == ACCELERATE
        self.any_acc = False
        self.decision_count = np.zeros(n, dtype=np.int64)
        self.next_decision = np.zeros(n, dtype=np.int64)  # step of each fish's next choice
        self.next_due = 0  # the earliest next_decision, a Python int
        self.burst = np.zeros(n, dtype=bool)  # a startle forces the next choice
        self.r_theta, self.r_phi = np.zeros(n), np.zeros(n)  # R(a_theta), R(a_phi)
        self.f_scale = np.ones(n)  # B3: this decision's |F| / F
        self.wall_until, self.wall_dir = np.full(n, -np.inf), np.zeros((3, n))
        self.food_until, self.food_idx = np.full(n, -np.inf), np.zeros(n, dtype=np.int64)
        self.chasing = np.zeros(n, dtype=bool)  # aiming at a food item (not fleeing)
        self.target_dir = self.wall_dir  # the remembered target's direction (3, N)
        self.bias = None  # the free-swimming drift (school, goal), (3, N) or None
        self.alive = np.ones(m_food, dtype=bool)
        self.eaten_time = np.full(m_food, np.nan)
        self.eaten_by = np.full(m_food, -1, dtype=np.int64)
        self.contained = np.zeros(n, dtype=np.int64)
        self.separated = np.zeros(n, dtype=np.int64)
        self.collided = np.zeros(n, dtype=np.int64)  # steps a body was pushed out of another
        self.avoid_dir, self.avoid_w = None, None  # steering past bodies ahead (3, N), (N,)
        self.counts = np.zeros((2, 4, 4), dtype=np.int64)  # transitions (mode, from, to)


def new_school(keys: np.ndarray, P: Traits, tank: Tank, margin: np.ndarray, m_food: int,
               initial_position=None, initial_yaw=None, initial_pitch=None) -> School:
    """The school at t = 0: given or drawn poses, speeds and fin phases, cruising."""
    n = len(keys)
    pos0, yaw0, pitch0 = _start_pose(keys, tank, margin, initial_position, initial_yaw,
                                     initial_pitch)
    s = School(n, m_food)
    max_pitch = P.posture.max_pitch
    s.pos[:] = pos0
    s.yaw[:] = yaw0
    np.clip(pitch0, -max_pitch, max_pitch, out=s.pitch)
    s.speed[:] = 0.3 * P.actuator.max_speed * rng.uniform(keys, _INIT_COUNTER, 4)
    s.fin_phase[:] = 2 * math.pi * rng.uniform(keys, _INIT_COUNTER, 5)
    return s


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
    """Start positions (3, n), headings and pitches: the given ones (checked; rows (n, 3),
    one per fish) or drawn per fish."""
    n = len(keys)
    lim = tank.size[:, None] / 2.0 - margin
    R, centre = tank.rotation, tank.matrix[:3, 3][:, None]
    if initial_position is None:
        u3 = np.stack([rng.symmetric(keys, _INIT_COUNTER, k) for k in range(3)])
        if tank.round:  # the square of draws mapped onto the disc, radius by radius
            r = np.hypot(u3[0], u3[1])
            u3[:2] *= np.abs(u3[:2]).max(axis=0) / np.maximum(r, 1e-300)
        pos = centre + R @ (u3 * lim * 0.8)
    else:
        pos = _floats(initial_position, (n, 3), "initial positions")
        local = tank.to_local(pos)
        out = ~tank.inside(local, tol=1e-9)
        if np.any(out):
            i = int(np.argmax(out))
            raise ParamError(f"fish {i} starts outside the tank at "
                             f"{np.round(pos[i], 4).tolist()}: move it inside the tank object")
        pos = centre + R @ tank.clamp(local.T, lim)
    yaw = (rng.symmetric(keys, _INIT_COUNTER, 3) * math.pi if initial_yaw is None
           else _floats(initial_yaw, (n,), "initial yaw"))
    pitch = np.zeros(n) if initial_pitch is None else _floats(initial_pitch, (n,),
                                                               "initial pitch")
    return pos, yaw, pitch
