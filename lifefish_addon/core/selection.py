"""Layer 3, motion selection in two stages, on each fish's decision interval.

Stage 1: the next module (accelerate, glide, cruise, brake) is drawn from the Markov
chain of the current mode (free or target-oriented). Stage 2: the module's random
draws R(a_theta) and R(a_phi), held until the next selection.

B2, the rhythm: with a rhythm variety c > 0 the time to the next decision is
T exp(sigma z - sigma^2 / 2), sigma^2 = ln(1 + c^2), z a standard normal of the fish's
decision stream: log-normal with mean T (the decision interval) and CV c.

B3, the burst variety: with a variety c > 0 each decision also draws its force's
magnitude |F| = F exp(sigma z - sigma^2 / 2), sigma^2 = ln(1 + c^2), log-normal with mean
F and CV c, held (``School.f_scale``) until the next decision.
"""

from __future__ import annotations

import numpy as np

from . import rng
from .state import ACCELERATE, MODULE_ROW, School
from .traits import Traits

_RHYTHM_SLOTS = (18, 19)  # the rhythm's two uniforms per decision (Box-Muller)
_FORCE_SLOTS = (20, 21)  # the burst variety's (B3)


class Selection:
    """The Markov chains, the decision interval and every decision's draws."""

    def __init__(self, P: Traits, keys: np.ndarray, dt: float, total_steps: int) -> None:
        self.keys = keys
        self.cum = P.cum  # cumulative transition rows (N, mode, from, to)
        self.a_theta, self.a_phi = P.accelerate.a_theta, P.accelerate.a_phi
        self.mean_steps = P.selection.decision_interval / dt
        self.interval_steps = np.maximum(1, np.round(self.mean_steps)).astype(np.int64)
        self.sigma = np.sqrt(np.log1p(P.selection.interval_cv ** 2))  # B2
        self.rhythm = bool(np.any(self.sigma > 0))
        self.f_sigma = np.sqrt(np.log1p(P.accelerate.force_cv ** 2))  # B3
        self.force_var = bool(np.any(self.f_sigma > 0))
        # Every decision's three draws (module, R(a_theta), R(a_phi)), made up front: a
        # draw depends only on the fish and its decision count, never on when it is taken.
        self.n_draws = int(total_steps // self.interval_steps.min()) + 2
        counter = np.arange(self.n_draws)[None, :]
        self.draws = np.stack([rng.uniform(keys[:, None], counter, 0),
                               rng.symmetric(keys[:, None], counter, 1),
                               rng.symmetric(keys[:, None], counter, 2)])  # (3, n, n_draws)

    def _draws(self, idx: np.ndarray, cd: np.ndarray):
        """u, s_theta, s_phi of these fish's decisions number ``cd``."""
        if cd.max() < self.n_draws:
            return self.draws[:, idx, cd]
        kd = self.keys[idx]  # more decisions than planned (startles): draw these directly
        return rng.uniform(kd, cd, 0), rng.symmetric(kd, cd, 1), rng.symmetric(kd, cd, 2)

    def _interval(self, idx: np.ndarray, cd: np.ndarray) -> np.ndarray:
        """Steps to these fish's next decision: the decision interval, or with a rhythm
        variety its log-normal draw (B2), at least one step."""
        if not self.rhythm:
            return self.interval_steps[idx]
        sig = self.sigma[idx]
        z = rng.normal(self.keys[idx], cd, _RHYTHM_SLOTS)
        steps = self.mean_steps[idx] * np.exp(sig * z - 0.5 * sig * sig)
        return np.maximum(1, np.round(steps)).astype(np.int64)

    def decide(self, s: School, step: int) -> None:
        """Stages 1 and 2 for the fish whose decision falls on this step."""
        idx = np.flatnonzero(s.next_decision == step)
        cd = s.decision_count[idx]
        u, s_theta, s_phi = self._draws(idx, cd)
        mode_i = s.mode[idx].astype(np.int64)
        was = s.module[idx]
        cum = self.cum[idx, mode_i, was]  # (k, 4)
        new = np.minimum((u[:, None] >= cum[:, :3]).sum(axis=1), 3)
        b = s.burst[idx]
        new = np.where(b, ACCELERATE, new)  # a startle forces the burst
        np.add.at(s.counts, (mode_i[~b], was[~b], new[~b]), 1)
        s.module[idx] = new
        s.burst[idx] = False
        s.r_theta[idx] = self.a_theta[idx] * s_theta  # stage 2: R(a_theta), R(a_phi)
        s.r_phi[idx] = self.a_phi[idx] * s_phi
        if self.force_var:  # B3: |F| / F log-normal, mean 1 and CV c
            sig = self.f_sigma[idx]
            z = rng.normal(self.keys[idx], cd, _FORCE_SLOTS)
            s.f_scale[idx] = np.exp(sig * z - 0.5 * sig * sig)
        s.next_decision[idx] += self._interval(idx, cd)
        s.decision_count[idx] += 1
        s.next_due = int(s.next_decision.min())
        s.X[MODULE_ROW] = s.module
        np.equal(s.module, ACCELERATE, out=s.acc)
        s.any_acc = bool(np.count_nonzero(s.acc))
