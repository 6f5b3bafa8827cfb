"""Layer 4, the actuator: the force of the accelerate module (eqs. 3-11), drag in the
other modules (eqs. 12-16), and the physical limits of speed and turn rate.

Paper frame to body frame: its force components map as forward = z, up = y, right = x.
The force direction is (theta, phi) about 90 degrees (eqs. 3-4): theta = 90 + posture
bias + R(a_theta) + aim, phi = 90 + R(a_phi) + aim, each within 90 +- 89 degrees.

Beyond the paper: no step's torque carries a turn past its aim (T1, ``settle``) and the
aim's lead steers back past zero by a share only (T4, ``aim``); a
pulse's turn comes first and settles in the coast (T2-T3, ``envelope``, ``straighten``),
its coast decays exponentially (R4, ``drag``) or flattens as it slows (R5,
``coast_shape``) and its force varies from burst to burst
(B3, ``thrust``); a slow fish out of the accelerate module rests (B1, ``rest``), the
thrust and drag on the speed ramp between modules (``ramps.py``, R1-R2), a fish steers
past the bodies ahead last (``collision.py``, C3-C5), and near the glass it swims
toward it no faster than it can stop (``habitat.py``, H4).

Equation codes (R, T, B, C, H): docs/MODEL.md#equation-codes.
"""

from __future__ import annotations

import math

import numpy as np
from numpy import (
    absolute,
    arctan2,
    copyto,
    cos,
    count_nonzero,
    divide,
    hypot,
    logical_and,
    maximum,
    minimum,
    multiply,
    negative,
    sign,
    sin,
    subtract,
)

from . import habitat, ramps
from .state import FLEEING, School
from .traits import DEG, Traits
from .world import Tank

MAX_OFF = 89.0 * DEG  # theta and phi stay within 90 +- 89 degrees
HALF_PI = math.pi / 2.0


def _full(value, shape) -> np.ndarray:
    return np.ascontiguousarray(np.broadcast_to(value, shape), dtype=np.float64)


class Actuator:
    """Per-fish force, mass, inertia and drag; scratch buffers for the step."""

    def __init__(self, P: Traits, dt: float, n: int, startle_on: bool, tank: Tank) -> None:
        self.startle_on = startle_on
        self.tank, self.length, self.wall_brake = tank, P.fin.body_length, P.habitat.wall_brake
        self.glass = bool(np.any(P.habitat.wall_brake > 0))
        top = P.actuator.max_speed * np.maximum(P.startle.speed_boost, 1.0)
        self.glass_reach2 = _full(0.5 * self.length + top * P.habitat.wall_brake, (2, n))
        self.half2 = _full((tank.size[:2] / 2.0)[:, None], (2, n))
        self.gap2 = np.empty((2, n))
        self.half_len2, self.out2 = _full(0.5 * self.length, (2, n)), np.empty((2, n))
        self.aligned = tank.aligned
        self.round, self.radius = tank.round, tank.radius
        self.posture_bias = P.posture.posture_bias  # deg per deg: the same factor in radians
        self.force, self.boost = P.accelerate.force, P.startle.boost - 1.0
        self.force_var = bool(np.any(P.accelerate.force_cv > 0))  # B3
        self.max_speed, self.speed_boost = P.actuator.max_speed, P.startle.speed_boost - 1.0
        self.max_w = maximum(P.actuator.max_angular_speed, 1e-300)
        inertia = P.accelerate.mass * P.accelerate.body_radius ** 2
        drag_v = P.glide.c_d * P.glide.rho * P.glide.area_v / 2.0  # D / u^2 (eq. 12)
        drag_w = P.glide.c_d * P.glide.rho * P.glide.area_w / 2.0
        zero = np.zeros(n)
        # Drag factor per module (accelerate, glide, cruise, brake), times dt: eqs. 12-16.
        self.bv_table = np.stack([zero, drag_v, zero, P.brake.b_v * drag_v], axis=1) * dt
        self.bw_table = np.stack([zero, drag_w, drag_w, P.brake.b_w * drag_w], axis=1) * dt
        self.gain_v = dt / P.accelerate.mass  # eqs. 8 and 10: speed change per newton of thrust
        self.gain_w = dt / inertia  # eqs. 9 and 11: turn-rate change per newton
        self.rows = np.arange(n)
        self.one2, self.zero1 = _full(1.0, (2, n)), np.zeros(n)
        self.max_off2, self.neg_max_off2 = _full(MAX_OFF, (2, n)), _full(-MAX_OFF, (2, n))
        self.half_pi2 = _full(HALF_PI, (2, n))
        self.lead2, self.steer2 = _full(P.senses.steer_lead, (2, n)), _full(P.senses.max_steer,
                                                                         (2, n))
        self.neg_steer2 = -self.steer2
        self.counter2 = _full(P.senses.counter_steer, (2, n))  # T4
        self.counter_on = bool(np.any(self.counter2 < 1.0))
        self.bvw = np.zeros((2, n))  # this module's drag factors (translation, rotation) dt
        self.g_speed, self.g_pitch, self.g_yaw = np.zeros(n), np.zeros(n), np.zeros(n)
        self.d_speed, self.d_w = np.zeros(n), np.zeros((2, n))  # this step's force's change
        self.tgt = np.zeros(n, dtype=bool)
        self.aimed, self.settle_span = np.zeros(n), P.senses.steer_lead + dt  # T1
        self.cap2 = np.empty((2, n))
        # The force's angles (theta, phi): made as offsets from 90 deg, then shifted
        # (direction); their cosines and sines each in a buffer of their own.
        self.OFF, self.trig, self.sines = np.empty((2, n)), np.empty((2, n)), np.empty((2, n))
        self.off_theta, self.off_phi = self.OFF
        self.cos_theta, self.cos_phi = self.trig
        self.sin_theta, self.sin_phi = self.sines
        self.dw_yaw, self.dw_pitch = self.d_w
        self.err, self.tmp2, self.sq = np.empty((2, n)), np.empty((2, n)), np.empty((3, n))
        self.err_yaw, self.err_pitch = self.err
        self.sq_v, self.sq_w, self.sq_pitch = self.sq  # u^2, then the drag factors
        self.sq_vw = self.sq[0:2]
        self.t1, self.t2, self.ta = np.empty(n), np.empty(n), np.empty(n)
        self.h, self.d_fwd, self.d_left, self.d_up = (np.empty(n) for _ in range(4))
        self._ramps(P, dt, n, drag_v)
        self._pulse(P, n)
        self.rest_speed = P.glide.rest_speed  # B1
        self.rest_on = bool(np.any(self.rest_speed > 0))

    def _ramps(self, P: Traits, dt: float, n: int, drag_v: np.ndarray) -> None:
        """R1-R2: each fish's profile (thrust share, drag multiplier) at its last module
        change, the profiles of its modules, and the time since the change."""
        self.ramp_time = P.actuator.ramp_time
        self.ramp_on = bool(np.any(self.ramp_time > 0))
        self.ramping = self.thrusting = False
        self.table = ramps.profiles(P.brake.b_v)  # (n, 4, 2)
        self.applied = np.full(n, -1, dtype=np.int64)  # the module the ramp heads for
        self.start, self.target = np.zeros((n, 2)), np.zeros((n, 2))
        self.elapsed, self.dt, self.drag_v = np.full(n, np.inf), dt, drag_v

    def _pulse(self, P: Traits, n: int) -> None:
        """R3: each fish's pulse time, the decision its pulse belongs to, and the time
        since that decision; a pulsing fish's accelerate module coasts with glide drag
        (profile (e, 1) instead of (1, 0), also without a ramp)."""
        self.pulse_time = P.accelerate.pulse_time
        self.pulse_on = bool(np.any(self.pulse_time > 0))
        if self.pulse_on:
            pulsing = self.pulse_time > 0
            self.table[pulsing, 0, ramps.DRAG_V] = 1.0
            self.bv_table[pulsing, 0] = self.bv_table[pulsing, 1]
        self.pulse_seen = np.full(n, -1, dtype=np.int64)
        self.pulse_elapsed = np.zeros(n)
        self._burst_shape(P, n)

    def _burst_shape(self, P: Traits, n: int) -> None:
        """R4-R5, T2, T3 for pulsing fish: the coast's per-step rate and power, the turn
        lead's span and force share, the turn settle's per-step rate (each 0 where off)."""
        pulsing = self.pulse_time > 0
        coast = pulsing & (P.accelerate.coast_time > 0)  # R4: exponential coast
        self.coast_on = bool(np.any(coast))
        if self.coast_on:
            self.table[coast, 0, ramps.DRAG_V] = 0.0
            self.bv_table[coast, 0] = 0.0
        self.coast_rate = np.where(coast, self.dt / np.where(coast, P.accelerate.coast_time,
                                                              1.0), 0.0)
        self.coast_power = np.where(coast, P.accelerate.coast_power, 0.0)  # R5
        self.power_on = bool(np.any(self.coast_power > 0))
        self.coast_peak = np.zeros(n)
        self.turn_lead = P.accelerate.turn_lead  # T2
        self.lead_on = bool(np.any(pulsing & (self.turn_lead > 0)))
        self.turn_time = np.where(self.turn_lead > 0, self.turn_lead, self.pulse_time)
        lead = self.turn_lead > 0  # T2: the lead's own force, where one is set
        self.turn_scale = np.where(lead & (P.accelerate.turn_force > 0),
                                   P.accelerate.turn_force / np.maximum(self.force, 1e-300),
                                   1.0)
        settle = P.accelerate.turn_settle  # T3: per-step decay rate dt / tau
        self.settle_on = bool(np.any(pulsing & (settle > 0)))
        self.settle_rate = np.where(pulsing & (settle > 0),
                                    self.dt / np.where(settle > 0, settle, 1.0), 0.0)
        self.env_turn = np.ones(n)

    def envelope(self, s: School) -> np.ndarray:
        """R3 each step: the thrust pulse's envelope (n,) at the step's middle; each
        accelerate decision restarts the clock (the pulse fades out even if the module
        changes). With a turn lead (T2) the torque's envelope ``env_turn`` spans the
        lead and the thrust's starts after it; without one they are the same."""
        new = (s.decision_count != self.pulse_seen) & s.acc
        self.pulse_elapsed[new] = 0.0
        if self.power_on:  # R5: the burst's top speed, from its decision on
            self.coast_peak[new] = s.speed[new]
        copyto(self.pulse_seen, s.decision_count)
        mid = self.pulse_elapsed + 0.5 * self.dt
        self.pulse_elapsed += self.dt
        if not self.lead_on:
            env = ramps.pulse_envelope(mid, self.pulse_time, self.ramp_time)
            self.env_turn = env
            return env
        self.env_turn = ramps.pulse_envelope(mid, self.turn_time, self.ramp_time)
        late = mid - self.turn_lead
        env = ramps.pulse_envelope(late, self.pulse_time, self.ramp_time)
        return env * (late >= 0.0)

    def set_module(self, s: School) -> None:
        """The gains and drag factors of each fish's current module (torque and D_w at
        once; thrust and D_v through the ramp where a ramp time is set)."""
        multiply(s.acc, self.gain_w, out=self.g_pitch)
        negative(self.g_pitch, out=self.g_yaw)
        self.bvw[1] = self.bw_table[self.rows, s.module]
        if not self.ramp_on:
            multiply(s.acc, self.gain_v, out=self.g_speed)
            self.bvw[0] = self.bv_table[self.rows, s.module]
            return
        changed = s.module != self.applied
        if count_nonzero(changed):
            # R1: the ramp restarts from the profile in force now; a startle burst (fear
            # at its onset, 1) starts at once (fast starts take 10-20 ms).
            w = ramps.ramp_weight(self.elapsed, self.ramp_time)
            now = ramps.blend(self.start, self.target, w)
            self.start[changed] = now[changed]
            self.elapsed[changed] = 0.0
            self.elapsed[changed & (s.fear >= 1.0)] = np.inf
            self.applied[:] = s.module
            self.target[:] = self.table[self.rows, s.module]
            self.ramping = True

    def ramp(self) -> None:
        """R1-R2 each step while a ramp runs: thrust share and D_v from the blend."""
        w = ramps.ramp_weight(self.elapsed, self.ramp_time)
        prof = ramps.blend(self.start, self.target, w)
        multiply(prof[:, ramps.THRUST], self.gain_v, out=self.g_speed)
        drag = prof[:, ramps.DRAG_V] * self.drag_v
        multiply(drag, self.dt, out=self.bvw[0])
        self.thrusting = bool(count_nonzero(self.g_speed))
        self.elapsed += self.dt
        self.ramping = bool(np.any(w < 1.0))

    def aim(self, s: School, direction: np.ndarray, share) -> None:
        """Shift phi and theta toward a world direction (3, n), ``share`` of the error.

        The error (in the body frame) is reduced by the turn rate times the steer lead to
        damp overshoot (past 0, steering back, by the counter-steer share of it: T4),
        and held within the max steer angle.
        """
        mul, add, sub = np.multiply, np.add, np.subtract
        h, ta, d_fwd, d_left, d_up, err = (self.h, self.ta, self.d_fwd, self.d_left,
                                           self.d_up, self.err)
        cos_y, cos_p, sin_y, sin_p = s.cos_yaw, s.cos_pitch, s.sin_yaw, s.sin_pitch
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
        arctan2(d_left, d_fwd, out=self.err_yaw)
        hypot(d_fwd, d_left, out=ta)
        arctan2(d_up, ta, out=self.err_pitch)
        mul(s.w, self.lead2, out=self.tmp2)
        sub(err, self.tmp2, out=err)
        if self.counter_on:  # T4: where the lead flips the error, the counter-steer
            add(err, self.tmp2, out=self.tmp2)  # share of it (0: the fish stops steering)
            mul(self.tmp2, err, out=self.tmp2)
            mul(err, self.counter2, out=err, where=self.tmp2 < 0.0)
        maximum(err, self.neg_steer2, out=err)
        minimum(err, self.steer2, out=err)
        mul(err, share, out=err)
        self.aimed += share
        add(self.off_phi, self.err_yaw, out=self.off_phi)
        sub(self.off_theta, self.err_pitch, out=self.off_theta)

    def direction(self, s: School) -> None:
        """theta and phi of the force (eqs. 3-4): posture control bias (balance sense),
        R(a_theta), R(a_phi), aiming at the target, then the drift of free swimming."""
        OFF, tgt = self.OFF, self.tgt
        off_theta = self.off_theta
        self.aimed[:] = 0.0
        multiply(self.posture_bias, s.pitch, out=off_theta)
        off_theta += s.r_theta
        copyto(self.off_phi, s.r_phi)
        if not s.any_acc:  # thrust fading out of a ramp: no aim (turning needs torque)
            maximum(OFF, self.neg_max_off2, out=OFF)
            minimum(OFF, self.max_off2, out=OFF)
            OFF += self.half_pi2
            return
        logical_and(s.acc, s.mode, out=tgt)
        if count_nonzero(tgt):
            self.aim(s, s.target_dir, tgt)
        if s.bias is not None:
            bias = s.bias
            share = (s.acc & ~tgt) * minimum(np.sqrt((bias * bias).sum(axis=0)), 1.0)
            if count_nonzero(share):  # a share of 0 adds 0 to finite angles: no aim
                self.aim(s, bias, share)
        if s.avoid_w is not None:  # a body ahead wins over the target and the school (C5);
            # the escape of a startled fish is ballistic (fright overrides the steering)
            share = s.acc * s.avoid_w
            if self.startle_on:
                share = share * (1.0 - s.fear)
            if count_nonzero(share):
                self.aim(s, s.avoid_dir, share)
        maximum(OFF, self.neg_max_off2, out=OFF)
        minimum(OFF, self.max_off2, out=OFF)
        OFF += self.half_pi2

    def thrust(self, s: School) -> None:
        """The accelerate module's force (eqs. 5-7) on speed and turn rates (eqs. 8-11);
        with a ramp, the thrust share of R2 while it fades in or out; with a pulse, the
        envelope of R3 on the force instead of R2's share."""
        if self.ramping:
            self.ramp()
        env = self.envelope(s) if self.pulse_on else None
        if not (s.any_acc or self.thrusting):
            return
        self.direction(s)
        OFF, t2, dw_yaw, dw_pitch = self.OFF, self.t2, self.dw_yaw, self.dw_pitch
        f_now = self.force * (1.0 + self.boost * s.fear) if self.startle_on else self.force
        if self.force_var:  # B3: this decision's |F|
            f_now = f_now * s.f_scale
        if env is not None:
            self.pulsed(s, f_now, env)
            return
        cos(OFF, out=self.trig)  # cos theta, cos phi
        sin(OFF, out=self.sines)  # sin theta, sin phi
        # eq. 6: paper y (up) pitches the fish (eqs. 9, 11).
        multiply(self.cos_theta, f_now, out=dw_pitch)
        dw_pitch *= self.g_pitch
        # eq. 5: paper x (right) yaws the fish to the right.
        multiply(self.sin_theta, f_now, out=t2)  # |F| sin theta
        multiply(t2, self.cos_phi, out=dw_yaw)
        dw_yaw *= self.g_yaw
        # eq. 7: paper z, thrust along the body axis (eqs. 8, 10).
        multiply(t2, self.sin_phi, out=self.d_speed)  # |F| sin theta sin phi
        self.d_speed *= self.g_speed
        self.settle()
        s.speed += self.d_speed
        s.w += self.d_w

    def pulsed(self, s: School, f_now, env: np.ndarray) -> None:
        """``thrust`` under R3: eqs. 5-11 with the force times the envelope, which is
        also the forward share (it has its own fade; R2's share for fish without a
        pulse)."""
        cos(self.OFF, out=self.trig)  # cos theta, cos phi
        sin(self.OFF, out=self.sines)  # sin theta, sin phi
        f_env = f_now * self.env_turn  # the torque's envelope (T2: the lead's, and
        if self.lead_on:  # the lead's own force)
            f_env = f_env * self.turn_scale
        self.dw_pitch[:] = self.cos_theta * f_env * self.g_pitch  # eqs. 6, 9, 11
        sin_theta_f = self.sin_theta * f_env
        self.dw_yaw[:] = sin_theta_f * self.cos_phi * self.g_yaw  # eqs. 5, 9, 11
        g_speed = np.where(self.pulse_time > 0, env * self.gain_v, self.g_speed)
        self.d_speed[:] = self.sin_theta * f_now * self.sin_phi * g_speed  # eqs. 7, 8, 10
        s.speed += self.d_speed
        s.w += self.d_w
        if self.settle_on:
            self.straighten(s)

    def straighten(self, s: School) -> None:
        """T3, turn settle: an accelerate fish whose torque has faded (weight 1 - e of
        the torque's envelope) loses turn rate as w <- w exp(-(1 - e) dt / tau), so a
        pulse's turn ends in the coast instead of holding (no drag in eqs. 9-11)."""
        coast = (1.0 - self.env_turn) * s.acc
        s.w *= np.exp(-self.settle_rate * coast)

    def settle(self) -> None:
        """T1: no step's torque carries a turn rate past the rate at which the aim
        settles. The aim's angles (theta and phi off 90 degrees, ``aim``) fall by the
        summed aim share S times (steer lead + dt) per unit of turn rate, so the rate
        that zeroes them is |dw| = |angle| / (S (lead + dt)); each of this step's
        changes (yaw from phi, pitch from theta) is held within it. Fish that aimed at
        nothing (S = 0) keep theirs: their drift has no settled rate. Without it a
        strong thrust swings the head from side to side every step (Euler overshoot).
        Continuous thrust only: a pulse (R3, ``pulsed``) is an impulse of a few steps,
        whose turn the settled rate would all but cancel."""
        aimed = self.aimed
        if not count_nonzero(aimed):
            return
        cap = self.cap2
        subtract(self.OFF, self.half_pi2, out=cap)
        absolute(cap, out=cap)
        divide(cap, aimed * self.settle_span, out=cap, where=aimed > 0)
        cap[:, aimed <= 0] = np.inf
        cap_theta, cap_phi = cap
        np.clip(self.dw_yaw, -cap_phi, cap_phi, out=self.dw_yaw)
        np.clip(self.dw_pitch, -cap_theta, cap_theta, out=self.dw_pitch)

    def rest(self, s: School) -> None:
        """B1, bout and rest: a fish out of the accelerate module that is slower than
        its rest speed stops, speed and turn rate 0, until its next accelerate decision
        (the glide's u^2 drag alone only slows it, never to a stop)."""
        still = (s.speed < self.rest_speed) & ~s.acc
        if count_nonzero(still):
            s.speed[still] = 0.0
            s.w[:, still] = 0.0

    def drag(self, s: School) -> None:
        """Glide, cruise and brake: D = C_D rho u^2 S / 2 (eqs. 12-16) on speed and turn
        rate. Coefficients are >= 0 by validation, so only the bound D dt <= 1 is needed."""
        sq_vw, one2 = self.sq_vw, self.one2
        multiply(s.motion, s.motion, out=self.sq)
        self.sq_w += self.sq_pitch
        sq_vw *= self.bvw
        minimum(sq_vw, one2, out=sq_vw)
        subtract(one2, sq_vw, out=sq_vw)
        s.speed *= self.sq_v
        s.w *= self.sq_w
        if self.coast_on:  # R4: u <- u exp(-dt / tau) in a pulsing accelerate module
            s.speed *= np.exp(-self.coast_rate * s.acc * self.coast_shape(s))

    def coast_shape(self, s: School) -> np.ndarray | float:
        """R5: the coast's rate relative to R4's, (u / u_peak)^m, u_peak the fastest
        speed since the fish's accelerate decision (1 where m = 0: R4's exponential)."""
        if not self.power_on:
            return 1.0
        np.maximum(self.coast_peak, s.speed, out=self.coast_peak)
        return (s.speed / np.maximum(self.coast_peak, 1e-12)) ** self.coast_power

    def near_glass(self, s: School) -> bool:
        """Whether any fish is close enough to a pane for the glass brake to bind (within
        half a body length plus its top speed times its brake time)."""
        if self.round:  # the round pane: the gap R - r, in row x
            self.gap2[0] = self.radius - np.hypot(s.local[0], s.local[1])
            return bool(count_nonzero(self.gap2[0] < self.glass_reach2[0]))
        absolute(s.local[:2], out=self.gap2)
        subtract(self.half2, self.gap2, out=self.gap2)
        return bool(count_nonzero(self.gap2 < self.glass_reach2))

    def glass_limit(self, s: School, brake: np.ndarray) -> np.ndarray | None:
        """H4's speed limit (n,), None where no fish swims toward a pane (no limit); in
        an unrotated tank from the gaps of ``near_glass`` and the tank-frame rows of
        the state (the same numbers as ``habitat.glass_speed_limit``)."""
        if self.round or not self.aligned:
            return habitat.glass_speed_limit(self.tank, s.pos, s.fwd, self.length,
                                             brake)
        out = self.out2
        sign(s.local[:2], out=out)
        out *= s.fwd[:2]  # the cosine toward each pane the fish is nearer
        if not count_nonzero(out > habitat.CLOSING):
            return None
        return habitat.glass_limit(self.gap2 - self.half_len2, out, brake)

    def limit(self, s: School) -> None:
        """Physical limits: maximum speed (raised by fear) and maximum angular speed."""
        speed, t1 = s.speed, self.t1
        cap = (self.max_speed * (1.0 + self.speed_boost * s.fear) if self.startle_on
               else self.max_speed)
        maximum(speed, self.zero1, out=speed)
        minimum(speed, cap, out=speed)
        if self.glass and self.near_glass(s):  # H4: no faster toward the glass than the
            # fish can stop; a fleeing fish (fear above FLEEING) does not brake for it
            brake = self.wall_brake * (s.fear <= FLEEING) if self.startle_on else self.wall_brake
            glass = self.glass_limit(s, brake)
            if glass is not None:
                minimum(speed, glass, out=speed)
        hypot(s.w_yaw, s.w_pitch, out=t1)
        maximum(t1, self.max_w, out=t1)
        divide(self.max_w, t1, out=t1)
        s.w *= t1
