"""J1, the turn jitter: a small yaw rate that wanders on its own, an Ornstein-Uhlenbeck
process of stationary sd ``turn_jitter`` and correlation time ``jitter_time``, added to
the heading each step in every module (real fish never swim dead straight: the
blind test of docs/REAL_FISH.md).

Exact discretisation: x' = a x + sd sqrt(1 - a^2) z with a = exp(-dt / tau) and z a
standard normal from the fish's own counter-based stream (``rng.py``, counter = the
step), so a fish's jitter depends only on the seed and the fish. The process starts
in its stationary distribution.
"""

from __future__ import annotations

import numpy as np

from . import rng
from .state import School
from .traits import Traits

_SLOTS = (16, 17)  # the jitter's two uniforms per step (Box-Muller)
_START = 1 << 41  # counter of the stationary start draw


class Jitter:
    """Each fish's jitter yaw rate (rad/s) and its step."""

    def __init__(self, P: Traits, keys: np.ndarray, dt: float) -> None:
        sd, tau = P.actuator.turn_jitter, P.actuator.jitter_time
        self.on = bool(np.any(sd > 0))
        self.keys, self.dt = keys, dt
        self.a = np.exp(-dt / tau)
        self.b = sd * np.sqrt(1.0 - self.a * self.a)
        self.rate = sd * rng.normal(keys, _START, _SLOTS) if self.on else np.zeros(len(keys))

    def step(self, s: School, step: int) -> None:
        """Advance the yaw rate one step and turn the heading by it."""
        self.rate *= self.a
        self.rate += self.b * rng.normal(self.keys, step, _SLOTS)
        s.yaw += self.rate * self.dt
