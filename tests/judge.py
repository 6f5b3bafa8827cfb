"""Judging a preset by what it reaches: its simulation's statistics against a recording's.

A fit is a noisy search and a simulation one draw, so a statistic is judged on three
seeds and counts as reached where most of them are within the README's tolerance
(``fit.mismatch`` <= 1). No test asserts a fitted parameter's value: the bits of a fit
follow the CPU's SIMD paths (tests/test_reference.py), what it reaches does not.
"""

from __future__ import annotations

from lifefish_addon.core import analysis, fit
from lifefish_addon.core.params import FishParams
from lifefish_addon.core.tracks import Recording
from tests.recordings import LARGE, SMALL

SEEDS = (0, 1, 2)
# What a fit of the whole 15-fish recording reaches on any machine
# (tests/validation/test_fit_recordings.py holds the same seven); the eighth, kurtosis,
# it reaches on some runs only.
REACHED_BY_THE_FIT = ("speed_median", "speed_cv", "accel_skewness", "turn_rate_median",
                      "burst_rate", "spectrum_slope", "wall_share")


def reached_by_most(sims: list[dict], target: dict, stat: str) -> bool:
    """Within tolerance of ``target`` for most of ``sims`` (two of three)."""
    ok = [fit.mismatch(stat, sim[stat], target[stat]) <= 1.0 for sim in sims]
    return sum(ok) > len(ok) / 2


def missed(params: FishParams, rec: Recording, stats, seeds=SEEDS) -> dict[str, list]:
    """The statistics of ``stats`` that the preset's simulation misses for most seeds,
    each with its simulated values and the recording's."""
    sims = [fit.simulated_stats(params, rec, seed=s) for s in seeds]
    target = analysis.topview_metrics(rec.position, rec.fps, rec.arena)
    return {k: [round(s[k], 4) for s in sims] + [round(target[k], 4)]
            for k in stats if not reached_by_most(sims, target, k)}


# Within tolerance now (fit on the first half, simulated against the second half) with
# the fish kept off the walls (tests/validation/test_half_split.py); on the large one the
# sharpest turns too, since the fit matches turn_rate_p90 by the body radius. (The small
# recording's bursts are left out: its halves differ by 1.3 tolerances, 0.98 against
# 0.67 per second, so the half-split check would skip them anyway.)
REACHABLE = {
    LARGE: ("speed_median", "speed_cv", "burst_rate", "spectrum_slope", "wall_share",
            "turn_rate_p90"),
    SMALL: ("speed_median", "speed_cv", "turn_rate_median", "spectrum_slope"),
}
