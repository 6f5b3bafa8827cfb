"""The blind test of ``compare --discriminate`` (issue 18): can a classifier tell
LifeFish's windows from a recording's?

Recording and simulation are cut into windows and described alike (``core.windows``).
Gradient boosting (scikit-learn's GradientBoostingClassifier, balanced class
weights) is cross-validated in 5 folds grouped by fish, so no fish is in both the
training and the test folds (one fish: grouped by time block). Balanced accuracy and
ROC AUC are reported as mean and sd over the folds, and the features that separate best
by permutation importance (AUC drop on the test folds) with each feature's own AUC.

Reference rows: the recording's first half against its second (the floor: what real
fish differ by) and a correlated random walk with the recording's speeds (the power).
LifeFish and the walk are judged as simulated ("raw") and as the tracker would have seen
them ("observed", ``core.observation``). A preset simulated ``--repeats`` times is one row,
its figures the mean and sd over the simulations, each judged in folds of its own (a
split of the fish is part of the test's spread). scikit-learn is an optional extra of the
command line, imported here only; the add-on never needs it.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from .core import analysis, observation, walk, windows
from .core.likeness import feature_auc, roc_auc, simulate_like
from .core.tracks import Recording

INSTALL = ("compare --discriminate needs scikit-learn: pip install scikit-learn "
           "(or pip install 'lifefish[cli]')")
FOLDS = 5
PERMUTATION_REPEATS = 5
TOP = 3
HALVES_ROW = "real 1st half vs 2nd"
WALK_ROW = "random walk"


class NoSklearn(RuntimeError):
    """scikit-learn is missing; the message says how to install it."""


def sklearn_parts() -> dict[str, Any]:
    """The scikit-learn pieces the test uses, imported on first use."""
    try:
        from sklearn.ensemble import GradientBoostingClassifier
        from sklearn.model_selection import StratifiedGroupKFold
    except ImportError:
        raise NoSklearn(INSTALL) from None
    return {"model": GradientBoostingClassifier, "folds": StratifiedGroupKFold}


def balanced_accuracy(y: np.ndarray, predicted: np.ndarray) -> float:
    """Mean over the classes present of the share of their windows predicted right."""
    return float(np.mean([np.mean(predicted[y == c] == c) for c in np.unique(y)]))


@dataclass
class Sample:
    """One side of a comparison: window features, and the group (fish, or time block)
    and start time of each window."""

    x: np.ndarray
    fish: np.ndarray
    start_s: np.ndarray


def sample(position: np.ndarray, fps: float, arena: np.ndarray | None, window_s: float,
           stride_s: float | None, names: tuple[str, ...] = windows.FEATURES) -> Sample:
    """The windows of tracks (T, N, 2) in BL at ``fps`` and their features ``names``."""
    win = windows.cut(position, fps, window_s, stride_s)
    cols = [windows.FEATURES.index(n) for n in names]
    return Sample(windows.features(win, arena)[:, cols], win.fish, win.start_s)


def _groups(a: Sample, b: Sample, same_fish: bool) -> np.ndarray:
    """Fold groups: the fish (the halves of one recording share their fish, a recording
    and a simulation do not); with fewer than FOLDS fish a side, FOLDS time blocks."""
    if min(np.unique(a.fish).size, np.unique(b.fish).size) >= FOLDS:
        off = 0 if same_fish else int(a.fish.max()) + 1
        return np.concatenate([a.fish, b.fish + off])

    def block(s: Sample) -> np.ndarray:
        span = max(float(s.start_s.max() - s.start_s.min()), 1e-9)
        return np.minimum((FOLDS * (s.start_s - s.start_s.min()) / span).astype(int),
                          FOLDS - 1)
    return np.concatenate([block(a), block(b)])


def _fill(train: np.ndarray, x: np.ndarray) -> np.ndarray:
    """NaN (an undefined feature) replaced by the training windows' median."""
    with warnings.catch_warnings():  # a feature undefined in every window: 0
        warnings.simplefilter("ignore", RuntimeWarning)
        med = np.nanmedian(np.where(np.isfinite(train), train, np.nan), axis=0)
    return np.where(np.isfinite(x), x, np.where(np.isfinite(med), med, 0.0))


def _score(y: np.ndarray, p: np.ndarray) -> float:
    """AUC where the test fold holds both classes, else balanced accuracy."""
    if np.unique(y).size == 2:
        return roc_auc(y, p)
    return balanced_accuracy(y, (p > 0.5).astype(int))


def permutation_drop(model, x: np.ndarray, y: np.ndarray, rng: np.random.Generator
                     ) -> np.ndarray:
    """Mean drop of the test fold's score when each feature's column is shuffled
    (PERMUTATION_REPEATS shuffles each; all copies predicted in one call)."""
    n, f = x.shape
    copies = np.repeat(x[None], f * PERMUTATION_REPEATS, axis=0)  # (f * R, n, f)
    for c in range(copies.shape[0]):
        copies[c, :, c // PERMUTATION_REPEATS] = x[rng.permutation(n), c // PERMUTATION_REPEATS]
    p = model.predict_proba(copies.reshape(-1, f))[:, 1].reshape(copies.shape[0], n)
    base = _score(y, model.predict_proba(x)[:, 1])
    drops = np.array([base - _score(y, row) for row in p])
    return drops.reshape(f, PERMUTATION_REPEATS).mean(axis=1)


def _fold(sk, x, y, train, test, seed) -> tuple[float, float, np.ndarray]:
    """Gradient boosting (scikit-learn's defaults: 100 trees of depth 3) trained with
    balanced class weights; its balanced accuracy, AUC and permutation drops."""
    xtr, xte = _fill(x[train], x[train]), _fill(x[train], x[test])
    w = np.bincount(y[train], minlength=2).astype(float)
    model = sk["model"](random_state=seed)
    model.fit(xtr, y[train], sample_weight=(len(train) / (2.0 * w))[y[train]])
    p = model.predict_proba(xte)[:, 1]
    bal = balanced_accuracy(y[test], (p > 0.5).astype(int))
    auc = roc_auc(y[test], p)
    drop = permutation_drop(model, xte, y[test], np.random.default_rng(seed))
    return bal, auc, drop


def classify(a: Sample, b: Sample, *, same_fish: bool = False, seed: int = 0,
             names: tuple[str, ...] = windows.FEATURES) -> dict[str, Any]:
    """Cross-validated blind test of ``a`` (class 0) against ``b`` (class 1), whose
    columns are the features ``names``."""
    sk = sklearn_parts()
    x = np.concatenate([a.x, b.x])
    y = np.r_[np.zeros(len(a.x), int), np.ones(len(b.x), int)]
    groups = _groups(a, b, same_fish) if min(len(a.x), len(b.x)) >= FOLDS else None
    if groups is None or np.unique(groups).size < FOLDS:
        raise ValueError(f"too few windows for {FOLDS} folds ({len(a.x)} against "
                         f"{len(b.x)}): use a longer recording or a shorter --window-s")
    split = sk["folds"](n_splits=FOLDS, shuffle=True, random_state=seed)
    folds = [_fold(sk, x, y, tr, te, seed) for tr, te in split.split(x, y, groups)]
    bal, auc = np.array([f[0] for f in folds]), np.array([f[1] for f in folds])
    imp = np.mean([f[2] for f in folds], axis=0)
    own = feature_auc(y, x)
    order = np.argsort(-imp)[:TOP]
    top = [{"feature": names[j], "importance": float(imp[j]),
            "auc": float(own[j]), "median_a": float(np.nanmedian(a.x[:, j])),
            "median_b": float(np.nanmedian(b.x[:, j]))} for j in order]
    return {"balanced_accuracy": {"mean": float(bal.mean()), "sd": float(bal.std()),
                                  "folds": bal},
            "auc": {"mean": float(np.nanmean(auc)), "sd": float(np.nanstd(auc)),
                    "folds": auc},
            "windows": [len(a.x), len(b.x)], "top_features": top,
            "feature_auc": dict(zip(names, own))}


# ------------------------------------------------------------------------ the rows
OBSERVATION = ("observed: white Gaussian position noise raising the simulation's noise "
               "estimate to the recording's (the position spectrum's floor at the top "
               "quarter of the band), at the recording's frame rate, with its gaps "
               "(bridged as the loader does)")


@dataclass
class Candidate:
    """Tracks to judge against the recording: (T, N, 2) BL at its frame rate."""

    label: str
    position: np.ndarray
    arena: np.ndarray | None
    preset: int | None = None  # which --simulate preset: its --repeats runs share it
    run: int = 0  # which of them: judged with folds of their own (the seed + run)


def _judge(part: Recording, cand: Candidate, real: Sample, settings: dict[str, Any],
           seed: int) -> dict[str, Any]:
    """One candidate, raw and observed, in folds drawn from ``seed`` + its run."""
    w, s, names = settings["window_s"], settings["stride_s"], settings["names"]
    seed += cand.run
    raw = sample(cand.position, part.fps, cand.arena, w, s, names)
    seen, sd = observation.observe(cand.position, part.position, part.fps,
                                   np.random.default_rng(seed + 7))
    obs = sample(seen, part.fps, cand.arena, w, s, names)
    return {"row": cand.label, "noise_sd_added_bl": sd,
            "raw": classify(real, raw, seed=seed, names=names),
            "observed": classify(real, obs, seed=seed, names=names)}


def merged(rows: list[dict[str, Any]], presets: list[int | None]) -> list[dict[str, Any]]:
    """Consecutive rows of one preset (``presets[i]`` that of ``rows[i]``, None for one
    of its own: its ``--repeats`` simulations) as one: its balanced accuracy and AUC the
    mean and sd over the runs of their means over the folds (one simulation's figure
    varies by a few hundredths with its seed), its features and windows the first
    run's. Presets that share a label stay apart."""
    out = []
    keys = [(i,) if p is None else ("preset", p) for i, p in enumerate(presets)]
    for _, pairs in itertools.groupby(zip(keys, rows), key=lambda kr: kr[0]):
        group = [r for _, r in pairs]
        if len(group) == 1:
            out.append(group[0])
            continue
        row = dict(group[0], runs=len(group), noise_sd_added_bl=float(
            np.mean([g["noise_sd_added_bl"] for g in group])))
        for kind in ("raw", "observed"):
            row[kind] = dict(group[0][kind])
            for figure in ("balanced_accuracy", "auc"):
                means = np.array([g[kind][figure]["mean"] for g in group])
                row[kind][figure] = {"mean": float(means.mean()), "sd": float(means.std()),
                                     "runs": means}
        out.append(row)
    return out


def blind_test(rec: Recording, candidates: list[Candidate], *, span: tuple | None = None,
               window_s: float = windows.WINDOW_S, stride_s: float | None = None,
               seed: int = 0, wall: bool = True) -> dict[str, Any]:
    """Every candidate against the recording (its ``span`` in seconds, else all), then
    the reference rows: the recording's halves, and a random walk judged like LifeFish.
    ``wall`` False leaves the wall-distance features out."""
    part = rec.window(*span) if span else rec
    names = tuple(n for n in windows.FEATURES if wall or n not in windows.WALL_FEATURES)
    settings = {"window_s": window_s, "stride_s": stride_s, "names": names}
    real = sample(part.position, part.fps, part.arena, window_s, stride_s, names)
    rows = merged([_judge(part, c, real, settings, seed) for c in candidates],
                  [c.preset for c in candidates])
    half = rec.duration_s / 2.0
    first, second = rec.window(0.0, half), rec.window(half, rec.duration_s)
    try:
        halves = classify(sample(first.position, rec.fps, rec.arena, window_s, stride_s,
                                 names),
                          sample(second.position, rec.fps, rec.arena, window_s, stride_s,
                                 names), same_fish=True, seed=seed, names=names)
    except ValueError as e:  # tracks that end early leave a half too few windows
        halves = {"skipped": str(e)}
    rows.append({"row": HALVES_ROW, "noise_sd_added_bl": 0.0, "raw": halves,
                 "observed": halves})
    n_t, n = part.position.shape[:2]
    rw = walk.random_walk(part.position, part.fps, part.arena, n, n_t,
                          np.random.default_rng(seed + 3))
    rows.append(_judge(part, Candidate(WALK_ROW, rw, part.arena), real, settings, seed))
    return {"recording": rec.source, "fps": rec.fps, "fish": int(rec.position.shape[1]),
            "span_s": [0.0, rec.duration_s] if span is None else list(span),
            "window_s": window_s, "stride_s": stride_s or window_s,
            "rate_hz": windows.RATE_HZ, "folds": FOLDS, "features": list(names),
            "noise_sd_bl": observation.noise_sd(part.position, part.fps),
            "observation_model": OBSERVATION, "rows": rows}


def _pm(d: dict[str, float]) -> str:
    m, s = d["mean"], d["sd"]
    runs = f" ({len(d['runs'])} runs)" if "runs" in d else ""
    return "n/a" if not math.isfinite(m) else f"{m:.3f} ± {s:.3f}{runs}"


def _features_cell(result: dict[str, Any]) -> str:
    return "; ".join(f"{t['feature']} ({t['auc']:.2f}: {t['median_a']:.3g} against "
                     f"{t['median_b']:.3g})" for t in result["top_features"])


def table_markdown(result: dict[str, Any]) -> str:
    """The blind-test table: one row per comparison, raw and observed."""
    head = ["", "balanced accuracy, raw", "AUC, raw", "balanced accuracy, observed",
            "AUC, observed",
            "top features, observed (own AUC: median of the recording (1st half) against "
            "the other's)"]
    lines = [f"Blind test of {result['recording']}, {result['span_s'][0]:.1f}-"
             f"{result['span_s'][1]:.1f} s: {result['window_s']:g} s windows every "
             f"{result['stride_s']:g} s at {result['rate_hz']:g} fps, {result['folds']} folds "
             f"grouped by fish (± sd over the folds; over the simulations where a row "
             f"has runs); tracker noise {result['noise_sd_bl']:.4f} BL", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in result["rows"]:
        if "skipped" in r["raw"]:
            lines.append(f"| {r['row']} | " + " | ".join(["n/a"] * 4)
                         + f" | not made: {r['raw']['skipped']} |")
            continue
        cells = [r["row"], _pm(r["raw"]["balanced_accuracy"]), _pm(r["raw"]["auc"]),
                 _pm(r["observed"]["balanced_accuracy"]), _pm(r["observed"]["auc"]),
                 _features_cell(r["observed"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------- command line
def add_arguments(p: argparse.ArgumentParser) -> None:
    """The blind test's flags on the ``compare`` parser."""
    p.add_argument("--discriminate", action="store_true",
                   help="blind test: can a classifier tell LifeFish's windows from the "
                        "recording's? (needs scikit-learn)")
    p.add_argument("--simulate", action="append", default=[], metavar="PRESET",
                   help="with --discriminate: a preset (name or JSON) to simulate in the "
                        "recording's arena and judge (repeatable; default: zebrafish when "
                        "no .npz is given)")
    p.add_argument("--window-s", type=float, default=windows.WINDOW_S,
                   help="with --discriminate: window length in seconds")
    p.add_argument("--stride-s", type=float, default=1.0,
                   help="with --discriminate: seconds between window starts")
    p.add_argument("--span", metavar="START,STOP",
                   help="with --discriminate: the seconds of the recording judged (e.g. "
                        "its second half); default: all of it")
    p.add_argument("--no-wall", action="store_true",
                   help="with --discriminate: leave the wall-distance features out")
    p.add_argument("--seed", type=int, default=0,
                   help="with --discriminate: seed of the simulations and folds")
    p.add_argument("--repeats", type=int, default=1,
                   help="with --discriminate: simulations of each --simulate preset "
                        "(seeds SEED to SEED+N-1), judged each in its own folds; its row "
                        "gives their mean and sd")


def _span(text: str | None, rec: Recording) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--span {text!r}: expected START,STOP in seconds") from None
    if not (0.0 <= a < b <= rec.duration_s + 1.0 / rec.fps):  # a frame over: rounding
        raise ValueError(f"--span {text!r}: need 0 <= START < STOP <= "
                         f"{rec.duration_s:.3f} (the recording's length in seconds)")
    return a, min(b, rec.duration_s)


def candidates(args, rec: Recording, part: Recording, default: str) -> list[Candidate]:
    """The .npz inputs (resampled to the recording's frame rate) and the --simulate
    presets, each simulated like ``part`` --repeats times; the default preset when
    neither is given."""
    from .core.params import load_preset

    out = []
    for path in (p for p in args.inputs if p.lower().endswith(".npz")):
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
        pos, arena = analysis.simulation_topview(data)
        pos = windows.resample(pos[..., :2], analysis.sample_rate(data), rec.fps)
        out.append(Candidate(f"LifeFish ({os.path.splitext(os.path.basename(path))[0]})",
                             pos, arena))
    for i, name in enumerate(args.simulate or ([] if out else [default])):
        params = load_preset(name)
        for run in range(args.repeats):
            pos, arena = simulate_like(part, params, args.seed + run)
            out.append(Candidate(f"LifeFish ({params.name or name})", pos, arena, i, run))
    return out


def run(args, track_kwargs: dict[str, Any], default: str) -> dict[str, Any]:
    """``compare --discriminate``: blind.md and blind.json in ``args.out``; raises
    NoSklearn, ValueError (bad flags) or the loader's TrackError."""
    from .core.tracks import load_tracks

    sklearn_parts()
    recs = [p for p in args.inputs if not p.lower().endswith(".npz")]
    if len(recs) != 1:
        raise ValueError(f"--discriminate needs exactly one recording (.npy, .csv or "
                         f"ZebraZoom .txt) among the inputs, got {len(recs)}")
    if not (args.window_s > 0 and args.stride_s > 0):
        raise ValueError("--window-s and --stride-s: must be positive seconds")
    if args.repeats < 1:
        raise ValueError(f"--repeats {args.repeats}: must be at least 1 (simulations of "
                         "each preset)")
    rec = load_tracks(recs[0], **track_kwargs)
    span = _span(args.span, rec)
    part = rec.window(*span) if span else rec
    result = blind_test(rec, candidates(args, rec, part, default), span=span,
                        window_s=args.window_s, stride_s=args.stride_s, seed=args.seed,
                        wall=not args.no_wall)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "blind.json"), "w", encoding="utf-8") as fh:
        json.dump(analysis.jsonable(result), fh, indent=2, allow_nan=False)
    with open(os.path.join(args.out, "blind.md"), "w", encoding="utf-8") as fh:
        fh.write(table_markdown(result))
    return result
