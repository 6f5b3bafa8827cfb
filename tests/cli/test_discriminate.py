"""The blind test of ``compare --discriminate`` (discriminate.py, issue 18)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from lifefish_addon import cli, discriminate
from lifefish_addon.core import tracks, windows
from tests.optional import require
from tests.recordings import LARVA_M, zebrazoom_example


def _sample(x: np.ndarray, n_fish: int) -> discriminate.Sample:
    fish = np.arange(len(x)) % n_fish
    return discriminate.Sample(x, fish, np.arange(len(x)) // n_fish * 1.0)


def test_without_sklearn_compare_discriminate_says_how_to_install(monkeypatch, tmp_path,
                                                                   capsys):
    # import sklearn raises ImportError, also where an earlier test imported its parts
    for name in ["sklearn"] + [m for m in sys.modules if m.startswith("sklearn.")]:
        monkeypatch.setitem(sys.modules, name, None)
    code = cli.main(["compare", str(tmp_path / "any.npy"), "--discriminate",
                     "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "pip install scikit-learn" in err
    assert not (tmp_path / "out").exists()


def test_blind_test_flags_without_discriminate_are_refused(tmp_path, capsys):
    code = cli.main(["compare", "a.npz", "b.npz", "--simulate", "p4",
                     "--out", str(tmp_path / "out")])
    assert code == 2 and "add --discriminate" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_bad_flags_are_one_line_and_exit_2(tmp_path, capsys):
    require("sklearn", "scikit-learn")
    code = cli.main(["compare", str(tmp_path / "a.npz"), "--discriminate",
                     "--out", str(tmp_path / "out")])
    assert code == 2
    assert "exactly one recording" in capsys.readouterr().err
    rec = tmp_path / "r.csv"
    rec.write_text("track,frame,x,y\n1,0,0,0\n")
    for flags, says in ((["--repeats", "0"], "--repeats 0: must be at least 1"),
                        (["--repeats", "2", "--window-s", "0"], "must be positive")):
        code = cli.main(["compare", str(rec), "--discriminate", *flags,
                         "--out", str(tmp_path / "out")])
        err = capsys.readouterr().err.strip()
        assert code == 2 and len(err.splitlines()) == 1 and says in err, err
    assert cli.main(["compare", "a.npz", "b.npz", "--repeats", "3",
                     "--out", str(tmp_path / "out")]) == 2
    assert "add --discriminate" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_each_repeated_simulation_is_judged_in_folds_of_its_own(monkeypatch):
    """--repeats N: run k of a preset is classified (raw and observed) with the seed
    SEED + k, its own split of the fish into folds: the split is part of the spread."""
    seeds: list[int] = []
    monkeypatch.setattr(discriminate, "classify",
                        lambda a, b, *, seed=0, **kw: seeds.append(seed) or {})
    pos = np.cumsum(np.random.default_rng(1).normal(0.0, 0.1, (400, 10, 2)), axis=0)
    rec = tracks.Recording(pos, 25.0, None, 0.035, 0.035, "walk")
    settings = {"window_s": 4.0, "stride_s": 1.0, "names": windows.FEATURES}
    for run in range(3):
        cand = discriminate.Candidate("LifeFish (p)", pos, None, 0, run)
        discriminate._judge(rec, cand, None, settings, 5)
    assert seeds == [5, 5, 6, 6, 7, 7]


def test_repeated_simulations_are_one_row_with_their_mean_and_spread():
    """--repeats: consecutive rows of one preset are merged, their figures the mean and sd
    of the runs' means over the folds; other rows stay as they were, also another
    preset of the same name."""
    require("sklearn", "scikit-learn")
    rng = np.random.default_rng(2)
    n, f = 60, len(windows.FEATURES)
    real = _sample(rng.normal(0.0, 1.0, (n, f)), 10)
    runs = []
    for shift in (1.0, 2.0):
        x = rng.normal(0.0, 1.0, (n, f))
        x[:, 0] += shift
        got = discriminate.classify(real, _sample(x, 10))
        runs.append({"row": "LifeFish (p)", "noise_sd_added_bl": shift / 100,
                     "raw": got, "observed": got})
    other = dict(runs[0], row=discriminate.WALK_ROW)
    rows = discriminate.merged(runs + [other], [0, 0, None])
    assert [r["row"] for r in rows] == ["LifeFish (p)", discriminate.WALK_ROW]
    apart = discriminate.merged(runs, [0, 1])  # two presets, one name: two rows
    assert [r["raw"] for r in apart] == [runs[0]["raw"], runs[1]["raw"]]
    one, means = rows[0], [r["raw"]["balanced_accuracy"]["mean"] for r in runs]
    assert one["runs"] == 2 and one["noise_sd_added_bl"] == pytest.approx(0.015)
    assert one["raw"]["balanced_accuracy"]["mean"] == pytest.approx(np.mean(means))
    assert one["raw"]["balanced_accuracy"]["sd"] == pytest.approx(np.std(means))
    assert rows[1] is other and "runs" not in rows[1]
    table = discriminate.table_markdown({
        "recording": "r", "span_s": [0, 1], "window_s": 4.0, "stride_s": 1.0,
        "rate_hz": 25.0, "folds": 5, "noise_sd_bl": 0.01, "rows": rows})
    assert table.count("(2 runs)") == 4  # accuracy and AUC, raw and observed


def test_classifier_tells_different_windows_apart_and_not_alike_ones():
    require("sklearn", "scikit-learn")
    rng = np.random.default_rng(0)
    n, f = 80, len(windows.FEATURES)
    a = rng.normal(0.0, 1.0, (n, f))
    shifted = rng.normal(0.0, 1.0, (n, f))
    shifted[:, 3] += 3.0  # one feature, three sd apart
    same = rng.normal(0.0, 1.0, (n, f))
    apart = discriminate.classify(_sample(a, 10), _sample(shifted, 10))
    alike = discriminate.classify(_sample(a, 10), _sample(same, 10))
    assert apart["balanced_accuracy"]["mean"] > 0.9 and apart["auc"]["mean"] > 0.95
    assert apart["top_features"][0]["feature"] == windows.FEATURES[3]
    assert apart["feature_auc"][windows.FEATURES[3]] > 0.95
    assert alike["balanced_accuracy"]["mean"] < 0.65
    assert len(apart["balanced_accuracy"]["folds"]) == discriminate.FOLDS
    again = discriminate.classify(_sample(a, 10), _sample(shifted, 10))
    np.testing.assert_allclose(again["auc"]["folds"], apart["auc"]["folds"], atol=1e-12)


def test_folds_group_by_fish_and_by_time_block_for_one_fish():
    rng = np.random.default_rng(1)
    a, b = _sample(rng.normal(size=(40, 2)), 8), _sample(rng.normal(size=(40, 2)), 8)
    g = discriminate._groups(a, b, same_fish=False)
    assert set(g[:40]) == set(range(8)) and set(g[40:]) == set(range(8, 16))
    assert set(discriminate._groups(a, b, same_fish=True)) == set(range(8))
    one = _sample(rng.normal(size=(40, 2)), 1)
    blocks = discriminate._groups(one, one, same_fish=False)
    assert set(blocks) == set(range(discriminate.FOLDS))
    assert np.all(np.diff(blocks[:40]) >= 0)  # blocks follow time


def test_balanced_accuracy_known_answer():
    """(ROC AUC's known answers: tests/core/test_likeness.py, where it lives.)"""
    # 3 of 4 of class 0 right, 1 of 2 of class 1: (0.75 + 0.5) / 2
    yy = np.array([0, 0, 0, 0, 1, 1])
    assert discriminate.balanced_accuracy(yy, np.array([0, 0, 0, 1, 1, 0])) == \
        pytest.approx(0.625)


def test_a_side_without_windows_is_refused_in_one_line_and_the_halves_row_says_so(
        tmp_path):
    """Tracks that end early (ZebraZoom's larvae) can leave a half without windows: a
    comparison then says so, and the blind test still reports its other rows."""
    require("sklearn", "scikit-learn")
    rng = np.random.default_rng(0)
    a = _sample(rng.normal(0.0, 1.0, (40, len(windows.FEATURES))), 8)
    empty = _sample(np.zeros((0, len(windows.FEATURES))), 8)
    with pytest.raises(ValueError, match="too few windows"):
        discriminate.classify(a, empty)
    rec = tracks.load_tracks(zebrazoom_example("example1", tmp_path), body_length_m=LARVA_M)
    result = discriminate.blind_test(rec, [], window_s=2.0)
    rows = {r["row"]: r for r in result["rows"]}
    assert "too few windows" in rows[discriminate.HALVES_ROW]["raw"]["skipped"]
    assert rows[discriminate.WALK_ROW]["raw"]["balanced_accuracy"]["mean"] > 0.6
    assert "not made: too few windows" in discriminate.table_markdown(result)


def test_the_blind_tests_simulation_starts_every_fish_in_a_round_arena(tmp_path):
    """``simulate_like`` in a round arena, for seeds whose square of draws puts fish
    past the edge (its starts were once drawn in the square: ``compare --discriminate
    --seed 4`` on the 15 zebrafish stopped with "fish 4 starts outside the tank"):
    every fish starts, and swims, in the disc."""
    from lifefish_addon.core.params import load_preset

    rng = np.random.default_rng(0)
    n_fish, n_t = 12, 50
    a = np.cumsum(rng.normal(0, 0.1, (n_t, n_fish)), axis=0)
    x, y = 0.1 * np.cos(a), 0.1 * np.sin(a)
    csv = tmp_path / "round.csv"
    csv.write_text("track,time,x,y\n" + "".join(
        f"{k},{i / 25},{x[i, k]},{y[i, k]}\n" for k in range(n_fish) for i in range(n_t)))
    radius, bl = 1.0, 0.035  # m: 28.6 BL, about the 15 zebrafish's arena
    rec = tracks.load_tracks(csv, body_length_m=bl, body_length=bl,
                             arena=("circle", 0.0, 0.0, radius))
    params = load_preset("zebrafish")
    past = radius / (radius - bl)  # a square draw this far out starts past the edge
    square = [s for s in range(60) if np.any(np.hypot(*np.random.default_rng(s).uniform(
        -0.8, 0.8, (n_fish, 3))[:, :2].T) > past)]
    assert len(square) >= 2
    for seed in square[:2]:
        pos, arena = discriminate.simulate_like(rec, params, seed)
        assert pos.shape == (n_t, n_fish, 2)
        # the centres keep to the glass within a tenth of a body (the hard constraint)
        assert np.nanmax(np.hypot(pos[..., 0], pos[..., 1])) < radius / bl + 0.1
