"""U1, the surge ripple (core/ripple.py): mean speed and distance unchanged, power at
twice the tail-beat frequency raised, and off by default."""

import math

import numpy as np

from lifefish_addon.core import params
from lifefish_addon.core.ripple import surge
from tests.simulation import open_water


def _straight(fps: float = 200.0, seconds: float = 4.0, speed: float = 0.2,
              stride_m: float = 0.04):
    """A fish swimming straight along x at constant speed, its fin phase by eq. 17."""
    t = np.arange(int(fps * seconds) + 1)[:, None] / fps
    phase = 2.0 * math.pi * speed * t / stride_m + 0.3
    pos = np.zeros((len(t), 1, 3))
    pos[..., 0] = speed * t
    zero = np.zeros_like(phase)
    return t, pos, np.full_like(phase, speed), phase, zero, zero


def test_the_ripple_keeps_mean_speed_and_distance_and_adds_power_at_twice_the_beat():
    fps, speed, stride_m, r = 200.0, 0.2, 0.04, 0.5
    t, pos, u, phase, yaw, pitch = _straight(fps, 4.0, speed, stride_m)
    out, u_out = surge(pos, u, phase, yaw, pitch, np.array([r]), np.array([stride_m]))
    beats = np.flatnonzero(np.diff(np.floor(phase[:, 0] / math.pi)))  # half-beat marks
    a, b = beats[0] + 1, beats[-1] + 1  # whole half beats
    assert abs(u_out[a:b].mean() / speed - 1.0) < 0.01
    assert abs((out[-1, 0, 0] - out[0, 0, 0]) / (pos[-1, 0, 0] - pos[0, 0, 0]) - 1.0) < 0.01
    assert np.abs(out[..., 0] - pos[..., 0]).max() <= r * stride_m / (2 * math.pi) + 1e-12
    v = np.diff(out[:, 0, 0]) * fps  # the speed the positions show
    f = np.fft.rfftfreq(v.size, 1.0 / fps)
    power = np.abs(np.fft.rfft(v - v.mean())) ** 2
    f2 = 2.0 * speed / stride_m  # twice the tail-beat frequency
    near = np.abs(f - f2) < 0.5
    assert power[near].max() > 100.0 * np.median(power[f > 1.0])
    assert abs(np.std(v) / (r * speed / math.sqrt(2.0)) - 1.0) < 0.05


def test_the_ripple_follows_the_heading_and_starts_in_place():
    t, pos, u, phase, yaw, pitch = _straight()
    yaw = yaw + math.pi / 2.0  # swimming along +y now
    out, _ = surge(pos, u, phase, yaw, pitch, np.array([0.4]), np.array([0.04]))
    assert np.allclose(out[0], pos[0], atol=1e-15)
    assert np.allclose(out[:, 0, 0], pos[:, 0, 0], atol=1e-12)  # nothing sideways
    assert np.abs(out[:, 0, 1] - pos[:, 0, 1]).max() > 1e-4


def test_the_ripple_is_output_only_and_off_at_zero():
    base = params.load_preset("zebrafish")
    off, on = open_water(base), open_water(base.replace("fin", surge_ripple=0.6))
    assert np.allclose(on.fin_phase, off.fin_phase, atol=1e-12)  # same trajectory beneath
    assert np.allclose(on.yaw, off.yaw, atol=1e-12)
    k_l = base.fin.stride * base.fin.body_length
    gap = np.linalg.norm(on.position - off.position, axis=-1)
    assert 0.0 < gap.max() <= 0.6 * k_l / (2 * math.pi) + 1e-9
    assert params.FishParams().fin.surge_ripple == 0.0
