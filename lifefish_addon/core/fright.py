"""S1, spontaneous startles (beyond the paper; issue 18): a fish startles on its own, with
no predator in sight, at a mean rate of ``startle.rate`` per second.

Tracked zebrafish make rare fast starts that nothing in the tank set off: the 8 fish's
second half holds one where five of them reach 10-22 BL/s at 150-220 BL/s^2 within 0.1 s
(their bursts' 90th percentile speed is 3-4 BL/s), and such few samples set a whole
recording's acceleration kurtosis (docs/REAL_FISH.md). At each sensing instant a fish
startles with probability 1 - exp(-rate dt_sense), from its own counter-based stream
(``rng.py``, counter = the step), and flees in a direction drawn uniformly in the
horizontal plane: the startle and flight of a predator's fright (fear 1, the burst
forced at once, ``memory.fear``), which ``startle.calm_time`` calms.
"""

from __future__ import annotations

import math

import numpy as np

from . import rng
from .traits import Traits

_SLOTS = (22, 23)  # the startle's draw and its direction, per sensing instant


class Fright:
    """Each fish's spontaneous startles: whether it startles at a sensing instant, and
    which way it flees."""

    def __init__(self, P: Traits, keys: np.ndarray, sense_dt: float) -> None:
        rate = P.startle.rate
        self.on = bool(np.any(rate > 0))
        self.keys = keys
        self.chance = -np.expm1(-rate * sense_dt)  # 1 - exp(-rate dt_sense)

    def startled(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """(n,) True for the fish that startle at this step, and (3, n) the way they flee
        (unit, horizontal)."""
        hit = rng.uniform(self.keys, step, _SLOTS[0]) < self.chance
        angle = 2.0 * math.pi * rng.uniform(self.keys, step, _SLOTS[1])
        return hit, np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
