"""The blind test's reference for power (issue 18): a correlated random walk with a
recording's speeds, in its arena.

Speed is a Gaussian AR(1) process with time constant ``tau_s`` mapped through the
normal CDF onto the recording's speed quantiles (so its distribution is the recording's);
the heading takes Gaussian steps sized for about the recording's median turn rate. A
step that would leave the arena turns the walker back towards the centre.
"""

from __future__ import annotations

import math

import numpy as np

from . import analysis

TAU_S: float = 0.5
_ERF = np.vectorize(math.erf, otypes=[float])


def inside(xy: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Points (M, 2) inside the closed polygon (K, 2), by the crossing rule."""
    a = np.asarray(polygon, dtype=float)
    b = np.roll(a, -1, axis=0)
    x, y = xy[:, 0:1], xy[:, 1:2]
    spans = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(invalid="ignore", divide="ignore"):
        cross = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (np.sum(spans & (x < cross), axis=1) % 2) == 1


def speed_series(speeds: np.ndarray, n_frames: int, n_fish: int, fps: float,
                 rng: np.random.Generator, tau_s: float = TAU_S) -> np.ndarray:
    """(T, N) speeds whose distribution is that of the samples ``speeds``."""
    phi = math.exp(-1.0 / (fps * tau_s))
    z = np.empty((n_frames, n_fish))
    z[0] = rng.standard_normal(n_fish)
    shocks = rng.standard_normal((n_frames, n_fish)) * math.sqrt(1.0 - phi * phi)
    for t in range(1, n_frames):
        z[t] = phi * z[t - 1] + shocks[t]
    u = 0.5 * (1.0 + _ERF(z / math.sqrt(2.0)))
    return np.quantile(np.sort(speeds), np.clip(u, 0.0, 1.0))


def random_walk(rec_position: np.ndarray, fps: float, arena: np.ndarray, n_fish: int,
                n_frames: int, rng: np.random.Generator, tau_s: float = TAU_S) -> np.ndarray:
    """Walk (T, N, 2) in BL at ``fps`` with the speeds and median turn rate of the
    recording ``rec_position`` (T', N', 2) in BL, inside ``arena`` (K, 2)."""
    kin = analysis.topview_kinematics(rec_position, fps)
    speeds = kin["speed"][np.isfinite(kin["speed"])]
    turn = float(np.nanmedian(kin["turn_rate"]))
    speed = speed_series(speeds, n_frames, n_fish, fps, rng, tau_s)
    # median |N(0, s)| = 0.6745 s; the central-difference heading spans two steps
    step_sd = turn / fps / 0.6745 * math.sqrt(2.0)
    lo, hi = arena.min(axis=0), arena.max(axis=0)
    pos = np.empty((n_frames, n_fish, 2))
    start = lo + (hi - lo) * rng.uniform(0.3, 0.7, (n_fish, 2))
    pos[0] = start
    heading = rng.uniform(-math.pi, math.pi, n_fish)
    turns = rng.normal(0.0, step_sd, (n_frames, n_fish))
    centre = (lo + hi) / 2.0
    for t in range(1, n_frames):
        heading = heading + turns[t]
        step = speed[t, :, None] / fps * np.stack([np.cos(heading), np.sin(heading)], -1)
        out = ~inside(pos[t - 1] + step, arena)
        if out.any():  # turn back towards the centre, keep the speed
            to_c = centre - pos[t - 1, out]
            heading[out] = np.arctan2(to_c[:, 1], to_c[:, 0]) + turns[t, out]
            step[out] = speed[t, out, None] / fps * np.stack(
                [np.cos(heading[out]), np.sin(heading[out])], -1)
        pos[t] = pos[t - 1] + step
    return pos
