"""Analysis of simulated movement traces (paper sections 2 and 5), numpy only.

Everything here works on the arrays of a simulation ``.npz`` (see ``summarize``):
skewness of the acceleration distribution (eq. 1, Fig. 3), power spectra of the
movement trace with fitted log-log slopes (Figs. 2 and 10), turn rates, speed
statistics, module occupancy and transition-matrix estimates.

Conventions: body frame forward +X, left +Y, up +Z; quaternions are (w, x, y, z) and
rotate the body frame into the world; world Z is up.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

MODULE_NAMES: tuple[str, ...] = ("accelerate", "glide", "cruise", "brake")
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


# ------------------------------------------------------------------------ summary
def _jsonable(obj: Any) -> Any:
    """Recursively convert numpy values to JSON types; nan/inf become None."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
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


def summarize(data: Mapping[str, Any]) -> dict[str, Any]:
    """JSON-serialisable metrics from the arrays of a simulation npz (or a dict).

    Required: ``position`` (T,N,3), ``speed`` (T,N), ``quaternion`` (T,N,4) and ``fps``
    or ``time``. Optional: ``module``, ``mode``, ``transition_counts``, ``tank_matrix``,
    ``body_length``, ``params``, ``contained_count``, ``food_eaten_time``; sections
    whose inputs are missing are None. Non-finite numbers are written as None.
    """
    fs = sample_rate(data)
    pos = np.asarray(data["position"], dtype=float)
    if pos.ndim == 2:
        pos = pos[:, None, :]
    n_t, n_fish = pos.shape[:2]
    speed = np.asarray(data["speed"], dtype=float).reshape(n_t, n_fish)
    quat = np.asarray(data["quaternion"], dtype=float).reshape(n_t, n_fish, 4)
    tank = (
        np.asarray(data["tank_matrix"], dtype=float)
        if _has(data, "tank_matrix")
        else None
    )

    acc = accelerations(speed, fs)
    acc_stats = {"skewness": skewness(acc), **_basic_stats(acc)}
    fin = acc[np.isfinite(acc)]
    acc_stats["p1"], acc_stats["p99"] = (
        (float(np.percentile(fin, 1)), float(np.percentile(fin, 99)))
        if fin.size
        else (None, None)
    )

    turn = turn_rates(quat, fs)
    turn_stats = {
        k: v
        for k, v in _basic_stats(turn).items()
        if k in ("mean", "std", "p50", "p95")
    }
    turn_stats["unit"] = "rad/s"

    body_len = (
        np.asarray(data["body_length"], dtype=float)
        if _has(data, "body_length")
        else 1.0
    )

    pitch = pitch_angles(quat)
    level = float(np.mean(np.abs(pitch) < math.radians(LEVEL_PITCH_DEG)))

    spec = trace_spectra(pos, fs, tank)
    spectra = {
        "trace": spec["trace"],
        "band_hz": list(spec["band"]),
        "bins": SLOPE_BINS,
        "horizontal_slope": spec["horizontal_slope"],
        "vertical_slope": spec["vertical_slope"],
        "horizontal_velocity_slope": spec["horizontal_velocity_slope"],
        "vertical_velocity_slope": spec["vertical_velocity_slope"],
    }

    out: dict[str, Any] = {
        "n_fish": n_fish,
        "n_samples": n_t,
        "fps": fs,
        "duration_s": (n_t - 1) / fs,
        "acceleration": acc_stats,
        "speed": speed_stats(speed, body_len),
        "turn_rate": turn_stats,
        "level_pitch_fraction": level,
        "level_pitch_deg": LEVEL_PITCH_DEG,
        "spectra": spectra,
        "module_occupancy": None,
        "module_occupancy_by_mode": None,
        "target_mode_fraction": None,
        "transitions": None,
    }

    mode = np.asarray(data["mode"]).reshape(n_t, n_fish) if _has(data, "mode") else None
    if mode is not None:
        out["target_mode_fraction"] = float(np.mean(mode == 1))
    if _has(data, "module"):
        module = np.asarray(data["module"]).reshape(n_t, n_fish)
        out["module_occupancy"] = module_occupancy(module)
        if mode is not None:
            out["module_occupancy_by_mode"] = {
                name: (
                    module_occupancy(module[mode == k]) if np.any(mode == k) else None
                )
                for k, name in enumerate(MODE_NAMES)
            }
    if _has(data, "transition_counts"):
        counts = np.asarray(data["transition_counts"]).astype(int).reshape(-1, 4, 4)
        mats = transition_matrix_estimate(counts)
        out["transitions"] = {
            (MODE_NAMES[k] if k < len(MODE_NAMES) else str(k)): {
                "counts": counts[k],
                "matrix": mats[k],
                "n": int(counts[k].sum()),
            }
            for k in range(counts.shape[0])
        }
        out["transitions"]["modules"] = list(MODULE_NAMES)

    for key in ("contained_count", "food_eaten_time"):
        if _has(data, key):
            v = np.asarray(data[key])
            out[key] = v.item() if v.ndim == 0 else v
    params = _params(data)
    if params is not None:
        out["params"] = params
    return _jsonable(out)
