"""Beyond the paper: a body that bends, banks and beats its pectoral fins.

Computed from the sampled motion after the simulation (output layer only, so the
trajectory is the same with or without it). Angles are radians, positive to the
fish's left (about its up axis) for the spine and head.
"""

from __future__ import annotations

import numpy as np

from .simulate import BRAKE, GLIDE

SPINE_BONES = 3  # spine.001 (front) .. spine.003 (rear), before the caudal fin
_SMOOTH = 0.15  # s, time constant for the pectoral-fin amplitude changes


def _smooth(x: np.ndarray, fps: float, tau: float) -> np.ndarray:
    """First-order low-pass along time (axis 0)."""
    a = 1.0 - np.exp(-1.0 / (fps * tau))
    out = np.empty_like(x)
    out[0] = x[0]
    for i in range(1, len(x)):
        out[i] = out[i - 1] + a * (x[i] - out[i - 1])
    return out


def body_pose(fin_phase, yaw_rate, speed, module, fps: float, P: dict) -> dict:
    """Spine (T, N, 3), head (T, N), pectoral (T, N) and roll (T, N) angles.

    ``P`` holds per-fish arrays (N,) of the Body parameters (degrees as in the preset)
    plus ``body_length``. The spine carries a wave travelling toward the tail: bone k
    lags the one before it by ``wave_lag`` and the caudal fin (phase ``fin_phase``)
    comes last; each bone also curves into the turn.
    """
    deg = np.pi / 180.0
    amp = P["spine_amplitude"] * deg
    k = np.arange(SPINE_BONES)
    rear = (k + 1) / SPINE_BONES  # amplitude grows toward the tail
    lag = (SPINE_BONES - k)[None, None, :] * P["wave_lag"][None, :, None]
    wave = (amp[None, :, None] * rear[None, None, :] ** 2
            * np.sin(fin_phase[:, :, None] + lag))
    curve = (P["turn_bend"] * deg)[None, :, None] * yaw_rate[:, :, None] * rear / 3.0
    spine = wave + curve
    head = -P["head_yaw"][None, :] * wave[:, :, 0] * (amp > 0)
    roll = -(P["bank"] * deg)[None, :] * yaw_rate
    # Pectoral fins: beat while gliding, braking or hovering (slow), flare when braking.
    hover = speed < 0.5 * P["body_length"][None, :]
    active = ((module == GLIDE) | (module == BRAKE) | hover).astype(np.float64)
    beat = _smooth(active * 0.8 + 0.2, fps, _SMOOTH)
    flare = _smooth((module == BRAKE).astype(np.float64), fps, _SMOOTH)
    t = np.arange(len(speed))[:, None] / fps
    pect = ((P["pectoral_amplitude"] * deg)[None, :] * beat
            * np.sin(2 * np.pi * P["pectoral_frequency"][None, :] * t)
            + (P["pectoral_flare"] * deg * (P["pectoral_amplitude"] > 0))[None, :] * flare)
    return {"spine_angle": spine, "head_angle": head, "pectoral_angle": pect,
            "roll": roll}
