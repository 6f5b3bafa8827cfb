"""Short windows of top-view tracks and their features, for the blind test (issue 18).

The same code describes a recording and a simulation: tracks (T, N, 2) in body lengths
(BL) at their frame rate are resampled to RATE_HZ, cut per fish into windows of a stated
length (any window touching a gap, a NaN, is skipped) and each window is described by
the features in FEATURES. The per-sample kinematics, burst count, spectrum and wall
distance are ``analysis``'s own (one definition each), applied window by window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import analysis

WINDOW_S: float = 4.0
RATE_HZ: float = 25.0
STRAIGHT_RAD_S: float = 1e-3
AUTOCORR_LAGS_S: tuple[float, ...] = (0.2, 0.5, 1.0, 2.0)
FEATURES: tuple[str, ...] = (
    "speed_p10", "speed_p50", "speed_p90", "speed_cv",
    "accel_skewness", "accel_kurtosis",
    "turn_p10", "turn_p50", "turn_p90", "straight_share",
    *(f"speed_acf_{lag:g}s" for lag in AUTOCORR_LAGS_S),
    "burst_rate", "wall_distance_median", "wall_distance_min", "speed_spectrum_slope",
)
WALL_FEATURES: tuple[str, ...] = ("wall_distance_median", "wall_distance_min")


@dataclass(frozen=True)
class Windows:
    """Windows cut from tracks: ``xy`` (W, L, 2) in BL at ``rate``; the fish (track
    column) each came from and its start time in seconds."""

    xy: np.ndarray
    fish: np.ndarray
    start_s: np.ndarray
    rate: float

    def __len__(self) -> int:
        return int(self.xy.shape[0])


def resample(position: np.ndarray, fps: float, rate: float = RATE_HZ) -> np.ndarray:
    """Positions (T, N, D) at ``fps`` linearly interpolated onto a ``rate`` grid.

    A new sample is NaN unless both recorded samples around it are tracked.
    """
    pos = np.asarray(position, dtype=float)
    t_old = np.arange(pos.shape[0]) / fps
    t_new = np.arange(int(math.floor(t_old[-1] * rate + 1e-9)) + 1) / rate
    i = np.clip(np.searchsorted(t_old, t_new, side="right") - 1, 0, pos.shape[0] - 2)
    w = ((t_new - t_old[i]) * fps)[:, None, None]
    return pos[i] * (1.0 - w) + pos[i + 1] * w  # NaN on either side gives NaN


def cut(position: np.ndarray, fps: float, window_s: float = WINDOW_S,
        stride_s: float | None = None, rate: float = RATE_HZ) -> Windows:
    """Every gap-free window of ``window_s`` per fish, starting each ``stride_s``
    (default: the window's length, no overlap), after resampling to ``rate``."""
    if not (window_s > 0 and (stride_s is None or stride_s > 0)):
        raise ValueError(f"window {window_s!r} s and stride {stride_s!r} s must be positive")
    xy = resample(np.asarray(position, dtype=float)[..., :2], fps, rate)
    n = int(round(window_s * rate))
    step = max(1, int(round((stride_s or window_s) * rate)))
    starts = np.arange(0, xy.shape[0] - n + 1, step)
    if starts.size == 0:
        return Windows(np.empty((0, n, 2)), np.empty(0, int), np.empty(0), rate)
    idx = starts[:, None] + np.arange(n)  # (S, n)
    win = np.moveaxis(xy[idx], 2, 1)  # (S, N, n, 2)
    ok = np.isfinite(win).all(axis=(2, 3))
    s_idx, fish = np.nonzero(ok)
    return Windows(win[s_idx, fish], fish.astype(int), starts[s_idx] / rate, rate)


def autocorrelation(x: np.ndarray, lag: int) -> np.ndarray:
    """Autocorrelation of each row of ``x`` (W, L) at ``lag`` samples: the biased
    estimate sum((x_t - m)(x_{t+lag} - m)) / sum((x_t - m)^2); NaN for a constant row."""
    d = x - x.mean(axis=1, keepdims=True)
    den = np.sum(d * d, axis=1)
    num = np.sum(d[:, :-lag] * d[:, lag:], axis=1) if 0 < lag < x.shape[1] else \
        np.full(x.shape[0], np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def _quantiles(a: np.ndarray, qs: tuple[int, ...]) -> np.ndarray:
    """Row-wise percentiles of the finite samples of ``a`` (W, L); NaN for empty rows."""
    out = np.full((a.shape[0], len(qs)), np.nan)
    has = np.isfinite(a).any(axis=1)
    if has.any():
        out[has] = np.nanpercentile(a[has], qs, axis=1).T
    return out


def _per_window(values: np.ndarray, fn) -> np.ndarray:
    return np.array([fn(v) for v in values], dtype=float)


def speed_spectrum_slope(speed: np.ndarray, rate: float) -> np.ndarray:
    """Log-log slope of each row's speed periodogram (``analysis.power_spectrum``,
    detrended, Hann) over ``analysis.spectrum_band``."""
    band = analysis.spectrum_band(rate)
    out = np.full(speed.shape[0], np.nan)
    for k, row in enumerate(speed):
        row = row[np.isfinite(row)]
        if row.size >= 8:
            f, p = analysis.power_spectrum(row, rate)
            out[k] = analysis.loglog_slope(f, p, band)
    return out


def _wall(xy: np.ndarray, arena: np.ndarray | None) -> np.ndarray:
    """Median and smallest distance (BL) to the arena border, per window (W, 2)."""
    if arena is None or len(xy) == 0:
        return np.full((len(xy), 2), np.nan)
    d = [analysis.border_distance(w, arena) for w in xy]  # one window at a time
    return np.array([[np.median(x), x.min()] for x in d])


def features(win: Windows, arena: np.ndarray | None = None) -> np.ndarray:
    """The FEATURES of each window, (W, len(FEATURES)); NaN where undefined (a window
    without moving samples has no turn rate; no arena, no wall distance)."""
    if len(win) == 0:
        return np.empty((0, len(FEATURES)))
    kin = analysis.topview_kinematics(np.moveaxis(win.xy, 0, 1), win.rate)
    speed, acc, turn = (kin[k].T for k in ("speed", "acceleration", "turn_rate"))
    speed, acc, turn = speed[:, 1:-1], acc[:, 2:-2], turn[:, 1:-1]  # defined samples
    mean = speed.mean(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cv = np.where(mean > 0, speed.std(axis=1) / np.where(mean > 0, mean, 1.0), np.nan)
        moving = np.isfinite(turn).sum(axis=1)
        straight = np.where(moving > 0, np.sum(turn < STRAIGHT_RAD_S, axis=1) /
                            np.maximum(moving, 1), np.nan)
    acf = [autocorrelation(speed, int(round(lag * win.rate))) for lag in AUTOCORR_LAGS_S]
    cols = [
        _quantiles(speed, (10, 50, 90)), cv[:, None],
        _per_window(acc, analysis.skewness)[:, None],
        _per_window(acc, analysis.kurtosis)[:, None],
        _quantiles(turn, (10, 50, 90)), straight[:, None],
        np.stack(acf, axis=1),
        _per_window(speed, lambda s: analysis.burst_rate(s[:, None], win.rate))[:, None],
        _wall(win.xy, arena), speed_spectrum_slope(speed, win.rate)[:, None],
    ]
    return np.concatenate(cols, axis=1)
