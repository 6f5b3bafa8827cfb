"""Fitting presets to recordings (core/fit.py): stage-1 recovery, determinism, tolerances.

Fits are judged by what they reach (tests/judge.py), never by their parameters' values.
The fits of whole recordings are validations, marked slow (the full tier runs them).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lifefish_addon import cli
from lifefish_addon.core import analysis, fit, tracks
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.simulate import SimConfig, Tank, simulate
from tests.judge import SEEDS, missed, reached_by_most
from tests.recordings import LARGE, SMALL, recording
from tests.simulation import L

BLM = 0.035
# Within tolerance now (fit on the first half, simulated against the second half) with
# the fish kept off the walls; the tests marked xfail below record what is not. (The
# small recording's bursts are left out: its halves differ by 1.3 tolerances, 0.98
# against 0.67 per second, so the check below would skip them anyway.)
REACHABLE = {
    LARGE: ("speed_median", "speed_cv", "burst_rate", "spectrum_slope", "wall_share"),
    SMALL: ("speed_median", "speed_cv", "turn_rate_median", "spectrum_slope"),
}


def test_labels_of_a_known_speed_trace():
    fs = 50.0
    up = np.linspace(1.0, 3.0, 50)  # +2 BL/s^2
    flat = np.full(50, 3.0)
    slow = np.linspace(3.0, 2.0, 50)  # -1 BL/s^2
    fast = np.linspace(2.0, 0.0, 25)  # -4 BL/s^2
    speed = np.concatenate([up, flat, slow, fast])[:, None]
    labels = fit.label_speed(speed, fs)[:, 0]
    for (a, b), module in zip(((10, 40), (60, 90), (110, 140), (160, 170)),
                              (fit.ACCELERATE, fit.CRUISE, fit.GLIDE, fit.BRAKE)):
        assert np.all(labels[a:b] == module), (module, labels[a:b])


def test_bouts_interval_and_counts_known_answer():
    # one fish: accelerate 2 intervals, glide 1, accelerate 3; a gap; cruise 1, brake 1
    col = [0] * 8 + [1] * 4 + [0] * 12 + [-1] + [2] * 4 + [3] * 4
    labels = np.array(col, dtype=np.int8)[:, None]
    runs = fit.bouts(labels)
    assert runs == [[(0, 8), (1, 4), (0, 12)], [(2, 4), (3, 4)]]
    assert fit.decision_interval(runs, fs=16.0) == pytest.approx(0.25)
    counts = fit.transition_counts(runs, 4)
    expect = np.zeros((4, 4))
    expect[0, 0], expect[0, 1], expect[1, 0], expect[2, 3] = 1 + 2, 1, 1, 1
    np.testing.assert_array_equal(counts, expect)
    m = np.array(fit.matrix_from_counts(counts))
    np.testing.assert_allclose(m.sum(axis=1), 1.0)
    assert m[0, 0] == pytest.approx(3.5 / 6.0, abs=1e-4)


@pytest.mark.slow
def test_recovers_the_p4_transition_matrix():
    """P4 run in a tank too big for its walls to be seen; the modules it sampled at the
    output rate go through the fit's bout / interval / counting path. (The speed-trace
    labels alone agree with P4's modules on about half the samples: at max speed the
    accelerate module holds speed like cruise, and glide drag vanishes at low speed.)"""
    p4 = load_preset("p4")
    fps = 32
    cfg = SimConfig(tank=Tank(np.eye(4), np.full(3, 20.0)), fps=fps, n_frames=fps * 120 + 1,
                    seed=3)
    res = simulate([p4] * 20, cfg)
    assert res.transition_counts[1].sum() == 0  # free swimming only
    interval, counts = fit.estimate_chain(res.module.astype(np.int8), fps)
    assert interval == pytest.approx(p4.selection.decision_interval)
    got = np.array(fit.matrix_from_counts(counts, prior=0.0))
    assert np.abs(got - np.array(p4.selection.free_matrix)).max() <= 0.05


@pytest.fixture(scope="module")
def large(tmp_path_factory):
    path = recording(LARGE, tmp_path_factory.mktemp("rec"))
    return path, tracks.load_tracks(path, body_length_m=BLM)


@pytest.mark.slow
def test_fit_command_is_deterministic_and_its_preset_loads(large, tmp_path, capsys):
    path, _ = large
    outs = []
    for k in range(2):
        out = tmp_path / f"zf{k}.json"
        code = cli.main(["fit", str(path), "--out", str(out), "--seed", "4", "--rounds", "3",
                         "--name", "Zebrafish fit"])
        assert code == 0
        outs.append(out.read_bytes())
    captured = capsys.readouterr()
    assert "statistic" in captured.out and "before" in captured.out
    assert "fit [" in captured.err and "100%" in captured.err
    assert outs[0] == outs[1]
    fitted = load_preset(tmp_path / "zf0.json")
    assert fitted.name == "Zebrafish fit" and fitted.fin.body_length == BLM
    assert json.loads(outs[0])["selection"]["decision_interval"] > 0
    npz = tmp_path / "zf.npz"
    assert cli.main(["simulate", "--preset", str(tmp_path / "zf0.json"), "--seconds", "3",
                     "--out", str(npz)]) == 0
    other = tmp_path / "seed5.json"
    assert cli.main(["fit", str(path), "--out", str(other), "--seed", "5", "--rounds", "3",
                     "--name", "Zebrafish fit"]) == 0
    assert other.read_bytes() != outs[0]


@pytest.mark.slow
def test_fit_improves_on_the_direct_estimate(large):
    _, rec = large
    result = fit.fit(rec, load_preset("sapphire_devil"))
    assert fit.score(result.after, result.target) < fit.score(result.before, result.target)
    within = [k for k in fit.STATS
              if fit.mismatch(k, result.after[k], result.target[k]) <= 1.0]
    assert set(REACHABLE[LARGE]) <= set(within)
    assert result.after["contained_share"] <= fit.CONTAINED_LIMIT
    # burst and coast: with the thrust pulse the skewness of the recording the preset
    # is fitted to is reached (before it the fit stayed at -1.1 to -1.5), and the turn rate
    assert {"accel_skewness", "turn_rate_median"} <= set(within)
    assert result.params.accelerate.pulse_time > 0


def _halves(rec: tracks.Recording) -> dict:
    """Fit the first half with each of SEEDS, simulate each fitted preset (seed + 1)
    against the second half: the simulated statistics per seed, the second half's and
    the first half's own."""
    half = rec.duration_s / 2
    first, second = rec.window(0, half), rec.window(half, rec.duration_s)
    sims = [fit.simulated_stats(fit.fit(first, load_preset("sapphire_devil"), seed=s).params,
                                second, seed=s + 1) for s in SEEDS]
    return {"sims": sims,
            "ref": analysis.topview_metrics(second.position, second.fps, second.arena),
            "own": analysis.topview_metrics(first.position, first.fps, first.arena)}


def _within_mostly(h: dict, stat: str) -> bool:
    """Within tolerance of the second half for most of the seeds (two of three)."""
    return reached_by_most(h["sims"], h["ref"], stat)


# The half-split checks follow the fits' paths, whose statistics sit near their
# tolerances: numpy 1.26 and 2.4 differ in the last bits of sin/cos and take different
# paths. They are checked in the numpy-only run, whose numpy tools/run_tests.sh pins.
FIT_NUMPY = "2.4.6"


@pytest.fixture(scope="module")
def halves(tmp_path_factory):
    if np.__version__ != FIT_NUMPY:
        pytest.skip(f"the half-split fit is checked with numpy {FIT_NUMPY} (the numpy-only "
                    f"run), this is {np.__version__}")
    folder = tmp_path_factory.mktemp("halves")
    return {name: _halves(tracks.load_tracks(recording(name, folder), body_length_m=BLM))
            for name in (SMALL, LARGE)}


@pytest.mark.slow
@pytest.mark.parametrize("name", [SMALL, LARGE])
def test_fit_first_half_matches_second_half(halves, name):
    """Every reachable statistic within tolerance for two of the three seeds, wherever
    the recording's own two halves agree within it (the small recording's halves
    disagree on speed CV; at 9 s they are too short for a 256-sample Welch segment at
    28 fps). Nor are the fish held at the walls (most seeds under the limit)."""
    h = halves[name]
    checked = [k for k in REACHABLE[name] if fit.mismatch(k, h["own"][k], h["ref"][k]) <= 1.0]
    assert len(checked) >= 2
    assert not [k for k in checked if not _within_mostly(h, k)]
    held = [sim["contained_share"] <= fit.CONTAINED_LIMIT for sim in h["sims"]]
    assert sum(held) > len(held) / 2


@pytest.mark.slow
def test_fit_reaches_burst_and_coast_on_the_held_out_half(halves):
    """The fit turns the thrust pulse on (the first half's acceleration is positively
    skewed) and every seed's preset bursts and coasts on the second half (skewness > 0).
    Its value within tolerance of the second half's +1.96 is not held: it passes or fails
    by the CPU's SIMD path (AVX-512: two seeds of three within; AVX2: at most one), as the small
    arena's held-out wall time does; docs/REAL_FISH.md has the figures."""
    h = halves[LARGE]
    assert all(sim["accel_skewness"] > 0 for sim in h["sims"])


# Avoidance and the glass brake keep the fish off the walls, so the rotational drag is
# free to set the open-water turn rate.
@pytest.mark.slow
def test_fit_reaches_the_zebrafish_turn_rate_off_the_walls(halves):
    assert _within_mostly(halves[LARGE], "turn_rate_median")


def test_start_rules_turn_the_pulse_and_wall_following_on_where_the_recording_shows_them(
        large, tmp_path):
    """The 15-fish recording is positively skewed and keeps off the wall: pulse on,
    wall-following off. The small round arena is hugged: wall-following on."""
    _, rec = large
    base = load_preset("sapphire_devil")
    p = fit.direct_estimate(rec, base)
    assert p.accelerate.pulse_time >= fit.MIN_PULSE_S
    assert p.selection.decision_interval >= fit.pulse_span(p.accelerate.pulse_time,
                                                           p.actuator.ramp_time) - 1e-12
    assert p.habitat.wall_distance == 0.0
    small = tracks.load_tracks(recording(SMALL, tmp_path), body_length_m=BLM)
    q = fit.direct_estimate(small, base)
    assert q.habitat.wall_distance >= fit.MIN_WALL_BL
    assert q.habitat.wall_weight > 0 and q.habitat.wall_brake > 0
    late = small.window(small.duration_s / 2, small.duration_s)  # negatively skewed? then off
    r = fit.direct_estimate(late, base)
    skew = analysis.topview_metrics(late.position, late.fps, late.arena)["accel_skewness"]
    assert (r.accelerate.pulse_time > 0) == (skew > 0)


def test_pulse_correction_keeps_the_impulse_and_off_parameters_stay_off():
    """Only the skewness is out: the pulse moves and the force with it (F x P kept).
    Only the wall time is out and wall-following is off: the view range moves."""
    p = load_preset("p4").replace("accelerate", pulse_time=0.1, force=0.01).replace(
        "selection", decision_interval=0.5)
    target = {k: 1.0 for k in fit.STATS}
    now = dict(target, accel_skewness=0.0, contained_share=0.0)
    q = fit.correct(p, [(p, now)], target)
    assert q.accelerate.pulse_time < p.accelerate.pulse_time
    assert q.accelerate.force * q.accelerate.pulse_time == pytest.approx(0.01 * 0.1)
    walls = dict(target, wall_share=0.5, contained_share=0.0)
    w = fit.correct(p, [(p, walls)], target)
    assert w.habitat.wall_distance == 0.0 and w.habitat.wall_weight == p.habitat.wall_weight
    assert w.senses.view_range != p.senses.view_range


@pytest.mark.slow
def test_the_shipped_zebrafish_preset_moves_like_the_recording(large):
    """presets/zebrafish.json, simulated in the recording's arena, reaches all eight
    statistics of the recording, on most of three seeds (its parameters are data, so only
    the simulation's last bits vary from CPU to CPU)."""
    _, rec = large
    assert missed(load_preset("zebrafish"), rec, fit.STATS) == {}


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
