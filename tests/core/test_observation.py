"""The blind test's observation model (core/observation.py): the tracker's noise and gaps."""

from __future__ import annotations

import numpy as np
import pytest

from lifefish_addon.core import observation, tracks

FPS = 32.0


def _circles(n_frames: int = 2000, n_fish: int = 3) -> np.ndarray:
    """Fish on circles of 5 BL at 1 rad/s (5 BL/s): smooth motion, no noise."""
    t = np.arange(n_frames)[:, None] / FPS + np.arange(n_fish)[None, :]
    return 5.0 * np.stack([np.cos(t), np.sin(t)], axis=-1)


def test_noise_sd_recovers_white_noise_on_smooth_motion():
    clean = _circles()
    assert observation.noise_sd(clean, FPS) < 0.005  # the motion alone reads as (almost) none
    rng = np.random.default_rng(0)
    for sd in (0.01, 0.03, 0.1):
        noisy = clean + rng.normal(0.0, sd, clean.shape)
        assert observation.noise_sd(noisy, FPS) == pytest.approx(sd, rel=0.1)


def test_noise_sd_does_not_read_fast_weaving_as_noise():
    """A fish at 5 BL/s weaving 0.3 BL side to side at 3 Hz has no tracker noise: the
    spectrum's floor says so (the mean squared displacement over one and two frames
    would read 0.02 BL), and white noise added to it is still recovered."""
    t = np.arange(2000) / FPS
    weave = np.stack([5.0 * t, 0.3 * np.sin(2 * np.pi * 3.0 * t)], axis=-1)
    clean = np.repeat(weave[:, None, :], 3, axis=1)
    assert observation.noise_sd(clean, FPS) < 0.002
    noisy = clean + np.random.default_rng(5).normal(0.0, 0.01, clean.shape)
    assert observation.noise_sd(noisy, FPS) == pytest.approx(0.01, rel=0.1)


def test_bridged_finds_the_gaps_the_loader_filled():
    rng = np.random.default_rng(1)
    pos = _circles(400, 2) + rng.normal(0.0, 0.02, (400, 2, 2))
    pos[100:104, 0] = np.nan  # short: bridged by fill_gaps
    pos[200:300, 1] = np.nan  # long: stays missing
    filled = tracks.fill_gaps(pos, FPS)
    gaps = observation.bridged(filled)
    assert np.flatnonzero(gaps[:, 0]).tolist() == [100, 101, 102, 103]
    assert np.flatnonzero(gaps[:, 1]).tolist() == list(range(200, 300))


def test_observe_matches_the_recordings_noise_and_gaps():
    rng = np.random.default_rng(2)
    rec = _circles(1000, 2) + rng.normal(0.0, 0.04, (1000, 2, 2))
    rec[500:503, 0] = np.nan
    rec[700:800, 1] = np.nan
    rec = tracks.fill_gaps(rec, FPS)
    sim = _circles(2000, 4)[:, :, ::-1]  # longer, more fish: the gaps are tiled
    seen, added = observation.observe(sim, rec, FPS, np.random.default_rng(3))
    assert added == pytest.approx(0.04, rel=0.15)
    ok = np.isfinite(seen[..., 0])
    assert observation.noise_sd(seen, FPS) == pytest.approx(observation.noise_sd(rec, FPS),
                                                               rel=0.1)
    # long gap: fish 1 and 3 (tiled), in both copies of the 1000 frames
    for k, t0 in ((1, 700), (3, 700), (1, 1700), (3, 1700)):
        assert not ok[t0:t0 + 100, k].any() and ok[t0 - 1, k] and ok[t0 + 100, k]
    # short gap: bridged by a straight line, as the loader did
    line = seen[499:504, 0]
    np.testing.assert_allclose(np.diff(line, 2, axis=0), 0.0, atol=1e-9)
    assert ok.mean() == pytest.approx(1 - 0.05, abs=0.01)
    # a simulation already as noisy as the recording gets no more
    _, none = observation.observe(rec, rec, FPS, np.random.default_rng(4))
    assert none == 0.0


def test_a_fish_at_rest_is_seen_not_bridged():
    pos = _circles(300, 1)
    pos[100:200, 0] = pos[100, 0]  # rests, held where it stopped (ZebraZoom's rests)
    gaps = observation.bridged(pos)
    assert not gaps[100:200, 0].any()
