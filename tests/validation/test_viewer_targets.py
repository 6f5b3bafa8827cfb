"""Issue 11's viewer targets, measured on whole runs in the sample tank (90 x 45 x 45 cm):
no body inside another, the tank used, few hard containments, the same acceleration
statistics at any frame rate (tools/viewer_metrics.py measures them). The brake's
half-time per preset is in tests/core/test_ramps.py."""

from functools import cache

import numpy as np
import pytest

from lifefish_addon.core.params import load_preset
from tools import viewer_metrics as vm

# The viewer targets are validations of whole runs: the full tier runs them.
pytestmark = pytest.mark.slow

PAPER_SKEWNESS = -0.05475  # eq. 1, the filmed Sapphire devil


@cache
def run(preset: str, n: int, fps: float, seed: int = 0) -> dict:
    return vm._run(preset, n, fps, seed=seed)


@pytest.mark.parametrize("preset, n", [("sapphire_devil", 12), ("neon_tetra", 40)])
def test_no_frame_has_two_bodies_inside_each_other(preset, n):
    d = run(preset, n, 24.0)
    thickness = load_preset(preset).collision.thickness
    assert thickness > 0
    assert vm.body_contacts(d, thickness)["intersecting_frames"] == 0.0
    assert d["collided_count"].shape == (n,)  # the hard constraint's uses, per fish


def test_the_default_school_uses_the_tank_and_is_seldom_held_by_it():
    d = run("sapphire_devil", 12, 24.0)
    use = vm.tank_use(d)
    assert use["height_used"] >= 0.60
    assert use["near_boundary"] >= 0.05
    assert vm.containment_share(d) < 0.001


@pytest.mark.parametrize("preset", ["p4", "sapphire_devil"])
def test_acceleration_skewness_does_not_depend_on_the_frame_rate(preset):
    skew = [vm.skewness_pair(run(preset, 10, fps, seed=3))[0] for fps in (24.0, 30.0, 60.0)]
    assert max(skew) - min(skew) <= 0.3
    if preset == "p4":  # 30 fps taken as the paper's video rate
        assert abs(skew[1] - PAPER_SKEWNESS) <= 0.3


@pytest.mark.parametrize("preset", ["p4", "sapphire_devil"])
def test_a_brake_in_the_simulation_takes_at_least_a_tenth_of_a_second_to_halve_the_speed(
        preset):
    d = run(preset, 10, 60.0, seed=3)
    speed, module, fps = d["speed"], d["module"], 60.0
    times = []
    for f in range(speed.shape[1]):
        onsets = np.flatnonzero((module[1:, f] == 3) & (module[:-1, f] != 3)) + 1
        for k in onsets:
            u0 = speed[k - 1, f]
            if u0 < 0.05:  # a crawl: drag (u^2) hardly acts
                continue
            run_len = np.argmax(module[k:, f] != 3) or len(module) - k
            half = np.flatnonzero(speed[k:k + run_len, f] <= 0.5 * u0)
            if len(half):
                times.append((half[0] + 1) / fps)
    assert len(times) >= 20
    assert min(times) >= 0.1
