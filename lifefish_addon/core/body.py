"""Layer 5, the body: attitude, the caudal fin's beat (eqs. 17-18) and the move each
step; then, beyond the paper, a body that bends, banks and beats its pectoral fins.

Body frame: forward +X, left +Y, up +Z (world Z up). The balance sense keeps the body
upright (no roll torque exists in eq. 9), so the attitude is a heading (yaw about world
Z) and a pitch. The spine, head, pectorals and roll are computed from the sampled motion
after the simulation (output only, so the trajectory is the same with or without them).
Angles are radians, positive to the fish's left (about its up axis) for spine and head.
"""

from __future__ import annotations

import math

import numpy as np
from numpy import absolute, copyto, cos, greater, maximum, minimum, multiply, sin

from .state import BRAKE, GLIDE, School
from .traits import Traits

SPINE_BONES = 3  # spine.001 (front) .. spine.003 (rear), before the caudal fin
_SMOOTH = 0.15  # s, time constant for the pectoral-fin amplitude changes


class Body:
    """Turning, pitch limits, the fin's phase and the move along the forward axis."""

    def __init__(self, P: Traits, dt: float, s: School) -> None:
        n = s.n
        s.rate_rows[0] = 2 * math.pi / (P.fin.stride * P.fin.body_length)  # k of eq. 17
        self.max_pitch = P.posture.max_pitch
        self.neg_max_pitch = -self.max_pitch
        self.dt1 = np.full(n, dt)
        self.dt2 = np.full((2, n), dt)
        self.zero1 = np.zeros(n)
        self.turn, self.rates = np.empty((2, n)), np.empty((4, n))
        self.t1, self.over = np.empty(n), np.empty(n, dtype=bool)

    @staticmethod
    def attitude(s: School) -> None:
        """The forward axis, and cos/sin of yaw and pitch, from the current state."""
        cos(s.angles, out=s.cos_a)
        sin(s.angles, out=s.sin_a)
        multiply(s.cos_pitch, s.cos_yaw, out=s.fwd_x)
        multiply(s.cos_pitch, s.sin_yaw, out=s.fwd_y)
        copyto(s.fwd_z, s.sin_pitch)

    def move(self, s: School) -> None:
        """Turn by the turn rates (pitch held within its limit), then swim speed dt along
        the new forward axis while the fin's phase advances k speed dt (eq. 17)."""
        t1 = self.t1
        multiply(s.w, self.dt2, out=self.turn)
        s.angles += self.turn
        absolute(s.pitch, out=t1)
        greater(t1, self.max_pitch, out=self.over)
        copyto(s.w_pitch, self.zero1, where=self.over)
        maximum(s.pitch, self.neg_max_pitch, out=s.pitch)
        minimum(s.pitch, self.max_pitch, out=s.pitch)
        self.attitude(s)
        multiply(s.speed, self.dt1, out=t1)
        multiply(s.rate_rows, t1, out=self.rates)  # fin phase (eq. 17) and position
        s.moved += self.rates


def body_quaternion(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray | float = 0.0
                    ) -> np.ndarray:
    """w, x, y, z of Rz(yaw) * Ry(-pitch) * Rx(roll); continuous in unwrapped yaw."""
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    cp, sp = np.cos(-pitch / 2), np.sin(-pitch / 2)
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    w = cy * cp * cr + sy * sp * sr
    x = cy * cp * sr - sy * sp * cr
    y = cy * sp * cr + sy * cp * sr
    z = sy * cp * cr - cy * sp * sr
    return np.stack(np.broadcast_arrays(w, x, y, z), axis=-1)


def _smooth(x: np.ndarray, fps: float, tau: float) -> np.ndarray:
    """First-order low-pass along time (axis 0)."""
    a = 1.0 - np.exp(-1.0 / (fps * tau))
    out = np.empty_like(x)
    out[0] = x[0]
    for i in range(1, len(x)):
        out[i] = out[i - 1] + a * (x[i] - out[i - 1])
    return out


def body_pose(fin_phase, yaw_rate, speed, module, fps: float, P: Traits) -> dict:
    """Spine (T, N, 3), head (T, N), pectoral (T, N) and roll (T, N) angles.

    ``P`` is the school's ``Traits`` (its Body group's angles in radians, and the
    body length). The spine carries a wave travelling toward the tail: bone k
    lags the one before it by ``wave_lag`` and the caudal fin (phase ``fin_phase``)
    comes last; each bone also curves into the turn.
    """
    amp = P.body.spine_amplitude
    k = np.arange(SPINE_BONES)
    rear = (k + 1) / SPINE_BONES  # amplitude grows toward the tail
    lag = (SPINE_BONES - k)[None, None, :] * P.body.wave_lag[None, :, None]
    wave = (amp[None, :, None] * rear[None, None, :] ** 2
            * np.sin(fin_phase[:, :, None] + lag))
    curve = P.body.turn_bend[None, :, None] * yaw_rate[:, :, None] * rear / 3.0
    spine = wave + curve
    head = -P.body.head_yaw[None, :] * wave[:, :, 0] * (amp > 0)
    roll = -P.body.bank[None, :] * yaw_rate
    # Pectoral fins: beat while gliding, braking or hovering (slow), flare when braking.
    hover = speed < 0.5 * P.fin.body_length[None, :]
    active = ((module == GLIDE) | (module == BRAKE) | hover).astype(np.float64)
    beat = _smooth(active * 0.8 + 0.2, fps, _SMOOTH)
    flare = _smooth((module == BRAKE).astype(np.float64), fps, _SMOOTH)
    t = np.arange(len(speed))[:, None] / fps
    pect = (P.body.pectoral_amplitude[None, :] * beat
            * np.sin(2 * np.pi * P.body.pectoral_frequency[None, :] * t)
            + (P.body.pectoral_flare * (P.body.pectoral_amplitude > 0))[None, :] * flare)
    return {"spine_angle": spine, "head_angle": head, "pectoral_angle": pect,
            "roll": roll}
