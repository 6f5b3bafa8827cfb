"""U1, the surge ripple: a beating tail thrusts twice per beat, so the body's speed
oscillates at twice the tail-beat frequency (output only, like the body's pose).

The fin's phase advances k u dt (eq. 17, K_F = 2 pi / (k L)). The ripple makes the
body move u (1 + r sin 2 phi) dt instead of u dt; the distance swum is then
phi / K_F - r cos(2 phi) / (2 K_F), the unrippled distance plus a bounded surge along
the heading, so the distance per beat and the mean speed are unchanged whatever the
speed. The trajectory the layers simulate is the unrippled one (the surge is at most
r k L / (4 pi), 0.04 BL for r = 0.9 and k = 0.6): the ripple is added when sampled.
"""

from __future__ import annotations

import math

import numpy as np


def surge(position: np.ndarray, speed: np.ndarray, phase: np.ndarray, yaw: np.ndarray,
          pitch: np.ndarray, ripple: np.ndarray, stride_m: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """Positions (T, N, 3) and speeds (T, N) with the U1 ripple of share ``ripple`` (N,)
    for fish of ``stride_m`` (k L, metres per beat, (N,)); ``phase`` (T, N) is the fin's
    phase, ``yaw`` and ``pitch`` (T, N) the heading. The surge is zero at the first
    sample, so a given start position stays where it was given."""
    amp = ripple * stride_m / (4.0 * math.pi)  # r / (2 K_F)
    along = amp[None, :] * (np.cos(2.0 * phase[:1]) - np.cos(2.0 * phase))  # (T, N)
    cp = np.cos(pitch)
    fwd = np.stack([cp * np.cos(yaw), cp * np.sin(yaw), np.sin(pitch)], axis=-1)
    pos = position + along[..., None] * fwd
    return pos, speed * (1.0 + ripple[None, :] * np.sin(2.0 * phase))
