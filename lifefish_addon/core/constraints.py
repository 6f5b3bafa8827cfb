"""Hard constraints, where the soft steering failed: no two fish interpenetrate, no fish
enters an obstacle or leaves the tank. Each use is counted per fish.

A cylinder holds a fish radially and in height, a box per axis. Bodies
(``collision.py``, C6) are resolved last, inside the tank (the clamp runs
in every pass, so a push never leaves a fish outside it), on a Verlet pair list that
is rebuilt only when some fish has moved half its skin since it was made. A fish
pushed off its course turns toward where it goes (``slip.py``, C7); the bodies are
then resolved once more at their new headings.

Equation codes (R, C, H): docs/MODEL.md#equation-codes.
"""

from __future__ import annotations

import numpy as np
from numpy import absolute, copyto, count_nonzero, greater, maximum, minimum, subtract

from . import collision, slip
from .behaviours import separate
from .body import Body
from .state import School
from .traits import Traits
from .world import SimConfig

FOLLOW_PASSES = 3  # turns toward the motion (C7) a step, each of the cap, each kept clear
SKIN_STEPS = 8  # steps of top speed a Verlet pair list stays valid for (at least 4)


class Constraints:
    """The tank's frame and the fish's margins, the obstacles, the minimum distances."""

    def __init__(self, P: Traits, config: SimConfig, margin: np.ndarray, schooling: bool,
                 n: int) -> None:
        tank = config.tank
        half = tank.size / 2.0
        self.R, self.RT, self.aligned = tank.rotation, tank.inverse, tank.aligned
        self.c3 = np.ascontiguousarray(np.broadcast_to(tank.matrix[:3, 3][:, None], (3, n)))
        self.lim3 = np.ascontiguousarray(half[:, None] - margin)  # (3, n)
        self.neg_lim3 = -self.lim3
        self.min_sep = P.schooling.min_distance * P.fin.body_length * (P.schooling.separation > 0)
        self.separating = schooling and bool(np.any(self.min_sep > 0))
        self.obstacles = config.obstacles
        self.gap = P.obstacle.clearance * P.fin.body_length
        self.tmp3, self.out3 = np.empty((3, n)), np.empty((3, n), dtype=bool)
        self.length, self.thickness = P.fin.body_length, P.collision.thickness
        self.bodies = n > 1 and bool(np.any(self.thickness > 0))
        # The list's skin: SKIN_STEPS steps at the top speed (raised by fear); its reach
        # adds the bodies' skin gap (C6: pairs that close to it are pushed).
        top = float((P.actuator.max_speed * np.maximum(P.startle.speed_boost, 1.0)).max())
        self.skin = SKIN_STEPS * top * float(config.dt)
        alpha = P.collision.max_slip  # C7: the slip limit (radians), off at 0
        self.slipping = bool(np.any(alpha > 0))
        self.body_skin = slip.SKIN if self.slipping else collision.SKIN  # C6's gap share
        self.reach = self.skin + self.body_skin * float((self.thickness * self.length).max())
        self.pairs, self.built = None, None
        self.tank, self.round = tank, tank.round  # a cylinder: held radially and in height
        self.r_lim, self.z_lim = self.lim3[0].copy(), self.lim3[2].copy()
        self.cos_slip = np.where(alpha > 0, np.cos(alpha), -2.0)  # -2: never turns
        self.turn_cap = slip.TURN_RATE * float(config.dt)  # the most C7 turns in a step
        self.least = slip.SLIP_SPEED * P.fin.body_length * float(config.dt)
        self.dt, self.max_pitch = float(config.dt), P.posture.max_pitch
        self.start = np.empty((3, n))

    def to_local(self, s: School) -> None:
        """Positions into tank coordinates (the senses read them too)."""
        if self.aligned:
            subtract(s.pos, self.c3, out=s.local)
        else:
            np.dot(self.RT, s.pos - self.c3, out=s.local)

    def place(self, s: School) -> None:
        """The start: fish placed closer than the constraints allow are pushed apart
        (inside the tank) before the first frame is taken; no use is counted and no
        fish turns (C7), so the first step does not jump."""
        counts = [c.copy() for c in (s.separated, s.contained, s.collided)]
        self.apply(s, turn=False)
        s.separated[:], s.contained[:], s.collided[:] = counts

    def apply(self, s: School, turn: bool = True) -> None:
        """Separate, push out of obstacles, keep inside the tank (within the margin);
        then, with ``turn``, C7 turns the pushed fish."""
        pos, pushed = s.pos, np.zeros(s.n, dtype=bool)
        if self.slipping:
            copyto(self.start, pos)
        if self.separating:
            vel, most = None, None
            if self.slipping:  # C6b, and the push held to what C7 can follow
                vel = s.speed * s.fwd
                most = self.dt * np.maximum(slip.PUSH_FLOOR * self.length,
                                            slip.PUSH_SLANT * s.speed)
            moved, by_school = separate(pos, self.min_sep, vel, most)
            pos[:] = moved
            s.separated += by_school
            pushed |= by_school
        if self.obstacles is not None:
            od, on = self.obstacles.sample(pos)
            inside = od < self.gap
            if inside.any():
                s.contained += inside
                pos += (maximum(self.gap - od, 0.0) * inside) * on
        self.to_local(s)
        if self.round:
            self._hold_round(s)
        else:
            self._hold_box(s)
        hit = self.resolve_bodies(s) if self.bodies else None
        if hit is not None:
            pushed |= hit
        if turn and self.slipping and pushed.any():
            hit = self._follow_all(s, pushed, hit)
        if hit is not None:
            s.collided += hit

    def _follow_all(self, s: School, pushed: np.ndarray, hit: np.ndarray | None
                    ) -> np.ndarray | None:
        """C7 for the pushed fish: up to ``FOLLOW_PASSES`` turns of the cap, each kept
        clear, then one resolution of what the turns left within the skin; the fish
        the bodies' constraint acted on (``hit`` with those added)."""
        moved = np.zeros(s.n, dtype=bool)
        for _ in range(FOLLOW_PASSES):
            turned = self._follow(s, pushed)
            if not turned.any():
                break
            moved |= turned
        if self.bodies and moved.any():
            hit |= self.resolve_bodies(s, first=False, turned=moved)
        return hit

    def _follow(self, s: School, pushed: np.ndarray) -> np.ndarray:
        """C7: each fish another fish pushed (``pushed``: a body or the minimum
        distance) more than the slip limit off its axis turns toward its realised motion
        (the swim plus all the pushes); which did. The glass and the rocks alone turn
        no fish: one held against them by its own aim (fleeing into a corner, nosing at
        food) would turn back and forth between the aim and the push, every step."""
        motion = s.pos - self.start
        motion += (s.speed * self.dt) * s.fwd
        fwd, turned = slip.follow(s.fwd, slip.reachable(motion, self.max_pitch),
                                  np.where(pushed, self.least, np.inf), self.cos_slip,
                                  self.turn_cap)
        if not turned.any():
            return turned
        yaw, pitch = slip.angles(fwd, s.yaw, self.max_pitch)
        slip.stop_opposed(s.w_yaw, yaw - s.yaw, turned)
        slip.stop_opposed(s.w_pitch, pitch - s.pitch, turned)
        if self.bodies:
            fwd = np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw),
                            np.sin(pitch)])
            turned = self._clear(s, fwd, turned)
        s.yaw[turned], s.pitch[turned] = yaw[turned], pitch[turned]
        Body.attitude(s)
        return turned

    def _clear(self, s: School, fwd: np.ndarray, turned: np.ndarray) -> np.ndarray:
        """C7's turns that keep clear: a fish whose turned body (axes ``fwd`` (3, n))
        would come nearer another than the skin, and nearer than before, keeps its
        heading (a turn never pushes a neighbour); which fish still turn."""
        if self.pairs is None:
            return turned
        i, j = self.pairs
        near = turned[i] | turned[j]
        if not near.any():
            return turned
        i, j = i[near], j[near]
        p = s.pos
        g_now = collision.gaps(*collision.capsules(p, s.fwd, self.length, self.thickness),
                               i, j)[0]
        a, b, r = collision.capsules(p, fwd, self.length, self.thickness)
        g_new = collision.gaps(a, b, r, i, j)[0]
        tol = collision.TOUCH * (r[i] + r[j])  # rounding is no turn toward a body
        bad = (g_new < self.body_skin * (r[i] + r[j]) - tol) & (g_new < g_now - tol)
        if not bad.any():
            return turned
        keep = turned.copy()
        keep[i[bad]] = False
        keep[j[bad]] = False
        return keep

    def _hold_box(self, s: School) -> None:
        """Each fish outside the box (within its margin) clamped back, counted."""
        pos, local = s.pos, s.local
        absolute(local, out=self.tmp3)
        greater(self.tmp3, self.lim3, out=self.out3)
        if count_nonzero(self.out3):
            outside = self.out3.any(axis=0)
            s.contained += outside
            maximum(local, self.neg_lim3, out=local)
            minimum(local, self.lim3, out=local)
            copyto(pos, local + self.c3 if self.aligned else self.R @ local + self.c3,
                      where=outside)

    def _hold_round(self, s: School) -> None:
        """Each fish outside the cylinder (within its margin) pulled back radially and
        in height, counted."""
        local = s.local
        r = np.hypot(local[0], local[1])
        outside = (r > self.r_lim) | (np.abs(local[2]) > self.z_lim)
        if not outside.any():
            return
        s.contained += outside
        local[:2] *= np.where(r > self.r_lim, self.r_lim / np.maximum(r, 1e-300), 1.0)
        np.clip(local[2], -self.z_lim, self.z_lim, out=local[2])
        copyto(s.pos, local + self.c3 if self.aligned else self.R @ local + self.c3,
               where=outside)

    def _inside(self, p: np.ndarray) -> np.ndarray:
        """Positions (3, n) clamped into the tank within each fish's margin."""
        if self.round:
            return self.R @ self.tank.clamp(self.RT @ (p - self.c3), self.lim3) + self.c3
        if self.aligned:
            return np.clip(p - self.c3, self.neg_lim3, self.lim3) + self.c3
        return self.R @ np.clip(self.RT @ (p - self.c3), self.neg_lim3, self.lim3) + self.c3

    def resolve_bodies(self, s: School, first: bool = True,
                       turned: np.ndarray | None = None) -> np.ndarray:
        """C6: push intersecting bodies apart (inside the tank); which fish were. With
        C7 on, the skin is ``slip.SKIN`` and the ``first`` resolution of a step shares
        each push by who closed the gap (C6b); the later ones, after the ``turned``
        fish turned (C7), push those fish (half each where both turned)."""
        p = s.pos
        if self.pairs is None or collision.list_stale(p, self.built, self.skin):
            self.pairs = collision.pair_list(p, self.reach, self.length)
            self.built = p.copy()
        if not len(self.pairs[0]):
            return np.zeros(s.n, dtype=bool)
        vel = s.speed * s.fwd if self.slipping and first else None
        moved, hits = collision.resolve(p, s.fwd, self.length, self.thickness,
                                        pairs=self.pairs, inside=self._inside, vel=vel,
                                        skin=self.body_skin, movers=turned)
        if moved is not p:
            s.pos[:] = moved
            self.to_local(s)
        return hits > 0
