"""Analysis of movement traces (paper sections 2 and 5), numpy only.

Simulation ``.npz`` arrays (see ``summarize``): skewness of the acceleration
distribution (eq. 1, Fig. 3), power spectra of the movement trace with fitted log-log
slopes (Figs. 2 and 10), turn rates, speed statistics, module occupancy and
transition-matrix estimates. Recordings and simulations alike (``topview_metrics``):
the top-view metrics in body lengths that docs/REAL_FISH.md defines, one definition each.

Conventions: body frame forward +X, left +Y, up +Z; quaternions are (w, x, y, z) and
rotate the body frame into the world; world Z is up.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .params import MODULES as MODULE_NAMES

MODE_NAMES: tuple[str, ...] = ("free", "target")
LEVEL_PITCH_DEG: float = 30.0
SLOPE_BINS: int = 20


# ----------------------------------------------------------------------------- stats
def skewness(x: np.ndarray) -> float:
    """Sample skewness, eq. 1: n/((n-1)(n-2)) * sum(((x - mean)/s)^3), s with ddof=1.

    Non-finite samples are ignored; returns nan for fewer than 3 samples or s == 0.
    """
    a = np.asarray(x, dtype=float).ravel()
    a = a[np.isfinite(a)]
    n = a.size
    if n < 3:
        return math.nan
    s = a.std(ddof=1)
    if not s > 0:
        return math.nan
    z = (a - a.mean()) / s
    return float(n / ((n - 1) * (n - 2)) * np.sum(z**3))


def _percentiles(a: np.ndarray, qs: tuple[int, ...] = (5, 50, 95)) -> dict[str, float]:
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {f"p{q}": math.nan for q in qs}
    vals = np.percentile(a, qs)
    return {f"p{q}": float(v) for q, v in zip(qs, vals)}


def _basic_stats(a: np.ndarray) -> dict[str, float]:
    """mean, std (ddof=0), p5, p50, p95 of the finite samples of ``a``."""
    a = np.asarray(a, dtype=float).ravel()
    a = a[np.isfinite(a)]
    if a.size == 0:
        out = {"mean": math.nan, "std": math.nan}
    else:
        out = {"mean": float(a.mean()), "std": float(a.std())}
    out.update(_percentiles(a))
    return out


# -------------------------------------------------------------------------- spectra
def power_spectrum(x: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Hann-windowed periodogram (power spectral density, unit^2/Hz).

    The mean and a least-squares linear trend are removed first. The f = 0 bin is
    dropped, so ``freqs[0] == fs / len(x)``.
    """
    a = np.asarray(x, dtype=float).ravel()
    n = a.size
    if n < 4:
        return np.empty(0), np.empty(0)
    t = np.arange(n, dtype=float)
    coef = np.polyfit(t, a, 1)
    a = a - np.polyval(coef, t)
    w = np.hanning(n)
    spec = np.fft.rfft(a * w)
    power = np.abs(spec) ** 2 / (fs * np.sum(w**2))
    # one-sided: double everything except DC and (for even n) Nyquist
    power[1:] *= 2.0
    if n % 2 == 0:
        power[-1] /= 2.0
    freqs = np.fft.rfftfreq(n, d=1.0 / fs)
    return freqs[1:], power[1:]


def _band_mask(freqs: np.ndarray, band: tuple[float, float]) -> np.ndarray:
    return (freqs >= band[0]) & (freqs <= band[1]) & (freqs > 0)


def binned_spectrum(
    freqs: np.ndarray,
    power: np.ndarray,
    band: tuple[float, float],
    n_bins: int = SLOPE_BINS,
) -> tuple[np.ndarray, np.ndarray]:
    """Power averaged in ``n_bins`` log-spaced frequency bins over ``band``.

    Returns (geometric-mean bin frequency, mean power) for the non-empty bins with
    positive power.
    """
    f = np.asarray(freqs, dtype=float)
    p = np.asarray(power, dtype=float)
    m = _band_mask(f, band) & np.isfinite(p) & (p > 0)
    f, p = f[m], p[m]
    if f.size == 0:
        return np.empty(0), np.empty(0)
    edges = np.logspace(np.log10(band[0]), np.log10(band[1]), n_bins + 1)
    idx = np.clip(np.searchsorted(edges, f, side="right") - 1, 0, n_bins - 1)
    cnt = np.bincount(idx, minlength=n_bins)
    psum = np.bincount(idx, weights=p, minlength=n_bins)
    lfsum = np.bincount(idx, weights=np.log10(f), minlength=n_bins)
    ok = cnt > 0
    fb = 10.0 ** (lfsum[ok] / cnt[ok])
    pb = psum[ok] / cnt[ok]
    return fb, pb


def spectral_slope(
    freqs: np.ndarray,
    power: np.ndarray,
    band: tuple[float, float] = (0.05, np.inf),
    n_bins: int = SLOPE_BINS,
) -> float:
    """Least-squares slope of log10(power) vs log10(freq) inside ``band``.

    The power is first averaged in ``n_bins`` log-spaced bins over the band (see
    ``binned_spectrum``) so that the many high-frequency bins do not dominate the fit
    and the periodogram's scatter is reduced. An infinite upper edge means the highest
    frequency. Returns nan with fewer than 3 usable bins.
    """
    f = np.asarray(freqs, dtype=float)
    lo, hi = float(band[0]), float(band[1])
    if not np.isfinite(hi):
        hi = float(f.max()) if f.size else lo
    if not (hi > lo > 0):
        return math.nan
    fb, pb = binned_spectrum(f, power, (lo, hi), n_bins)
    if fb.size < 3:
        return math.nan
    slope, _ = np.polyfit(np.log10(fb), np.log10(pb), 1)
    return float(slope)


def _orthonormal_tank(tank_matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (columns normalised, i.e. any object scale removed) and translation."""
    m = np.asarray(tank_matrix, dtype=float)
    rot = m[:3, :3]
    norms = np.linalg.norm(rot, axis=0)
    norms[norms == 0] = 1.0
    return rot / norms, m[:3, 3]


def tank_frame_positions(
    position: np.ndarray, tank_matrix: np.ndarray | None
) -> np.ndarray:
    """World positions (..., 3) expressed in the tank frame, in metres.

    ``tank_matrix`` maps tank-local coordinates to the world (origin assumed at the
    tank centre, axes along the box edges). Any scale in it is ignored so the result
    stays in metres; ``None`` means the identity.
    """
    p = np.asarray(position, dtype=float)
    if tank_matrix is None:
        return p.copy()
    rot, trans = _orthonormal_tank(tank_matrix)
    # local = R^T (p - t); for row vectors: (p - t) @ R
    return (p - trans) @ rot


def _mean_spectrum(traces: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Spectra of each column of ``traces`` (T, N), averaged over columns."""
    powers = []
    freqs = np.empty(0)
    for k in range(traces.shape[1]):
        col = traces[:, k]
        if not np.all(np.isfinite(col)):
            continue
        freqs, p = power_spectrum(col, fs)
        powers.append(p)
    if not powers:
        return np.empty(0), np.empty(0)
    return freqs, np.mean(powers, axis=0)


def trace_spectra(
    position: np.ndarray,
    fs: float,
    tank_matrix: np.ndarray | None = None,
    band: tuple[float, float] | None = None,
) -> dict[str, Any]:
    """Power spectra of the horizontal and vertical movement traces (Figs. 2 and 10).

    Traces, per fish, in the tank frame (``tank_frame_positions``):
    horizontal = the x coordinate (the camera's left-right axis of a side view,
    as in Fig. 1), vertical = the z coordinate (up). Each trace's spectrum
    (``power_spectrum``: mean/trend removed, Hann window) is taken from the position
    itself, as is -- no differencing -- which is what the paper's Figs. 2/10 show;
    spectra are averaged over fish and slopes fitted over ``band`` (default
    (0.05 Hz, fs/4)). For comparison the spectra of the velocities of the same two
    coordinates (finite differences) are also given: a position that is the integral
    of a velocity has a slope two lower than the velocity's.

    Returns a dict with: ``freqs``; ``horizontal``, ``vertical`` (mean power);
    ``horizontal_slope``, ``vertical_slope``; ``horizontal_velocity``,
    ``vertical_velocity`` (their frequency axis is ``velocity_freqs``) and
    ``horizontal_velocity_slope``, ``vertical_velocity_slope``; ``band``;
    ``trace`` = "position, tank frame x (horizontal) and z (vertical)".
    """
    p = tank_frame_positions(position, tank_matrix)
    if p.ndim == 2:
        p = p[:, None, :]
    if band is None:
        band = (0.05, fs / 4.0)
    band = (float(band[0]), float(band[1]))
    fh, ph = _mean_spectrum(p[:, :, 0], fs)
    _, pv = _mean_spectrum(p[:, :, 2], fs)
    vel = np.diff(p, axis=0) * fs
    fvh, pvh = _mean_spectrum(vel[:, :, 0], fs)
    _, pvv = _mean_spectrum(vel[:, :, 2], fs)
    return {
        "trace": "position, tank frame x (horizontal) and z (vertical)",
        "band": band,
        "freqs": fh,
        "horizontal": ph,
        "vertical": pv,
        "horizontal_slope": spectral_slope(fh, ph, band),
        "vertical_slope": spectral_slope(fh, pv, band),
        "velocity_freqs": fvh,
        "horizontal_velocity": pvh,
        "vertical_velocity": pvv,
        "horizontal_velocity_slope": spectral_slope(fvh, pvh, band),
        "vertical_velocity_slope": spectral_slope(fvh, pvv, band),
    }


# --------------------------------------------------------------------- kinematics
def accelerations(speed: np.ndarray, fs: float) -> np.ndarray:
    """Tangential acceleration samples (m/s^2): forward difference of speed times fs.

    ``speed`` is (T,) or (T, N); the result is flattened over fish, (T-1)*N samples.
    """
    s = np.asarray(speed, dtype=float)
    return (np.diff(s, axis=0) * fs).ravel()


def acceleration_histogram(
    acc: np.ndarray,
    bins: int | np.ndarray = 61,
    range_: tuple[float, float] | None = None,
    density: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Histogram (values, edges) of acceleration samples.

    With ``range_`` None the range is symmetric about 0, +-the 99.5th percentile of
    |acc| (so a few extreme samples do not squash the plot; they fall outside).
    ``density`` True gives a probability density.
    """
    a = np.asarray(acc, dtype=float).ravel()
    a = a[np.isfinite(a)]
    if range_ is None and not np.ndim(bins):
        lim = float(np.percentile(np.abs(a), 99.5)) if a.size else 1.0
        lim = lim if lim > 0 else 1.0
        range_ = (-lim, lim)
    return np.histogram(a, bins=bins, range=range_, density=density)


def forward_vectors(quaternion: np.ndarray) -> np.ndarray:
    """World direction of the body +X axis for quaternions (..., 4) in (w, x, y, z)."""
    q = np.asarray(quaternion, dtype=float)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    norm[norm == 0] = 1.0
    w, x, y, z = np.moveaxis(q / norm, -1, 0)
    return np.stack(
        (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)),
        axis=-1,
    )


def turn_rates(quaternion: np.ndarray, fs: float) -> np.ndarray:
    """Turn rate (rad/s): angle between successive forward vectors times fs.

    ``quaternion`` is (T, ..., 4); the result keeps the leading shape, (T-1, ...).
    The angle is atan2(|a x b|, a . b), accurate for small and large angles; roll about
    the forward axis does not count as turning.
    """
    f = forward_vectors(quaternion)
    a, b = f[:-1], f[1:]
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    return np.arctan2(cross, dot) * fs


def pitch_angles(quaternion: np.ndarray) -> np.ndarray:
    """Pitch (rad), the elevation of the forward vector above the horizontal plane."""
    f = forward_vectors(quaternion)
    return np.arcsin(np.clip(f[..., 2], -1.0, 1.0))


def speed_stats(
    speed: np.ndarray, body_length: np.ndarray | float
) -> dict[str, dict[str, float]]:
    """Speed statistics: {"m_per_s": {...}, "bl_per_s": {...}}.

    Each inner dict has mean, std, p5, p50, p95. ``speed`` is (T,) or (T, N) and
    ``body_length`` a scalar or (N,) (per fish) in metres.
    """
    s = np.asarray(speed, dtype=float)
    bl = np.asarray(body_length, dtype=float)
    rel = s / bl if s.ndim < 2 or bl.ndim == 0 else s / bl[None, :]
    return {"m_per_s": _basic_stats(s), "bl_per_s": _basic_stats(rel)}


# ---------------------------------------------------------------- action selection
def module_occupancy(module: np.ndarray) -> dict[str, float]:
    """Fraction of samples spent in each motion module, keyed by module name."""
    m = np.asarray(module).ravel().astype(int)
    n = m.size
    counts = np.bincount(
        m[(m >= 0) & (m < len(MODULE_NAMES))], minlength=len(MODULE_NAMES)
    )
    return {
        name: (float(c) / n if n else math.nan) for name, c in zip(MODULE_NAMES, counts)
    }


def transition_matrix_estimate(counts: np.ndarray) -> np.ndarray:
    """Row-normalised transition counts (..., 4, 4) -> probabilities; empty rows -> nan."""
    c = np.asarray(counts, dtype=float)
    rows = c.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(rows > 0, c / np.where(rows > 0, rows, 1.0), np.nan)


# ------------------------------------------------------------- top view, in BL
# One definition of each metric, shared by recordings and simulations. Positions are
# (T, N, 2|3) in body lengths (BL), NaN where a fish is not tracked; x, y is the top view.
MOVING_BL_S: float = 0.5
WELCH_SEGMENT: int = 256
SPECTRUM_BAND_HZ: tuple[float, float] = (0.2, 6.0)
SPECTRUM_MAX_FPS_SHARE: float = 0.4
WALL_BL: float = 1.0
BURST_PROMINENCE_STD: float = 0.5
BURST_INTERVALS_MIN: int = 10
CLOSING_BL_S = 0.5  # closing on the glass faster than this (BL/s): above the tracker's
# noise in a central difference (0.01 BL at 30 fps: 0.2 BL/s)
REST_BL_S = 0.1  # slower than this (BL/s) a fish is at rest (rest_share)
STARTLE_MAD = 20.0  # an acceleration past this x the median absolute deviation: a startle
BURST_LOOK_S = 0.3  # the burst's shape: how far before a peak its turn is sought
BURST_COAST_S = 0.12  # and how long after it the coast and the settled turn are read
BURST_TAIL_S = 0.5  # how long after it the coast's shape is read (R5), to the next burst
COAST_POWERS = np.linspace(0.0, 3.0, 61)  # the powers m it is sought among


def central_difference(x: np.ndarray, fs: float) -> np.ndarray:
    """d x / dt along axis 0 by central differences, (x[t+1] - x[t-1]) fs / 2; ends NaN."""
    a = np.asarray(x, dtype=float)
    out = np.full_like(a, np.nan)
    out[1:-1] = (a[2:] - a[:-2]) * (fs / 2.0)
    return out


def kurtosis(x: np.ndarray) -> float:
    """Excess kurtosis m4 / m2^2 - 3 of the finite samples (0 for a normal distribution)."""
    a = np.asarray(x, dtype=float).ravel()
    a = a[np.isfinite(a)]
    if a.size < 4:
        return math.nan
    d = a - a.mean()
    m2 = float(np.mean(d**2))
    return float(np.mean(d**4) / m2**2 - 3.0) if m2 > 0 else math.nan


def startle_onsets(acc: np.ndarray, fs: float) -> tuple[int, float]:
    """Startles in an acceleration (T, N) and its tracked fish-seconds: the onsets of
    samples over STARTLE_MAD x the median absolute deviation of all of them (S1; the
    bursts of both trajectorytools recordings stay under it but for 1 in 230
    fish-seconds of the 15 fish, the 8 fish's first half has 4 in 70). No onset in an
    acceleration that never varies."""
    a = np.asarray(acc, dtype=float)
    fin = a[np.isfinite(a)]
    seconds = fin.size / fs
    mad = float(np.median(np.abs(fin - np.median(fin)))) if fin.size else 0.0
    if not mad > 0:  # no samples, or an acceleration that never varies
        return 0, seconds
    over = np.nan_to_num(a, nan=-np.inf) > STARTLE_MAD * mad
    return int(over[0].sum() + (over[1:] & ~over[:-1]).sum()), seconds


def topview_kinematics(position: np.ndarray, fs: float) -> dict[str, np.ndarray]:
    """Speed (BL/s), acceleration d speed/dt (BL/s^2), turn rate |d heading/dt| (rad/s).

    All (T, N), NaN where undefined; the turn rate only where faster than MOVING_BL_S.
    """
    vel = central_difference(np.asarray(position, float)[..., :2], fs)
    speed = np.hypot(vel[..., 0], vel[..., 1])
    heading = np.arctan2(vel[..., 1], vel[..., 0])
    dh = np.full_like(heading, np.nan)
    dh[1:-1] = np.angle(np.exp(1j * (heading[2:] - heading[:-2])))
    turn = np.abs(dh) * (fs / 2.0)
    turn[~(speed > MOVING_BL_S)] = np.nan
    return {"velocity": vel, "speed": speed, "acceleration": central_difference(speed, fs),
            "turn_rate": turn}


def peak_prominences(x: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """Prominence of each peak: its height above the higher of its two bases.

    A base is the lowest point between the peak and the nearest higher sample on that
    side (or the end of ``x``), as in scipy.signal.peak_prominences. The nearest higher
    samples come from one pass of a stack each way, the lowest points from a table of
    running minima over spans of 2^k (time and memory O(T log T), not O(peaks T)).
    """
    x = np.asarray(x, dtype=float)
    peaks = np.asarray(peaks, dtype=np.int64)
    if peaks.size == 0:
        return np.empty(0)
    left_stop, right_stop = _nearest_higher(x)
    lo = left_stop[peaks] + 1  # the base spans (stop, peak] and [peak, stop)
    hi = right_stop[peaks] - 1
    return x[peaks] - np.maximum(_span_min(x, lo, peaks), _span_min(x, peaks, hi))


def _nearest_higher(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each sample, the index of the nearest strictly higher sample to its left
    (-1 if none) and to its right (len(x) if none)."""
    return _left_higher(x), x.size - 1 - _left_higher(x[::-1])[::-1]


def _left_higher(x: np.ndarray) -> np.ndarray:
    """The index of the nearest strictly higher sample to the left of each, else -1."""
    values = x.tolist()
    out = np.empty(len(values), dtype=np.int64)
    stack: list[int] = []
    for i, v in enumerate(values):
        while stack and values[stack[-1]] <= v:
            stack.pop()
        out[i] = stack[-1] if stack else -1
        stack.append(i)
    return out


def _span_min(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """min(x[lo[i]:hi[i] + 1]) for each i (lo <= hi), from a sparse table of minima."""
    table = [x]
    while 2 ** len(table) <= x.size:
        last, half = table[-1], 2 ** (len(table) - 1)
        table.append(np.minimum(last[:-half], last[half:]))
    k = np.floor(np.log2(hi - lo + 1)).astype(np.int64)
    out = np.empty(lo.size)
    for level in np.unique(k):
        at = k == level
        row = table[level]
        out[at] = np.minimum(row[lo[at]], row[hi[at] - 2 ** level + 1])
    return out


def local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices of samples higher than the previous and not lower than the next."""
    x = np.asarray(x, dtype=float)
    return np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:])) + 1


def _runs(valid: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    v = np.concatenate(([False], np.asarray(valid, bool), [False])).astype(np.int8)
    edges = np.flatnonzero(np.diff(v))
    return [(a, b) for a, b in zip(edges[0::2], edges[1::2]) if b - a >= min_len]


def _fish_runs(s: np.ndarray) -> list[tuple[int, int, int]]:
    """(fish, start, stop) of every unbroken run of finite samples of ``s`` (T, N), fish
    by fish: the order ``burst_peaks`` lists its runs in."""
    return [(k, a, b) for k in range(s.shape[1]) for a, b in _runs(np.isfinite(s[:, k]), 3)]


def burst_peaks(speed: np.ndarray) -> list[tuple[np.ndarray, int]]:
    """Per unbroken run of finite samples (of each fish of ``speed`` (T, N), in
    ``_fish_runs``' order): the sample indices of its bursts within the run, the speed
    peaks with prominence >= BURST_PROMINENCE_STD x the speed's std, and the run's
    length."""
    s = np.asarray(speed, dtype=float)
    fin = s[np.isfinite(s)]
    threshold = BURST_PROMINENCE_STD * float(fin.std()) if fin.size else math.inf
    out = []
    for k, a, b in _fish_runs(s):
        run = s[a:b, k]
        peaks = local_maxima(run)
        out.append((peaks[peak_prominences(run, peaks) >= threshold], b - a))
    return out


def burst_rate(speed: np.ndarray, fs: float) -> float:
    """Bursts (``burst_peaks``) per second: their count over the runs' total duration."""
    return _burst_rate(burst_peaks(speed), fs)


def burst_interval_cv(speed: np.ndarray) -> float:
    """Coefficient of variation of the time between successive bursts (``burst_peaks``)
    of one fish's run: about 1 for bursts at random (a Poisson process), 0 for a
    strict beat. NaN with fewer than BURST_INTERVALS_MIN intervals."""
    return _burst_interval_cv(burst_peaks(speed))


def burst_shape(speed: np.ndarray, turn: np.ndarray, fs: float,
                bursts: list[tuple[np.ndarray, int]] | None = None) -> dict[str, float]:
    """The bursts' shape (R4, T2, T3), from every burst (``burst_peaks``) with
    BURST_LOOK_S before and BURST_COAST_S after it tracked (each (T, N)):
    ``burst_coast_time``, tau of the coast exp(-t / tau), from the median of
    log(u[t+1] / u[t]) over the samples after the peak; ``burst_turn_lead``, the median
    over bursts of how long before the peak the fish turns (the time centroid of its
    turn rate from BURST_LOOK_S before the peak to BURST_COAST_S after it);
    ``burst_turn_after``, the median over bursts of the mean turn rate in the
    BURST_COAST_S after the peak over that before it (0: the turn is over when the push
    peaks); ``burst_rise_time``, the mean time from the slowest speed in the
    BURST_LOOK_S before the peak to the peak. NaN where no burst qualifies."""
    s, w = np.asarray(speed, float), np.asarray(turn, float)
    look, after = max(int(round(BURST_LOOK_S * fs)), 2), max(int(round(BURST_COAST_S * fs)), 2)
    peaks = burst_peaks(s) if bursts is None else bursts
    lag = np.arange(look, -after - 1, -1) / fs  # seconds before the peak
    logs, leads, ratios, rises = [], [], [], []
    for (k, a, _), (idx, _) in zip(_fish_runs(s), peaks):
        for p in idx + a:
            if p - look < a or p + after >= s.shape[0] or not np.isfinite(
                    s[p - look:p + after + 1, k]).all():
                continue
            rises.append((look - int(np.argmin(s[p - look:p + 1, k]))) / fs)
            u = s[p:p + after + 1, k]
            moving = (u[1:] > 0) & (u[:-1] > 0)
            logs.extend(np.log(u[1:][moving] / u[:-1][moving]))
            pre, post = w[p - look:p + 1, k], w[p + 1:p + after + 1, k]
            if np.isfinite(pre).all() and np.isfinite(post).all() and pre.mean() > 0:
                both = np.concatenate((pre, post))
                leads.append(float(np.dot(both, lag)) / float(both.sum()))
                ratios.append(post.mean() / pre.mean())
    rate = float(np.median(logs)) if logs else math.nan
    return {"burst_coast_time": -1.0 / (rate * fs) if rate < 0 else math.nan,
            "burst_turn_lead": float(np.median(leads)) if leads else math.nan,
            "burst_turn_after": float(np.median(ratios)) if ratios else math.nan,
            "burst_rise_time": float(np.mean(rises)) if rises else math.nan}


def burst_coast_power(speed: np.ndarray, fs: float,
                      bursts: list[tuple[np.ndarray, int]] | None = None) -> float:
    """The coast's power m (R5): the median over bursts (``burst_peaks``) of u / u_peak
    from each peak over BURST_TAIL_S, each burst up to the next, fitted by
    u / u_peak = (1 + m t / tau)^(-1 / m) (m = 0: exp(-t / tau)), m among COAST_POWERS,
    tau by least squares through the origin of the linearised curve; the m whose curve
    is closest in log. NaN where fewer than BURST_INTERVALS_MIN bursts are tracked so
    long or the median curve does not fall."""
    s = np.asarray(speed, dtype=float)
    tail = max(int(round(BURST_TAIL_S * fs)), 3)
    curves = []
    for (k, a, b), (idx, _) in zip(_fish_runs(s), burst_peaks(s) if bursts is None else bursts):
        stops = np.append(idx[1:] + a, b)
        for p, stop in zip(idx + a, stops):
            u = s[p:p + tail + 1, k]
            if u.size == tail + 1 and u[0] > 0:
                curves.append(np.where(np.arange(tail + 1) < stop - p, u / u[0], np.nan))
    if len(curves) < BURST_INTERVALS_MIN:
        return math.nan
    tracked = np.array(curves)[:, 1:]
    seen = np.isfinite(tracked).sum(axis=0) >= BURST_INTERVALS_MIN  # lags enough reach
    c = np.nanmedian(tracked[:, seen], axis=0)
    t = (np.arange(1, tail + 1) / fs)[seen]
    ok = (c > 0) & (c < 1)
    if np.count_nonzero(ok) < 3:
        return math.nan
    c, t = c[ok], t[ok]
    m = COAST_POWERS[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        y = np.where(m > 0, (c ** -m - 1.0) / m, -np.log(c))  # = t / tau
        rate = (y @ t) / (t @ t)  # 1 / tau per power
        model = np.where(m > 0, -np.log1p(m * rate[:, None] * t) / m, -rate[:, None] * t)
    err = np.sum((model - np.log(c)) ** 2, axis=1)
    return float(COAST_POWERS[int(np.nanargmin(err))])


def burst_metrics(speed: np.ndarray, turn: np.ndarray, fs: float) -> dict[str, float]:
    """``burst_rate``, ``burst_interval_cv``, ``burst_shape``'s four and
    ``burst_coast_power``, from one search for the bursts (``burst_peaks``)."""
    bursts = burst_peaks(speed)
    return {"burst_rate": _burst_rate(bursts, fs),
            "burst_interval_cv": _burst_interval_cv(bursts),
            **burst_shape(speed, turn, fs, bursts),
            "burst_coast_power": burst_coast_power(speed, fs, bursts)}


def _burst_rate(runs: list[tuple[np.ndarray, int]], fs: float) -> float:
    samples = sum(n for _, n in runs)
    return float(sum(p.size for p, _ in runs) * fs / samples) if samples else math.nan


def _burst_interval_cv(runs: list[tuple[np.ndarray, int]]) -> float:
    gaps = np.concatenate([np.diff(p) for p, _ in runs] or [np.empty(0)])
    if gaps.size < BURST_INTERVALS_MIN:
        return math.nan
    return float(gaps.std() / gaps.mean())


def welch(x: np.ndarray, fs: float, nperseg: int = WELCH_SEGMENT) -> tuple[np.ndarray, ...]:
    """Welch power spectral density: periodic Hann, 50% overlap, mean removed per segment.

    Returns (freqs, summed one-sided PSD, number of segments); freqs exclude 0.
    """
    a = np.asarray(x, dtype=float)
    w = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(nperseg) / nperseg)
    starts = np.arange(0, a.size - nperseg + 1, nperseg // 2)
    if starts.size == 0:
        return np.fft.rfftfreq(nperseg, 1 / fs)[1:], np.zeros(nperseg // 2), 0
    seg = a[starts[:, None] + np.arange(nperseg)]
    seg = (seg - seg.mean(axis=1, keepdims=True)) * w
    p = np.abs(np.fft.rfft(seg, axis=1)) ** 2 / (fs * np.sum(w**2))
    p[:, 1:] *= 2.0
    if nperseg % 2 == 0:
        p[:, -1] /= 2.0
    return np.fft.rfftfreq(nperseg, 1 / fs)[1:], p[:, 1:].sum(axis=0), starts.size


def position_spectrum(position: np.ndarray, fs: float, nperseg: int = WELCH_SEGMENT
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Mean Welch PSD of the x and y position over every unbroken stretch of at least
    ``nperseg`` samples (256 by default)."""
    pos = np.asarray(position, dtype=float)
    total, n = np.zeros(nperseg // 2), 0
    freqs = np.fft.rfftfreq(nperseg, 1 / fs)[1:]
    for k in range(pos.shape[1]):
        for a, b in _runs(np.isfinite(pos[:, k, 0]), nperseg):
            for axis in (0, 1):
                _, p, m = welch(pos[a:b, k, axis], fs, nperseg)
                total, n = total + p, n + m
    return freqs, (total / n if n else np.full(freqs.size, np.nan))


def spectrum_band(fs: float) -> tuple[float, float]:
    """The slope's band: SPECTRUM_BAND_HZ, the top at most 0.4 x fs."""
    return SPECTRUM_BAND_HZ[0], min(SPECTRUM_BAND_HZ[1], SPECTRUM_MAX_FPS_SHARE * fs)


def loglog_slope(freqs: np.ndarray, power: np.ndarray, band: tuple[float, float]) -> float:
    """Least-squares slope of log10 power against log10 frequency over the band."""
    m = (freqs >= band[0]) & (freqs <= band[1]) & np.isfinite(power) & (power > 0)
    if np.count_nonzero(m) < 3:
        return math.nan
    return float(np.polyfit(np.log10(freqs[m]), np.log10(power[m]), 1)[0])


def border_distance(xy: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Distance (BL) from points (..., 2) to the closed polygon's edges (K, 2)."""
    a = np.asarray(polygon, dtype=float)
    b = np.roll(a, -1, axis=0)
    pts = np.asarray(xy, dtype=float)[..., None, :]
    ab = b - a
    t = np.clip(np.sum((pts - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, -1), 1e-12),
                0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.sqrt(np.sum((pts - closest) ** 2, axis=-1)).min(axis=-1)


def closing_times(dist: np.ndarray, fps: float,
                  min_speed: float = CLOSING_BL_S) -> np.ndarray:
    """Seconds to contact of the tracked samples closing on the border faster than
    ``min_speed`` BL/s, from their border distances (T, n) in BL (``border_distance``):
    the gap to the hard containment (half a body from the glass) over the speed toward
    the glass (the distance's central difference). A glass brake of T_b (H4) keeps
    every one at least T_b."""
    if dist.shape[0] < 3:
        return np.empty(0)
    toward = -np.gradient(dist, axis=0) * fps
    closing = np.isfinite(toward) & (toward > min_speed)
    return np.maximum(dist[closing] - 0.5, 0.0) / toward[closing]


def wall_share(position: np.ndarray, arena: np.ndarray) -> float:
    """Share of tracked samples within WALL_BL of the arena border (top view)."""
    xy = np.asarray(position, dtype=float)[..., :2].reshape(-1, 2)
    xy = xy[np.isfinite(xy[:, 0])]
    if xy.size == 0:
        return math.nan
    near = np.concatenate([border_distance(c, arena) <= WALL_BL
                           for c in np.array_split(xy, max(1, xy.shape[0] // 4096))])
    return float(near.mean())


def group_metrics(position: np.ndarray, velocity: np.ndarray) -> dict[str, float]:
    """Median nearest-neighbour distance (BL, top view) and mean polarisation.

    Polarisation at a frame is |mean of the unit headings| of the fish moving faster
    than MOVING_BL_S there (frames with fewer than two such fish are skipped).
    """
    xy = np.asarray(position, dtype=float)[..., :2]
    d = np.linalg.norm(xy[:, :, None, :] - xy[:, None, :, :], axis=-1)
    n = xy.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    nn = np.where(np.isfinite(d), d, np.inf).min(axis=2)
    nn = nn[np.isfinite(nn)]
    sp = np.linalg.norm(velocity, axis=-1)
    moving = sp > MOVING_BL_S
    unit = np.where(moving[..., None], velocity / np.where(moving, sp, 1.0)[..., None], 0.0)
    count = moving.sum(axis=1)
    ok = count >= 2
    pol = np.linalg.norm(unit.sum(axis=1)[ok], axis=-1) / count[ok]
    return {"nn_distance_median": float(np.median(nn)) if nn.size else math.nan,
            "polarisation_mean": float(pol.mean()) if pol.size else math.nan}


def topview_metrics(position: np.ndarray, fs: float,
                    arena: np.ndarray | None) -> dict[str, Any]:
    """Every shared metric of one recording or simulation (defined in docs/REAL_FISH.md)."""
    pos = np.asarray(position, dtype=float)
    kin = topview_kinematics(pos, fs)
    sp = kin["speed"][np.isfinite(kin["speed"])]
    acc = kin["acceleration"]
    freqs, power = position_spectrum(pos, fs)
    turn = kin["turn_rate"]
    turned = bool(np.isfinite(turn).any())
    turn_median = float(np.nanmedian(turn)) if turned else math.nan
    turn_p10, turn_p90 = ((float(v) for v in np.nanpercentile(turn, [10, 90])) if turned
                          else (math.nan, math.nan))
    out: dict[str, Any] = {
        "speed_median": float(np.median(sp)) if sp.size else math.nan,
        "speed_cv": float(sp.std() / sp.mean()) if sp.size and sp.mean() > 0 else math.nan,
        "accel_skewness": skewness(acc),
        "accel_kurtosis": kurtosis(acc),
        "turn_rate_median": turn_median, "turn_rate_p10": turn_p10,
        "turn_rate_p90": turn_p90,
        **burst_metrics(kin["speed"], turn, fs),
        "rest_share": float(np.mean(sp < REST_BL_S)) if sp.size else math.nan,
        "spectrum_slope": loglog_slope(freqs, power, spectrum_band(fs)),
        "wall_share": wall_share(pos, arena) if arena is not None else math.nan,
        "height_used": math.nan,
        "nn_distance_median": math.nan,
        "polarisation_mean": math.nan,
    }
    if pos.shape[-1] == 3:
        z = pos[..., 2][np.isfinite(pos[..., 2])]
        out["height_used"] = float(np.percentile(z, 95) - np.percentile(z, 5)) if z.size \
            else math.nan
    if pos.shape[1] >= 2:
        out.update(group_metrics(pos, kin["velocity"]))
    return out


def simulation_topview(data: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray | None]:
    """A simulation's positions in BL in the tank frame (z = height) and its arena box.

    One body length for the school: the median of ``body_length`` (1 m if absent). The
    arena is the tank's x-y rectangle when ``tank_size`` is known, else None.
    """
    tank = np.asarray(data["tank_matrix"], dtype=float) if _has(data, "tank_matrix") else None
    pos = tank_frame_positions(np.asarray(data["position"], dtype=float), tank)
    if pos.ndim == 2:
        pos = pos[:, None, :]
    bl = float(np.median(data["body_length"])) if _has(data, "body_length") else 1.0
    arena = None
    if _has(data, "tank_size"):
        hx, hy = np.asarray(data["tank_size"], dtype=float).ravel()[:2] / (2 * bl)
        arena = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        if _has(data, "tank_shape") and str(np.asarray(data["tank_shape"])) == "cylinder":
            arena = circle_polygon(0.0, 0.0, hx)
    return pos / bl, arena


CIRCLE_VERTICES = 90  # a circle's border polygon: within 0.06 % of the radius


def circle_polygon(cx: float, cy: float, r: float, k: int = CIRCLE_VERTICES) -> np.ndarray:
    """The border (k, 2) of the circle of radius r about (cx, cy), as a polygon."""
    a = np.linspace(0.0, 2.0 * math.pi, k, endpoint=False)
    return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)


def fitted_circle(polygon: np.ndarray, rel_tol: float = 0.05) -> tuple[float, float, float] | None:
    """(cx, cy, r) of a round arena's border polygon, None for any other shape.

    Round: at least 8 vertices, each within ``rel_tol`` x r of the least-squares
    circle through them (x^2 + y^2 = 2 cx x + 2 cy y + r^2 - cx^2 - cy^2)."""
    a = np.asarray(polygon, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or len(a) < 8 or not np.all(np.isfinite(a)):
        return None
    design = np.column_stack([2.0 * a, np.ones(len(a))])
    sol = np.linalg.lstsq(design, (a * a).sum(axis=1), rcond=None)[0]
    cx, cy = float(sol[0]), float(sol[1])
    r2 = float(sol[2]) + cx * cx + cy * cy
    if not r2 > 0:
        return None
    r = math.sqrt(r2)
    if np.abs(np.hypot(a[:, 0] - cx, a[:, 1] - cy) - r).max() > rel_tol * r:
        return None
    return cx, cy, r


# ------------------------------------------------------------------------ summary
def jsonable(obj: Any) -> Any:
    """Recursively convert numpy values to JSON types; nan/inf become None."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, bytes):
        return obj.decode("utf-8", "replace")
    return obj


def _has(data: Any, key: str) -> bool:
    try:
        return key in data
    except TypeError:
        return False


def sample_rate(data: Any) -> float:
    """Sampling rate (Hz): the ``fps`` field, else 1 / median step of ``time``."""
    if _has(data, "fps"):
        return float(np.asarray(data["fps"]).ravel()[0])
    t = np.asarray(data["time"], dtype=float)
    return float(1.0 / np.median(np.diff(t)))


def _params(data: Any) -> Any:
    if not _has(data, "params"):
        return None
    raw = np.asarray(data["params"])
    raw = raw.item() if raw.ndim == 0 else raw.ravel()[0]
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", "replace")
    try:
        return json.loads(str(raw))
    except (TypeError, ValueError):
        return str(raw)


def _acceleration_section(speed: np.ndarray, fs: float) -> dict[str, Any]:
    acc = accelerations(speed, fs)
    out = {"skewness": skewness(acc), **_basic_stats(acc)}
    fin = acc[np.isfinite(acc)]
    out["p1"], out["p99"] = (
        (float(np.percentile(fin, 1)), float(np.percentile(fin, 99)))
        if fin.size
        else (None, None)
    )
    return out


def _turn_section(quat: np.ndarray, fs: float) -> dict[str, Any]:
    turn = turn_rates(quat, fs)
    out: dict[str, Any] = {
        k: v for k, v in _basic_stats(turn).items() if k in ("mean", "std", "p50", "p95")
    }
    out["unit"] = "rad/s"
    return out


def _spectra_section(pos: np.ndarray, fs: float, tank: np.ndarray | None) -> dict[str, Any]:
    spec = trace_spectra(pos, fs, tank)
    keys = ("horizontal_slope", "vertical_slope", "horizontal_velocity_slope",
            "vertical_velocity_slope")
    return {"trace": spec["trace"], "band_hz": list(spec["band"]), "bins": SLOPE_BINS,
            **{k: spec[k] for k in keys}}


def _module_sections(data: Mapping[str, Any], n_t: int, n_fish: int) -> dict[str, Any]:
    """module_occupancy(_by_mode), target_mode_fraction and transitions (or None)."""
    out: dict[str, Any] = {"module_occupancy": None, "module_occupancy_by_mode": None,
                           "target_mode_fraction": None, "transitions": None}
    mode = np.asarray(data["mode"]).reshape(n_t, n_fish) if _has(data, "mode") else None
    if mode is not None:
        out["target_mode_fraction"] = float(np.mean(mode == 1))
    if _has(data, "module"):
        module = np.asarray(data["module"]).reshape(n_t, n_fish)
        out["module_occupancy"] = module_occupancy(module)
        if mode is not None:
            out["module_occupancy_by_mode"] = {
                name: (module_occupancy(module[mode == k]) if np.any(mode == k) else None)
                for k, name in enumerate(MODE_NAMES)
            }
    if _has(data, "transition_counts"):
        counts = np.asarray(data["transition_counts"]).astype(int).reshape(-1, 4, 4)
        mats = transition_matrix_estimate(counts)
        out["transitions"] = {
            (MODE_NAMES[k] if k < len(MODE_NAMES) else str(k)): {
                "counts": counts[k], "matrix": mats[k], "n": int(counts[k].sum())}
            for k in range(counts.shape[0])
        }
        out["transitions"]["modules"] = list(MODULE_NAMES)
    return out


def summarize(data: Mapping[str, Any]) -> dict[str, Any]:
    """JSON-serialisable metrics from the arrays of a simulation npz (or a dict).

    Required: ``position`` (T,N,3), ``speed`` (T,N), ``quaternion`` (T,N,4) and ``fps``
    or ``time``. Optional: ``module``, ``mode``, ``transition_counts``, ``tank_matrix``,
    ``tank_size``, ``body_length``, ``params``, ``contained_count``, ``food_eaten_time``;
    sections whose inputs are missing are None. Non-finite numbers are written as None.
    ``topview`` holds the metrics shared with recordings (``topview_metrics``).
    """
    fs = sample_rate(data)
    pos = np.asarray(data["position"], dtype=float)
    if pos.ndim == 2:
        pos = pos[:, None, :]
    n_t, n_fish = pos.shape[:2]
    speed = np.asarray(data["speed"], dtype=float).reshape(n_t, n_fish)
    quat = np.asarray(data["quaternion"], dtype=float).reshape(n_t, n_fish, 4)
    tank = np.asarray(data["tank_matrix"], dtype=float) if _has(data, "tank_matrix") else None
    body_len = np.asarray(data["body_length"], dtype=float) if _has(data, "body_length") else 1.0
    pitch = pitch_angles(quat)
    out: dict[str, Any] = {
        "source": "simulation",
        "n_fish": n_fish,
        "n_samples": n_t,
        "fps": fs,
        "duration_s": (n_t - 1) / fs,
        "acceleration": _acceleration_section(speed, fs),
        "speed": speed_stats(speed, body_len),
        "turn_rate": _turn_section(quat, fs),
        "level_pitch_fraction": float(np.mean(np.abs(pitch) < math.radians(LEVEL_PITCH_DEG))),
        "level_pitch_deg": LEVEL_PITCH_DEG,
        "spectra": _spectra_section(pos, fs, tank),
        **_module_sections(data, n_t, n_fish),
    }
    top_pos, arena = simulation_topview(data)
    out["topview"] = topview_metrics(top_pos, fs, arena)
    for key in ("contained_count", "food_eaten_time"):
        if _has(data, key):
            v = np.asarray(data[key])
            out[key] = v.item() if v.ndim == 0 else v
    params = _params(data)
    if params is not None:
        out["params"] = params
    return jsonable(out)


def summarize_recording(position: np.ndarray, fps: float, arena: np.ndarray | None,
                        body_length_m: float, source: str = "") -> dict[str, Any]:
    """The metrics.json of a recording: its ``topview`` section and what it was read from.

    ``position`` (T, N, 2|3) is in body lengths (NaN = not tracked), ``arena`` the border
    polygon in BL.
    """
    pos = np.asarray(position, dtype=float)
    valid = np.isfinite(pos[..., 0])
    out = {
        "source": "recording",
        "file": source,
        "n_fish": int(pos.shape[1]),
        "n_samples": int(pos.shape[0]),
        "fps": float(fps),
        "duration_s": (pos.shape[0] - 1) / float(fps),
        "tracked_fraction": float(valid.mean()),
        "body_length_m": float(body_length_m),
        "topview": topview_metrics(pos, fps, arena),
    }
    return jsonable(out)
