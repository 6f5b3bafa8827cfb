"""Layer 4, the actuator (core/actuator.py): the accelerate module's force (eqs. 3-11),
drag in glide, cruise and brake (eqs. 12-16), and the physical limits of speed and turn
rate, on single steps with known answers and on whole runs."""

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lifefish_addon.core import analysis, rng
from lifefish_addon.core.actuator import Actuator
from lifefish_addon.core.params import FishParams, load_preset
from lifefish_addon.core.state import ACCELERATE, BRAKE, CRUISE, GLIDE, School
from lifefish_addon.core.traits import DEG, per_fish
from tests.simulation import TANK, run

DT = 1 / 60


def _acting(module, n=3, frightened=False, **groups):
    """An Actuator of P4 without variety, ramp, pulse or glass brake (the paper's
    actuator) and a school of ``n`` fish in ``module``, level, free swimming."""
    fp = (load_preset("p4").replace("individual", variety=0.0)
          .replace("actuator", ramp_time=0.0).replace("accelerate", pulse_time=0.0)
          .replace("habitat", wall_brake=0.0))
    for group, fields in groups.items():
        fp = fp.replace(group, **fields)
    P = per_fish([fp] * n, rng.fish_keys(0, np.arange(n)))
    act = Actuator(P, DT, n, frightened, TANK)
    s = School(n, 0)
    s.module[:] = module
    np.equal(s.module, ACCELERATE, out=s.acc)
    s.any_acc = bool(s.acc.any())
    s.cos_yaw[:], s.cos_pitch[:] = 1.0, 1.0
    s.sin_yaw[:], s.sin_pitch[:] = 0.0, 0.0
    act.set_module(s)
    return act, s, fp


def test_thrust_along_the_body_when_the_draws_are_zero():
    """theta = phi = 90 degrees (eqs. 3-4 with R(a) = 0, level): the whole force drives
    forward (eq. 7), du = F dt / m (eqs. 8, 10), and no torque turns the fish."""
    act, s, fp = _acting(ACCELERATE)
    act.thrust(s)
    a = fp.accelerate
    np.testing.assert_allclose(s.speed, a.force * DT / a.mass, rtol=1e-12)
    np.testing.assert_allclose(s.w, 0.0, atol=1e-15)


def test_a_drawn_phi_splits_the_force_into_thrust_and_a_turn():
    """R(a_phi) = +30 degrees: phi = 120 degrees; forward F sin(phi) (eq. 7) and a yaw
    torque F cos(phi) to the fish's left (eq. 5, paper x is right), dw = torque dt / I
    with I = m r^2 (eqs. 9, 11). R(a_theta) = +30 degrees pitches it down (eq. 6)."""
    act, s, fp = _acting(ACCELERATE)
    s.r_phi[:] = [30 * DEG, -30 * DEG, 0.0]
    s.r_theta[:] = [0.0, 0.0, 30 * DEG]
    act.thrust(s)
    a = fp.accelerate
    gain_v, gain_w = a.force * DT / a.mass, a.force * DT / (a.mass * a.body_radius ** 2)
    s60 = math.sin(math.radians(120))
    np.testing.assert_allclose(s.speed, [gain_v * s60, gain_v * s60, gain_v * s60],
                               rtol=1e-12)
    np.testing.assert_allclose(s.w_yaw, [0.5 * gain_w, -0.5 * gain_w, 0.0], rtol=1e-12,
                               atol=1e-15)
    np.testing.assert_allclose(s.w_pitch, [0.0, 0.0, -0.5 * gain_w], atol=1e-15 * gain_w)


def test_the_force_direction_stays_within_89_degrees_of_straight():
    """R(a_phi) = +-100 degrees is held at phi = 90 +- 89 degrees: almost all of the force
    turns the fish, sin(1 degree) of it drives it forward."""
    act, s, fp = _acting(ACCELERATE, n=2)
    s.r_phi[:] = [100 * DEG, -100 * DEG]
    act.thrust(s)
    a = fp.accelerate
    gain_v, gain_w = a.force * DT / a.mass, a.force * DT / (a.mass * a.body_radius ** 2)
    one = math.radians(1.0)
    np.testing.assert_allclose(s.speed, gain_v * math.sin(one), rtol=1e-9)
    np.testing.assert_allclose(s.w_yaw, [gain_w * math.cos(one), -gain_w * math.cos(one)],
                               rtol=1e-9)


@pytest.mark.parametrize("module, b_v, b_w", [(GLIDE, 1.0, 1.0), (CRUISE, 0.0, 1.0),
                                               (BRAKE, None, None), (ACCELERATE, 0.0, 0.0)])
def test_drag_is_cd_rho_u2_s_over_two_in_each_module(module, b_v, b_w):
    """One step of drag on u = 0.2 m/s and w = 3 rad/s: u (1 - D_v dt u^2) with
    D_v = C_D rho S_v / 2 (eqs. 12-13) times the module's factor: glide 1, cruise 0,
    brake B_v (eq. 15), accelerate 0; the turn rate alike with S_w and B_w (eq. 14, 16)."""
    act, s, fp = _acting(module)
    if module == BRAKE:
        b_v, b_w = fp.brake.b_v, fp.brake.b_w
    s.speed[:], s.w_yaw[:], s.w_pitch[:] = 0.2, 3.0, 0.0
    act.drag(s)
    g = fp.glide
    dv, dw = g.c_d * g.rho * g.area_v / 2, g.c_d * g.rho * g.area_w / 2
    np.testing.assert_allclose(s.speed, 0.2 * (1 - min(b_v * dv * DT * 0.04, 1.0)),
                               rtol=1e-12)
    np.testing.assert_allclose(s.w_yaw, 3.0 * (1 - min(b_w * dw * DT * 9.0, 1.0)),
                               rtol=1e-12)


def test_drag_never_reverses_the_motion():
    """D dt is held at 1 at most: a huge drag stops the fish, never turns it back."""
    act, s, fp = _acting(BRAKE, brake={"b_v": 1000.0, "b_w": 1000.0})
    s.speed[:], s.w_yaw[:] = 5.0, 50.0
    g = fp.glide
    assert 1000 * g.c_d * g.rho * min(g.area_v * 25, g.area_w * 2500) / 2 * DT > 1
    act.drag(s)
    np.testing.assert_array_equal(s.speed, 0.0)
    np.testing.assert_array_equal(s.w_yaw, 0.0)


def test_limits_hold_speed_within_zero_and_the_maximum_and_scale_the_turn_rate():
    act, s, fp = _acting(CRUISE)
    top, w_max = fp.actuator.max_speed, fp.actuator.max_angular_speed
    s.speed[:] = [-0.1, 0.5 * top, 3 * top]
    s.w_yaw[:] = [0.0, 3 * w_max, 0.1 * w_max]
    s.w_pitch[:] = [0.0, 4 * w_max, 0.0]
    act.limit(s)
    np.testing.assert_allclose(s.speed, [0.0, 0.5 * top, top], rtol=1e-12)
    # the turn rate is scaled, its direction kept: (3, 4) -> (0.6, 0.8) w_max
    np.testing.assert_allclose(s.w_yaw, [0.0, 0.6 * w_max, 0.1 * w_max], rtol=1e-12)
    np.testing.assert_allclose(s.w_pitch, [0.0, 0.8 * w_max, 0.0], rtol=1e-12)


def test_fear_raises_the_force_and_the_speed_limit():
    """A frightened fish (fear 1) pushes with boost x F and may swim speed_boost x the
    maximum speed; at fear 0 both are the preset's."""
    act, s, fp = _acting(ACCELERATE, n=2, frightened=True, startle={"distance": 0.1})
    s.fear[:] = [1.0, 0.0]
    act.thrust(s)
    st_ = fp.startle
    np.testing.assert_allclose(s.speed[0], st_.boost * s.speed[1], rtol=1e-12)
    top = fp.actuator.max_speed
    s.speed[:] = 10 * top
    act.limit(s)
    np.testing.assert_allclose(s.speed, [st_.speed_boost * top, top], rtol=1e-12)


@settings(max_examples=25, deadline=None)
@given(force=st.floats(0.0005, 0.02), a_phi=st.floats(0, 89), a_theta=st.floats(0, 89),
       radius=st.floats(0.005, 0.5), max_speed=st.floats(0.01, 1.0),
       max_w=st.floats(0.1, 20), interval=st.floats(0.02, 2.0), seed=st.integers(0, 999))
def test_property_valid_params_stay_physical(force, a_phi, a_theta, radius, max_speed,
                                             max_w, interval, seed):
    fp = FishParams.from_dict({
        "accelerate": {"force": force, "a_phi": a_phi, "a_theta": a_theta,
                       "body_radius": radius},
        "actuator": {"max_speed": max_speed, "max_angular_speed": max_w},
        "selection": {"decision_interval": interval}})
    res = run(fp, n=3, seconds=8, seed=seed)
    assert np.all(np.isfinite(res.position)) and np.all(np.isfinite(res.quaternion))
    assert np.all(res.speed >= 0) and np.all(res.speed <= max_speed + 1e-12)
    assert np.all(res.angular_speed <= max_w + 1e-9)
    assert np.allclose(np.linalg.norm(res.quaternion, axis=2), 1.0)
    assert np.all(np.abs(TANK.to_local(res.position)) <= TANK.size / 2)


def _aim_left(settle=True, steps=60, force=0.4):
    """One level fish aiming at a target 60 degrees to its left under a force strong
    enough that one Euler step of eq. 9 would carry its turn past the aim; its turn
    rates step by step and its final heading (degrees)."""
    act, s, _ = _acting(ACCELERATE, n=1, accelerate=dict(force=force),
                        actuator=dict(max_angular_speed=20.0))
    if not settle:
        act.settle = lambda: None
    s.mode[:] = True
    s.target_dir[:] = np.array([[math.cos(60 * DEG)], [math.sin(60 * DEG)], [0.0]])
    rates = []
    for _ in range(steps):
        act.thrust(s)
        act.limit(s)
        s.yaw += s.w_yaw * DT
        s.cos_yaw[:], s.sin_yaw[:] = np.cos(s.yaw), np.sin(s.yaw)
        rates.append(float(s.w_yaw[0]))
    return np.array(rates), math.degrees(float(s.yaw[0]))


def test_a_strong_turn_settles_on_its_aim_without_swinging_back_and_forth():
    """T1: the turn rate rises toward the rate that closes the aim in the steer lead
    and never swings to the other side; the heading arrives at 60 degrees (within 3)."""
    rates, heading = _aim_left()
    assert rates.min() >= 0.0
    assert abs(heading - 60.0) < 3.0


@pytest.mark.parametrize("counter", [1.0, 0.5, 0.0])
def test_t4_the_counter_steer_scales_the_leads_steer_back(counter):
    """T4: a fish turning left at 2 rad/s toward a target 10 degrees to its left, with a
    0.25 s lead (0.5 rad ahead, past the aim): the steer back, 10 degrees less 0.5 rad,
    is taken whole, by half or not at all; a lead that does not reach past the aim is
    untouched whatever the counter-steer."""
    act, s, _ = _acting(ACCELERATE, n=1, senses=dict(counter_steer=counter,
                                                     steer_lead=0.25))
    aim = 10 * DEG
    s.target_dir[:] = np.array([[math.cos(aim)], [math.sin(aim)], [0.0]])
    for rate, want in ((2.0, counter * (aim - 0.5)), (0.2, aim - 0.05)):
        s.w_yaw[:] = rate
        act.off_phi[:], act.off_theta[:] = 0.0, 0.0
        act.aim(s, s.target_dir, np.ones(1))
        assert float(act.off_phi[0]) == pytest.approx(want, abs=1e-12)


def test_without_the_settle_the_same_turn_swings_every_step():
    """The power of the test above: the plain Euler step of the same fish reverses its
    turn rate again and again (the head swings side to side, 15 degrees a step)."""
    rates, _ = _aim_left(settle=False)
    flips = np.count_nonzero(np.sign(rates[1:]) * np.sign(rates[:-1]) < 0)
    assert flips >= 10


@pytest.mark.parametrize("module", [GLIDE, CRUISE, BRAKE])
def test_b1_a_slow_fish_out_of_a_bout_rests(module):
    act, s, _ = _acting(module, n=3, glide={"rest_speed": 0.01})
    assert act.rest_on
    s.speed[:] = [0.005, 0.02, 0.0099]
    s.w[:] = 1.5
    act.rest(s)
    np.testing.assert_array_equal(s.speed, [0.0, 0.02, 0.0])
    np.testing.assert_array_equal(s.w[:, [0, 2]], 0.0)  # no turn at rest
    np.testing.assert_array_equal(s.w[:, 1], 1.5)


def test_b1_an_accelerating_fish_does_not_rest_and_off_rests_none():
    act, s, _ = _acting(ACCELERATE, n=2, glide={"rest_speed": 0.05})
    s.speed[:] = 0.001
    act.rest(s)
    np.testing.assert_array_equal(s.speed, 0.001)
    act, s, _ = _acting(GLIDE, n=2)
    assert not act.rest_on


def test_b1_rest_speed_gives_bout_and_rest_swimming():
    # a fixed zebrafish that glides between its bursts (the shipped one beats: nearly
    # every decision a burst, and a fish rests only out of the accelerate module)
    fp = load_preset(Path(__file__).parents[1] / "data" / "zebrafish_before_round_arenas.json")
    moving = run(fp, n=4, seconds=20.0, fps=30.0)
    resting = run(fp.replace("glide", rest_speed=0.5 * fp.actuator.max_speed), n=4,
                  seconds=20.0, fps=30.0)
    def still(res):
        step = np.linalg.norm(np.diff(res.position, axis=0), axis=-1)
        return float(np.mean(step < 1e-9))
    assert still(moving) < 0.01
    assert still(resting) > 0.2  # frames where the fish did not move at all


def test_a_larger_body_radius_turns_less_sharply():
    """Eq. 9's inertia m r^2: the fit lowers the sharpest turns (turn_rate_p90) by it,
    step by step (the shipped zebrafish: 3.1, 2.3 and 2.0 rad/s at r = 0.05, 0.1 and
    0.2 m; 16 times the inertia, a third less)."""
    fp = load_preset("zebrafish")

    def p90(radius):
        res = run(fp.replace("accelerate", body_radius=radius), n=4, seconds=15.0, fps=30.0)
        pos = res.position[:, :, :2] / fp.fin.body_length
        return analysis.topview_metrics(pos, 30.0, None)["turn_rate_p90"]
    sharpest = [p90(r) for r in (0.05, 0.1, 0.2)]
    assert sharpest[2] < sharpest[1] < sharpest[0] and sharpest[2] < 0.75 * sharpest[0]


def _envelopes(steps, **accelerate):
    """(thrust, torque) envelopes of one accelerate decision, step by step (R3, T2)."""
    act, s, _ = _acting(ACCELERATE, n=1, accelerate=accelerate)
    s.decision_count[:] = 1
    out = []
    for _ in range(steps):
        env = act.envelope(s)
        out.append((float(env[0]), float(act.env_turn[0])))
    return np.array(out)


def test_t2_the_turn_comes_first_then_the_thrust():
    """Turn first (T2), no ramp: the torque acts alone for the lead, then the thrust
    pulse follows; without a lead both share the pulse's envelope (R3 as before)."""
    lead, pulse = 6 * DT, 4 * DT
    e = _envelopes(14, pulse_time=pulse, turn_lead=lead)
    np.testing.assert_array_equal(e[:, 1], [1.0] * 6 + [0.0] * 8)  # the torque
    np.testing.assert_array_equal(e[:, 0], [0.0] * 6 + [1.0] * 4 + [0.0] * 4)  # thrust
    together = _envelopes(14, pulse_time=pulse)
    np.testing.assert_array_equal(together[:, 0], together[:, 1])
    np.testing.assert_array_equal(together[:, 0], [1.0] * 4 + [0.0] * 10)


def test_t2_a_turn_before_the_push_heads_the_burst_the_new_way():
    """A fish that turns first bends its heading before its speed rises (the order the
    tracked zebrafish show, docs/REAL_FISH.md); without the lead both start together."""
    rows = [[1.0, 0.0, 0.0, 0.0]] * 4
    fp = (load_preset("p4").replace("individual", variety=0.0)
          .replace("selection", decision_interval=0.5, free_matrix=rows, target_matrix=rows)
          .replace("accelerate", a_theta=0.0, a_phi=60.0, pulse_time=0.1, force=0.002)
          .replace("actuator", ramp_time=0.0, turn_jitter=0.0)
          .replace("habitat", wall_distance=0.0, wall_brake=0.0, depth_width=0.0))

    def onsets(f):
        res = run(f, n=6, seconds=2.0, fps=60.0)
        turn = np.abs(np.diff(np.unwrap(res.yaw, axis=0), axis=0))[30:58]  # 0.5-0.97 s
        rise = np.diff(res.speed[30:59], axis=0) > 1e-9
        return turn.argmax(axis=0), rise.argmax(axis=0)
    turn, rise = onsets(fp.replace("accelerate", turn_lead=0.1))
    assert np.all(turn < rise)
    assert np.all(rise >= 5)  # the thrust waits for the 0.1 s lead (6 steps)
    _, rise0 = onsets(fp)
    assert np.all(rise0 <= 1)


def test_t3_a_pulse_turn_settles_in_the_coast():
    """Turn settle (T3): once the torque has faded, an accelerate fish's turn rate
    decays as exp(-dt / tau) per step; during the torque, and with tau = 0, it holds."""
    tau = 0.2
    act, s, _ = _acting(ACCELERATE, n=1, accelerate={"pulse_time": 0.1,
                                                        "turn_settle": tau})
    assert act.settle_on
    s.w[:] = 2.0
    act.env_turn = np.ones(1)
    act.straighten(s)
    np.testing.assert_array_equal(s.w, 2.0)  # the torque still acts
    act.env_turn = np.zeros(1)
    for k in range(1, 4):
        act.straighten(s)
        np.testing.assert_allclose(s.w, 2.0 * math.exp(-k * DT / tau), rtol=1e-12)
    act, _, _ = _acting(ACCELERATE, n=1, accelerate={"pulse_time": 0.1})
    assert not act.settle_on
    act, _, _ = _acting(ACCELERATE, n=1, accelerate={"turn_settle": tau})
    assert not act.settle_on  # without a pulse there is no coast to settle in


def test_t2_the_lead_turns_with_its_own_force():
    """A turn force (T2) sets the lead's torque apart from the push: the first step's
    change of turn rate scales by turn force / force; 0 keeps the force's."""
    def first_turn(**accelerate):
        act, s, fp = _acting(ACCELERATE, n=1, accelerate={"pulse_time": 0.1,
                                                            "turn_lead": 0.1, **accelerate})
        s.decision_count[:] = 1
        s.r_phi[:] = 0.3  # a drawn R(a_phi): a turn
        act.thrust(s)
        return float(s.w_yaw[0]), fp.accelerate.force
    base, force = first_turn()
    assert base != 0.0
    own, _ = first_turn(turn_force=0.25 * force)
    assert own == pytest.approx(0.25 * base, rel=1e-12)


def test_t2_a_pulsing_zebrafish_pushed_harder_swims_faster_not_slower():
    """What an animator does: raise the shipped zebrafish's Force. Its turn has a force
    of its own (T2), so twice and three times the push swim faster, and rest no more.
    With the torque on the push's force (turn force 0) a stronger push turns each burst
    past its aim: at three times the force the fish dither to a stop."""
    def swum(fp, factor: float) -> tuple[float, float]:  # median BL/s, share at rest
        fp = fp.replace("accelerate", force=fp.accelerate.force * factor)
        res = run(fp, n=6, seconds=12.0, fps=25.0, seed=2)
        u = res.speed[75:] / fp.fin.body_length
        return float(np.median(u)), float(np.mean(u < analysis.REST_BL_S))

    zf = load_preset("zebrafish")
    (u1, rest1), (u2, rest2), (u3, rest3) = (swum(zf, k) for k in (1.0, 2.0, 3.0))
    assert u1 < u2 < u3 and max(rest2, rest3) < rest1 + 0.05
    coupled = zf.replace("accelerate", turn_force=0.0)
    assert swum(coupled, 3.0)[0] < 0.5 * u1


def test_b3_each_decisions_force_scales_the_thrust():
    """The burst variety's draw (B3, ``School.f_scale``) multiplies the force of eqs.
    5-7: the first step's speed gain scales with it; off, the scale is not read."""
    def gain(scale, cv):
        act, s, _ = _acting(ACCELERATE, n=1, accelerate={"force_cv": cv})
        s.f_scale[:] = scale
        act.thrust(s)
        return float(s.speed[0])
    assert gain(1.7, 0.5) == pytest.approx(1.7 * gain(1.0, 0.5), rel=1e-12)
    assert gain(1.7, 0.0) == gain(1.0, 0.0)
