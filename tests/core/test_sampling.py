"""Sampling at the output frame rate (core/sampling.py): the plan of steps and fractions,
interpolated and held rows, and a frame rate that never changes the motion."""

import numpy as np

from lifefish_addon.core.sampling import Sampler, sample_plan
from lifefish_addon.core.simulate import SimConfig
from lifefish_addon.core.state import LERP, MODULE_ROW, School
from tests.simulation import TANK, run


def test_sampling_rate_does_not_change_motion():
    a, b = run(fps=24, seconds=8), run(fps=48, seconds=8)
    assert np.allclose(a.time, b.time[::2])
    assert np.max(np.abs(a.position - b.position[::2])) < 1e-6
    assert np.max(np.abs(a.quaternion - b.quaternion[::2])) < 1e-9


def test_odd_frame_rates_sample_the_same_trajectory():
    a, b = run(fps=30000 / 1001, seconds=4), run(fps=60, seconds=4)
    # Same internal motion: positions at 29.97 fps interpolate the 60 fps ones closely.
    for i, t in enumerate(a.time[:50]):
        j = int(t * 60)
        w = t * 60 - j
        ref = b.position[j] * (1 - w) + b.position[j + 1] * w
        assert np.max(np.abs(a.position[i] - ref)) < 2e-3


def test_sample_plan_maps_each_frame_onto_its_step_and_fraction():
    """24 fps on 60 steps a second: frame k is at k / 24 s, 2.5 k steps in, so frames
    alternate between a whole step (fraction 0) and half a step; shared times are exact."""
    t, step, frac = sample_plan(24.0, 7, 60.0)
    np.testing.assert_allclose(t, np.arange(7) / 24.0, rtol=0, atol=1e-15)
    assert step.tolist() == [0, 2, 5, 7, 10, 12, 15]
    np.testing.assert_allclose(frac, [0, 0.5, 0, 0.5, 0, 0.5, 0], atol=1e-9)
    # 30000/1001 fps: never a step past the last, fractions in [0, 1)
    t, step, frac = sample_plan(30000 / 1001, 300, 60.0)
    assert np.all(np.diff(step) >= 1) and np.all((frac >= 0) & (frac < 1))
    np.testing.assert_allclose(step + frac, t * 60.0, atol=1e-9)


def test_take_interpolates_the_pose_and_holds_the_module():
    """Over one step the interpolated rows go linearly from their value at the step's
    start to its end, at each frame's fraction; the module is the one at the end."""
    cfg = SimConfig(tank=TANK, fps=24.0, n_frames=3, dt=1 / 60)
    sampler = Sampler(cfg, 2)
    assert sampler.total_steps == 6  # frames at steps 0, 2.5 and 5
    s = School(2, 0)
    for step in range(sampler.total_steps):
        sampler.hold(s)
        s.X[:LERP] = step + 1.0  # every interpolated row ends the step at step + 1
        s.X[MODULE_ROW] = step % 4
        sampler.take(s, step)
    out = sampler.OUT
    # each step starts at its index: frames at step 0 (+0), 2 (+0.5) and 5 (+0)
    expect = np.broadcast_to(np.array([0.0, 2.5, 5.0])[:, None, None], out[:, :LERP].shape)
    np.testing.assert_allclose(out[:, :LERP], expect, atol=1e-12)
    assert out[:, MODULE_ROW, 0].tolist() == [0.0, 2.0, 1.0]
