"""Tests of lifefish_addon.core.analysis and lifefish_addon.report (known answers)."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from lifefish_addon.core import analysis
from tests.optional import require

# ------------------------------------------------------------------ helpers


def _yaw_quat(psi: np.ndarray) -> np.ndarray:
    """(w, x, y, z) for a rotation by psi about world Z."""
    psi = np.asarray(psi, float)
    z = np.zeros_like(psi)
    return np.stack((np.cos(psi / 2), z, z, np.sin(psi / 2)), axis=-1)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack(
        (
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ),
        axis=-1,
    )


def _pink(n: int, seed: int, exponent: float = 1.0) -> np.ndarray:
    """Noise with power ~ 1/f^exponent, by shaping the FFT of white noise."""
    rng = np.random.default_rng(seed)
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n)
    f[0] = f[1]
    spec *= f ** (-exponent / 2.0)
    spec[0] = 0.0
    return np.fft.irfft(spec, n)


def _synthetic_data(
    n_fish: int = 3,
    seconds: float = 60.0,
    fps: float = 24.0,
    seed: int = 7,
    optional: bool = True,
) -> dict[str, np.ndarray]:
    """A small, plausible simulation output: fish shuttling inside a 1.2 x 0.5 x 0.6 m tank."""
    rng = np.random.default_rng(seed)
    n_t = int(seconds * fps) + 1
    t = np.arange(n_t) / fps
    size = np.array([1.2, 0.5, 0.6])
    # smooth random phases -> bounded, wandering paths
    phase = np.cumsum(0.25 + 0.15 * rng.standard_normal((n_t, n_fish, 3)), axis=0) / fps
    phase *= np.array([1.0, 1.3, 0.7]) * 2.0
    phase += rng.uniform(0, 2 * np.pi, (1, n_fish, 3))
    local = 0.4 * size * np.sin(phase)
    # tank: rotated 30 deg about Z and moved; position given in world coordinates
    ang = math.radians(30.0)
    tank = np.eye(4)
    tank[:3, :3] = [
        [math.cos(ang), -math.sin(ang), 0],
        [math.sin(ang), math.cos(ang), 0],
        [0, 0, 1],
    ]
    tank[:3, 3] = [2.0, -1.0, 0.5]
    world = local @ tank[:3, :3].T + tank[:3, 3]
    vel = np.gradient(world, 1.0 / fps, axis=0)
    speed = np.linalg.norm(vel, axis=-1)
    yaw = np.arctan2(vel[..., 1], vel[..., 0])
    pitch = np.arcsin(np.clip(vel[..., 2] / np.maximum(speed, 1e-9), -1, 1))
    # yaw about Z then pitch about body Y (positive pitch = nose up = rotate by -pitch)
    q_pitch = np.stack(
        (np.cos(-pitch / 2), 0 * pitch, np.sin(-pitch / 2), 0 * pitch), axis=-1
    )
    quat = _quat_mul(_yaw_quat(yaw), q_pitch)
    module = rng.integers(0, 4, (n_t, n_fish))
    mode = (rng.random((n_t, n_fish)) < 0.25).astype(int)
    counts = rng.integers(0, 20, (2, 4, 4))
    counts[1, 2, :] = 0  # an empty row -> nan -> null in JSON
    data = {
        "time": t,
        "position": world,
        "quaternion": quat,
        "speed": speed,
        "module": module,
        "mode": mode,
        "fin_angle": 0.3 * np.sin(2 * np.pi * 3 * t)[:, None] * np.ones((1, n_fish)),
        "tank_matrix": tank,
        "tank_size": size,
        "body_length": np.full(n_fish, 0.05),
        "params": np.array(json.dumps({"seed": seed, "pattern": "P4"})),
        "transition_counts": counts,
        "fps": np.array(fps),
    }
    if optional:
        data["contained_count"] = np.array(n_fish)
        data["food_eaten_time"] = np.array([12.5] + [np.nan] * (n_fish - 1))
    return data


# ------------------------------------------------------------------ skewness


def test_skewness_known_value_and_direct_formula():
    # [0, 0, 0, 1]: mean 1/4, s = 1/2, z^3 sums to 3, n/((n-1)(n-2)) = 2/3 -> 2
    assert analysis.skewness([0.0, 0.0, 0.0, 1.0]) == pytest.approx(2.0, abs=1e-12)
    x = np.random.default_rng(0).gamma(2.0, size=500)
    n, m, s = x.size, x.mean(), x.std(ddof=1)
    direct = n / ((n - 1) * (n - 2)) * sum(((xi - m) / s) ** 3 for xi in x)
    assert analysis.skewness(x) == pytest.approx(direct, rel=1e-10)


def test_skewness_symmetric_and_exponential():
    x = np.random.default_rng(1).standard_normal(10_000)
    assert abs(analysis.skewness(np.concatenate([x, -x]))) < 1e-10
    e = np.random.default_rng(2).exponential(size=200_000)
    assert analysis.skewness(e) == pytest.approx(2.0, abs=0.1)  # exponential: skew 2
    assert analysis.skewness(-e) < -1.8
    assert math.isnan(analysis.skewness([1.0, 2.0]))
    assert math.isnan(analysis.skewness(np.ones(10)))


# ------------------------------------------------------------------ spectra


def test_power_spectrum_parseval_and_peak():
    fs, n = 20.0, 4096
    x = np.random.default_rng(3).standard_normal(n)
    f, p = analysis.power_spectrum(x, fs)
    assert f[0] == pytest.approx(fs / n)  # f = 0 dropped
    assert f[-1] == pytest.approx(fs / 2)
    assert f.shape == p.shape == (n // 2,)
    # integral of the one-sided PSD = variance (white noise, Hann-normalised PSD)
    assert np.sum(p) * (fs / n) == pytest.approx(x.var(), rel=0.05)
    t = np.arange(n) / fs
    f, p = analysis.power_spectrum(np.sin(2 * np.pi * 3.0 * t) + 0.5 * t + 7.0, fs)
    assert f[np.argmax(p)] == pytest.approx(3.0, abs=fs / n)
    # the trend and mean are removed: nothing left at the lowest frequencies
    assert p[:5].max() < 1e-6 * p.max()


@pytest.mark.parametrize(
    ("kind", "expected"),
    [("white", 0.0), ("pink", -1.0), ("brown", -2.0)],
)
def test_spectral_slope_of_coloured_noise(kind, expected):
    fs, n = 10.0, 2**15
    rng = np.random.default_rng(11)
    if kind == "white":
        x = rng.standard_normal(n)
    elif kind == "pink":
        x = _pink(n, seed=12, exponent=1.0)
    else:
        x = np.cumsum(rng.standard_normal(n))
    f, p = analysis.power_spectrum(x, fs)
    slope = analysis.spectral_slope(f, p, band=(0.01, fs / 4))
    assert slope == pytest.approx(expected, abs=0.2)


def test_spectral_slope_exact_power_law_and_degenerate_band():
    f = np.linspace(0.01, 5, 2000)
    assert analysis.spectral_slope(f, 3.0 * f**-1.5, band=(0.05, 2.5)) == pytest.approx(
        -1.5, abs=1e-3
    )
    assert math.isnan(analysis.spectral_slope(f, f**-1.0, band=(10.0, 20.0)))


def test_trace_spectra_in_tank_frame():
    fs, n = 20.0, 2**13
    rng = np.random.default_rng(5)
    local = np.zeros((n, 2, 3))
    local[..., 0] = np.cumsum(rng.standard_normal((n, 2)), axis=0)  # brown in tank x
    local[..., 2] = rng.standard_normal((n, 2))  # white in z
    # tank rotated 90 deg about Z, scaled (Blender cube of half-sizes), translated
    tank = np.array(
        [[0.0, -0.25, 0, 1.0], [0.6, 0.0, 0, 2.0], [0, 0, 0.3, 3.0], [0, 0, 0, 1]]
    )
    rot = tank[:3, :3] / np.linalg.norm(tank[:3, :3], axis=0)
    world = local @ rot.T + tank[:3, 3]
    back = analysis.tank_frame_positions(world, tank)
    np.testing.assert_allclose(back, local, atol=1e-9)
    spec = analysis.trace_spectra(world, fs, tank)
    assert spec["band"] == (0.05, fs / 4)
    assert spec["horizontal_slope"] == pytest.approx(-2.0, abs=0.2)
    assert spec["vertical_slope"] == pytest.approx(0.0, abs=0.2)
    # velocity of a random walk is white; velocity of white noise rises as f^2
    assert spec["horizontal_velocity_slope"] == pytest.approx(0.0, abs=0.2)
    assert spec["vertical_velocity_slope"] == pytest.approx(2.0, abs=0.3)
    assert spec["freqs"].shape == spec["horizontal"].shape == spec["vertical"].shape


# ------------------------------------------------------------------ kinematics


def test_accelerations_and_histogram():
    fs = 30.0
    t = np.arange(91) / fs
    speed = np.stack((0.1 + 0.2 * t, 0.5 - 0.1 * t), axis=1)
    acc = analysis.accelerations(speed, fs)
    assert acc.shape == (90 * 2,)
    np.testing.assert_allclose(
        acc.reshape(90, 2), np.tile([0.2, -0.1], (90, 1)), atol=1e-9
    )
    dens, edges = analysis.acceleration_histogram(
        np.random.default_rng(0).standard_normal(5000)
    )
    assert edges[0] == pytest.approx(-edges[-1])
    assert np.sum(dens * np.diff(edges)) == pytest.approx(1.0)


def test_turn_rate_constant_yaw_recovered():
    fs, rate = 30.0, 0.7  # rad/s
    t = np.arange(300) / fs
    q_level = _yaw_quat(rate * t)
    # same yaw with a constant 40 deg roll about body X: roll is not turning
    roll = math.radians(40.0)
    q_roll = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    q_rolled = _quat_mul(q_level, np.broadcast_to(q_roll, q_level.shape))
    quat = np.stack((q_level, -3.0 * q_rolled), axis=1)  # sign and norm must not matter
    tr = analysis.turn_rates(quat, fs)
    assert tr.shape == (299, 2)
    np.testing.assert_allclose(tr, rate, rtol=0.01)
    fwd = analysis.forward_vectors(q_level[:1])
    np.testing.assert_allclose(fwd, [[1.0, 0.0, 0.0]], atol=1e-12)


def test_pitch_from_quaternion():
    beta = math.radians(20.0)
    # rotation by +beta about body +Y turns +X towards -Z: nose down by beta
    q = np.array([[math.cos(beta / 2), 0.0, math.sin(beta / 2), 0.0]])
    assert analysis.pitch_angles(q)[0] == pytest.approx(-beta)


def test_speed_stats_in_body_lengths():
    speed = np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]])
    st = analysis.speed_stats(speed, np.array([0.1, 0.2]))
    assert st["m_per_s"]["mean"] == pytest.approx(0.35)
    assert st["m_per_s"]["p50"] == pytest.approx(0.35)
    assert st["bl_per_s"]["mean"] == pytest.approx((1 + 3 + 5 + 1 + 2 + 3) / 6)
    assert st["m_per_s"]["p5"] < st["m_per_s"]["p50"] < st["m_per_s"]["p95"]
    assert st["m_per_s"]["std"] == pytest.approx(np.std(speed))


# ------------------------------------------------------------------ action selection


def test_module_occupancy_known():
    occ = analysis.module_occupancy(np.array([[0, 1], [1, 2], [2, 2], [0, 0], [2, 2]]))
    assert occ == {"accelerate": 0.3, "glide": 0.2, "cruise": 0.5, "brake": 0.0}


def test_transition_matrix_estimate_known():
    counts = np.array([[0, 2, 2, 0], [1, 0, 0, 3], [0, 0, 0, 0], [5, 0, 0, 5]])
    m = analysis.transition_matrix_estimate(counts)
    np.testing.assert_allclose(m[0], [0, 0.5, 0.5, 0])
    np.testing.assert_allclose(m[1], [0.25, 0, 0, 0.75])
    assert np.all(np.isnan(m[2]))
    np.testing.assert_allclose(m[3], [0.5, 0, 0, 0.5])
    both = analysis.transition_matrix_estimate(np.stack((counts, 2 * counts)))
    assert both.shape == (2, 4, 4)
    np.testing.assert_allclose(both[1], m)


# ------------------------------------------------------------------ summary and report


def test_summarize_synthetic():
    data = _synthetic_data()
    m = analysis.summarize(data)
    json.dumps(m, allow_nan=False)  # strictly JSON
    expected = {
        "n_fish",
        "n_samples",
        "fps",
        "duration_s",
        "acceleration",
        "speed",
        "turn_rate",
        "level_pitch_fraction",
        "level_pitch_deg",
        "spectra",
        "module_occupancy",
        "module_occupancy_by_mode",
        "target_mode_fraction",
        "transitions",
        "contained_count",
        "food_eaten_time",
        "params",
    }
    assert expected <= set(m)
    assert m["n_fish"] == 3 and m["n_samples"] == 1441 and m["fps"] == 24.0
    assert m["duration_s"] == pytest.approx(60.0)
    acc = analysis.accelerations(data["speed"], 24.0)
    assert m["acceleration"]["skewness"] == pytest.approx(analysis.skewness(acc))
    assert m["acceleration"]["std"] == pytest.approx(np.std(acc))
    assert m["speed"]["m_per_s"]["mean"] == pytest.approx(np.mean(data["speed"]))
    assert m["speed"]["bl_per_s"]["mean"] == pytest.approx(
        np.mean(data["speed"]) / 0.05
    )
    assert 0 < m["turn_rate"]["mean"] < m["turn_rate"]["p95"]
    assert 0.0 <= m["level_pitch_fraction"] <= 1.0
    assert m["target_mode_fraction"] == pytest.approx(np.mean(data["mode"] == 1))
    assert sum(m["module_occupancy"].values()) == pytest.approx(1.0)
    free = m["transitions"]["free"]
    assert free["counts"] == data["transition_counts"][0].tolist()
    for row in free["matrix"]:
        assert sum(row) == pytest.approx(1.0)
    assert m["transitions"]["target"]["matrix"][2] == [None] * 4
    spec = m["spectra"]
    assert spec["band_hz"] == [0.05, 6.0]
    # smooth bounded paths: steeply falling spectra
    assert spec["horizontal_slope"] < -1.0 and spec["vertical_slope"] < -1.0
    assert m["contained_count"] == 3
    assert m["food_eaten_time"] == [12.5, None, None]
    assert m["params"] == {"seed": 7, "pattern": "P4"}


def test_summarize_without_optional_fields():
    data = _synthetic_data(n_fish=2, seconds=10.0, optional=False)
    for key in (
        "module",
        "mode",
        "transition_counts",
        "tank_matrix",
        "body_length",
        "params",
        "fps",
    ):
        del data[key]
    m = analysis.summarize(data)
    json.dumps(m, allow_nan=False)
    assert m["fps"] == pytest.approx(24.0)
    assert m["module_occupancy"] is None and m["transitions"] is None
    assert m["target_mode_fraction"] is None
    assert "contained_count" not in m and "food_eaten_time" not in m
    assert isinstance(m["spectra"]["horizontal_slope"], float)


def test_analyze_npz_writes_metrics_and_figures(tmp_path):
    require("matplotlib", "matplotlib")
    from lifefish_addon import report

    path = tmp_path / "trace.npz"
    np.savez(path, **_synthetic_data())
    out = tmp_path / "report"
    m = report.analyze_npz(str(path), str(out))
    with open(out / "metrics.json", encoding="utf-8") as fh:
        on_disk = json.load(fh)
    assert on_disk == m
    assert m["n_fish"] == 3 and m["transitions"]["modules"] == list(
        analysis.MODULE_NAMES
    )
    for name in ("trajectory.png", "spectrum.png", "acceleration.png"):
        f = out / name
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f.stat().st_size > 15_000


def test_analyze_npz_without_matplotlib(tmp_path, monkeypatch):
    from lifefish_addon import report

    path = tmp_path / "trace.npz"
    np.savez(path, **_synthetic_data(n_fish=1, seconds=5.0))
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # makes the import fail
    with pytest.raises(RuntimeError, match="pip install matplotlib"):
        report.analyze_npz(str(path), str(tmp_path / "out"))
    assert (tmp_path / "out" / "metrics.json").exists()


# ------------------------------------------------------------------ metric answers
def test_kurtosis_and_central_difference():
    rng = np.random.default_rng(1)
    assert analysis.kurtosis(rng.standard_normal(200_000)) == pytest.approx(0.0, abs=0.05)
    assert analysis.kurtosis(rng.uniform(size=200_000)) == pytest.approx(-1.2, abs=0.02)
    d = analysis.central_difference(np.arange(10.0) ** 2, fs=2.0)
    assert math.isnan(d[0]) and math.isnan(d[-1])
    np.testing.assert_allclose(d[1:-1], 2.0 * 2 * np.arange(1, 9))


def test_peak_prominences_known_answer():
    x = np.array([0.0, 3.0, 1.0, 2.0, 0.0, 2.5, 0.5])
    peaks = analysis.local_maxima(x)
    np.testing.assert_array_equal(peaks, [1, 3, 5])
    np.testing.assert_allclose(analysis.peak_prominences(x, peaks), [3.0, 1.0, 2.0])


def test_burst_rate_of_a_periodic_speed():
    fs = 30.0
    t = np.arange(int(20 * fs)) / fs
    speed = (2.0 + np.sin(2 * np.pi * 1.5 * t))[:, None]
    assert analysis.burst_rate(speed, fs) == pytest.approx(1.5, rel=0.05)


def _bursts_at(times: np.ndarray, fs: float, seconds: float) -> np.ndarray:
    """A speed trace (T, 1): 2 BL/s with a 0.1 s burst to 6 BL/s at each time."""
    t = np.arange(int(seconds * fs)) / fs
    speed = 2.0 + sum(4.0 * np.exp(-0.5 * ((t - b) / 0.05) ** 2) for b in times)
    return speed[:, None]


def test_burst_interval_cv_tells_a_beat_from_bursts_at_random():
    """B2's statistic: bursts on a strict beat have a CV near 0, bursts spaced at
    random (exponential gaps, at least 0.3 s apart) near 1, a loose beat in between;
    fewer than BURST_INTERVALS_MIN intervals give NaN."""
    fs, rng = 50.0, np.random.default_rng(4)
    beat = np.arange(0.5, 60.0, 0.5)
    assert analysis.burst_interval_cv(_bursts_at(beat, fs, 61.0)) < 0.05
    loose = np.cumsum(rng.lognormal(np.log(0.6), 0.3, 100))
    assert analysis.burst_interval_cv(_bursts_at(loose, fs, loose[-1] + 1)) == \
        pytest.approx(0.3, abs=0.08)
    spaced = np.cumsum(0.3 + rng.exponential(1.5, 100))
    assert analysis.burst_interval_cv(_bursts_at(spaced, fs, spaced[-1] + 1)) > 0.7
    assert np.isnan(analysis.burst_interval_cv(_bursts_at(beat[:5], fs, 4.0)))


def test_welch_slope_of_a_random_walk():
    rng = np.random.default_rng(3)
    walk = np.cumsum(rng.standard_normal((20_000, 1, 2)), axis=0)
    f, p = analysis.position_spectrum(walk, 30.0)
    assert analysis.loglog_slope(f, p, analysis.spectrum_band(30.0)) == pytest.approx(
        -2.0, abs=0.15)
    assert analysis.spectrum_band(10.0) == (0.2, 4.0)


def test_turn_rate_wall_share_and_group_metrics():
    fs, omega, r = 20.0, 0.5, 4.0
    t = np.arange(400) / fs
    circle = np.stack([r * np.cos(omega * t), r * np.sin(omega * t)], axis=-1)
    pos = np.stack([circle, circle * 1.25], axis=1)  # (T, 2, 2): concentric fish
    kin = analysis.topview_kinematics(pos, fs)
    np.testing.assert_allclose(np.nanmedian(kin["turn_rate"], axis=0), omega, rtol=1e-3)
    arena = np.array([[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]])
    d = analysis.border_distance(np.array([[0.0, 0.0], [4.5, 0.0], [4.5, 4.9]]), arena)
    np.testing.assert_allclose(d, [5.0, 0.5, 0.1])
    inner = analysis.wall_share(circle[:, None], arena)
    assert inner == pytest.approx(np.mean(np.max(np.abs(circle), axis=1) >= 4.0), abs=1e-9)
    g = analysis.group_metrics(pos, kin["velocity"])
    assert g["nn_distance_median"] == pytest.approx(1.0)
    assert g["polarisation_mean"] == pytest.approx(1.0)


def test_closing_times_are_the_gap_over_the_speed_toward_the_glass():
    """A fish swimming straight at a pane at 2 BL/s reaches the containment (half a
    body from the glass) in gap / 2 s; one swimming along it, or away, closes on
    nothing."""
    fs, u = 20.0, 2.0
    arena = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
    x = 5.0 + u * np.arange(40) / fs  # toward x = 10: 5 BL away, 2 BL/s
    along = np.stack([np.linspace(-5.0, 5.0, 40), np.full(40, 9.0)], axis=-1)
    pos = np.stack([np.stack([x, np.zeros(40)], axis=-1), along, along[::-1]], axis=1)
    ttc = analysis.closing_times(analysis.border_distance(pos, arena), fs)
    np.testing.assert_allclose(np.sort(ttc), np.sort((10.0 - x - 0.5) / u), atol=1e-9)
    assert analysis.closing_times(analysis.border_distance(pos[:, 1:], arena), fs).size == 0
    assert analysis.closing_times(analysis.border_distance(pos[:2], arena), fs).size == 0


def test_rest_share_counts_the_samples_at_rest():
    fs = 25.0
    x = np.concatenate([np.zeros(100), np.arange(1, 301) * 2.0 / fs])  # rest, then 2 BL/s
    pos = np.stack([x, np.zeros_like(x)], axis=-1)[:, None, :]
    share = analysis.topview_metrics(pos, fs, None)["rest_share"]
    assert abs(share - 0.25) < 0.02


def test_turn_rate_p90_of_two_turning_speeds():
    """Fish circling at 0.5 and at 2 rad/s: the 90th percentile is the faster's turn."""
    fs, r = 20.0, 4.0
    t = np.arange(400) / fs
    fish = [np.stack([r * np.cos(w * t), r * np.sin(w * t)], axis=-1) for w in (0.5, 2.0)]
    m = analysis.topview_metrics(np.stack(fish, axis=1), fs, None)
    assert m["turn_rate_p90"] == pytest.approx(2.0, rel=1e-3)
    assert m["turn_rate_p10"] == pytest.approx(0.5, rel=1e-3)


def _burst_and_coast(fs: float, seconds: float, tau: float, turn_before: bool,
                     period: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Speed (T, 1): every ``period`` a linear rise over 0.1 s to 8 BL/s, then a coast
    8 exp(-t / tau); turn rate (T, 1): 3 rad/s over the 0.1 s before each peak and 0.3
    after (``turn_before``), else 0.3 before and 3 after."""
    t = np.arange(int(seconds * fs)) / fs
    since = (t - 0.3) % period  # the peaks at 0.4, 0.9, ...
    rise, coast = since < 0.1, since >= 0.1
    low = 8.0 * np.exp(-(period - 0.1) / tau)
    speed = np.where(rise, low + (8.0 - low) * since / 0.1, 8.0 * np.exp(-(since - 0.1) / tau))
    high, low = (3.0, 0.3) if turn_before else (0.3, 3.0)
    turn = np.where(rise, high, np.where(coast & (since < 0.25), low, 0.3))
    speed[t < 0.3] = 2.0
    return speed[:, None], turn[:, None]


def test_burst_shape_of_a_known_burst_and_coast():
    """The burst's shape (R4, T2, T3): the coast's time constant, the rise, a turn made
    before the peak (a lead of about 0.05 s, little left after it) against one made
    after it (a negative lead, more after than before)."""
    fs = 100.0
    speed, first = _burst_and_coast(fs, 30.0, 0.25, True)
    got = analysis.burst_shape(speed, first, fs)
    assert got["burst_coast_time"] == pytest.approx(0.25, rel=0.05)
    assert got["burst_rise_time"] == pytest.approx(0.1, abs=0.015)
    assert 0.02 < got["burst_turn_lead"] < 0.08 and got["burst_turn_after"] < 0.5
    _, late = _burst_and_coast(fs, 30.0, 0.25, False)
    later = analysis.burst_shape(speed, late, fs)
    assert later["burst_turn_lead"] < 0.0 and later["burst_turn_after"] > 2.0
    assert analysis.burst_shape(speed, first, fs)["burst_coast_time"] == pytest.approx(
        analysis.burst_shape(_burst_and_coast(fs, 30.0, 0.5, True)[0], first,
                             fs)["burst_coast_time"] / 2.0, rel=0.1)
    flat = analysis.burst_shape(np.full((300, 1), 2.0), np.zeros((300, 1)), fs)
    assert all(math.isnan(v) for v in flat.values())
    m = analysis.topview_metrics(np.cumsum(speed / fs, axis=0)[:, :, None] * [1.0, 0.0],
                                 fs, None)
    assert m["burst_coast_time"] == pytest.approx(got["burst_coast_time"], rel=0.1)


@pytest.mark.parametrize("m", [0.0, 0.7, 1.5])
def test_burst_coast_power_of_a_known_coast(m):
    """R5's reading: bursts every 0.6 s, each a 0.1 s rise to 8 BL/s and a coast
    8 (1 + m t / tau)^(-1/m) (exp(-t / tau) at m = 0): the power comes back within
    0.15; a speed without bursts gives NaN."""
    fs, tau, period = 100.0, 0.2, 0.6
    t = np.arange(int(40 * fs)) / fs
    since = t % period
    after = np.maximum(since - 0.1, 0.0)
    coast = np.exp(-after / tau) if m == 0 else (1.0 + m * after / tau) ** (-1.0 / m)
    low = coast[int(round((period - 0.01) * fs))]
    speed = np.where(since < 0.1, low + (1.0 - low) * since / 0.1, coast) * 8.0
    got = analysis.burst_coast_power(speed[:, None], fs)
    assert got == pytest.approx(m, abs=0.15)
    assert math.isnan(analysis.burst_coast_power(np.full((500, 1), 2.0), fs))
    both = analysis.burst_metrics(speed[:, None], np.zeros((t.size, 1)), fs)
    assert both["burst_coast_power"] == got
