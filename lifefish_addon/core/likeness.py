"""How alike a simulation's windows look to a recording's, without a classifier (issue 18).

The blind test (``compare --discriminate``) trains a classifier, an optional extra the
add-on never needs. The fit needs a cheaper judge it can run itself: each window feature's
own ROC AUC between the recording's windows and the simulation's (``windows.FEATURES``,
the blind test's description), 0.5 where the two cannot be told apart by that feature.
The likeness distance is the mean of |AUC - 0.5| over the features defined on both
sides. Over ten fits of each trajectorytools recording's first half, judged on eight
simulations, it ranks the fits as the blind test on the held-out second half does
(correlation 0.96 on the 15 fish, 0.72 on the 8; docs/REAL_FISH.md), so the fit keeps
the candidate it finds nearest.
"""

from __future__ import annotations

import math

import numpy as np

from . import analysis, windows
from .arenas import start_positions, tank_for
from .simulate import SimConfig, simulate
from .tracks import Recording

WARMUP_S = 5.0  # the start from rest, simulated and left out
STRIDE_S = 1.0  # windows start every second, as the blind test's


def roc_auc(y: np.ndarray, score: np.ndarray) -> float:
    """ROC AUC of ``score`` for class 1: the Mann-Whitney U over n1 n0, ties counted
    half (average ranks); NaN unless both classes are present."""
    y = np.asarray(y).astype(bool)
    n1, n0 = int(y.sum()), int((~y).sum())
    if n1 == 0 or n0 == 0:
        return math.nan
    _, inv, counts = np.unique(score, return_inverse=True, return_counts=True)
    ranks = (np.cumsum(counts) - (counts - 1) / 2.0)[inv]  # average rank, 1-based
    return float((ranks[y].sum() - n1 * (n1 + 1) / 2.0) / (n1 * n0))


def feature_auc(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Each feature's own ROC AUC for class 1 over its finite windows (NaN if constant
    or one class is missing)."""
    out = np.full(x.shape[1], np.nan)
    for j in range(x.shape[1]):
        ok = np.isfinite(x[:, j])
        if ok.any() and np.ptp(x[ok, j]) > 0:
            out[j] = roc_auc(y[ok], x[ok, j])
    return out


def distance(real: np.ndarray, sim: np.ndarray) -> float:
    """The likeness distance of two sets of window features (W, F): the mean over the
    features of how far their own AUC lies from 0.5 (0: no feature tells them apart;
    0.5: every feature does). NaN where no feature is defined on both sides."""
    x = np.concatenate([real, sim])
    y = np.r_[np.zeros(len(real)), np.ones(len(sim))]
    auc = feature_auc(y, x)
    auc = auc[np.isfinite(auc)]
    return float(np.mean(np.abs(auc - 0.5))) if auc.size else math.nan


def window_features(position: np.ndarray, fps: float, arena: np.ndarray | None,
                    window_s: float = windows.WINDOW_S) -> np.ndarray:
    """The features of top-view tracks (T, N, 2) in BL cut into windows every STRIDE_S."""
    return windows.features(windows.cut(position, fps, window_s, STRIDE_S), arena)


def recording_features(rec: Recording, window_s: float = windows.WINDOW_S) -> np.ndarray:
    """The window features of a recording's top view (its 2D tracks, in its arena)."""
    return window_features(rec.position[..., :2], rec.fps, rec.arena, window_s)


def simulate_like(rec: Recording, params, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``params`` simulated as many fish and as long as ``rec``, at its frame rate, in
    a tank of the arena's shape and size (``tank_for``) from the fit's starts
    (``start_positions``), after WARMUP_S left out (the start from rest); top-view
    BL and arena."""
    n = rec.position.shape[1]
    tank = tank_for(rec, params.senses.view_range)
    skip = int(round(WARMUP_S * rec.fps))
    cfg = SimConfig(tank=tank, fps=rec.fps, n_frames=rec.position.shape[0] + skip, seed=seed)
    start = start_positions(tank, n, seed, params.fin.body_length, level=True)
    res = simulate([params] * n, cfg, initial_position=start)
    pos, arena = analysis.simulation_topview({"position": res.position,
                                              "tank_matrix": res.tank_matrix,
                                              "tank_size": res.tank_size,
                                              "body_length": res.body_length})
    return pos[skip:, :, :2], arena


def simulated_distance(params, rec: Recording, real: np.ndarray, seeds: list[int],
                       window_s: float = windows.WINDOW_S) -> float:
    """The likeness distance between ``real`` (``recording_features``) and the windows
    of ``params`` simulated like ``rec`` once per seed, pooled."""
    sims = []
    for s in seeds:
        pos, arena = simulate_like(rec, params, s)
        sims.append(window_features(pos, rec.fps, arena, window_s))
    return distance(real, np.concatenate(sims))
