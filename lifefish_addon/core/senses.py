"""Layer 1, vision: what each fish sees of walls, obstacles, food, a predator, the
school and a goal. The senses only look; the memory (``memory.py``) keeps what they saw.

Beyond the paper: the bodies ahead (``collision.py``, C3-C5) and the places a fish keeps
to (``habitat.py``, H1-H3) are looked at anew every reaction time; the school is either
every neighbour in range (metric rule) or the k nearest (topological rule).

Equation codes (R, C, H): docs/MODEL.md#equation-codes.
"""

from __future__ import annotations

import numpy as np
from numpy import (
    absolute,
    copyto,
    cos,
    count_nonzero,
    greater,
    less,
    logical_or,
    maximum,
    minimum,
    multiply,
    sign,
    subtract,
)

from . import collision, habitat
from .behaviours import social_direction, social_topological, unit
from .neighbours import k_nearest
from .state import School
from .traits import FULL_TURN, Traits
from .world import SimConfig

# Share of its pitch a wall-follower drops as it turns from the glass (the posture
# control of tropical fish, which keep level): the generic steer keeps the pitch, and a
# follower turning late and hard at the glass would otherwise climb or dive steeply.
GLASS_LEVEL = 0.75


def _full(value, shape) -> np.ndarray:
    """A constant as a full-size contiguous array (no scalar operands in the step)."""
    return np.ascontiguousarray(np.broadcast_to(value, shape), dtype=np.float64)


def round_wall(local: np.ndarray, ft: np.ndarray, radius: float, dist: np.ndarray,
               facing: np.ndarray, sgn: np.ndarray) -> np.ndarray:
    """The round glass of a cylinder as the walls sense sees a box's face, in place.

    The face ahead is the glass's tangent plane where the heading meets it: at ray
    length s (|p + s f_h| = R, f_h the forward axis ``ft``'s level part, tank frame),
    outward normal n = (p + s f_h) / R. Row x of ``dist`` and ``facing`` (3, n)
    becomes the distance to that plane, s (n . f), and the cosine n . f, with ``sgn``
    x 1; row y a face never seen (facing 0). A fish heading straight up or down meets
    no glass (distance R). Returns n's x and y (2, n)."""
    px, py, fx, fy = local[0], local[1], ft[0], ft[1]
    a = fx * fx + fy * fy
    b = px * fx + py * fy
    room = maximum(radius * radius - (px * px + py * py), 0.0)
    root = np.sqrt(b * b + a * room)
    level = a > 1e-12
    s = np.where(level, (root - b) / np.where(level, a, 1.0), 0.0)
    normal = np.stack([px + s * fx, py + s * fy]) / radius
    cos = np.where(level, root / radius, 0.0)  # n . f = (b + a s) / R
    dist[0] = np.where(level, s * cos, radius)
    dist[1] = radius
    facing[0], facing[1] = cos, 0.0
    sgn[:2] = 1.0
    return normal


class Senses:
    """The senses of N fish: view range, field of view, and the world they look at."""

    def __init__(self, P: Traits, config: SimConfig, n: int) -> None:
        tank = config.tank
        self.P = P
        self.R, self.RT, self.aligned = tank.rotation, tank.inverse, tank.aligned
        self.view = P.senses.view_range
        self.cos_half_fov = cos(minimum(P.senses.fov, FULL_TURN) / 2.0)
        self.see_all = P.senses.fov >= FULL_TURN
        # A wall is a target when it is within range and in view ahead (heading toward it).
        self.facing_min = maximum(np.where(self.see_all, -1.0, self.cos_half_fov), 0.0)
        self.half3 = _full((tank.size / 2.0)[:, None], (3, n))
        self.view3 = _full(self.view, (3, n))
        self.gain3 = _full(-2.0 / maximum(self.view, 1e-9), (3, n))
        self.two3 = _full(2.0, (3, n))
        self.fmin3 = _full(self.facing_min, (3, n))
        self.half_len = P.fin.body_length / 2.0
        self.rows = np.arange(n)
        self.food, self.obstacles = config.food, config.obstacles
        self.predator, self.goal = config.predator, config.goal
        self.m_food = self.food.count if self.food is not None else 0
        self.startle_on = self.predator is not None and bool(np.any(P.startle.distance > 0))
        self.goal_on = self.goal is not None and bool(np.any(P.goal.weight > 0))
        rules = P.schooling
        self.schooling = bool(np.any(rules.separation + rules.alignment + rules.attraction > 0))
        self._bodies_and_places(P, config, n)
        self.drifting = self.schooling or self.goal_on or self.habitat_on
        self.ftb, self.sgn, self.dist, self.facing, self.tmp3, self.steer = (
            np.empty((3, n)) for _ in range(6))
        self.seen, self.ahead_ok = np.empty((3, n), dtype=bool), np.empty((3, n), dtype=bool)
        self.seen_x, self.seen_y, self.seen_z = self.seen
        self.any_wall = np.empty(n, dtype=bool)
        self.fpos = self.head = self.rel = self.fd = None  # this step's food, seen from heads

    def _bodies_and_places(self, P: Traits, config: SimConfig, n: int) -> None:
        """Switches and constants of the body avoidance, habitat and topological rule."""
        dt = float(config.dt)
        L = self.L = P.fin.body_length
        self.tank = config.tank
        self.follow_on = bool(np.any(P.habitat.wall_distance > 0))
        self.cover_on = self.obstacles is not None and bool(np.any(P.habitat.cover_affinity > 0))
        self.habitat_on = (self.follow_on or self.cover_on
                           or bool(np.any(P.habitat.depth_width > 0))
                           or bool(np.any(P.habitat.bottom_affinity > 0)))
        # Obstacles: with cover affinity a rock is a wall to turn from only within a body
        # length of the clearance, so fish can come close to it.
        self.obstacle_range = np.where(P.habitat.cover_affinity > 0,
                                       minimum(self.view, (P.obstacle.clearance + 1.0) * L),
                                       self.view)
        self.reach = minimum(self.view, P.collision.avoid_reach * L)
        body = P.collision
        self.avoid_on = n > 1 and bool(np.any((body.thickness > 0) & (body.avoidance > 0)
                                              & (self.reach > 0)))
        self.react_steps = max(1, round(float(P.collision.reaction_time.min()) / dt))
        self.place_bias = None  # the habitat's bias, (3, n), from the last look
        self.topo = P.schooling.topological_k > 0
        self.topo_on = self.schooling and bool(np.any(self.topo))
        self.k = int(P.schooling.topological_k.max())
        self.repick_steps = max(1, round(float(P.schooling.repick_time.min()) / dt))
        self.picked = None  # the k nearest of each fish, (n, k), -1 padded
        self.next_look = self.next_pick = 0  # steps of the next look and re-pick
        self.level = GLASS_LEVEL * (P.habitat.wall_distance > 0)
        # habitat.wall_trigger's constants, per face and fish: its floor and who follows.
        pref = P.habitat.wall_distance * L
        self.trig_floor3 = _full(0.5 * (pref + 0.5 * L), (3, n))
        self.not_follow3 = np.ascontiguousarray(np.broadcast_to(~(pref > 0), (3, n)))
        self.all_follow = bool(np.all(pref > 0))
        self.trig3 = np.empty((3, n))
        self.round, self.radius = config.tank.round, config.tank.radius

    def _trigger(self, facing: np.ndarray) -> np.ndarray:
        """``habitat.wall_trigger`` for the three faces ahead (3, n), into a buffer."""
        out = self.trig3
        multiply(self.view3, facing, out=out)
        maximum(out, self.trig_floor3, out=out)
        minimum(self.view3, out, out=out)
        if not self.all_follow:
            copyto(out, self.view3, where=self.not_follow3)
        return out

    def walls(self, s: School) -> tuple[np.ndarray, np.ndarray | None]:
        """Fish with a tank wall in view and the direction to steer (None: no wall seen).

        Per axis only the wall ahead can be in view: its distance and the cosine between
        forward and its outward normal. The steer runs along the wall (forward less its
        outward part) and pushes inward, harder the closer the wall.
        """
        ft = s.fwd if self.aligned else np.dot(self.RT, s.fwd, out=self.ftb)
        sgn, dist, facing, seen, tmp3 = self.sgn, self.dist, self.facing, self.seen, self.tmp3
        sign(ft, out=sgn)
        multiply(sgn, s.local, out=dist)
        subtract(self.half3, dist, out=dist)
        absolute(ft, out=facing)
        if self.round:  # the round glass in rows x and y (see round_wall)
            self.normal_xy = round_wall(s.local, ft, self.radius, dist, facing, sgn)
        if self.follow_on:  # a wall-follower turns away later (habitat.wall_trigger)
            less(dist, self._trigger(facing), out=seen)
        else:
            less(dist, self.view3, out=seen)
        greater(facing, self.fmin3, out=self.ahead_ok)
        seen &= self.ahead_ok
        any_wall = self.any_wall
        logical_or(self.seen_x, self.seen_y, out=any_wall)
        any_wall |= self.seen_z
        if not count_nonzero(any_wall):
            return any_wall, None
        multiply(dist, self.gain3, out=tmp3)
        tmp3 += self.two3
        tmp3 += facing
        tmp3 *= seen
        tmp3 *= sgn
        if self.follow_on:  # a wall-follower turns from the glass nearly level
            tmp3[2] += self.level * ft[2]
        if self.round:  # the outward normal's x and y, as sgn is the box's
            tmp3[:2] = tmp3[0] * self.normal_xy
        subtract(s.fwd, tmp3 if self.aligned else self.R @ tmp3, out=self.steer)
        return any_wall, self.steer

    def obstacles_seen(self, s: School, any_wall: np.ndarray):
        """Fish with an obstacle in view and the steer away from it, or None.

        Seen like walls: steer along the surface from the wall steer (or forward) and push
        away along the distance gradient.
        """
        od, on = self.obstacles.sample(s.pos)
        into = -(s.fwd * on).sum(axis=0)
        seen_o = (od < self.obstacle_range) & (into > self.facing_min)
        if not seen_o.any():
            return None
        turn = (into + 2.0 + od * self.gain3[0]) * on
        base = np.where(any_wall, s.wall_dir, s.fwd)
        return seen_o, base + turn

    def food_contact(self, s: School, t: float) -> bool:
        """Eating is contact, checked every step: a head within the eat distance of an item
        eats it. False when there is no food left to see."""
        if not (self.m_food and s.alive.any()):
            return False
        alive = s.alive
        self.fpos = fpos = self.food.at(t)
        self.head = head = s.pos + s.fwd * self.half_len
        self.rel = rel = fpos[:, None, :] - head[:, :, None]  # (3, n, m)
        self.fd = fd = np.linalg.norm(rel, axis=0)  # (n, m)
        eat = (fd < self.P.senses.eat_distance[:, None]) & alive[None, :]
        if eat.any():
            for j in np.flatnonzero(eat.any(axis=0)):
                s.eaten_by[j] = int(np.argmax(eat[:, j]))
                s.eaten_time[j] = t
            alive &= ~eat.any(axis=0)
        return True

    def food_seen(self, s: School) -> tuple[np.ndarray, np.ndarray]:
        """Fish that see an item (in range and field of view) and the nearest one seen."""
        rel, fd = self.rel, self.fd
        cosang = np.einsum("knm,kn->nm", rel, s.fwd) / maximum(fd, 1e-12)
        vis = (s.alive[None, :] & (fd < self.view[:, None])
               & (self.see_all[:, None] | (cosang > self.cos_half_fov[:, None])))
        sees_food = vis.any(axis=1)
        nearest = np.argmin(np.where(vis, fd, np.inf), axis=1)
        return sees_food, nearest

    def predator_near(self, s: School, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Fish within startle distance of the nearest predator, and the way away (3, n)."""
        away = s.pos[:, :, None] - self.predator.at(t)[:, None, :]  # (3, n, predators)
        pd = np.linalg.norm(away, axis=0)
        k = np.argmin(pd, axis=1)
        near = pd[self.rows, k] < self.P.startle.distance
        return near, away[:, self.rows, k]

    def look_around(self, s: School, step: int) -> None:
        """Every reaction time: the steer past the bodies ahead (C3-C5) into the state,
        and the habitat's bias (H1-H3: glass, depth band, bottom, cover) for the drift."""
        if step < self.next_look or not (self.avoid_on or self.habitat_on):
            return
        self.next_look = step + self.react_steps
        P, pos, fwd = self.P, s.pos, s.fwd
        if self.avoid_on:
            pairs = self._school_pairs() if self.topo_on and bool(np.all(self.topo)) else None
            d, w = collision.avoidance(pos, fwd, s.speed, self.L, P.collision.thickness, self.reach,
                                       P.collision.avoidance, self.facing_min, pairs=pairs)
            s.avoid_dir, s.avoid_w = (d, w) if w.any() else (None, None)
        if self.habitat_on:
            bias = np.zeros((3, s.n))
            for on, fn, args in (
                    (self.follow_on, habitat.wall_following,
                     (P.habitat.wall_distance, P.habitat.wall_weight, self.view)),
                    (bool(np.any(P.habitat.depth_width > 0)), habitat.depth_band,
                     (P.habitat.depth_centre, P.habitat.depth_width, P.habitat.depth_weight)),
                    (bool(np.any(P.habitat.bottom_affinity > 0)), habitat.bottom_affinity,
                     (P.habitat.bottom_affinity,))):
                if on:
                    heading, weight = fn(self.tank, pos, fwd, self.L, *args)
                    bias += weight * heading
            if self.cover_on:
                heading, weight = habitat.cover_affinity(self.obstacles, pos, fwd, self.L,
                                                         P.habitat.cover_affinity)
                bias += weight * heading
            self.place_bias = bias

    def _school_pairs(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The k nearest as ordered pairs (i, j), the bodies a schooling fish watches."""
        if self.picked is None:
            return None
        i, j = np.nonzero(self.picked >= 0)
        return i, self.picked[i, j]

    def school(self, s: School, step: int) -> np.ndarray:
        """Separation, alignment and attraction (3, n): every neighbour in range (metric
        rule) or the k nearest (topological rule, the set re-picked every repick time,
        their positions and headings read now)."""
        P, pos, fwd = self.P, s.pos, s.fwd
        if not self.topo_on:
            return social_direction(pos, fwd, P, self.cos_half_fov, self.see_all)
        if self.picked is None or step >= self.next_pick:
            self.next_pick = step + self.repick_steps
            self.picked, _ = k_nearest(pos, self.k,
                                       max_range=float(P.schooling.neighbour_range.max()))
            self.picked[np.arange(self.k)[None, :] >= P.schooling.topological_k[:, None]] = -1
        out = social_topological(pos, fwd, P, self.cos_half_fov, self.see_all, self.picked)
        if not np.all(self.topo):
            metric = social_direction(pos, fwd, P, self.cos_half_fov, self.see_all)
            out = np.where(self.topo, out, metric)
        return out

    def drift(self, s: School, t: float, step: int = 0) -> np.ndarray | None:
        """The free-swimming drift (3, n): separation, alignment and attraction to the
        neighbours seen, the pull of a goal farther than its radius and the habitat's
        bias; None if none of them."""
        if not self.drifting:
            return None
        P = self.P
        bias = np.zeros((3, s.n)) if self.place_bias is None else self.place_bias.copy()
        if self.schooling:
            bias += self.school(s, step)
        if self.goal_on:  # a fish heading for its goal leaves its habitat's places
            to_goal = self.goal.at(t)[:, :1] - s.pos
            far = np.sqrt((to_goal * to_goal).sum(axis=0)) > P.goal.radius
            if self.place_bias is not None:
                bias -= (far * (P.goal.weight > 0)) * self.place_bias
            bias += (P.goal.weight * far) * unit(to_goal)
        return bias
