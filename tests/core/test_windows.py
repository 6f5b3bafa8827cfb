"""Window features of the blind test (core/windows.py) on traces with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from lifefish_addon.core import windows

RATE = windows.RATE_HZ
F = {name: i for i, name in enumerate(windows.FEATURES)}


def _line(step: float, n: int) -> np.ndarray:
    """One fish moving along +x by ``step`` BL per sample, (n, 1, 2)."""
    xy = np.zeros((n, 1, 2))
    xy[:, 0, 0] = np.arange(n) * step
    return xy


def _from_speed(speed: np.ndarray, rate: float = RATE) -> np.ndarray:
    """A straight track whose speed is ``speed`` (BL/s) per sample, (n, 1, 2)."""
    xy = np.zeros((speed.size, 1, 2))
    xy[:, 0, 0] = np.concatenate([[0.0], np.cumsum(speed[1:]) / rate])
    return xy


def test_resample_of_a_straight_line_is_exact_and_gaps_stay_gaps():
    xy = _line(0.1, 321)  # 10 s at 32 fps, 3.2 BL/s
    xy[100, 0] = np.nan
    out = windows.resample(xy, 32.0, 25.0)
    assert out.shape == (251, 1, 2)
    t = np.arange(251) / 25.0
    ok = np.isfinite(out[:, 0, 0])
    np.testing.assert_allclose(out[ok, 0, 0], 3.2 * t[ok], atol=1e-9)
    # the two new samples around the missing one (t = 100/32 s) are missing, no others
    assert np.flatnonzero(~ok).tolist() == [78]


def test_cut_skips_every_window_touching_a_gap():
    xy = _line(0.125, 250)  # 10 s at 25 fps
    xy[120, 0] = np.nan
    win = windows.cut(xy, RATE, window_s=4.0, stride_s=1.0)
    # starts 0, 1, ... 6 s; sample 120 (4.8 s) lies in those starting at 1, 2, 3, 4 s
    np.testing.assert_allclose(win.start_s, [0.0, 5.0, 6.0])
    assert win.xy.shape == (3, 100, 2) and np.all(win.fish == 0)
    with pytest.raises(ValueError, match="positive"):
        windows.cut(xy, RATE, window_s=0.0)


def test_straight_constant_speed():
    x = windows.features(windows.cut(_line(0.125, 100), RATE))[0]  # 3.125 BL/s
    for k in ("speed_p10", "speed_p50", "speed_p90"):
        assert x[F[k]] == pytest.approx(3.125, abs=1e-9)
    assert x[F["speed_cv"]] == pytest.approx(0.0, abs=1e-9)
    assert x[F["straight_share"]] == 1.0
    assert x[F["turn_p90"]] == pytest.approx(0.0, abs=1e-9)
    assert x[F["burst_rate"]] == 0.0
    # no spread: no skewness, kurtosis or autocorrelation; no arena: no wall distance
    for k in ("accel_skewness", "accel_kurtosis", "speed_acf_0.2s", "wall_distance_median"):
        assert np.isnan(x[F[k]]), k


def test_circle_turns_at_speed_over_radius():
    t = np.arange(100) / RATE
    r, omega = 2.0, 1.5  # 3 BL/s on a 2 BL circle: 1.5 rad/s
    xy = np.stack([r * np.cos(omega * t), r * np.sin(omega * t)], -1)[:, None, :]
    x = windows.features(windows.cut(xy, RATE))[0]
    for k in ("turn_p10", "turn_p50", "turn_p90"):
        assert x[F[k]] == pytest.approx(omega, rel=1e-6)
    assert x[F["straight_share"]] == 0.0
    # central differences see the chord: speed = 2 r sin(omega dt) / (2 dt)
    expect = r * np.sin(omega / RATE) * RATE
    assert x[F["speed_p50"]] == pytest.approx(expect, rel=1e-9)


def test_autocorrelation_known_answers():
    n = 1000
    row = np.cos(2 * np.pi * np.arange(n) / 50.0)[None, :]  # period 50 samples
    # biased estimate: cos(2 pi lag / 50) (n - lag) / n
    for lag, expect in ((25, -(n - 25) / n), (50, (n - 50) / n), (100, (n - 100) / n)):
        assert windows.autocorrelation(row, lag)[0] == pytest.approx(expect, abs=1e-9)
    assert np.isnan(windows.autocorrelation(row, n)[0])  # no pairs that far apart
    assert np.isnan(windows.autocorrelation(np.ones((1, 10)), 2)[0])


def test_speed_wave_gives_its_autocorrelation_and_one_burst_a_period():
    t = np.arange(100) / RATE
    speed = 3.0 + np.sin(2 * np.pi * 1.0 * t)  # one peak a second
    x = windows.features(windows.cut(_from_speed(speed), RATE))[0]
    # 98 usable samples; lags 5 (0.2 s), 25 (1 s), 50 (2 s) samples
    assert x[F["speed_acf_1s"]] == pytest.approx((98 - 25) / 98, abs=0.05)
    assert x[F["speed_acf_2s"]] == pytest.approx((98 - 50) / 98, abs=0.05)
    assert x[F["speed_acf_0.2s"]] == pytest.approx(np.cos(2 * np.pi * 0.2) * 93 / 98,
                                                   abs=0.05)
    assert x[F["burst_rate"]] == pytest.approx(1.0, abs=0.3)
    assert x[F["speed_cv"]] == pytest.approx(1 / np.sqrt(2) / 3.0, rel=0.05)


def test_acceleration_skewness_sign_of_burst_and_coast():
    t = np.arange(100) / RATE
    phase = (t * 1.0) % 1.0
    coast = np.where(phase < 0.1, phase / 0.1, 1 - (phase - 0.1) / 0.9)  # fast rise
    burst = windows.features(windows.cut(_from_speed(2.0 + coast), RATE))[0]
    brake = windows.features(windows.cut(_from_speed(2.0 + coast[::-1]), RATE))[0]
    assert burst[F["accel_skewness"]] > 1.0
    assert brake[F["accel_skewness"]] < -1.0


def test_wall_distance_in_a_square():
    arena = np.array([[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]])
    xy = _line(0.02, 100)  # x from 0 to 1.98 along y = 3
    xy[..., 1] = 3.0
    x = windows.features(windows.cut(xy, RATE), arena)[0]
    assert x[F["wall_distance_median"]] == pytest.approx(2.0, abs=1e-9)
    assert x[F["wall_distance_min"]] == pytest.approx(2.0, abs=1e-9)


def test_speed_spectrum_slope_of_white_and_brown_speed():
    rng = np.random.default_rng(1)
    n_win = 200
    white = 3.0 + 0.3 * rng.standard_normal((n_win, 100))
    brown = 3.0 + 0.05 * np.cumsum(rng.standard_normal((n_win, 100)), axis=1)
    s_white = windows.speed_spectrum_slope(white, RATE)
    s_brown = windows.speed_spectrum_slope(brown, RATE)
    assert np.mean(s_white) == pytest.approx(0.0, abs=0.2)
    assert np.mean(s_brown) == pytest.approx(-2.0, abs=0.35)


def test_features_of_many_fish_match_one_at_a_time():
    rng = np.random.default_rng(2)
    xy = np.cumsum(rng.normal(0.0, 0.1, (200, 3, 2)), axis=0)
    both = windows.features(windows.cut(xy, RATE, stride_s=2.0))
    one = np.concatenate([windows.features(windows.cut(xy[:, [k]], RATE, stride_s=2.0))
                          for k in range(3)])
    win = windows.cut(xy, RATE, stride_s=2.0)
    order = np.lexsort((win.start_s, win.fish))
    np.testing.assert_allclose(both[order], one, equal_nan=True, atol=1e-12)
