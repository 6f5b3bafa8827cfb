"""Layer 2, sensory memory and mode: a target seen is remembered for ``memory_time``;
while any is remembered the fish swims target-oriented, otherwise free. Fear of a
predator decays over ``calm_time``. Arrays are (3, n) columns, one per fish, and the
food's (3, m) (``Points.at``).
"""

from __future__ import annotations

import numpy as np
from numpy import add, copyto, greater

from .behaviours import unit
from .state import FLEEING, MODE_ROW, School
from .traits import Traits


class Memory:
    """What each fish remembers: wall or obstacle, food item, predator (fear)."""

    def __init__(self, P: Traits, dt: float, sense_steps: int, n: int) -> None:
        self.memory = P.senses.memory_time
        self.calm_decay = np.exp(-dt * sense_steps / P.startle.calm_time)
        self.t_now = np.empty(n)
        self.until = np.empty(n)

    def look_at(self, t: float) -> None:
        """Start a sensing instant at time t."""
        self.t_now.fill(t)

    def wall(self, s: School, seen: np.ndarray, direction: np.ndarray) -> None:
        """Remember the steer away from a wall or obstacle seen now."""
        copyto(s.wall_dir, direction, where=seen)
        add(self.memory, self.t_now, out=self.until)
        copyto(s.wall_until, self.until, where=seen)

    def wall_mode(self, s: School) -> None:
        """Target-oriented while a wall is remembered; the target is its steer."""
        greater(s.wall_until, self.t_now, out=s.mode)
        s.target_dir = s.wall_dir

    def food(self, s: School, t: float, sees: np.ndarray, nearest: np.ndarray,
             fpos: np.ndarray, head: np.ndarray) -> None:
        """Remember the nearest item seen; chase a remembered item that is still there."""
        s.food_idx[sees] = nearest[sees]
        s.food_until[sees] = t + self.memory[sees]
        active = (s.food_until > t) & s.alive[s.food_idx]
        s.mode |= active
        s.chasing = active
        s.target_dir = np.where(active, fpos[:, s.food_idx] - head, s.wall_dir)

    def chase(self, s: School, fpos: np.ndarray, head: np.ndarray) -> None:
        """Between sensing instants: the remembered item, seen from where the head is now."""
        if s.chasing.any():
            s.target_dir = np.where(s.chasing, fpos[:, s.food_idx] - head, s.target_dir)

    def fear(self, s: School, step: int, t: float, near: np.ndarray, away: np.ndarray
             ) -> None:
        """Startle and flight: a fish near a predator is afraid (fear 1, decaying after);
        a new fright forces a burst at this step; fleeing overrides the chase. ``away``
        (3, n) points off the nearest predator."""
        onset = near & (s.fear < 0.5)
        copyto(s.fear, np.where(near, 1.0, s.fear * self.calm_decay))
        if onset.any():
            s.next_decision[onset] = step
            s.next_due = step
            s.burst |= onset
        fleeing = s.fear > FLEEING
        s.chasing = s.chasing & ~fleeing
        flee = unit(away) + (s.wall_until > t) * unit(s.wall_dir)
        s.mode |= fleeing
        s.target_dir = np.where(fleeing, flee, s.target_dir)

    @staticmethod
    def settle(s: School) -> None:
        """The mode as sensed this instant, into the sampled state."""
        s.X[MODE_ROW] = s.mode
