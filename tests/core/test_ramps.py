"""Thrust and drag ramps (R1-R2): exact switch at 0, linear blend, brakes of 0.1 s+."""

import math

import numpy as np
import pytest

from lifefish_addon.core import ramps
from tools import make_presets

DT = 1.0 / 60.0


def test_zero_ramp_switches_exactly_and_a_ramp_blends_linearly():
    prof = ramps.profiles(np.array([4.0, 8.0]))
    assert prof.shape == (2, 4, 2)
    np.testing.assert_array_equal(prof[1], [[1, 0], [0, 1], [0, 0], [0, 8]])
    start, target = prof[:, 0], prof[:, 3]  # accelerate -> brake
    w0 = ramps.ramp_weight(np.zeros(2), np.zeros(2))
    np.testing.assert_array_equal(ramps.blend(start + 0.1234, target, w0), target)
    w = ramps.ramp_weight(np.array([0.05, 0.3]), np.array([0.2, 0.2]))
    np.testing.assert_array_equal(w, [0.25, 1.0])
    np.testing.assert_allclose(ramps.blend(start, target, w)[0], [0.75, 1.0])


def test_ramp_keeps_each_modules_impulse():
    """Thrust share integrated over accelerate (0.5 s) then glide: 0.5 s at any ramp."""
    for tau in (0.0, 0.1, 0.2, 0.4):
        share, total = 0.0, 0.0
        for step in range(120):
            t = step * DT
            if t < 0.5:
                share = ramps.blend(np.zeros((1, 1)), np.ones((1, 1)),
                                    ramps.ramp_weight(np.array([t]), np.array([tau])))[0, 0]
                at_switch = share
            else:
                share = ramps.blend(np.full((1, 1), at_switch), np.zeros((1, 1)),
                                    ramps.ramp_weight(np.array([t - 0.5]),
                                                      np.array([tau])))[0, 0]
            total += share * DT
        assert total == pytest.approx(0.5, abs=1.5 * DT)


def test_brake_half_time_follows_the_drag_law():
    u0, k = np.array([0.2]), np.array([100.0])
    fine = 1e-4
    no_ramp = ramps.brake_half_time(u0, k, np.array([4.0]), np.array([0.0]), fine)
    assert no_ramp[0] == pytest.approx(1.5 / (4 * 100 * 0.04), rel=1e-2)  # 1.5 / D0
    ramp = ramps.brake_half_time(u0, k, np.array([4.0]), np.array([0.2]), fine)
    assert ramp[0] == pytest.approx(np.sqrt(3 * 0.2 / 16.0), rel=1e-2)  # sqrt(3 tau / D0)
    # Today's P4 at 60 steps/s: five steps, the jolt the ramp removes.
    p4 = ramps.brake_half_time(u0, k, np.array([4.0]), np.array([0.0]), DT)
    assert p4[0] == pytest.approx(5 * DT)
    assert np.isinf(ramps.brake_half_time(u0, k, np.array([0.0]), np.array([0.0]), DT,
                                          limit=1.0))[0]


@pytest.mark.parametrize("name", list(make_presets.PRESETS))
def test_every_preset_brakes_over_a_tenth_of_a_second_or_more(name):
    fp = make_presets.PRESETS[name]
    drag = np.array([fp.glide.c_d * fp.glide.rho * fp.glide.area_v / 2])
    for start in (0.0, 1.0):  # from cruise or accelerate, and from glide
        t = ramps.brake_half_time(np.array([fp.actuator.max_speed]), drag,
                                  np.array([fp.brake.b_v]), np.array([fp.actuator.ramp_time]),
                                  DT, start=start)
        assert t[0] >= 0.1, (name, start, t)
    # and the ramp is at least half a tail beat at top speed (the shortest beat)
    half_beat = fp.fin.stride * fp.fin.body_length / (2 * fp.actuator.max_speed)
    assert fp.actuator.ramp_time >= half_beat - 1e-9


@pytest.mark.parametrize("ramp", [0.0, 0.05, 0.1, 0.3])
def test_pulse_envelope_keeps_the_impulse_and_never_jumps(ramp):
    """R3: integrated at the steps' middles the envelope gives F x P, whatever the ramp;
    with a ramp it changes by at most dt / min(ramp, P) a step; P = 0 is 1 throughout."""
    t = np.arange(60) * DT + 0.5 * DT
    for pulse in (0.1, 0.2, 0.5):
        e = np.array([ramps.pulse_envelope(np.array([x]), np.array([pulse]),
                                           np.array([ramp]))[0] for x in t])
        assert e.sum() * DT == pytest.approx(pulse, abs=0.5 * DT if ramp == 0 else 1e-9)
        assert e[0] <= 1.0 and e[-1] == 0.0
        if ramp > 0:
            assert np.abs(np.diff(e)).max() <= DT / min(ramp, pulse) + 1e-12
    off = ramps.pulse_envelope(t, np.zeros_like(t), np.full_like(t, ramp))
    np.testing.assert_array_equal(off, 1.0)


def test_pulse_pushes_only_at_the_start_of_each_accelerate_interval():
    """Always accelerating, straight (R(a) = 0), with a 0.1 s pulse every 0.5 s: without
    drag the speed rises by F / m x 0.1 s per interval and holds in between; with glide
    drag it coasts down between the pulses (a pulsing fish's accelerate glides)."""
    from lifefish_addon.core.params import load_preset
    from lifefish_addon.core.simulate import SimConfig, Tank, simulate

    rows = [[1.0, 0.0, 0.0, 0.0]] * 4
    fp = (load_preset("p4").replace("selection", decision_interval=0.5, free_matrix=rows,
                                    target_matrix=rows)
          .replace("accelerate", a_theta=0.0, a_phi=0.0, pulse_time=0.1, force=0.001)
          .replace("actuator", max_speed=5.0, ramp_time=0.1)
          .replace("habitat", wall_distance=0.0, wall_brake=0.0, depth_width=0.0))
    cfg = SimConfig(tank=Tank(np.eye(4), np.full(3, 50.0)), fps=60, n_frames=121, seed=1)
    res = simulate([fp, fp.replace("glide", area_v=0.0)], cfg, initial_yaw=np.zeros(2),
                   initial_pitch=np.zeros(2))
    coasting = res.speed[:, 0]
    assert np.all(np.diff(coasting[44:59]) < 0) and np.all(np.diff(coasting[74:89]) < 0)
    u = res.speed[:, 1]
    gain = fp.accelerate.force / fp.accelerate.mass * fp.accelerate.pulse_time
    for k in (0, 1, 2):  # interval k: the pulse (and its fade) is over by 0.2 s into it
        start, coast, end = 30 * k, 30 * k + 14, 30 * k + 29
        assert u[end] == pytest.approx(u[coast], abs=1e-12)
        if k:
            assert u[end] - u[30 * (k - 1) + 29] == pytest.approx(gain, rel=1e-6)
        assert u[start + 3] > u[start]


def test_r4_the_coast_decays_exponentially_and_lets_a_burst_peak():
    """Coast time (R4): between pulses the speed falls by exp(-dt / tau) each step,
    whatever the glide's area; under the glide's drag the explicit step of eq. 13 caps
    the speed after a step at (2/3) / sqrt(3 D' dt) (D' = C_D rho S / 2), so doubling the
    force barely raises the peak, while with a coast time the peak gains the impulse."""
    from lifefish_addon.core.params import load_preset
    from lifefish_addon.core.simulate import SimConfig, Tank, simulate

    rows = [[1.0, 0.0, 0.0, 0.0]] * 4
    fp = (load_preset("p4").replace("individual", variety=0.0)
          .replace("selection", decision_interval=0.5, free_matrix=rows,
                   target_matrix=rows)
          .replace("accelerate", a_theta=0.0, a_phi=0.0, pulse_time=0.05, force=0.05)
          .replace("glide", area_v=0.5)
          .replace("actuator", max_speed=2.0, ramp_time=0.0)
          .replace("habitat", wall_distance=0.0, wall_brake=0.0, depth_width=0.0))
    tau = 0.25
    coast = fp.replace("accelerate", coast_time=tau)
    fish = [fp, fp.replace("accelerate", force=0.1), coast,
            coast.replace("accelerate", force=0.1), coast.replace("glide", area_v=5.0)]
    cfg = SimConfig(tank=Tank(np.eye(4), np.full(3, 500.0)), fps=60, n_frames=60, seed=1)
    res = simulate(fish, cfg, initial_yaw=np.zeros(5), initial_pitch=np.zeros(5))
    u = res.speed
    ratio = u[40:59, 2:] / u[39:58, 2:]  # the coast after the second pulse, at either
    np.testing.assert_allclose(ratio, math.exp(-DT / tau), rtol=1e-9)  # area
    drag = fp.glide.c_d * fp.glide.rho * fp.glide.area_v / 2.0
    cap = (2.0 / 3.0) / math.sqrt(3.0 * drag * DT)
    peak = u[30:40].max(axis=0)  # the second pulse: 0.5-0.65 s
    assert peak[0] <= cap + 1e-12 and peak[1] <= cap + 1e-12
    assert peak[1] < 1.1 * peak[0]
    impulse = 0.05 * fp.accelerate.pulse_time / fp.accelerate.mass
    assert peak[3] - peak[2] == pytest.approx(impulse, rel=0.1)
    assert peak[2] > 2.0 * cap


def test_r5_the_coast_flattens_as_the_fish_slows():
    """Coast power (R5): after the pulse each step multiplies the speed by
    exp(-(dt / tau) (u / u_peak)^m), u_peak the burst's top speed, so the coast follows
    u_peak (1 + m t / tau)^(-1/m) and stays above R4's exponential; m = 0 is R4's."""
    from lifefish_addon.core.params import load_preset
    from lifefish_addon.core.simulate import SimConfig, Tank, simulate

    rows = [[1.0, 0.0, 0.0, 0.0]] * 4
    fp = (load_preset("p4").replace("individual", variety=0.0)
          .replace("selection", decision_interval=1.0, free_matrix=rows,
                   target_matrix=rows)
          .replace("accelerate", a_theta=0.0, a_phi=0.0, pulse_time=0.05, force=0.1,
                   coast_time=0.2)
          .replace("actuator", max_speed=5.0, ramp_time=0.0)
          .replace("habitat", wall_distance=0.0, wall_brake=0.0, depth_width=0.0))
    fish = [fp, fp.replace("accelerate", coast_power=0.7),
            fp.replace("accelerate", coast_power=1.0)]
    cfg = SimConfig(tank=Tank(np.eye(4), np.full(3, 500.0)), fps=60, n_frames=120, seed=1)
    u = simulate(fish, cfg, initial_yaw=np.zeros(3), initial_pitch=np.zeros(3)).speed
    t, shape = np.arange(30) * DT, []
    for k, m in enumerate((0.0, 0.7, 1.0)):  # the second burst, from each fish's peak
        top = int(np.argmax(u[55:75, k])) + 55
        coast = u[top:top + 30, k] / u[top, k]
        if m == 0.0:  # R4 as before
            np.testing.assert_allclose(coast[1:] / coast[:-1], math.exp(-DT / 0.2),
                                       rtol=1e-9)
        else:  # the closed form, to the explicit steps' error (under 5% in 0.5 s)
            np.testing.assert_allclose(coast, (1.0 + m * t / 0.2) ** (-1.0 / m), rtol=0.05)
        shape.append(coast[-1])
    assert shape[2] > shape[1] > 2.0 * shape[0]
