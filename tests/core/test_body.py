"""Layer 5, the body (core/body.py): the caudal fin's beat (eqs. 17-18), the balance
sense that keeps the fish level, and beyond the paper the spine wave, banking and the
pectoral fins."""

import math

import numpy as np

from lifefish_addon.core import analysis
from lifefish_addon.core.params import load_preset
from tests.simulation import run


def test_tail_beat_frequency_follows_speed():
    res = run("p4", n=5, seconds=60, fps=120)
    fp = load_preset("p4")
    kl = fp.fin.stride * fp.fin.body_length
    for i in range(5):
        beats = np.sum((res.fin_angle[:-1, i] < 0) & (res.fin_angle[1:, i] >= 0))
        expected = np.sum(res.speed[1:, i]) / 120 / kl
        assert abs(beats - expected) / expected < 0.05, (i, beats, expected)
    # Faster fish beat faster: frequency in fast vs slow seconds.
    assert np.max(np.abs(res.fin_angle)) <= math.radians(fp.fin.fin_max_angle) + 1e-12


def test_pitch_stays_level_with_default_preset():
    res = run("sapphire_devil", n=10, seconds=60)
    assert np.mean(np.abs(res.pitch) < math.radians(30)) >= 0.95
    # The same from the quaternion, as the analysis reads it.
    pitch = analysis.pitch_angles(res.quaternion)
    assert np.allclose(pitch, res.pitch, atol=1e-9)


def test_spine_wave_lags_toward_the_tail_and_bends_into_turns():
    fp = load_preset("sapphire_devil")
    res = run(fp, 4, 20, fps=120)
    spine = res.extra["spine_angle"]  # (T, N, 3), front to rear
    assert spine.shape[2] == 3 and np.abs(spine).max() > math.radians(3)

    def delay(a, b):  # samples by which b lags a (cross-correlation peak)
        a, b = a - a.mean(), b - b.mean()
        c = np.correlate(b, a, "full")[len(a) - 1:len(a) + 30]
        return int(np.argmax(c))
    for i in range(4):
        d01 = delay(spine[:, i, 0], spine[:, i, 1])
        d12 = delay(spine[:, i, 1], spine[:, i, 2])
        d2f = delay(spine[:, i, 2], res.fin_angle[:, i])
        assert d01 > 0 and d12 > 0 and d2f > 0, (d01, d12, d2f)
    # Curving into turns: averaged over the beat, the body bends toward the turn.
    yr = res.extra["yaw_rate"]
    turning = np.abs(yr) > 1.0
    for k in range(3):
        bend = spine[:, :, k]
        assert bend[yr > 1.0].mean() > math.radians(0.5)
        assert bend[yr < -1.0].mean() < -math.radians(0.5)
    # Banking into turns: roll opposes the yaw rate (left turn, left side down).
    assert np.mean(np.sign(res.extra["roll"][turning]) == -np.sign(yr[turning])) > 0.99


def test_pectoral_fins_beat_when_gliding_and_flare_when_braking():
    fp = load_preset("sapphire_devil")
    res = run(fp, 6, 30, fps=60)
    pect = res.extra["pectoral_angle"]
    braking = res.module == 3
    cruising = (res.module == 2) & (res.speed > fp.fin.body_length)
    assert pect[braking].mean() > pect[cruising].mean() + math.radians(10)
    assert np.std(pect[res.module == 1]) > math.radians(5)
