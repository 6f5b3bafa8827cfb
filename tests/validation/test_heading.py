"""Issue 19's slide bounds: while faster than 1 BL/s a fish swims head first (C7)."""

import numpy as np
import pytest

from tests.simulation import SLIDE_SCHOOLS, pushed_school, slide_angles


@pytest.mark.slow
@pytest.mark.parametrize("preset,n,size", SLIDE_SCHOOLS)
def test_pushed_fish_swim_head_first_99_percent_of_the_time(preset, n, size):
    """60 s at 24 fps (the issue's runs, with its pushes: bodies and glass)."""
    res = pushed_school(preset, n, size, 60)
    assert res.extra["collided_count"].sum() > 0  # the constraint was at work
    ang = slide_angles(res)
    assert np.percentile(ang, 99) < 20.0


ZEBRAFISH_45 = pytest.mark.xfail(
    strict=True, reason="issue 19: the fitted zebrafish (bursts in thrust pulses, 15 "
    "fish in a 50 cm box) still has frames past 45 degrees: 2 in a minute, up to 133, "
    "with the coast's power (R5); 5, up to 87, beating before it; 2-7 a minute, up to "
    "119, before the beat: a pulse (R3) swings "
    "the head several degrees a step and sweeps it into a neighbour (T1 settles "
    "continuous thrust only)")


@pytest.mark.slow
@pytest.mark.parametrize("preset,n,size", [
    pytest.param(*school, marks=ZEBRAFISH_45) if school[0] == "zebrafish" else school
    for school in SLIDE_SCHOOLS])
def test_no_frame_slides_past_45_degrees(preset, n, size):
    assert slide_angles(pushed_school(preset, n, size, 60)).max() < 45.0
