"""S1, spontaneous startles (beyond the paper; issue 18): a fish startles on its own, with
no predator in sight, at a mean rate of ``startle.rate`` per second.

Tracked zebrafish make rare fast starts that nothing in the tank set off: the 8 fish's
second half holds one where five of them reach 10-22 BL/s at 150-220 BL/s^2 within 0.1 s
(their bursts' 90th percentile speed is 3-4 BL/s), and such few samples set a whole
recording's acceleration kurtosis (docs/REAL_FISH.md). At each sensing instant a fish
startles with probability 1 - exp(-rate dt_sense), from its own counter-based stream
(``rng.py``, counter = the step), and flees in a direction drawn uniformly in the
horizontal plane, mirrored off a side wall within its view range that it would lead
into (a startled fish flees from the glass, not into it): the startle and flight of a
predator's fright (fear 1, the burst forced at once, ``memory.fear``), which
``startle.calm_time`` calms.
"""

from __future__ import annotations

import math

import numpy as np

from . import rng
from .traits import Traits
from .world import Tank

_SLOTS = (22, 23)  # the startle's draw and its direction, per sensing instant


class Fright:
    """Each fish's spontaneous startles: whether it startles at a sensing instant, and
    which way it flees."""

    def __init__(self, P: Traits, keys: np.ndarray, sense_dt: float, tank: Tank) -> None:
        rate = P.startle.rate
        self.on = bool(np.any(rate > 0))
        self.keys = keys
        self.chance = -np.expm1(-rate * sense_dt)  # 1 - exp(-rate dt_sense)
        self.tank, self.reach = tank, P.senses.view_range

    def startled(self, step: int, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) True for the fish that startle at this step, and (3, n) the way they flee
        (unit, horizontal), off the glass in view (``off_the_glass``); ``local``: the
        fish's tank-frame positions (3, n)."""
        hit = rng.uniform(self.keys, step, _SLOTS[0]) < self.chance
        angle = 2.0 * math.pi * rng.uniform(self.keys, step, _SLOTS[1])
        way = np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
        return hit, off_the_glass(way, local, self.tank, self.reach)


def off_the_glass(way: np.ndarray, local: np.ndarray, tank: Tank, reach: np.ndarray
                  ) -> np.ndarray:
    """The ways (3, n) fish flee, turned off the side glass: where a fish is within
    ``reach`` (n,) of a side wall and its way leads into it, the way is mirrored in that
    wall (its part along the outward normal reversed), so a startled fish flees from
    the glass it sees instead of into it. ``local``: the fish's tank-frame positions."""
    w = way.copy() if tank.aligned else tank.inverse @ way
    if tank.round:
        r = np.maximum(np.hypot(local[0], local[1]), 1e-12)
        normal = local[:2] / r
        out = (w[:2] * normal).sum(axis=0)
        w[:2] -= 2.0 * ((tank.radius - r < reach) & (out > 0.0)) * out * normal
    else:
        for i in (0, 1):
            gap = tank.size[i] / 2.0 - np.sign(w[i]) * local[i]
            w[i] = np.where(gap < reach, -w[i], w[i])
    return w if tank.aligned else tank.rotation @ w
