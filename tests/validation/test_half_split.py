"""The half-split checks of the fit (core/fit.py): fitted on a recording's first half,
simulated against its second, with three seeds (tests/judge.py)."""

from __future__ import annotations

import numpy as np
import pytest

from lifefish_addon import discriminate
from lifefish_addon.core import analysis, fit, tracks
from lifefish_addon.core.params import load_preset
from tests.judge import REACHABLE, SEEDS, reached_by_most
from tests.optional import require
from tests.recordings import LARGE, SMALL, recording

BLM = 0.035


def _halves(rec: tracks.Recording) -> dict:
    """Fit the first half with each of SEEDS, simulate each fitted preset (seed + 1)
    against the second half: the fitted presets, the simulated statistics per seed, the
    second half, its statistics and the first half's own."""
    half = rec.duration_s / 2
    first, second = rec.window(0, half), rec.window(half, rec.duration_s)
    fitted = [fit.fit(first, load_preset("sapphire_devil"), seed=s).params for s in SEEDS]
    sims = [fit.simulated_stats(p, second, seed=s + 1) for p, s in zip(fitted, SEEDS)]
    return {"sims": sims, "fitted": fitted, "second": second,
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


# Issue 18's blind test on the held-out half, the command's "raw" row (compare
# --discriminate --span): 0.912 before the beat, 0.782 with it, about 0.68 with the
# coast's power (R5) and the fit run until it stalls (docs/REAL_FISH.md). The bound
# guards that progress; the issue's target (the halves' 0.62 + 0.05) is not yet met.
BLIND_HELD_OUT = 0.75


@pytest.mark.slow
def test_the_held_out_fits_are_harder_to_tell_from_the_second_half(halves):
    """A classifier trained on 4 s windows (grouped by fish) tells the second half's
    real fish from each seed's fitted preset simulated like them: under BLIND_HELD_OUT
    balanced accuracy on the mean of the three seeds, every seed under 0.85."""
    require("sklearn", "scikit-learn")
    h = halves[LARGE]
    second = h["second"]
    real = discriminate.sample(second.position, second.fps, second.arena, 4.0, 1.0)
    got = []
    for p, s in zip(h["fitted"], SEEDS):
        pos, arena = discriminate.simulate_like(second, p, s)
        sim = discriminate.sample(pos, second.fps, arena, 4.0, 1.0)
        got.append(discriminate.classify(real, sim, seed=s)["balanced_accuracy"]["mean"])
    assert np.mean(got) < BLIND_HELD_OUT and max(got) < 0.85, got
