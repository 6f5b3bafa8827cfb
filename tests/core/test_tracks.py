"""Reading recordings (core/tracks.py): bad files refused in one line, gaps, columns,
the arena, the trajectorytools recordings, and analyze, compare and fit on bad input."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from lifefish_addon import cli
from lifefish_addon.core import analysis, tracks
from tests.recordings import LARGE, PLAIN, SMALL, recording

BLM = 0.035


def write_csv(path, rows, header="track,frame,x,y"):
    path.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return path


def line_rows(n=100, track="a", start=0, speed=1.0, fps=25.0, skip=()):
    return [(track, start + i, speed * i / fps, 0.5) for i in range(n) if i not in skip]


def save_object_npy(path, obj):
    arr = np.empty((), dtype=object)
    arr[()] = obj
    np.save(path, arr, allow_pickle=True)
    return path


def run_cli(argv, capsys):
    code = cli.main(argv)
    err = capsys.readouterr().err.strip()
    return code, err


# ------------------------------------------------------------------------ bad files
@pytest.mark.parametrize("rows,header,match", [
    ([("a", 0, 1.0)], "track,frame,x", "missing column"),
    ([("a", 0, "fast", 1.0)], "track,frame,x,y", "not a number"),
    ([("a", 0, 1.0, 1.0), ("a", 0, 2.0, 1.0)], "track,frame,x,y", "duplicate rows"),
    ([("a", i, 0.01 * i, 0) for i in range(40)], "track,frame,x,y", "at least 2 s"),
    ([("a", 0.5, 1.0, 1.0)] * 1, "track,frame,x,y", "whole numbers"),
])
def test_bad_csv_is_one_line_and_exit_2(tmp_path, capsys, rows, header, match):
    path = write_csv(tmp_path / "bad.csv", rows, header)
    with pytest.raises(tracks.TrackError, match=match):
        tracks.load_tracks(path, body_length_m=BLM, fps=25.0)
    out = tmp_path / "out"
    code, err = run_cli(["analyze", str(path), "--out", str(out), "--fps", "25"], capsys)
    assert code == 2 and match in err and "\n" not in err
    assert not out.exists()  # nothing changed


def test_fps_must_be_positive(tmp_path, capsys):
    path = write_csv(tmp_path / "ok.csv", line_rows())
    for fps in (0.0, -5.0):
        with pytest.raises(tracks.TrackError, match="positive"):
            tracks.load_tracks(path, body_length_m=BLM, fps=fps)
    with pytest.raises(tracks.TrackError, match="give --fps"):
        tracks.load_tracks(path, body_length_m=BLM)
    npy = save_object_npy(tmp_path / "zero.npy", {"trajectories": np.zeros((100, 1, 2)),
                                                  "frames_per_second": 0,
                                                  "body_length": 10.0})
    code, err = run_cli(["fit", str(npy), "--out", str(tmp_path / "p.json")], capsys)
    assert code == 2 and "must be a positive number" in err
    assert not (tmp_path / "p.json").exists()


class _Evil:
    def __reduce__(self):
        import os
        return (os.system, ("touch PWNED",))


@pytest.mark.parametrize("content,match", [
    ([1, 2, 3], "not the dict"),
    # a set: refused when rebuilt (numpy 2 pickles it without a global) or as the
    # builtins.set global (numpy 1.x, protocol 3)
    ({"trajectories": np.zeros((9, 1, 2)), "bad": {1, 2}}, "not plain data|not allowed"),
    ({"trajectories": np.zeros((9, 1, 2)), "bad": np.array([None], dtype=object)},
     "not plain data"),
    ({"positions": np.zeros((9, 1, 2))}, "no 'trajectories'"),
    ({"trajectories": np.zeros((9, 2))}, "shaped"),
])
def test_wrong_unpickled_content_is_refused(tmp_path, content, match):
    path = save_object_npy(tmp_path / "x.npy", content)
    with pytest.raises(tracks.TrackError, match=match):
        tracks.load_tracks(path, body_length_m=BLM, fps=30.0)


def test_a_pickle_that_would_run_code_is_refused_unexecuted(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = save_object_npy(tmp_path / "evil.npy", {"trajectories": _Evil()})
    with pytest.raises(tracks.TrackError, match="not allowed"):
        tracks.read_npy(path)
    assert not (tmp_path / "PWNED").exists()
    raw = tmp_path / "raw.npy"
    header = open(path, "rb").read(128)
    raw.write_bytes(header[:128] + pickle.dumps(_Evil()))
    with pytest.raises(tracks.TrackError):
        tracks.read_npy(raw)
    assert not (tmp_path / "PWNED").exists()


def test_not_a_npy_and_unknown_suffix(tmp_path):
    bad = tmp_path / "x.npy"
    bad.write_bytes(b"hello world")
    with pytest.raises(tracks.TrackError, match="not a .npy"):
        tracks.load_tracks(bad, body_length_m=BLM)
    other = tmp_path / "x.txt"
    other.write_text("track,frame,x,y\n")
    with pytest.raises(tracks.TrackError, match="unknown format"):
        tracks.load_tracks(other, body_length_m=BLM)


# ----------------------------------------------------------------------------- gaps
def test_short_gaps_are_interpolated_long_ones_split(tmp_path):
    fps = 25.0
    short = set(range(20, 26))  # 6 frames = 0.24 s
    long = set(range(60, 67))  # 7 frames = 0.28 s
    rows = line_rows(120, skip=short | long, fps=fps)
    rec = tracks.load_tracks(write_csv(tmp_path / "g.csv", rows), body_length_m=BLM,
                             fps=fps, body_length=0.1)
    x = rec.position[:, 0, 0] * 0.1  # metres, shifted by the arena's centre
    np.testing.assert_allclose(x[19:27] - x[0], np.arange(19, 27) / fps, atol=1e-12)
    assert np.all(np.isnan(rec.position[60:67, 0])) and np.isfinite(x[59]) and np.isfinite(x[67])
    speed = analysis.topview_kinematics(rec.position, fps)["speed"][:, 0]
    assert np.all(np.isnan(speed[59:68]))  # nothing bridges the long gap
    np.testing.assert_allclose(speed[1:59], 10.0)  # 1 m/s at 0.1 m per BL


def test_leading_and_trailing_gaps_stay_missing():
    pos = np.arange(20.0)[:, None, None] * np.ones((1, 1, 2))
    pos[:3] = np.nan
    pos[-2:] = np.nan
    pos[8:10, 0, 1] = np.nan  # one coordinate missing is a missing sample
    out = tracks.fill_gaps(pos, fps=10.0)
    assert np.isnan(out[:3]).all() and np.isnan(out[-2:]).all()
    np.testing.assert_allclose(out[8:10, 0, 0], [8.0, 9.0])


def test_time_column_several_tracks_and_3d(tmp_path):
    rows = [(t, i / 10.0, 0.01 * i * (k + 1), 0.2, 0.05 * k) for k, t in enumerate("ab")
            for i in range(40)]
    path = write_csv(tmp_path / "t.csv", rows, "track,time,x,y,z")
    rec = tracks.load_tracks(path, body_length_m=0.02)
    assert rec.fps == pytest.approx(10.0) and rec.position.shape == (40, 2, 3)
    assert rec.unit_per_bl == 0.02  # a CSV without a body length is in metres
    speed = analysis.topview_kinematics(rec.position, rec.fps)["speed"]
    np.testing.assert_allclose(np.nanmedian(speed, axis=0), [5.0, 10.0])


def test_arena_flag_overrides_the_bounding_box(tmp_path):
    path = write_csv(tmp_path / "a.csv", line_rows())
    box = tracks.load_tracks(path, body_length_m=BLM, fps=25, body_length=0.5)
    # the tracks' bounding box grown by half a body each side (EDGE_BL)
    assert np.ptp(box.arena[:, 0]) == pytest.approx(99 / 25 / 0.5 + 2 * tracks.EDGE_BL)
    flag = tracks.load_tracks(path, body_length_m=BLM, fps=25, body_length=0.5,
                              arena=(-1, -1, 9, 3))
    np.testing.assert_allclose(np.ptp(flag.arena, axis=0), [20.0, 8.0])
    np.testing.assert_allclose(flag.arena_size_m(), [20 * BLM, 8 * BLM])
    with pytest.raises(tracks.TrackError, match="X0 < X1"):
        tracks.load_tracks(path, body_length_m=BLM, fps=25, arena=(1, 0, 0, 1))


# ------------------------------------------------------------------ real recordings
def test_trajectorytools_recordings_are_read(tmp_path):
    small = tracks.load_tracks(recording(SMALL, tmp_path), body_length_m=BLM)
    assert small.position.shape == (508, 8, 2) and small.fps == 28.0
    # the file's border (a circle about 14 BL across) does not hold the tracks: the arena
    # is the box they fill, grown by half a body
    assert small.unit_per_bl == 58.0 and small.arena.shape == (4, 2)
    assert 14 < np.ptp(small.arena[:, 0]) < 15 and 11 < np.ptp(small.arena[:, 1]) < 12
    large = tracks.load_tracks(recording(LARGE, tmp_path), body_length_m=BLM)
    assert large.position.shape == (1000, 15, 2) and large.fps == 32.0
    m = analysis.topview_metrics(large.position, large.fps, large.arena)
    # the figures issue 12 quotes for this recording
    assert m["speed_cv"] == pytest.approx(0.55, abs=0.01)
    assert m["accel_kurtosis"] == pytest.approx(8.0, abs=0.1)
    assert m["spectrum_slope"] == pytest.approx(-3.6, abs=0.05)
    assert large.arena.shape == (16, 2) and m["wall_share"] < 0.01  # its own border
    assert analysis.topview_metrics(small.position, small.fps,
                                    small.arena)["wall_share"] > 0.25
    with pytest.raises(tracks.TrackError, match="give --fps"):
        tracks.load_tracks(recording(PLAIN, tmp_path), body_length_m=BLM)
    plain = tracks.load_tracks(tmp_path / PLAIN, body_length_m=BLM, fps=30, body_length=1)
    assert plain.position.shape == (300, 100, 2)


def test_cli_errors_for_recordings_are_one_line(tmp_path, capsys):
    ok = write_csv(tmp_path / "ok.csv", line_rows(120))
    code, err = run_cli(["compare", str(ok), "--out", str(tmp_path / "c")], capsys)
    assert code == 2 and "at least two" in err
    code, err = run_cli(["compare", str(ok), str(tmp_path / "none.csv"), "--fps", "25",
                         "--out", str(tmp_path / "c")], capsys)
    assert code == 2 and "no such file" in err and not (tmp_path / "c").exists()
    code, err = run_cli(["fit", str(ok), "--fps", "25", "--out",
                         str(tmp_path / "missing" / "p.json")], capsys)
    assert code == 2 and "does not exist" in err and "\n" not in err
    code, err = run_cli(["analyze", str(ok), "--arena", "1,2,3", "--out", str(tmp_path)],
                        capsys)
    assert code == 2 and "--arena" in err


def test_analyze_a_recording_without_matplotlib(tmp_path, capsys, monkeypatch):
    import sys

    ok = write_csv(tmp_path / "ok.csv", line_rows(120))
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    code, err = run_cli(["analyze", str(ok), "--fps", "25", "--out", str(tmp_path / "a")],
                        capsys)
    # as for a simulation: the numbers are written, a note says the figures were skipped
    assert code == 0 and "figures skipped" in err and "pip install matplotlib" in err
    assert not list((tmp_path / "a").glob("*.png"))
    m = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert m["source"] == "recording" and m["topview"]["speed_median"] > 0


def test_a_border_the_fish_cross_is_not_the_arena(tmp_path):
    """A file's border is the arena where it holds the tracks (99% within 0.5 BL of its
    inside); a border the fish swim across is replaced by the water the tracks show,
    their bounding box grown by half a body, so the recording's wall statistics and the
    fit's tank read the same glass."""
    xy = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]])
    square = np.array([[-1.0, -1.0], [5.0, -1.0], [5.0, 3.0], [-1.0, 3.0]])
    assert tracks.inside(xy + 0.5, square).all() and not tracks.inside(xy * 3, square)[1:].any()
    assert tracks.holds(square, xy) and tracks.holds(square, xy * 1.1)  # 0.4 BL out
    assert not tracks.holds(square, xy * 2.0)
    ring = analysis.circle_polygon(0.0, 0.0, 3.0)
    assert tracks.inside(np.array([[0.0, 0.0], [2.9, 0.0]]), ring).all()
    assert not tracks.inside(np.array([[3.1, 0.0], [0.0, -3.1]]), ring).any()
    pos = np.zeros((3, 1, 2))
    pos[:, 0] = [[0.0, 0.0], [4.0, 2.0], [8.0, 0.0]]  # two of three beyond the square
    kept = tracks._arena_polygon(None, square, pos[:2], 1.0)
    np.testing.assert_allclose(kept, square)
    grown = tracks._arena_polygon(None, square, pos, 2.0)  # 2 file units per BL
    np.testing.assert_allclose(grown.min(axis=0), [-1.0, -1.0])
    np.testing.assert_allclose(grown.max(axis=0), [9.0, 3.0])


def test_a_tracking_jump_is_blanked_and_a_burst_is_not():
    """blank_jumps: a step 25 times both its neighbours' (lost a frame, caught it up)
    becomes a break, both its ends NaN; a burst that rises over frames, a resting fish's
    one-step flicker (below the 99th percentile) and a tracker that held a resting fish
    (a zero step beside it) stay as they are."""
    n_t = 200
    x = np.cumsum(np.full((n_t, 3), 0.02), axis=0)  # three fish, 0.02 a frame
    x[120:, 0] += 0.5  # fish 0: one step of 0.52 between steps of 0.02
    burst = np.cumsum(np.linspace(0.02, 0.2, 10))  # fish 1: a burst over 10 frames
    x[60:, 1] += np.concatenate([burst, np.full(n_t - 70, burst[-1])])
    x[:100, 2] = 0.0  # fish 2 held at rest, then moves off with one long step
    x[100:, 2] = 0.5 + 0.02 * np.arange(n_t - 100)
    pos = np.stack([x, np.zeros_like(x)], axis=-1)
    out, count = tracks.blank_jumps(pos)
    assert count == 1
    assert np.isnan(out[119:121, 0]).all()
    assert np.isfinite(np.delete(out[:, 0], [119, 120], axis=0)).all()
    np.testing.assert_array_equal(out[:, 1:], pos[:, 1:])
    assert tracks.blank_jumps(pos[:2])[1] == 0  # too short to judge


def test_the_8_fish_recordings_tracking_jump_is_blanked_on_loading(tmp_path, capsys):
    """The 8 zebrafish's fish 7 at 8.75 s (14.7, 1.9, then 49.2 and 2.3 BL/s): the one
    jump in the trajectorytools recordings, which ``fit`` reports; the 15 fish have
    none."""
    from lifefish_addon import cli
    from tests.recordings import LARGE, SMALL, recording

    path = recording(SMALL, tmp_path)
    small = tracks.load_tracks(path, body_length_m=0.035)
    assert small.jumps == 1 and small.window(0.0, 9.0).jumps == 1
    assert np.isnan(small.position[245:247, 7]).all()
    assert tracks.load_tracks(recording(LARGE, tmp_path), body_length_m=0.035).jumps == 0
    assert cli.main(["fit", str(path), "--body-length-m", "0.035", "--rounds", "0",
                     "--out", str(tmp_path / "f.json")]) == 0
    assert "1 tracking jump(s) blanked" in capsys.readouterr().out
