"""Fitting presets to recordings (core/fit.py): the speed labels, bouts and chain of
stage 1, the start rules and corrections, round arenas, and a cost that does not grow
with the recording (a window sample, a fixed simulation per round, Ctrl-C).

Fits are judged by what they reach (tests/judge.py), never by their parameters' values.
The fits of whole recordings are validations: tests/validation/test_fit_recordings.py
and test_half_split.py.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lifefish_addon.core import analysis, fit, tracks
from lifefish_addon.core.params import load_preset
from tests.recordings import LARGE, SMALL, recording

BLM = 0.035
ROOT = Path(__file__).resolve().parents[2]
FPS = 25.0
BL = 0.035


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


@pytest.fixture(scope="module")
def large(tmp_path_factory):
    path = recording(LARGE, tmp_path_factory.mktemp("rec"))
    return path, tracks.load_tracks(path, body_length_m=BLM)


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


def test_a_fish_off_the_glass_brakes_as_late_as_the_recording_shows(large, tmp_path):
    """H4 of fish that keep off the glass is read off the recording: the low percentile
    of its times to contact, shorter than the base's 0.8 s for the 15 fish. Too few
    samples closing on the glass keep the base's; a wall-follower keeps its brake."""
    _, rec = large
    base = load_preset("sapphire_devil")
    p = fit.direct_estimate(rec, base)
    ttc = analysis.closing_times(
        analysis.border_distance(rec.position[..., :2], rec.arena), rec.fps)
    assert p.habitat.wall_distance == 0.0 and ttc.size >= fit.MIN_CLOSING
    assert 0.0 < p.habitat.wall_brake < base.habitat.wall_brake
    assert np.mean(ttc < p.habitat.wall_brake) == pytest.approx(fit.GLASS_BRAKE_PCT / 100,
                                                                abs=0.002)
    brief = rec.window(0.0, 0.2)
    assert fit.direct_estimate(brief, base).habitat.wall_brake == base.habitat.wall_brake
    small = tracks.load_tracks(recording(SMALL, tmp_path), body_length_m=BLM)
    assert fit.direct_estimate(small, base).habitat.wall_brake == base.habitat.wall_brake


def test_the_beat_starts_where_the_bursts_come_regularly(large, tmp_path):
    """The beat's start rule: the 15 fish burst on a loose beat (bursts' CV under
    BEAT_CV): nearly every decision accelerates, on an interval of the burst rate, with
    the bursts' own rhythm, a coast (R4) of the recording's, the R3 estimate's impulse,
    a turn lead and settle and a burst variety; in open water the counter-steer stays
    whole (T4). The 8 fish's first half beats along the glass: the lead only stops a
    steer. Their second half bursts at random (CV 1.0): off, the chain as counted, the
    counter-steer whole. A beating preset is fitted on the burst's shape too."""
    _, rec = large
    base = load_preset("sapphire_devil")
    plain = fit.direct_estimate(rec, base)
    m = analysis.topview_metrics(rec.position, rec.fps, rec.arena)
    assert m["burst_interval_cv"] < fit.BEAT_CV
    with pytest.MonkeyPatch.context() as mp:  # the same estimate without the beat
        mp.setattr(fit, "BEAT_CV", 0.0)
        counted = fit.direct_estimate(rec, base)
    p = plain
    assert fit.beats(p) and not fit.beats(counted)
    assert p.selection.interval_cv == pytest.approx(m["burst_interval_cv"], rel=0.1)
    assert [r[0] for r in p.selection.free_matrix] == [fit.BEAT_ACCELERATE] * 4
    np.testing.assert_allclose(np.sum(p.selection.free_matrix, axis=1), 1.0)
    assert p.selection.decision_interval == pytest.approx(
        fit.BEAT_ACCELERATE / m["burst_rate"], rel=0.2)
    assert p.accelerate.coast_time == pytest.approx(m["burst_coast_time"], rel=0.2)
    a, c = p.accelerate, counted.accelerate
    assert a.force * a.pulse_time == pytest.approx(c.force * c.pulse_time)
    assert 0 < a.turn_lead < a.pulse_time and a.turn_settle > 0 and a.force_cv > 0
    assert p.senses.counter_steer == counted.senses.counter_steer == 1.0  # open water
    small = tracks.load_tracks(recording(SMALL, tmp_path), body_length_m=BLM)
    early = fit.direct_estimate(small.window(0.0, small.duration_s / 2), base)
    assert fit.beats(early) and early.habitat.wall_distance > 0  # a beating wall-follower
    assert early.senses.counter_steer == fit.BEAT_COUNTER_STEER == 0.0
    late = small.window(small.duration_s / 2, small.duration_s)
    assert analysis.topview_metrics(late.position, late.fps, late.arena)[
        "burst_interval_cv"] > fit.BEAT_CV
    q = fit.direct_estimate(late, base)
    assert not fit.beats(q) and q.accelerate.coast_time == 0.0
    assert q.senses.counter_steer == 1.0
    assert q.selection.free_matrix[0][0] != fit.BEAT_ACCELERATE
    beat_stats = {s for _, _, s, _ in fit.BEAT_CORRECTIONS}
    assert set(fit.BEAT_TOLERANCES) <= beat_stats


def test_the_turn_variety_stays_within_its_bound(large):
    """No fitted burst pushes more sideways than forward: a beating fit starts its turn
    variety at MAX_TURN_VARIETY at most, whatever the base's; a turn rate far below its
    target moves a narrower variety up, but one at the bound no further, and the next
    line out (the decision interval on the burst rate) takes the round."""
    _, rec = large
    p = fit.direct_estimate(rec, load_preset("sapphire_devil").replace("accelerate",
                                                                       a_phi=80.0))
    assert fit.beats(p) and p.accelerate.a_phi == fit.MAX_TURN_VARIETY
    target = {k: 1.0 for k in fit.STATS + tuple(fit.BEAT_TOLERANCES)}
    now = dict(target, turn_rate_median=0.3, burst_rate=0.8)
    q = fit.correct(p, [(p, now)], target, corrections=fit.BEAT_CORRECTIONS)
    assert q.accelerate.a_phi == p.accelerate.a_phi
    assert q.selection.decision_interval != p.selection.decision_interval
    narrow = p.replace("accelerate", a_phi=20.0)
    r = fit.correct(narrow, [(narrow, now)], target, corrections=fit.BEAT_CORRECTIONS)
    assert 20.0 < r.accelerate.a_phi <= fit.MAX_TURN_VARIETY


def test_a_line_whose_last_move_changed_nothing_hands_over():
    """The burst rate is furthest out and the decision interval its line; once a move
    of the interval leaves the burst rate exactly as it was (below what the simulation
    resolves), the next line out, the glide's area on the turn rate, takes the round."""
    p = load_preset("p4")
    target = {k: 1.0 for k in fit.STATS}
    now = dict(target, burst_rate=0.3, turn_rate_median=1.5, contained_share=0.0)
    q = fit.correct(p, [(p, now)], target)
    assert q.selection.decision_interval != p.selection.decision_interval
    assert q.glide.area_w == p.glide.area_w
    r = fit.correct(q, [(p, now), (q, dict(now))], target)
    assert r.selection.decision_interval == q.selection.decision_interval
    assert r.glide.area_w != q.glide.area_w
    moved = dict(now, burst_rate=0.35)  # a move that did change it keeps the line
    assert fit.correct(q, [(p, now), (q, moved)], target).selection.decision_interval != (
        q.selection.decision_interval)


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


def walk(seconds: float, n_fish: int = 1, seed: int = 0) -> np.ndarray:
    """A smooth random walk (T, N, 2) in metres inside a 0.6 m box, at FPS."""
    rng = np.random.default_rng(seed)
    n_t = int(seconds * FPS) + 1
    heading = np.cumsum(rng.normal(0, 0.15, (n_t, n_fish)), axis=0)
    speed = 0.05 + 0.04 * np.abs(np.sin(np.arange(n_t) / 7.0))[:, None]
    step = np.stack([np.cos(heading), np.sin(heading)], -1) * (speed / FPS)[..., None]
    pos = np.cumsum(step, axis=0)
    return 0.3 - np.abs((pos % 1.2) - 0.6)  # folded back into [-0.3, 0.3]


def walk_recording(seconds: float, n_fish: int = 1) -> tracks.Recording:
    """A recording of ``walk``, in body lengths, in its 0.6 m box."""
    pos = walk(seconds, n_fish) / BL
    arena = np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]) / BL
    return tracks.Recording(pos, FPS, arena, BL, BL, "walk")


def test_a_long_recording_is_read_from_evenly_spread_windows():
    rec = walk_recording(20 * 60)
    sample = fit.sample_windows(rec)
    width = max(int(fit.WINDOW_S * FPS), fit.WINDOW_SEGMENTS * analysis.WELCH_SEGMENT)
    count = int(fit.SAMPLE_S * FPS) // width
    assert sample.position.shape == (count * width + 2 * (count - 1), 1, 2)
    gaps = np.flatnonzero(np.isnan(sample.position[:, 0, 0]))
    ends = np.arange(1, count) * (width + 2) - 2  # two NaN frames after each window
    np.testing.assert_array_equal(gaps, np.sort(np.concatenate([ends, ends + 1])))
    # the first window is the recording's start, the last its end
    np.testing.assert_array_equal(sample.position[:width], rec.position[:width])
    np.testing.assert_array_equal(sample.position[-width:], rec.position[-width:])
    assert count * width / FPS <= fit.SAMPLE_S
    short = walk_recording(60)
    assert fit.sample_windows(short) is short
    # the statistics of the sample are those of the whole, within their tolerances
    whole = analysis.topview_metrics(rec.position, FPS, rec.arena)
    part = analysis.topview_metrics(sample.position, FPS, sample.arena)
    for k in ("speed_median", "speed_cv", "turn_rate_median", "spectrum_slope", "wall_share"):
        assert fit.mismatch(k, part[k], whole[k]) < 0.5, k


def test_each_round_simulates_the_same_however_long_the_recording(monkeypatch):
    """The simulation a round runs (fish, frames) is fixed: SIM_S seconds of the
    recording's fish count held within MIN_SIM_FISH..MAX_SIM_FISH."""
    seen = []

    class Stop(Exception):
        pass

    def spy(fish, config, **kw):
        seen.append((len(fish), config.n_frames))
        raise Stop

    monkeypatch.setattr(fit, "simulate", spy)
    p = load_preset("zebrafish")
    for seconds, n in ((20, 1), (20 * 60, 1), (30, 12), (5 * 60, 40)):
        with pytest.raises(Stop):
            fit.simulated_stats(p, walk_recording(seconds, n), seed=0)
    frames = int(fit.SIM_S * FPS) + 1
    assert seen == [(fit.MIN_SIM_FISH, frames), (fit.MIN_SIM_FISH, frames), (12, frames),
                    (fit.MAX_SIM_FISH, frames)]


def test_the_fit_ranks_a_statistic_past_its_aim_behind_one_inside_it():
    """Within its tolerance, a statistic past AIM of it ranks the round behind one
    inside the aim (a blind test sees what the tolerances allow), and ahead of any round
    with a statistic out of tolerance."""
    assert 0.0 < fit.AIM < 1.0
    _, tol = fit.TOLERANCES["speed_median"]
    target = {"speed_median": 2.0}

    def at(share: float) -> float:  # the fit's score at this share of the tolerance
        return fit.score({"speed_median": 2.0 * (1.0 + share * tol)}, target,
                         ("speed_median",))

    inside, past, out = at(0.8 * fit.AIM), at(1.2 * fit.AIM), at(1.2)
    assert fit.mismatch("speed_median", 2.0 * (1.0 + 1.2 * fit.AIM * tol), 2.0) < 1.0
    assert inside < 0.1 and inside + 0.3 < past < 1.0 <= out


def test_a_fit_that_finds_no_better_round_stops_after_stall_rounds(monkeypatch):
    """Rounds whose statistics never beat the first end the fit STALL rounds after it
    (the model cannot get closer), not after all ROUNDS; a new best restarts the count.
    (Each round's statistics differ a little, as noisy simulations do: a move that left
    them exactly as they were would hand its round over instead.)"""
    rec = walk_recording(20, 1)
    target = analysis.topview_metrics(rec.position, rec.fps, rec.arena)
    far = {k: 3.0 * v if v else 1.0 for k, v in target.items()} | {"contained_share": 0.0}
    calls = []

    def stats(params, rec, seed, **kw):
        calls.append(1)
        better = len(calls) == 10  # round 9 beats round 0 by one statistic
        out = {k: v * (1.0 + 1e-6 * len(calls)) for k, v in far.items()}
        if better:
            out["speed_median"] = target["speed_median"]
        return out

    monkeypatch.setattr(fit, "simulated_stats", stats)
    result = fit.refine(rec, load_preset("zebrafish"), rounds=200)
    assert len(result.rounds) == 10 + fit.STALL
    assert result.after["speed_median"] == target["speed_median"]


def test_a_line_that_led_the_fit_astray_rests_after_the_way_back(monkeypatch):
    """The burst rate is furthest out, but every move of its line (the decision
    interval) puts four more statistics out. After PATIENCE such rounds the fit goes
    back to the best, and the next statistic's line (the glide's area on the turn
    rate) takes the round from there: the interval rests until
    a new best. (The fit used to step the same way again at half the step, and loop.)"""
    rec = walk_recording(20, 1)
    target = analysis.topview_metrics(rec.position, rec.fps, rec.arena)
    seen: list = []

    def stats(params, rec, seed, **kw):
        seen.append(params)
        out = dict(target, burst_rate=3.0 * target["burst_rate"],
                   turn_rate_median=1.8 * target["turn_rate_median"], contained_share=0.0)
        if _value(params, "selection", "decision_interval") != _value(
                seen[0], "selection", "decision_interval"):
            for k in ("speed_median", "speed_cv", "turn_rate_p90", "wall_share"):
                out[k] = 5.0 * target[k] + 1.0
        return {k: v * (1.0 + 1e-6 * len(seen)) for k, v in out.items()}

    monkeypatch.setattr(fit, "simulated_stats", stats)
    monkeypatch.setattr(fit, "beats", lambda params: False)
    fit.refine(rec, load_preset("zebrafish"), rounds=fit.PATIENCE + 1)
    interval = [_value(p, "selection", "decision_interval") for p in seen]
    area = [_value(p, "glide", "area_w") for p in seen]
    assert len(seen) == fit.PATIENCE + 2
    assert all(x != interval[0] for x in interval[1:-1])  # the strayed rounds
    assert interval[-1] == interval[0] and area[-1] != area[0]  # back, another line


def _value(params, group: str, name: str) -> float:
    return float(getattr(getattr(params, group), name))


def _read_until(proc, stream, marker: bytes, timeout: float) -> bytes:
    """What the process wrote on ``stream`` until ``marker`` (or the timeout)."""
    os.set_blocking(stream.fileno(), False)
    got, end = b"", time.monotonic() + timeout
    while marker not in got and time.monotonic() < end and proc.poll() is None:
        chunk = stream.read()
        if chunk:
            got += chunk
        else:
            time.sleep(0.05)
    return got


def test_ctrl_c_ends_the_fit_with_one_line_and_no_preset(tmp_path):
    """A fit of a 20-minute recording shows its progress bar; SIGINT (Ctrl-C) then ends
    it with one line, exit status 130 and no preset (nor a partial one)."""
    npy, out = tmp_path / "long.npy", tmp_path / "fitted.json"
    np.save(npy, walk(20 * 60))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "lifefish_addon", "fit", str(npy), "--out", str(out),
         "--fps", str(FPS), "--body-length", str(BL), "--body-length-m", str(BL)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        # as from a terminal: a job started in the background inherits SIGINT ignored,
        # and Python then leaves it ignored (no KeyboardInterrupt to test)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        err = _read_until(proc, proc.stderr, b"fit [", timeout=240)
        assert b"fit [" in err, err
        proc.send_signal(signal.SIGINT)
        rest_out, rest_err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130
    text = (err + rest_err).decode()
    lines = [ln for ln in text.replace("\r", "\n").splitlines() if ln.strip()]
    assert lines[-1] == f"lifefish: fit cancelled: {out} not written"
    assert not [ln for ln in lines if not ln.startswith("fit [")][:-1], text
    assert "Traceback" not in text and not rest_out.strip()
    assert not out.exists() and not Path(f"{out}.part").exists()


def test_the_jitter_starts_from_the_slowest_turns():
    """J1's start rule: the sd whose half-normal |rate| has the recording's 10th
    percentile; off where a tenth of the samples or more swim dead straight."""
    turn = np.abs(np.random.default_rng(0).normal(0.0, 0.3, 20000))
    d = {"actuator": {}}
    fit._jitter_estimate(d, turn)
    assert abs(d["actuator"]["turn_jitter"] / 0.3 - 1.0) < 0.05
    fit._jitter_estimate(d, np.concatenate([np.zeros(300), turn[:1000]]))
    assert d["actuator"]["turn_jitter"] == 0.0
    assert ("actuator", "turn_jitter", "turn_rate_p10", +1) in fit.CORRECTIONS
    # the sharpest turns (the blind test's giveaway) by the inertia: a larger body
    # radius turns more slowly
    assert ("accelerate", "body_radius", "turn_rate_p90", -1) in fit.CORRECTIONS


def test_bout_and_rest_starts_where_the_recording_rests():
    """B1's start rule: on where more than REST_ON of the samples are at rest, with
    the moving samples' 10th percentile as the rest speed; off otherwise."""
    moving = np.random.default_rng(1).uniform(1.0, 3.0, 1000)  # BL/s
    d = {"glide": {}}
    fit._rest_estimate(d, np.concatenate([np.zeros(1000), moving]), 0.004)
    assert d["glide"]["rest_speed"] == pytest.approx(0.004 * np.percentile(moving, 10))
    fit._rest_estimate(d, np.concatenate([np.zeros(100), moving]), 0.004)
    assert d["glide"]["rest_speed"] == 0.0
    assert ("glide", "rest_speed", "rest_share", +1) in fit.CORRECTIONS
    assert fit.mismatch("rest_share", 0.5, 0.7) == pytest.approx(2.0)
