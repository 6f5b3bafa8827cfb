"""Beyond the paper: thrust and drag change over a ramp time, never in one step.

Each motion module is a profile of two multipliers, (thrust share, translational
drag), of the forward thrust (eqs. 8, 10) and of D_v = C_D rho u^2 S / 2 (eqs. 12-13,
15): accelerate (1, 0), glide (0, 1), cruise (0, 0), brake (0, B_v). Turning keeps
the paper's instant switch (torque of eq. 9 only while accelerating, D_w by module):
ramping it as well lengthened every turn and made P3 turn like P2 in a trial (free
turn rate 1.12 -> 1.43 rad/s, against Table 2), while the speed, which the jolts and
the acceleration statistics are about, needs the ramp.

- R1: at a module change the applied profile blends linearly from its value at the
  change, P0, to the new module's, P1, over the ramp time tau:
  P(t) = (1 - w) P0 + w P1 with w = min(1, (t - t_change) / tau); tau = 0 is today's
  instant switch (w = 1 exactly, so P = P1 bit for bit).
- R2: the step adds thrust share * F_forward / m * dt to the speed (eqs. 8, 10) and
  applies u <- u (1 - min(m_v D_v dt, 1)) (eq. 13 with D dt clamped to [0, 1]).

- R3, the thrust pulse (``pulse_time`` P > 0, burst-and-coast): the force of an
  accelerate decision (eqs. 5-9, thrust and torque) is scaled by the envelope
  e(t) = clip(min(t, P + r - t) / r, 0, 1), t the time since the decision, r =
  min(tau, P): it fades in over r, holds, and fades out over r, so its impulse is
  F P exactly (shifted by r / 2) and it never changes in one step; tau = 0 is a
  square pulse of P. e replaces R1's thrust share (it is its own ramp), and a
  pulsing fish's accelerate profile is (e, 1): it coasts with glide drag around and
  after the pulse (a fish always has drag; the paper's accelerate can leave it out
  only because its force is held). A pulse fades out even if the module changes
  before P + r; a
  decision interval of at least P + r keeps one pulse from cutting the last one
  short. P = 0 is off (the force acts for the whole interval, as the paper).

Why: drag grows with u^2, so a brake is strongest at its start. Without a ramp the
speed under a brake of D0 = B_v C_D rho S u0^2 / 2 halves in t = 1.5 / D0 (du/dt =
-D u); at 60 steps/s the clamped explicit step takes 83 ms for P4 at full speed
(D0 = 16/s, five steps). The clamp only stops drag from reversing motion; it does
not bound how fast D changes. With the ramp from cruise (m_v = 0) the drag builds up
as D0 t / tau and the half-speed time becomes t = sqrt(3 tau / D0) if that is within
the ramp, else t = 1.5 / D0 + tau / 2: tau = 0.1 s gives 0.14 s for P4 (0.15 s in
60 Hz steps). A ramp keeps each module's impulse (the blend of a
module held longer than tau is shifted by tau / 2, not shortened).

Equation codes (R, C, H): docs/MODEL.md#equation-codes.
"""

from __future__ import annotations

import numpy as np

THRUST, DRAG_V = range(2)


def profiles(b_v: np.ndarray) -> np.ndarray:
    """Per-fish module profiles (n, 4, 2): rows accelerate, glide, cruise, brake."""
    out = np.zeros((len(b_v), 4, 2))
    out[:, 0, THRUST] = 1.0
    out[:, 1, DRAG_V] = 1.0
    out[:, 3, DRAG_V] = b_v
    return out


def ramp_weight(elapsed: np.ndarray, ramp_time: np.ndarray) -> np.ndarray:
    """w (n,) of R1: the share of the change done ``elapsed`` seconds after it."""
    safe = np.where(ramp_time > 0, ramp_time, 1.0)
    return np.where(ramp_time > 0, np.clip(elapsed / safe, 0.0, 1.0), 1.0)


def pulse_envelope(elapsed: np.ndarray, pulse_time: np.ndarray, ramp_time: np.ndarray
                   ) -> np.ndarray:
    """e (n,) of R3 at ``elapsed`` seconds since the decision (the step's middle); 1
    where the pulse is off (P = 0)."""
    r = np.minimum(ramp_time, pulse_time)
    square = (elapsed < pulse_time).astype(float)
    safe = np.where(r > 0, r, 1.0)
    soft = np.clip(np.minimum(elapsed, pulse_time + r - elapsed) / safe, 0.0, 1.0)
    return np.where(pulse_time > 0, np.where(r > 0, soft, square), 1.0)


def blend(start: np.ndarray, target: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(1 - w) start + w target (R1), rows (n, 2): exactly ``target`` where w = 1."""
    w = np.asarray(w, float)[:, None]
    return (1.0 - w) * start + w * target


def brake_half_time(speed: np.ndarray, drag_v: np.ndarray, b_v: np.ndarray,
                    ramp_time: np.ndarray, dt: float, start: float = 0.0,
                    limit: float = 5.0) -> np.ndarray:
    """Seconds (n,) a brake takes to halve ``speed`` under R1-R2, step by step.

    ``drag_v`` is C_D rho S_v / 2, ``start`` the translational drag multiplier of the
    module before the brake (0 for cruise and accelerate, 1 for glide); thrust is
    taken as already off, which only shortens the brake. ``limit`` (s) bounds the
    search; fish that never halve within it get inf.
    """
    u = np.array(speed, dtype=float)
    goal = 0.5 * u
    done = np.full(len(u), np.inf)
    begin = np.full(len(u), float(start))
    for step in range(int(np.ceil(limit / dt))):
        w = ramp_weight(np.full(len(u), step * dt), ramp_time)
        m = (1.0 - w) * begin + w * b_v
        u *= 1.0 - np.minimum(m * drag_v * u * u * dt, 1.0)
        newly = (u <= goal) & np.isinf(done)
        done[newly] = (step + 1) * dt
        if not np.isinf(done).any():
            break
    return done
