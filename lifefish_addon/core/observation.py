"""The observation model of the blind test (issue 18): a simulation seen as the tracker
saw the fish.

A tracker reports the true position plus a small error. Its level is estimated from the
positions themselves, per axis, at the recording's own frame rate: over one and two
frames a swimming fish moves ballistically, so the mean squared displacement is
MSD(k) = 2 s^2 + k^2 v^2 and the white error's variance is s^2 = (4 MSD(1) - MSD(2)) / 6
(``noise_sd``). The same estimate of a simulation holds what the motion itself
contributes, so the simulation gets white Gaussian noise of variance s_rec^2 - s_sim^2
(at least 0) and the recording's gaps: its untracked samples, and the short gaps the
loader bridged by straight lines, bridged the same way (``observe``).
"""

from __future__ import annotations

import math

import numpy as np

from . import tracks


def noise_sd(position: np.ndarray) -> float:
    """Position error (same units as ``position`` (T, N, 2)), from the ballistic
    intercept of the mean squared displacement at one and two frames, pooled over fish
    and axes; 0 when the estimate is negative. NaN samples are left out."""
    p = np.asarray(position, dtype=float)[..., :2]
    d1 = p[1:] - p[:-1]
    d2 = p[2:] - p[:-2]
    msd1, msd2 = np.nanmean(d1**2), np.nanmean(d2**2)
    return float(math.sqrt(max(0.0, (4.0 * msd1 - msd2) / 6.0)))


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
    add = math.sqrt(max(0.0, noise_sd(rec) ** 2 - noise_sd(s) ** 2))
    s += rng.normal(0.0, add, s.shape)
    gaps = bridged(rec)
    t = np.arange(s.shape[0]) % gaps.shape[0]
    k = np.arange(s.shape[1]) % gaps.shape[1]
    s[gaps[t][:, k]] = np.nan
    return tracks.fill_gaps(s, fps), add
