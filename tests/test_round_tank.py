"""Round tanks: a cylinder's walls held, seen, followed and braked for, as a box's are."""

import math
from pathlib import Path

import numpy as np
import pytest

from lifefish_addon import cli
from lifefish_addon.core import analysis, fit, habitat, senses, tracks
from lifefish_addon.core.params import ParamError, load_preset
from lifefish_addon.core.simulate import SimConfig, Tank, simulate

L = 0.035
R = 0.15


def ones(n, v=1.0):
    return np.full(n, v)


def cylinder(radius=R, height=0.12, rot=False):
    m = np.eye(4)
    if rot:  # turned about its axis and moved: the frame maps it
        a = 0.9
        m[:3, :3] = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
        m[:3, 3] = [0.4, -1.0, 0.2]
    return Tank.cylinder(m, radius, height)


def test_wall_following_holds_the_preferred_distance_to_the_round_glass():
    """H1 in a cylinder: the bias points at the glass when far, away when close, along it
    at the preferred distance; and a toy fish turning toward it settles along the glass."""
    tank = cylinder()
    pref = 1.0
    lp = np.array([[0.0, R - 1.9 * L, 0.0], [0.0, R - 0.3 * L, 0.0], [0.0, R - L, 0.0]])
    lf = np.array([[1.0, 0.0, 0.0]] * 3)
    d, w = habitat.wall_following(tank, lp, lf, ones(3, L), ones(3, pref), ones(3), ones(3, 0.1))
    assert np.all(w == 1.0)
    assert d[0, 1] > 0.5 and d[1, 1] < -0.5 and abs(d[2, 1]) < 1e-9 and d[2, 0] > 0.99
    far = habitat.wall_following(tank, np.zeros((1, 3)), lf[:1], ones(1, L), ones(1, pref),
                                 ones(1), ones(1, 0.05))[1]
    assert far[0] == 0.0  # out of range
    p, f = lp[:1].copy(), habitat._unit(np.array([[1.0, 0.3, 0.0]]))
    for _ in range(1200):
        d, w = habitat.wall_following(tank, p, f, ones(1, L), ones(1, pref), ones(1),
                                      ones(1, 0.1))
        f = habitat._unit(f + np.minimum(w, 1)[:, None] * (d - f) * 4.0 / 60)
        p = p + 0.05 / 60 * f
    r = math.hypot(p[0, 0], p[0, 1])
    assert R - r == pytest.approx(pref * L, abs=0.15 * L)
    assert abs(float(p[0, :2] @ f[0, :2])) / r < 0.1  # along the glass, not into it


def test_wall_following_keeps_simulated_fish_near_the_round_wall():
    """Eight zebrafish for 60 s in a cylinder 14 BL across: wall-following at 2 BL keeps
    them near that distance from the round glass (median within 1 BL of it, and over a
    BL nearer than with it off), most of the time within 3 BL (far more than off)."""
    tank = cylinder(radius=0.25, height=0.15)
    # a fixed zebrafish preset (the shipped one as fitted before round arenas), so that
    # the check does not move with the shipped fit
    p = load_preset(Path(__file__).parent / "data" / "zebrafish_before_round_arenas.json"
                    ).replace("habitat", wall_weight=2.0, wall_brake=0.8)
    cfg = SimConfig(tank=tank, fps=10, n_frames=601, seed=3)
    out = {}
    for wd in (0.0, 2.0):
        res = simulate([p.replace("habitat", wall_distance=wd)] * 8, cfg)
        gap = (0.25 - np.hypot(res.position[..., 0], res.position[..., 1])) / res.body_length
        out[wd] = gap[100:]  # after the first 10 s
    assert abs(np.median(out[2.0]) - 2.0) < 1.0
    assert np.median(out[2.0]) < np.median(out[0.0]) - 1.0
    near = {k: float((v < 3.0).mean()) for k, v in out.items()}
    assert near[2.0] > 0.7 and near[2.0] > near[0.0] + 0.2


def test_glass_brake_at_the_round_glass_known_answer():
    tank = cylinder()
    gap = 0.03
    lp = np.array([[R - L / 2 - gap, 0.0, 0.0], [R - L / 2 - gap, 0.0, 0.0],
                   [R - L / 2 - gap, 0.0, 0.0]])
    lf = habitat._unit(np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]))
    lim = habitat.glass_speed_limit(tank, lp, lf, ones(3, L), ones(3, 0.25))
    np.testing.assert_allclose(lim[:2], [gap / 0.25, gap / 0.25 / math.sqrt(0.5)])
    assert lim[2] == np.inf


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
    tank = fit.tank_for(rec, 0.07)
    assert tank.round and tank.radius == pytest.approx(0.25)
    box = tracks.load_tracks(csv, body_length_m=0.035, arena=(0.2, -0.4, 0.8, 0.2))
    assert box.round_arena() is None and fit.tank_for(box).shape == "box"
    assert not fit.tank_for(tracks.load_tracks(csv, body_length_m=0.035)).round  # bbox


@pytest.mark.parametrize("name, radius_bl, holds", [
    ("test_trajectories_idtrackerai_with_border.npy", 6.9, False),
    ("trajectories_with_points.npy", 28.4, True)])
def test_the_trajectorytools_arenas_are_round_and_fitted_in_a_cylinder_if_they_hold_the_fish(
        name, radius_bl, holds, tmp_path):
    """Both recordings' border polygons (11 and 16 points) are circles to 1%. The 15-fish
    recording's tracks lie inside theirs: the fit simulates it in a cylinder of that
    radius. The 8-fish recording's do not (a third of its samples lie over 0.5 BL
    outside, up to 2.7 BL): that border is not the water's edge, and the fit keeps the
    box around it."""
    from tests.recordings import recording

    rec = tracks.load_tracks(recording(name, tmp_path), body_length_m=L)
    cx, cy, r = rec.round_arena()
    assert r == pytest.approx(radius_bl, rel=0.01) and math.hypot(cx, cy) < 0.02 * r
    tank = fit.tank_for(rec, 2 * L)
    assert tank.round == holds and (fit.round_arena(rec) is not None) == holds
    if holds:
        assert tank.radius == pytest.approx(r * L)
    else:
        np.testing.assert_allclose(tank.size[:2], rec.arena_size_m())
