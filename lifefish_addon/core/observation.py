"""The observation model of the blind test (issue 18): a simulation seen as the tracker
saw the fish.

A tracker reports the true position plus a small error. Its level is read from the
position spectrum's floor, per axis, at the recording's own frame rate: a swimming
fish's spectrum falls as about f^-4, so at the top of the band (FLOOR_BAND of the
Nyquist frequency) what is left is the tracker's white error, whose one-sided density is
2 s^2 / fps (``noise_sd``; an upper bound, the motion adds a little). The same estimate of
a simulation holds what its motion contributes there, so the simulation gets white
Gaussian noise of variance s_rec^2 - s_sim^2 (at least 0) and the recording's gaps: its
untracked samples, and the short gaps the loader bridged by straight lines, bridged the
same way (``observe``). (An estimate from the mean squared displacement at one and two
frames read the fish's own fast turns as noise: 0.022 BL on the 15-fish recording,
twice its floor, docs/REAL_FISH.md.)
"""

from __future__ import annotations

import math

import numpy as np

from . import analysis, tracks

FLOOR_SEGMENT: int = 64  # samples per Welch segment of the floor (2 s at 32 fps)
FLOOR_BAND: tuple[float, float] = (0.75, 1.0)  # of the Nyquist frequency


def noise_sd(position: np.ndarray, fps: float) -> float:
    """White position error (units of ``position`` (T, N, 2)): the sd whose density
    2 s^2 / fps is the median of ``analysis.position_spectrum`` (FLOOR_SEGMENT-sample
    Welch segments) over FLOOR_BAND of the Nyquist frequency; 0 when no stretch is that
    long."""
    freqs, psd = analysis.position_spectrum(position, fps, FLOOR_SEGMENT)
    if not np.isfinite(psd).all():
        return 0.0
    nyquist = fps / 2.0
    band = (freqs >= FLOOR_BAND[0] * nyquist) & (freqs <= FLOOR_BAND[1] * nyquist)
    return float(math.sqrt(float(np.median(psd[band])) * fps / 2.0))


def bridged(position: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """(T, N) True where a sample is missing or lies on the straight line the loader
    drew across a short gap (zero second difference on both axes, while moving: a fish
    at rest, as ZebraZoom reports larvae between bouts, is seen, not bridged)."""
    p = np.asarray(position, dtype=float)[..., :2]
    out = ~np.isfinite(p).all(axis=-1)
    second = np.abs(p[2:] - 2.0 * p[1:-1] + p[:-2])
    scale = tol * (1.0 + np.abs(p[1:-1]))
    moving = np.any(np.abs(p[2:] - p[1:-1]) > scale, axis=-1)
    out[1:-1] |= np.all(second <= scale, axis=-1) & moving
    return out


def observe(sim: np.ndarray, rec: np.ndarray, fps: float,
            rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """``sim`` (T, N, 2) as the tracker of ``rec`` (both in BL at ``fps``) would report
    it: noise raising its ``noise_sd`` to the recording's, and the recording's gaps
    (tiled over time and fish when ``sim`` is longer or has more fish), bridged as the
    loader does. Returns the observed positions and the noise sd added."""
    s = np.array(sim, dtype=float)[..., :2]
    add = math.sqrt(max(0.0, noise_sd(rec, fps) ** 2 - noise_sd(s, fps) ** 2))
    s += rng.normal(0.0, add, s.shape)
    gaps = bridged(rec)
    t = np.arange(s.shape[0]) % gaps.shape[0]
    k = np.arange(s.shape[1]) % gaps.shape[1]
    s[gaps[t][:, k]] = np.nan
    return tracks.fill_gaps(s, fps), add
