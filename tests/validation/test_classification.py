"""The blind test's classifications on the recordings (discriminate.py, issue 18): its
power against a random walk, the recording's halves near chance, and the command's
table end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lifefish_addon import cli, discriminate
from lifefish_addon.core import tracks, walk, windows
from tests.optional import require
from tests.recordings import LARGE, SMALL, recording

BLM = 0.035


@pytest.fixture(scope="module")
def large(tmp_path_factory):
    return tracks.load_tracks(recording(LARGE, tmp_path_factory.mktemp("rec")),
                              body_length_m=BLM)


@pytest.mark.slow
def test_power_a_random_walk_is_caught_and_real_halves_are_not(large):
    """On the 15-fish recording: a correlated random walk with the recording's speeds is
    caught above 0.9 balanced accuracy, raw and with the tracker's noise and gaps (noise
    alone does not pass the test); the recording's halves stay near chance."""
    require("sklearn", "scikit-learn")
    from lifefish_addon.core import observation

    real = discriminate.sample(large.position, large.fps, large.arena, 4.0, 1.0)
    n_t, n = large.position.shape[:2]
    rw = walk.random_walk(large.position, large.fps, large.arena, n, n_t,
                          np.random.default_rng(3))
    seen, _ = observation.observe(rw, large.position, large.fps, np.random.default_rng(4))
    for track in (rw, seen):
        got = discriminate.classify(real, discriminate.sample(track, large.fps, large.arena,
                                                              4.0, 1.0))
        assert got["balanced_accuracy"]["mean"] > 0.9, got["balanced_accuracy"]
    half = large.duration_s / 2
    for names in (windows.FEATURES,
                  tuple(f for f in windows.FEATURES if f not in windows.WALL_FEATURES)):
        a, b = (discriminate.sample(r.position, large.fps, large.arena, 4.0, 1.0, names)
                for r in (large.window(0, half), large.window(half, large.duration_s)))
        got = discriminate.classify(a, b, same_fish=True, names=names)
        assert got["balanced_accuracy"]["mean"] < 0.65, (len(names), got["balanced_accuracy"])


@pytest.mark.slow
def test_compare_discriminate_writes_the_table(tmp_path, capsys):
    """The command end to end on the 8-fish recording: LifeFish (zebrafish, simulated
    twice) judged on the second half, the two reference rows, raw and observed."""
    require("sklearn", "scikit-learn")
    path = recording(SMALL, tmp_path)
    rec = tracks.load_tracks(path, body_length_m=BLM)
    span = f"{rec.duration_s / 2:.3f},{rec.duration_s:.3f}"
    out = tmp_path / "blind"
    assert cli.main(["compare", str(path), "--discriminate", "--body-length-m", str(BLM),
                     "--span", span, "--repeats", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    result = json.loads((out / "blind.json").read_text())
    rows = [r["row"] for r in result["rows"]]
    assert rows == ["LifeFish (zebrafish)", discriminate.HALVES_ROW, discriminate.WALK_ROW]
    assert all(r in printed for r in rows) and (out / "blind.md").is_file()
    lifefish = result["rows"][0]  # two simulations (seeds 0 and 1), one row
    assert lifefish["runs"] == 2 and len(lifefish["raw"]["auc"]["runs"]) == 2
    assert "(2 runs)" in printed
    for r in result["rows"]:
        for kind in ("raw", "observed"):
            assert 0.0 <= r[kind]["balanced_accuracy"]["mean"] <= 1.0
            assert len(r[kind]["top_features"]) == discriminate.TOP
    # the tracker's noise is read from the recording; the simulation gets at most that
    # much (none where its own motion already fills the spectrum's floor)
    assert result["noise_sd_bl"] > 0.0
    assert 0.0 <= result["rows"][0]["noise_sd_added_bl"] <= result["noise_sd_bl"]
    assert result["span_s"] == pytest.approx([rec.duration_s / 2, rec.duration_s], abs=1e-3)
