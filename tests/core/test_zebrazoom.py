"""ZebraZoom results as tracks (core/zebrazoom.py): bouts on their frames, rest held
between them, units from configUsed.json, the well as the arena, bad files in one line,
and the zebrazoom wheel's example larvae."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lifefish_addon import cli
from lifefish_addon.core import tracks, zebrazoom
from tests.recordings import LARVA_M, zebrazoom_example


def bout(start, xs, ys):
    return {"BoutStart": start, "BoutEnd": start + len(xs) - 1, "HeadX": list(xs),
            "HeadY": list(ys)}


def write_results(folder, wells, fps=100, pixel_mm=0.1, size=(150, 2000)):
    folder.mkdir(parents=True, exist_ok=True)
    d = {"wellPoissMouv": [[w] for w in wells], "firstFrame": 1,
         "wellPositions": [{"topLeftX": 0, "topLeftY": 0, "lengthX": size[0],
                            "lengthY": size[1]} for _ in wells]}
    path = folder / "results_x.txt"
    path.write_text(json.dumps(d))
    if fps is not None:
        (folder / "configUsed.json").write_text(json.dumps(
            {"videoFPS": fps, "videoPixelSize": pixel_mm}))
    return path


def two_larvae(folder, **kw):
    n = 400  # frames, 4 s at 100 fps
    a = [bout(1, np.linspace(50, 60, 20), np.full(20, 500.0)),
         bout(200, np.linspace(60, 70, 30), np.full(30, 500.0)),
         bout(n - 20, np.linspace(70, 75, 21), np.full(21, 500.0))]
    b = [bout(1, np.full(n, 100.0), np.linspace(100, 900, n))]
    return write_results(folder, [a, b], **kw)


def test_bouts_are_placed_on_their_frames_and_the_larva_rests_between_them(tmp_path):
    rec = tracks.load_tracks(two_larvae(tmp_path), body_length_m=LARVA_M)
    assert rec.fps == 100.0
    bl_px = LARVA_M * 1000 / 0.1  # 40 pixels per body length
    assert rec.unit_per_bl == pytest.approx(bl_px)
    x = rec.position[:, 0, 0] * bl_px
    assert np.ptp(x[20:199]) == pytest.approx(0.0, abs=1e-9)  # held where bout 1 ended
    assert x[199] - x[0] == pytest.approx(10.0)
    assert np.all(np.diff(x[199:229]) > 0)  # moving in bout 2
    assert np.isfinite(rec.position).all()
    # the well (150 x 2000 px) is the arena, centred: 3.75 x 50 BL
    assert np.ptp(rec.arena, axis=0) == pytest.approx([150 / bl_px, 2000 / bl_px])


def test_after_the_last_bout_the_track_is_unknown(tmp_path):
    a = [bout(1, np.linspace(50, 60, 300), np.full(300, 500.0))]
    b = [bout(1, np.full(500, 100.0), np.linspace(100, 900, 500))]
    rec = tracks.load_tracks(write_results(tmp_path, [a, b]), body_length_m=LARVA_M)
    assert rec.position.shape[:2] == (500, 2)
    assert np.isnan(rec.position[300:, 0]).all() and np.isfinite(rec.position[:300, 0]).all()


@pytest.mark.parametrize("change, match", [
    (lambda d: d.update(wellPoissMouv=[]), "list of wells"),
    (lambda d: d.update(wellPoissMouv=[[[{"BoutStart": 1}]]]), "needs BoutStart"),
    (lambda d: d["wellPoissMouv"][0][0][0].update(HeadX=[1.0], HeadY=[2.0]), "one per frame"),
])
def test_bad_results_are_refused_in_one_line(tmp_path, change, match):
    path = two_larvae(tmp_path)
    d = json.loads(path.read_text())
    change(d)
    path.write_text(json.dumps(d))
    with pytest.raises(tracks.TrackError, match=match) as e:
        tracks.load_tracks(path, body_length_m=LARVA_M)
    assert "\n" not in str(e.value)


def test_without_its_config_the_frame_rate_and_units_must_be_given(tmp_path, capsys):
    path = two_larvae(tmp_path, fps=None)
    with pytest.raises(tracks.TrackError, match="give --fps"):
        tracks.load_tracks(path, body_length_m=LARVA_M)
    with pytest.raises(tracks.TrackError, match="give --body-length"):
        tracks.load_tracks(path, body_length_m=LARVA_M, fps=100.0)
    rec = tracks.load_tracks(path, body_length_m=LARVA_M, fps=50.0, body_length=40.0)
    assert rec.fps == 50.0 and rec.unit_per_bl == 40.0
    assert cli.main(["analyze", str(path), "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--fps" in err


def test_a_text_file_without_bouts_is_not_taken_for_results(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("x,y\n1,2\n")
    assert not zebrazoom.is_results(path)
    with pytest.raises(tracks.TrackError, match="unknown format"):
        tracks.load_tracks(path, body_length_m=LARVA_M)


def test_the_wheels_example_larvae_read_as_bouts_and_rests(tmp_path):
    rec = tracks.load_tracks(zebrazoom_example("example1", tmp_path), body_length_m=LARVA_M)
    assert rec.fps == 100.0 and rec.position.shape[1] == 12
    step = np.linalg.norm(np.diff(rec.position, axis=0), axis=-1) * rec.fps  # BL/s
    moving = np.nanmean(step > 0.5)
    assert 0.05 < moving < 0.6  # bouts, then rests
    assert np.nanmax(step) < 100  # no tracking jumps of a body length a frame
    assert rec.duration_s > 10
