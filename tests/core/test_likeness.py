"""The likeness of windows without a classifier (core/likeness.py), and the fit that keeps
the likest of its candidates (core/fit.py: fit, refine)."""

from __future__ import annotations

import numpy as np
import pytest

from lifefish_addon.core import fit, likeness, tracks, windows
from lifefish_addon.core.params import load_preset
from tests.core.test_fit import walk_recording

BL = 0.035


def test_roc_auc_known_answers():
    y = np.array([0, 0, 1, 1])
    assert likeness.roc_auc(y, np.array([0.1, 0.4, 0.35, 0.8])) == pytest.approx(0.75)
    assert likeness.roc_auc(y, np.array([0.5, 0.5, 0.5, 0.5])) == pytest.approx(0.5)
    assert likeness.roc_auc(y, np.array([0.1, 0.2, 0.3, 0.4])) == pytest.approx(1.0)
    assert np.isnan(likeness.roc_auc(np.zeros(3), np.arange(3.0)))


def test_the_distance_is_nought_for_the_same_windows_and_half_for_parted_ones():
    x = np.random.default_rng(0).normal(size=(200, 5))
    assert likeness.distance(x, x) == pytest.approx(0.0, abs=1e-12)
    assert likeness.distance(x, x + 100.0) == pytest.approx(0.5)
    half = x.copy()
    half[:, :1] += 100.0  # one feature of five tells them apart: 0.5 / 5
    assert likeness.distance(x, half) == pytest.approx(0.1, abs=0.02)
    blank = np.full_like(x, np.nan)
    blank[:, 0] = x[:, 0]  # features undefined on one side are left out
    assert likeness.distance(x, blank) == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(likeness.distance(x, np.full_like(x, np.nan)))


def _recording(preset: str, seconds: float, seed: int) -> tracks.Recording:
    """``preset`` simulated like the 0.6 m walk box: its tracks as a recording."""
    box = walk_recording(seconds, 4)
    pos, arena = likeness.simulate_like(box, load_preset(preset), seed)
    return tracks.Recording(pos, box.fps, arena, BL, BL, preset)


def test_a_preset_is_likest_to_itself():
    """Windows of zebrafish simulated with another seed lie nearer its own than a random
    walk's or another species' do: the distance has power."""
    rec = _recording("zebrafish", 60.0, 1)
    real = likeness.recording_features(rec)
    assert real.shape == (4 * 57, len(windows.FEATURES))  # 4 s windows every second
    own = likeness.simulated_distance(load_preset("zebrafish"), rec, real, [7, 8])
    other = likeness.simulated_distance(load_preset("angelfish"), rec, real, [7, 8])
    walk = likeness.recording_features(walk_recording(60.0, 4))
    assert own < 0.12 < likeness.distance(real, walk)
    assert own < other


def test_one_candidate_is_the_refinement_itself():
    rec = walk_recording(20.0, 2)
    one = fit.fit(rec, load_preset("zebrafish"), seed=3, rounds=2, candidates=1)
    alone = fit.refine(rec, load_preset("zebrafish"), seed=3, rounds=2)
    assert one.params == alone.params and one.likeness == []
    with pytest.raises(ValueError, match="candidates 0: must be 1.."):
        fit.fit(rec, load_preset("zebrafish"), candidates=0)


def test_the_fit_keeps_the_candidate_whose_windows_look_likest():
    rec = walk_recording(20.0, 2)
    base = load_preset("zebrafish")
    got = fit.fit(rec, base, seed=3, rounds=2, candidates=2)
    each = [fit.refine(rec, base, seed=3 + k * fit.CANDIDATE_STRIDE, rounds=2).params
            for k in range(2)]
    assert each[0] != each[1] and len(got.likeness) == 2
    real = likeness.recording_features(rec)
    seeds = [fit.LIKENESS_SEED + 3 * fit.LIKENESS_SIMS + j for j in range(fit.LIKENESS_SIMS)]
    d = [likeness.simulated_distance(p, rec, real, seeds) for p in each]
    np.testing.assert_allclose(got.likeness, d, rtol=1e-9)
    assert got.params == each[int(np.argmin(d))]
    assert fit.fit(rec, base, seed=3, rounds=2, candidates=2).params == got.params


def test_a_fit_stopped_in_its_second_candidate_keeps_the_first():
    rec = walk_recording(20.0, 2)
    base = load_preset("zebrafish")
    seen: list[tuple[float, str]] = []

    def progress(fraction: float, text: str) -> bool:
        seen.append((fraction, text))
        return not text.startswith("fit 2/3")

    got = fit.fit(rec, base, seed=3, rounds=2, progress=progress, candidates=3)
    assert got.params == fit.refine(rec, base, seed=3, rounds=2).params
    assert len(got.likeness) == 1  # the first judged, the second stopped unjudged
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions) and 0.33 < fractions[-1] < 0.67
    assert seen[0][1].startswith("fit 1/3, round 0")


def test_the_candidates_are_judged_on_at_most_a_minute_of_sixteen_fish(monkeypatch):
    """The likeness simulations cost no more for a long recording of many fish: each is
    as long as the recording's sample up to LIKENESS_S, with its fish up to
    MAX_SIM_FISH; the recording's own windows are all of them."""
    rec = walk_recording(90.0, 20)
    seen = []

    def judged(params, like, real, seeds):
        seen.append((like.position.shape, real.shape[0], len(seeds)))
        return float(len(seen))

    monkeypatch.setattr(likeness, "simulated_distance", judged)
    got = fit.fit(rec, load_preset("zebrafish"), rounds=0, candidates=2)
    frames = int(fit.LIKENESS_S * rec.fps) + 1
    assert seen == [((frames, fit.MAX_SIM_FISH, 2), 20 * 87, fit.LIKENESS_SIMS)] * 2
    assert got.likeness == [1.0, 2.0]
    assert got.params == fit.refine(rec, load_preset("zebrafish"), rounds=0).params
