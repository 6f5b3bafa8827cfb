"""The tank a recording's fish are simulated in (core/arenas.py): a cylinder for a round
arena that holds the tracks, else a box; where the simulated fish start."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lifefish_addon import cli
from lifefish_addon.core import analysis, arenas, tracks
from tests.simulation import L

BL = 0.035


def test_a_csv_with_a_circle_arena_is_fitted_in_a_cylinder(tmp_path):
    """--arena circle:CX,CY,R: the arena is that circle, centred; the fit's tank is a
    cylinder of its radius. A box arena stays a box."""
    rng = np.random.default_rng(0)
    a = np.cumsum(rng.normal(0, 0.1, 400))
    x, y = 0.5 + 0.2 * np.cos(a), -0.1 + 0.2 * np.sin(a)
    csv = tmp_path / "round.csv"
    csv.write_text("track,time,x,y\n" + "".join(f"1,{i / 25},{x[i]},{y[i]}\n"
                                                  for i in range(400)))
    kw = cli._track_kwargs(cli._parser().parse_args(
        ["fit", str(csv), "--out", "o.json", "--arena", "circle:0.5,-0.1,0.25",
         "--body-length-m", "0.035", "--body-length", "0.035"]))
    rec = tracks.load_tracks(csv, **kw)
    cx, cy, r = rec.round_arena()
    assert (cx, cy) == pytest.approx((0.0, 0.0), abs=1e-9) and r == pytest.approx(0.25 / 0.035)
    tank = arenas.tank_for(rec, 0.07)
    assert tank.round and tank.radius == pytest.approx(0.25)
    box = tracks.load_tracks(csv, body_length_m=0.035, arena=(0.2, -0.4, 0.8, 0.2))
    assert box.round_arena() is None and arenas.tank_for(box).shape == "box"
    assert not arenas.tank_for(tracks.load_tracks(csv, body_length_m=0.035)).round  # bbox


def test_start_positions_lie_inside_a_round_tank_and_a_box():
    """The simulations' starts (the fit's and the blind test's): within 0.8 of the
    half-size less a body, on the disc of a round tank (a square of draws would put about
    3% of them past its edge), level for a top view."""
    from lifefish_addon.core.world import Tank

    round_tank = Tank.cylinder(np.eye(4), 0.25, 0.3)
    box = Tank(np.eye(4), np.array([0.5, 0.3, 0.3]))
    for seed in range(20):
        p = arenas.start_positions(round_tank, 16, seed, BL, level=True)
        assert np.all(np.hypot(p[:, 0], p[:, 1]) <= 0.8 * (0.25 - BL) + 1e-12)
        assert np.all(p[:, 2] == 0.0)
        q = arenas.start_positions(box, 16, seed, BL, level=False)
        assert np.all(np.abs(q) <= 0.8 * (box.size / 2 - BL) + 1e-12)
        assert np.ptp(q[:, 2]) > 0


@pytest.mark.parametrize("name, radius_bl, holds", [
    ("test_trajectories_idtrackerai_with_border.npy", 6.9, False),
    ("trajectories_with_points.npy", 28.4, True)])
def test_the_trajectorytools_arenas_are_round_and_fitted_in_a_cylinder_if_they_hold_the_fish(
        name, radius_bl, holds, tmp_path):
    """Both recordings' border polygons (11 and 16 points) are circles to 1%. The 15-fish
    recording's tracks lie inside theirs: its arena is that circle, and the fit
    simulates it in a cylinder of that radius. The 8-fish recording's do not (a third of
    its samples lie over 0.5 BL outside, up to 2.7 BL): that border is not the water's
    edge, so the arena (for the recording's wall statistics and the fit's tank alike)
    is the box its tracks fill, grown by half a body."""
    from tests.recordings import recording

    path = recording(name, tmp_path)
    rec = tracks.load_tracks(path, body_length_m=L)
    pos, _, unit, border = tracks._npy_tracks(path)
    circle = analysis.fitted_circle(np.asarray(border, float) / unit)
    assert circle[2] == pytest.approx(radius_bl, rel=0.01)
    tank = arenas.tank_for(rec, 2 * L)
    assert tank.round == holds and (rec.round_arena() is not None) == holds
    if holds:
        cx, cy, r = rec.round_arena()
        assert math.hypot(cx, cy) < 0.02 * r and tank.radius == pytest.approx(r * L)
    else:
        xy = rec.position[..., :2].reshape(-1, 2)
        span = np.nanmax(xy, axis=0) - np.nanmin(xy, axis=0) + 2 * tracks.EDGE_BL
        np.testing.assert_allclose(rec.arena.max(axis=0) - rec.arena.min(axis=0), span)
        np.testing.assert_allclose(tank.size[:2], span * L)
