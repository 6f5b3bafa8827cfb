"""J1, the turn jitter (core/jitter.py): its sd and correlation time are the
parameters', each fish's stream is its own, and it is off by default."""

import math
from types import SimpleNamespace

import numpy as np

from lifefish_addon.core import params, rng
from lifefish_addon.core.jitter import Jitter
from tests.simulation import open_water


def _traits(sd: float, tau: float, n: int):
    return SimpleNamespace(actuator=SimpleNamespace(turn_jitter=np.full(n, sd),
                                                    jitter_time=np.full(n, tau)))


def _rates(sd: float, tau: float, n: int, steps: int, dt: float, seed: int = 0):
    keys = rng.fish_keys(seed, np.arange(n))
    j = Jitter(_traits(sd, tau, n), keys, dt)
    s = SimpleNamespace(yaw=np.zeros(n))
    out = np.empty((steps, n))
    for k in range(steps):
        j.step(s, k)
        out[k] = j.rate
    return out, s.yaw


def test_the_jitter_has_the_stated_sd_and_correlation_time():
    sd, tau, dt = 0.4, 0.25, 1.0 / 60.0
    x, yaw = _rates(sd, tau, 64, 3000, dt)
    assert abs(x.std() / sd - 1.0) < 0.05
    lag = int(round(tau / dt))
    acf = np.mean(x[:-lag] * x[lag:]) / np.mean(x * x)
    assert abs(acf - math.exp(-1.0)) < 0.05
    assert np.allclose(yaw, x.sum(axis=0) * dt, rtol=1e-9, atol=1e-12)  # the heading turns


def test_each_fish_jitters_on_its_own_stream():
    a, _ = _rates(0.3, 0.2, 2, 200, 0.02, seed=5)
    b, _ = _rates(0.3, 0.2, 6, 200, 0.02, seed=5)
    c, _ = _rates(0.3, 0.2, 2, 200, 0.02, seed=6)
    assert np.allclose(a, b[:, :2], atol=1e-15)
    assert not np.allclose(a, c)


def test_no_jitter_is_todays_motion_and_jitter_changes_it():
    # off by default and in the hand-made presets; the fitted zebrafish has its own
    assert params.FishParams().actuator.turn_jitter == 0
    assert params.load_preset("sapphire_devil").actuator.turn_jitter == 0
    assert params.load_preset("zebrafish").actuator.turn_jitter > 0
    base = params.load_preset("zebrafish").replace("actuator", turn_jitter=0.0)
    today = open_water(base)
    off = open_water(base.replace("actuator", jitter_time=3.0))  # a time alone switches nothing
    assert np.allclose(off.position, today.position, atol=1e-12)
    on = open_water(base.replace("actuator", turn_jitter=0.5))
    assert np.abs(on.position - today.position).max() > 1e-3
    again = open_water(base.replace("actuator", turn_jitter=0.5))
    assert np.allclose(on.position, again.position, atol=1e-12)
