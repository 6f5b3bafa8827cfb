"""Fit a preset to a recording: direct estimates, then refinement by simulation.

Stage 1 (paper 3.2) is estimated from the speed trace: each sample is labelled
accelerate / glide / cruise / brake by its acceleration, runs of one label are bouts,
the decision interval is the median bout duration, and each bout of k intervals gives
k - 1 self-transitions and one transition to the next bout's module. Stage 2 (3.3) and
the physical limits are estimated from the same labels (thrust while accelerating,
drag while gliding and braking, speed and turn-rate limits).

Where the bursts come on a loose beat, the start rule of the beat replaces the counted
chain: nearly every decision a burst, shaped as the recording's (``_beat_estimate``),
refined on the burst's shape too (``BEAT_CORRECTIONS``, ``BEAT_TOLERANCES``).

Refinement simulates the preset in a tank of the arena's size and, each round, moves
the one parameter (``CORRECTIONS``: one parameter per statistic) whose statistic is
furthest from the recording by a damped secant step in log(parameter): estimation of a
monotone relation, not a general optimiser. When the rounds wander off (``PATIENCE``
rounds since the best that are ``LOST`` worse than it) the next starts again from the
best; the parameters that strayed rest until a new best and take half steps after. The
round closest to the recording (fewest statistics outside AIM x ``TOLERANCES``, then
the smallest mismatch) is kept.

Equation codes (R, B, T, C, H): docs/MODEL.md#equation-codes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field, fields, replace

import numpy as np

from . import analysis, likeness
from .arenas import start_positions, tank_for
from .params import ACCELERATE, BRAKE, CRUISE, GLIDE, GROUPS, FishParams
from .simulate import SimConfig, simulate
from .tracks import Recording

SMOOTH_S = 0.15  # moving average of the acceleration before labelling
CRUISE_SIGMA = 0.25  # |a| below this x robust std: cruise
BRAKE_SIGMA = 1.0  # a below -this x robust std: brake (between: glide)
PRIOR_COUNT = 0.5  # pseudo-count per transition, so no row is empty
# Each round simulates SIM_S seconds of MIN_SIM_FISH to MAX_SIM_FISH fish (the
# recording's count where it is in between), however long the recording: at 25 fps that
# is 3 or more 256-sample Welch segments per fish and axis for the spectrum's slope,
# and hundreds of bursts and thousands of accelerations for the others.
SIM_S = 40.0
MIN_SIM_FISH = 8
MAX_SIM_FISH = 16
# The recording's statistics (and the direct estimate) come from at most SAMPLE_S
# seconds of it: windows of WINDOW_S (at least WINDOW_SEGMENTS Welch segments) spread
# evenly over a longer recording.
SAMPLE_S = 300.0
WINDOW_S = 30.0
WINDOW_SEGMENTS = 4
ROUNDS = 50
CANDIDATES = 3  # fits from as many seeds; the likest (core/likeness.py) is kept
MAX_CANDIDATES = 9
CANDIDATE_STRIDE = 1000  # seed apart of two candidates
LIKENESS_SIMS = 8  # simulations of each candidate that judge its likeness
LIKENESS_SEED = 10_000  # their seeds start here (the fit's seed times LIKENESS_SIMS on)
LIKENESS_S = 60.0  # each as long as the recording's sample, at most (and its fish, 16)
CONTAINED_LIMIT = 0.005  # share of fish-steps held in the tank by the hard constraint
DAMPING = 0.8  # share of the secant step taken (the statistics are noisy)
WALL_VIEW_BL = 2.0  # first view range, and "near the wall" for the target matrix
WALL_FOLLOW_SHARE = 0.15  # wall time (within 1 BL) above which the fish follow the wall
MIN_WALL_BL = 0.75  # closest preferred wall distance (the containment is at 0.5 BL)
MIN_PULSE_S = 1.0 / 30.0  # shortest thrust pulse: half a tail beat of a 15 Hz burst,
# and two steps of the default 60 Hz simulation, so that the step resolves it
PATIENCE = 3  # rounds since the best, at least LOST worse than it, before going back
LOST = 2.0  # two more statistics out of tolerance than the best round
AIM = 0.5  # the fit aims at this share of each tolerance: it scores, orders and stops
# on the mismatch over AIM (``aimed``), behind the count out of tolerance (``score``).
# A blind test tells apart fish as far off as the tolerances allow: held out, the 8
# fish read 0.664 aimed at the whole tolerances, 0.639 at half, 0.678 at 0.3 (compare
# --repeats 3 with one fold split for every run; docs/REAL_FISH.md)
DONE = 0.25  # every statistic within this share of its aim: the fit is done
STALL = 25  # rounds without a new best after which the fit stops (it has converged,
# or the model cannot get closer: a round costs one simulation of SIM_S seconds)
MIN_JITTER = 0.02  # rad/s: the smallest refined jitter (below it the model's own
# turns set the 10th percentile, and the rounds go to the other statistics)
JITTER_P10 = 0.12566  # 10th percentile of |z|, z standard normal (the jitter's start)
WALL_BRAKE_S = 0.8  # glass brake of a wall-follower whose base preset has none
GLASS_BRAKE_PCT = 1.0  # H4 of a fish that does not follow the glass: this percentile of
# its times to contact (the 15 zebrafish's first half: 0.49 s; a wall-follower keeps
# WALL_BRAKE_S, its brake holding it along the glass with H1)
MIN_CLOSING = 100  # samples closing on the glass, at least, for that percentile
REST_ON = 0.15  # share of samples at rest (analysis.REST_BL_S) that switches B1 on
BEAT_CV = 0.75  # bursts spaced more regularly than this (burst_interval_cv; 1 at random;
# the 8 zebrafish 0.70, their first half 0.63, their second 1.0)
# are a beat: the beat's start rule (B2-B3, R4, T2-T3) replaces the labelled chain
BEAT_ACCELERATE = 0.9  # a beating fish's chain: this share of each row to accelerate
MIN_STARTLES = 3  # fewer startles in the recording say nothing of their rate: off
STARTLE_CALM_S = 0.15  # S1: a fast start's flight calms over this (fear 1 to FLEEING
# in 3 of them, 0.45 s: the 8 zebrafish's fastest starts are over within half a second)
BEAT_FORCE_CV = 0.3  # the burst variety's start (B3), refined on the kurtosis
MAX_TURN_VARIETY = 45.0  # deg: a beating fit's a_phi at most this (its start and its
# refinement; a fit without the beat keeps the base's), so no burst pushes more
# sideways than forward (R(a) is uniform in [-a, a]); the turn statistics leave a
# family from 17 to 89 degrees, the widest told apart (docs/REAL_FISH.md)
BEAT_COUNTER_STEER = 0.0  # T4: a beating wall-follower's lead stops its steer, never
# reverses it (a quick pulsing fish steered back every step at the glass, dithering)

# statistic -> (kind, tolerance): "rel" |s/r - 1|, "abs" |s - r|, "kurt" ratio of k + 3.
TOLERANCES: dict[str, tuple[str, float]] = {
    "speed_median": ("rel", 0.30), "speed_cv": ("rel", 0.30),
    "accel_skewness": ("abs", 0.6), "accel_kurtosis": ("kurt", 2.0),
    "turn_rate_median": ("rel", 0.40), "turn_rate_p10": ("rel", 0.50),
    "turn_rate_p90": ("rel", 0.40),
    "burst_rate": ("rel", 0.35),
    "spectrum_slope": ("abs", 0.7), "wall_share": ("abs", 0.15),
    "rest_share": ("abs", 0.10),
}
# the burst's shape (analysis.burst_shape): statistics of a beating fit only
BEAT_TOLERANCES: dict[str, tuple[str, float]] = {
    "burst_coast_time": ("rel", 0.25), "burst_turn_after": ("abs", 0.15),
    "burst_coast_power": ("abs", 0.3),
}

# (group, parameter, statistic, sign of d statistic / d parameter). One line per
# parameter; a statistic with two lines uses the first that can move: a parameter at
# the end of its range, or at 0 where 0 is off (the thrust pulse, wall-following: the
# direct estimate's start rule decides whether they are on), hands over to the next.
# The thrust pulse moves at constant impulse (force x pulse_time): at a given speed and
# burst rate the skewness is set by how brief the burst is, not by its size.
Correction = tuple[str, str, str, int]
Line = tuple[str, str]  # a correction's (group, parameter)
_TURNS_WALLS_REST: tuple[Correction, ...] = (  # the lines every fit shares
    ("actuator", "turn_jitter", "turn_rate_p10", +1),
    ("accelerate", "body_radius", "turn_rate_p90", -1),
    ("habitat", "wall_distance", "wall_share", -1),
    ("habitat", "wall_weight", "wall_share", +1),
    ("senses", "view_range", "wall_share", -1),
    ("glide", "rest_speed", "rest_share", +1),
)
CORRECTIONS: tuple[Correction, ...] = (
    ("glide", "area_v", "speed_median", -1),
    ("accelerate", "force", "speed_cv", +1),
    ("selection", "decision_interval", "burst_rate", -1),
    ("accelerate", "pulse_time", "accel_skewness", -1),
    ("glide", "area_w", "turn_rate_median", -1),
) + _TURNS_WALLS_REST
# A beating fit (``_beat_estimate``) moves the burst's own parameters instead: the
# force on the speed (the coast has no glide drag, R4), the coast on the coast and its
# power on the coast's shape (R5), the turn variety on the turn rate (the glide's
# angular drag acts in a tenth of the decisions), the settle on the turn left after
# the peak (T3), the burst variety on the kurtosis (B3).
BEAT_CORRECTIONS: tuple[Correction, ...] = (
    ("accelerate", "force", "speed_median", +1),
    ("accelerate", "coast_time", "burst_coast_time", +1),
    ("accelerate", "coast_power", "burst_coast_power", +1),
    ("selection", "decision_interval", "burst_rate", -1),
    ("accelerate", "pulse_time", "accel_skewness", -1),
    ("startle", "boost", "accel_kurtosis", +1),
    ("accelerate", "force_cv", "accel_kurtosis", +1),
    ("accelerate", "a_phi", "turn_rate_median", +1),
    ("accelerate", "turn_settle", "burst_turn_after", +1),
) + _TURNS_WALLS_REST
# parameter -> the parameter whose 0 switches it off
OFF_AT_ZERO = {("actuator", "turn_jitter"): ("actuator", "turn_jitter"),
               ("accelerate", "pulse_time"): ("accelerate", "pulse_time"),
               ("habitat", "wall_distance"): ("habitat", "wall_distance"),
               ("habitat", "wall_weight"): ("habitat", "wall_distance"),
               ("glide", "rest_speed"): ("glide", "rest_speed"),
               ("startle", "boost"): ("startle", "rate")}


def _tolerance(stat: str) -> tuple[str, float]:
    return TOLERANCES[stat] if stat in TOLERANCES else BEAT_TOLERANCES[stat]


def mismatch(stat: str, sim: float | None, rec: float | None) -> float:
    """|difference| in units of the statistic's tolerance (1 = at the limit; nan if unknown)."""
    if sim is None or rec is None or not (math.isfinite(sim) and math.isfinite(rec)):
        return math.nan
    kind, tol = _tolerance(stat)
    if kind == "rel":
        return abs(sim / rec - 1.0) / tol if rec else math.inf
    if kind == "kurt":
        a, b = sim + 3.0, rec + 3.0
        return abs(math.log(a / b)) / math.log(tol) if a > 0 and b > 0 else math.inf
    return abs(sim - rec) / tol


def aimed(stat: str, sim: float | None, rec: float | None) -> float:
    """``mismatch`` in units of the fit's aim, AIM x the tolerance."""
    return mismatch(stat, sim, rec) / AIM


def _measure(stat: str, value: float) -> float:
    """The scale the corrections work on: log for ratio statistics, else as is."""
    kind = _tolerance(stat)[0]
    if kind == "rel":
        return math.log(max(value, 1e-9))
    if kind == "kurt":
        return math.log(max(value + 3.0, 1e-9))
    return value


# -------------------------------------------------------------------- stage 1
def label_speed(speed: np.ndarray, fs: float) -> np.ndarray:
    """Module labels (T, N) from a speed trace (BL/s), -1 where the speed is undefined.

    The acceleration (central differences, then a SMOOTH_S moving average) is compared
    with its robust std s: above CRUISE_SIGMA s accelerate, within +-CRUISE_SIGMA s
    cruise, down to -BRAKE_SIGMA s glide, below that brake.
    """
    acc = analysis.central_difference(np.asarray(speed, dtype=float), fs)
    width = max(1, int(round(SMOOTH_S * fs)))
    kernel = np.ones(width) / width
    smooth = np.full_like(acc, np.nan)
    for k in range(acc.shape[1]):
        smooth[:, k] = np.convolve(acc[:, k], kernel, mode="same")
    fin = smooth[np.isfinite(smooth)]
    sigma = 1.4826 * float(np.median(np.abs(fin - np.median(fin)))) if fin.size else 1.0
    labels = np.full(acc.shape, -1, dtype=np.int8)
    labels[smooth > CRUISE_SIGMA * sigma] = ACCELERATE
    labels[np.abs(smooth) <= CRUISE_SIGMA * sigma] = CRUISE
    labels[(smooth < -CRUISE_SIGMA * sigma) & (smooth >= -BRAKE_SIGMA * sigma)] = GLIDE
    labels[smooth < -BRAKE_SIGMA * sigma] = BRAKE
    return labels


def bouts(labels: np.ndarray) -> list[list[tuple[int, int]]]:
    """Per unbroken stretch of one fish: its bouts as (module, length in samples)."""
    out = []
    for k in range(labels.shape[1]):
        col = labels[:, k].astype(np.int64)
        cuts = np.flatnonzero(np.diff(col)) + 1
        starts = np.concatenate(([0], cuts))
        lengths = np.diff(np.concatenate((starts, [col.size])))
        run: list[tuple[int, int]] = []
        for s, n in zip(starts, lengths):
            if col[s] < 0:
                if run:
                    out.append(run)
                run = []
            else:
                run.append((int(col[s]), int(n)))
        if run:
            out.append(run)
    return out


def decision_interval(runs: list[list[tuple[int, int]]], fs: float) -> float:
    """Median duration (s) of the bouts that are not cut by the start or end of a run."""
    inner = [n for run in runs for _, n in run[1:-1]]
    if not inner:
        inner = [n for run in runs for _, n in run]
    return float(np.median(inner)) / fs


def transition_counts(runs: list[list[tuple[int, int]]], interval_samples: float
                      ) -> np.ndarray:
    """4x4 counts: a bout of k intervals is k - 1 self-transitions, then one onward."""
    counts = np.zeros((4, 4))
    for run in runs:
        for i, (m, n) in enumerate(run):
            counts[m, m] += max(1, int(round(n / interval_samples))) - 1
            if i + 1 < len(run):
                counts[m, run[i + 1][0]] += 1
    return counts


def matrix_from_counts(counts: np.ndarray, prior: float = PRIOR_COUNT) -> tuple:
    """Row-stochastic matrix (rounded to 4 places, rows summing to 1) from counts."""
    c = np.asarray(counts, dtype=float) + prior
    m = np.round(c / c.sum(axis=1, keepdims=True), 4)
    m[:, -1] = 1.0 - m[:, :-1].sum(axis=1)
    return tuple(tuple(float(x) for x in row) for row in m)


def estimate_chain(labels: np.ndarray, fs: float) -> tuple[float, np.ndarray]:
    """(decision interval in s, transition counts) from per-sample module labels."""
    runs = bouts(labels)
    if not runs:
        return 0.25, np.zeros((4, 4))
    interval = decision_interval(runs, fs)
    return interval, transition_counts(runs, interval * fs)


# -------------------------------------------------------------------- stage 2
def _robust_mean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else math.nan


def _clip(group: str, name: str, value: float) -> float:
    """``value`` held inside the parameter's range from params.py."""
    meta = next(f.metadata for f in fields(GROUPS[group]) if f.name == name)
    return float(min(max(value, meta["lo"]), meta["hi"]))


def direct_estimate(rec: Recording, base: FishParams, name: str = "Fitted",
                    seed: int = 0) -> FishParams:
    """A preset from the recording's own statistics, before any simulation.

    Body length from the recording; max speed the 99.5th percentile of speed; the
    stage-1 chain from the labelled speed trace (``estimate_chain``); force = mass x
    the median acceleration while accelerating; translational drag from
    gliding (eq. 13, -a = D_v u with D_v = C_D rho S u^2 / 2); brake multiplier from the
    braking decelerations (eq. 15); max angular speed the 99th percentile turn rate.
    The target-oriented matrix is counted from the samples within WALL_VIEW_BL of the
    border, which is also the first view range. Top-view data keeps the fish level
    (pitch variety 0, max pitch at its lowest, 1 degree).
    """
    fs, blm, whole = rec.fps, rec.body_length_m, rec
    rec = sample_windows(rec)
    kin = analysis.topview_kinematics(rec.position, fs)
    speed, acc = kin["speed"], kin["acceleration"]
    labels = label_speed(speed, fs)
    interval, counts = estimate_chain(labels, fs)
    near = analysis.border_distance(rec.position[..., :2], rec.arena) < WALL_VIEW_BL
    _, wall_counts = estimate_chain(np.where(near, labels, -1), fs)
    sp = speed[np.isfinite(speed)]
    d = base.to_dict()
    d["name"] = name
    d["description"] = (f"Fitted by lifefish fit (seed {seed}) to {rec.source}: "
                        f"{whole.position.shape[1]} fish, {whole.duration_s:.0f} s at "
                        f"{fs:g} fps, "
                        f"body length {blm:g} m; started from the {base.name} preset.")
    d["fin"]["body_length"] = blm
    d["actuator"]["max_speed"] = _clip("actuator", "max_speed", np.percentile(sp, 99.5) * blm)
    turn = kin["turn_rate"][np.isfinite(kin["turn_rate"])]
    if turn.size:
        d["actuator"]["max_angular_speed"] = _clip("actuator", "max_angular_speed",
                                                   float(np.percentile(turn, 99)))
    d["selection"]["decision_interval"] = _clip("selection", "decision_interval",
                                                max(interval, 1.0 / 60.0))
    d["selection"]["free_matrix"] = [list(r) for r in matrix_from_counts(counts)]
    d["selection"]["target_matrix"] = [list(r) for r in matrix_from_counts(wall_counts)]
    a_acc = _robust_mean(np.where(labels == ACCELERATE, acc, np.nan)) * blm
    if math.isfinite(a_acc) and a_acc > 0:
        d["accelerate"]["force"] = _clip("accelerate", "force", base.accelerate.mass * a_acc)
    u3 = (speed * blm) ** 3
    glide = _robust_mean(np.where(labels == GLIDE, -acc * blm / np.maximum(u3, 1e-12), np.nan))
    g = base.glide
    if math.isfinite(glide) and glide > 0:
        d["glide"]["area_v"] = _clip("glide", "area_v", 2 * glide / (g.c_d * g.rho))
        brake = _robust_mean(np.where(labels == BRAKE, -acc * blm / np.maximum(u3, 1e-12),
                                      np.nan))
        if math.isfinite(brake):
            d["brake"]["b_v"] = _clip("brake", "b_v", max(brake / glide, 1.0))
    if rec.position.shape[-1] == 2:  # a top view says nothing of pitch: keep level
        d["accelerate"]["a_theta"] = 0.0
        d["posture"]["max_pitch"] = _clip("posture", "max_pitch", 0.0)
    d["senses"]["view_range"] = _clip("senses", "view_range", WALL_VIEW_BL * blm)
    _pulse_estimate(d, labels, acc * blm, fs, base)
    _beat_estimate(d, kin, fs)
    _jitter_estimate(d, turn)
    _rest_estimate(d, sp, blm)
    _wall_estimate(d, rec, base, float(np.percentile(sp, 90)) if sp.size else 0.0)
    _counter_estimate(d)
    _startle_estimate(d, acc, fs)
    return FishParams.from_dict(d)


def _startle_estimate(d: dict, acc: np.ndarray, fs: float) -> None:
    """Start rule of the spontaneous startles (S1), into the preset dict ``d``: the
    recording's own rate (``analysis.startle_onsets`` over its fish-seconds), each
    flight calmed over STARTLE_CALM_S; off (rate 0) where it has fewer than
    MIN_STARTLES, whatever the base's."""
    onsets, seconds = analysis.startle_onsets(acc, fs)
    rate = onsets / seconds if onsets >= MIN_STARTLES else 0.0
    d["startle"]["rate"] = _clip("startle", "rate", rate)
    if d["startle"]["rate"] > 0:
        d["startle"]["calm_time"] = _clip("startle", "calm_time", STARTLE_CALM_S)


def _pulse_estimate(d: dict, labels: np.ndarray, acc: np.ndarray, fs: float,
                    base: FishParams) -> None:
    """Start rule of the thrust pulse (R3), into the preset dict ``d``.

    On where the acceleration is positively skewed (eq. 1): bursts sharper than the
    coasts, which a force held for a whole interval cannot give. A pulse of P fades
    in and out over min(P, r), r the ramp time, and so lasts ``pulse_span`` P +
    min(P, r): P is the one whose span is the median accelerate bout (at least
    MIN_PULSE_S); the force gives the bout's speed gain within
    it (mass x the median acceleration while accelerating x bout / P: the same impulse
    as the force held over the bout); the decision interval is at least the span.
    """
    if not analysis.skewness(acc) > 0:
        d["accelerate"]["pulse_time"] = 0.0
        return
    runs = bouts(labels)
    inner = [n for run in runs for m, n in run[1:-1] if m == ACCELERATE]
    if not inner:
        return
    ramp = d["actuator"].get("ramp_time", base.actuator.ramp_time)
    bout = float(np.median(inner)) / fs
    pulse = _clip("accelerate", "pulse_time", max(bout - ramp, bout / 2.0, MIN_PULSE_S))
    d["accelerate"]["pulse_time"] = pulse
    a_acc = _robust_mean(np.where(labels == ACCELERATE, acc, np.nan))
    if math.isfinite(a_acc) and a_acc > 0:
        d["accelerate"]["force"] = _clip("accelerate", "force",
                                         base.accelerate.mass * a_acc * bout / pulse)
    d["selection"]["decision_interval"] = max(d["selection"]["decision_interval"],
                                              pulse_span(pulse, ramp))


def _beat_estimate(d: dict, kin: dict[str, np.ndarray], fs: float) -> None:
    """Start rule of the beat, into the preset dict ``d``: on where the fish pulse (R3)
    and their bursts come more regularly than BEAT_CV (``analysis.burst_interval_cv``).
    Each chain row goes BEAT_ACCELERATE to accelerate (the rest as counted), so that
    nearly every decision is a burst: the interval is that share over the burst rate,
    its variety (B2) the bursts' own CV. The burst's shape comes from the recording's
    (``analysis.burst_shape``): the pulse half the rise (its fade-in is the other half)
    at the R3 estimate's impulse, the coast (R4-R5) its coast time and power; the fish
    see the glass from as far as a fast burst (the speed's 90th percentile) carries
    them, pulse and coast (at least WALL_VIEW_BL: else the glass brake, H4, cuts the
    bursts short near it); the turn leads by half the pulse (T2) and settles over half
    the coast window (T3), turned by a force of its own, the burst's (T2); the burst
    variety (B3) starts at BEAT_FORCE_CV, the turn variety at most MAX_TURN_VARIETY
    (the refinement's bound, ``_bounded``). Off otherwise: the seven at 0, whatever the
    base's."""
    sel, acc, u = d["selection"], d["accelerate"], kin["speed"]
    m = analysis.burst_metrics(u, kin["turn_rate"], fs)
    cv, rate = m["burst_interval_cv"], m["burst_rate"]
    coast, rise = m["burst_coast_time"], m["burst_rise_time"]
    sel["interval_cv"] = 0.0
    for name in ("coast_time", "coast_power", "turn_lead", "turn_force", "turn_settle",
                 "force_cv"):
        acc[name] = 0.0
    if not (acc["pulse_time"] > 0 and cv < BEAT_CV and rate > 0
            and math.isfinite(coast) and math.isfinite(rise)):
        return
    sel["decision_interval"] = _clip("selection", "decision_interval",
                                     BEAT_ACCELERATE / rate)
    sel["interval_cv"] = _clip("selection", "interval_cv", cv)
    for key in ("free_matrix", "target_matrix"):
        sel[key] = [_beat_row(row) for row in sel[key]]
    pulse = _clip("accelerate", "pulse_time", max(rise / 2.0, MIN_PULSE_S))
    acc["force"] = _clip("accelerate", "force", acc["force"] * acc["pulse_time"] / pulse)
    acc["pulse_time"] = pulse
    acc["coast_time"] = _clip("accelerate", "coast_time", coast)
    if math.isfinite(m["burst_coast_power"]):  # R5: the coast's shape, as tracked
        acc["coast_power"] = _clip("accelerate", "coast_power", m["burst_coast_power"])
    reach = float(np.nanpercentile(u, 90)) * (pulse_span(pulse, d["actuator"]["ramp_time"])
                                              + coast)  # BL a fast burst carries the fish
    d["senses"]["view_range"] = _clip("senses", "view_range", max(reach, WALL_VIEW_BL)
                                      * d["fin"]["body_length"])
    acc["turn_lead"] = _clip("accelerate", "turn_lead", pulse / 2.0)
    acc["turn_force"] = acc["force"]  # T2: the turn's own, so the force line moves the
    # speed alone (the torque's share of a stronger push overshoots the aim: the fish
    # dither, at twice this force a third of them at rest)
    acc["turn_settle"] = _clip("accelerate", "turn_settle", analysis.BURST_COAST_S / 2.0)
    acc["force_cv"] = BEAT_FORCE_CV
    acc["a_phi"] = min(acc["a_phi"], MAX_TURN_VARIETY)


def _beat_row(row: list[float]) -> list[float]:
    """A chain row that goes BEAT_ACCELERATE to accelerate, the rest shared as counted."""
    rest = sum(row[1:])
    others = [x / rest for x in row[1:]] if rest > 0 else [1.0 / (len(row) - 1)] * (
        len(row) - 1)
    return [BEAT_ACCELERATE] + [(1.0 - BEAT_ACCELERATE) * x for x in others]


def beats(params: FishParams) -> bool:
    """Whether a preset is a beating fit's (``_beat_estimate``): a rhythm and a coast."""
    return _beating(params.selection.interval_cv, params.accelerate.coast_time)


def _beating(interval_cv: float, coast_time: float) -> bool:
    """``beats``' rule on the two values (a preset's or a preset dict's)."""
    return interval_cv > 0 and coast_time > 0


def _counter_estimate(d: dict) -> None:
    """Start rule of the counter-steer (T4), into the preset dict ``d``: BEAT_COUNTER_STEER
    for beating wall-followers (a rhythm, a coast and a wall distance), whose quick
    pulsing fish meet the glass all the time and dithered there while the lead steered
    them back; whole (1) otherwise (in open water the whole damping aims better: the 15
    zebrafish's fits read 0.78-0.81 blind with 0, 0.75 with 1)."""
    beat = _beating(d["selection"]["interval_cv"], d["accelerate"]["coast_time"])
    walls = d["habitat"]["wall_distance"] > 0
    d["senses"]["counter_steer"] = BEAT_COUNTER_STEER if beat and walls else 1.0


def _jitter_estimate(d: dict, turn: np.ndarray) -> None:
    """Start rule of the turn jitter (J1), into the preset dict ``d``: on where the
    recording's slowest turns are not straight (a 10th percentile of the turn rate
    above 0), with the sd whose |rate| has that 10th percentile (JITTER_P10 sd, the
    half-normal's) and the base's correlation time; refinement then moves the sd on the
    10th percentile (the model's own turns add to the jitter's)."""
    p10 = float(np.percentile(turn, 10)) if turn.size else 0.0
    d["actuator"]["turn_jitter"] = (_clip("actuator", "turn_jitter", p10 / JITTER_P10)
                                    if p10 > 0 else 0.0)


def _rest_estimate(d: dict, speed: np.ndarray, blm: float) -> None:
    """Start rule of bout and rest (B1), into the preset dict ``d``: on where more than
    REST_ON of the samples are at rest (slower than analysis.REST_BL_S), with the rest
    speed the 10th percentile of the moving samples' speed; refinement moves it on the
    share at rest."""
    moving = speed[speed >= analysis.REST_BL_S]
    if np.mean(speed < analysis.REST_BL_S) > REST_ON and moving.size:
        d["glide"]["rest_speed"] = _clip("glide", "rest_speed",
                                         float(np.percentile(moving, 10)) * blm)
    else:
        d["glide"]["rest_speed"] = 0.0


def pulse_span(pulse: float, ramp: float) -> float:
    """Seconds a thrust pulse of ``pulse`` lasts with its fade in and out (R3)."""
    return pulse + min(pulse, ramp)


def _wall_estimate(d: dict, rec: Recording, base: FishParams, fast: float) -> None:
    """Start rule of wall-following (H1, H4), into the preset dict ``d``.

    On where the fish spend more than WALL_FOLLOW_SHARE of the time within 1 BL of the
    border: the preferred distance is the median border distance (BL) of the samples
    within WALL_VIEW_BL of it (at least MIN_WALL_BL), the weight the base preset's, and
    the glass brake the base's (WALL_BRAKE_S where it has none). Off (0) otherwise: the
    glass brake the recording's (``_glass_brake``), and the glass seen from at least as
    far as a ``fast`` fish (BL/s, the 90th percentile) covers in the brake time, where
    the brake would start to slow it, so it turns off the glass before it brakes.
    """
    each = analysis.border_distance(rec.position[..., :2], rec.arena)  # (T, n) BL
    dist = each[np.isfinite(each)]
    if not dist.size or analysis.wall_share(rec.position, rec.arena) <= WALL_FOLLOW_SHARE:
        d["habitat"]["wall_distance"] = 0.0
        brake = d["habitat"]["wall_brake"] = _glass_brake(each, rec.fps,
                                                          base.habitat.wall_brake)
        sight = fast * brake * d["fin"]["body_length"]
        d["senses"]["view_range"] = _clip("senses", "view_range",
                                          max(d["senses"]["view_range"], sight))
        return
    near = dist[dist < WALL_VIEW_BL]
    h = base.habitat
    d["habitat"]["wall_distance"] = _clip("habitat", "wall_distance",
                                          max(float(np.median(near)), MIN_WALL_BL))
    d["habitat"]["wall_weight"] = h.wall_weight if h.wall_weight > 0 else 0.5
    d["habitat"]["wall_brake"] = h.wall_brake if h.wall_brake > 0 else WALL_BRAKE_S


def _glass_brake(dist: np.ndarray, fps: float, brake: float) -> float:
    """H4's brake time T_b of fish that do not follow the glass, read off the recording's
    border distances (T, n):
    the GLASS_BRAKE_PCT percentile of its times to contact (``analysis.closing_times``),
    the shortest the fish allow themselves, as T_b keeps every one at least T_b (a
    brake longer than that slows them from further off than the fish slow). ``brake``
    (the base's) where fewer than MIN_CLOSING samples close on the glass."""
    ttc = analysis.closing_times(dist, fps)
    if ttc.size < MIN_CLOSING:
        return brake
    return _clip("habitat", "wall_brake", float(np.percentile(ttc, GLASS_BRAKE_PCT)))


# ------------------------------------------------------------------ refinement
STATS = tuple(TOLERANCES)
Progress = Callable[[float, str], bool | None]


@dataclass
class FitResult:
    """The fitted preset, the recording's statistics and each round's."""

    params: FishParams
    target: dict[str, float]
    before: dict[str, float]
    after: dict[str, float]
    rounds: list[dict[str, float]] = field(default_factory=list)
    likeness: list[float] = field(default_factory=list)  # each candidate's distance


def sample_windows(rec: Recording, total_s: float = SAMPLE_S,
                   window_s: float = WINDOW_S) -> Recording:
    """The recording itself when at most ``total_s`` long, else windows of ``window_s``
    (at least WINDOW_SEGMENTS Welch segments) spread evenly over it, ``total_s`` in
    all, two NaN frames between two (a break every statistic respects: no central
    difference spans two windows)."""
    n_t = rec.position.shape[0]
    width = max(int(round(window_s * rec.fps)), WINDOW_SEGMENTS * analysis.WELCH_SEGMENT)
    count = max(1, int(total_s * rec.fps) // width)
    if n_t <= count * width:
        return rec
    starts = np.linspace(0, n_t - width, count).round().astype(int)
    gap = np.full((2, *rec.position.shape[1:]), np.nan)
    parts = [p for a in starts for p in (rec.position[a:a + width], gap)][:-1]
    return Recording(np.concatenate(parts), rec.fps, rec.arena, rec.body_length_m,
                     rec.unit_per_bl, rec.source)


def simulated_stats(params: FishParams, rec: Recording, seed: int, n_fish: int | None = None,
                    seconds: float | None = None) -> dict[str, float]:
    """Top-view metrics of ``params`` simulated in the recording's arena at its frame
    rate: SIM_S seconds of the recording's fish count held within MIN_SIM_FISH to
    MAX_SIM_FISH, whatever the recording's length."""
    n = n_fish or min(max(rec.position.shape[1], MIN_SIM_FISH), MAX_SIM_FISH)
    secs = seconds or SIM_S
    tank = tank_for(rec, params.senses.view_range)
    cfg = SimConfig(tank=tank, fps=rec.fps, n_frames=int(secs * rec.fps) + 1, seed=seed)
    start = start_positions(tank, n, seed, params.fin.body_length,
                            level=rec.position.shape[-1] == 2)
    res = simulate([params] * n, cfg, initial_position=start)
    data = {"position": res.position, "tank_matrix": res.tank_matrix,
            "tank_size": res.tank_size, "body_length": res.body_length}
    pos, arena = analysis.simulation_topview(data)
    if rec.position.shape[-1] == 2:
        pos = pos[..., :2]
    out = analysis.topview_metrics(pos, rec.fps, arena)
    out["contained_share"] = float(res.contained_count.sum()) / (n * secs / cfg.dt)
    return out


def score(sim: dict[str, float], target: dict[str, float],
          stats: tuple[str, ...] = STATS) -> float:
    """Statistics outside tolerance (hard containment above CONTAINED_LIMIT counts as
    two: fish held against the wall are worse than any one statistic missed), plus half
    the share of them outside the fit's aim (``aimed`` over 1) and a thousandth of the
    mean squared aimed mismatch (each capped at 10): under 0.6 together, so they only
    rank rounds with as many statistics out of tolerance."""
    tol = [x for x in (mismatch(k, sim[k], target[k]) for k in stats) if math.isfinite(x)]
    aim = [min(x / AIM, 10.0) for x in tol]  # ``aimed``, capped
    n = max(len(tol), 1)
    walls = sim.get("contained_share", 0.0) > CONTAINED_LIMIT
    return float(sum(x > 1.0 for x in tol) + 2 * walls
                 + 0.5 * sum(x > 1.0 for x in aim) / n + sum(x * x for x in aim) / (1000.0 * n))


def _default_slope(stat: str) -> float:
    """|d measure / d log(parameter)| assumed before a secant is known."""
    return 1.0 if _tolerance(stat)[0] != "abs" else 0.1


def _step(p: float, stat: str, now: float, goal: float, slope: float | None,
          sign: int, damping: float = DAMPING) -> float:
    """One damped secant step in log(p) toward ``goal``, at most a factor 2."""
    gap = damping * (_measure(stat, goal) - _measure(stat, now))
    s = slope if slope is not None and slope * sign > 0 else sign * _default_slope(stat)
    return p * math.exp(max(-math.log(2.0), min(math.log(2.0), gap / s)))


def _value(params: FishParams, group: str, name: str) -> float:
    return float(getattr(getattr(params, group), name))


def _slope(history: list[tuple[FishParams, dict]], group: str, name: str,
           stat: str, corrections: tuple[Correction, ...] = CORRECTIONS) -> float | None:
    """d statistic / d log(parameter) from the last round that changed only it."""
    tied = {(group, name)} | ({("accelerate", "force")} if name == "pulse_time" else set())
    others = [(g, n) for g, n, _, _ in corrections if (g, n) not in tied]
    for (p0, s0), (p1, s1) in zip(history[-2::-1], history[:0:-1]):
        x0, x1 = _value(p0, group, name), _value(p1, group, name)
        if (x0 > 0 and x1 > 0 and x0 != x1 and math.isfinite(s0[stat])
                and all(_value(p0, g, n) == _value(p1, g, n) for g, n in others)):
            return (_measure(stat, s1[stat]) - _measure(stat, s0[stat])) / math.log(x1 / x0)
    return None


def correct(params: FishParams, history: list[tuple[FishParams, dict]],
            target: dict[str, float], damping: float | Mapping[Line, float] = DAMPING,
            corrections: tuple[Correction, ...] = CORRECTIONS,
            resting: Collection[Line] = ()) -> FishParams:
    """One CORRECTIONS parameter moved by a secant step (a share ``damping`` of it, or
    of its own entry where ``damping`` maps (group, name) to a share) on its own
    statistic: the one whose statistic is furthest out, skipping parameters held at
    their range's end, those whose last move did not change their statistic at all and
    the ``resting`` ones.
    ``history[-1]`` is the round of ``params``. Returns ``params`` itself when nothing
    is left to correct."""
    now = history[-1][1]
    todo = [(aimed(stat, now[stat], target[stat]), g, n, stat, sign)
            for g, n, stat, sign in corrections]
    for m, group, name, stat, sign in sorted(todo, key=lambda t: -t[0] if math.isfinite(
            t[0]) else 0.0):
        if not (math.isfinite(m) and m > 0.25):
            continue
        switch = OFF_AT_ZERO.get((group, name))
        if (group, name) in resting or (switch is not None
                                        and _value(params, *switch) == 0.0):
            continue
        slope = _slope(history, group, name, stat, corrections)
        if slope == 0.0:  # its last move left the statistic exactly as it was (below
            continue  # what the simulation resolves): the next line takes the round
        x = max(_value(params, group, name), 1e-6)
        share = (damping.get((group, name), DAMPING) if isinstance(damping, Mapping)
                 else damping)
        new = _bounded(params, group, name,
                       _clip(group, name, _step(x, stat, now[stat], target[stat], slope,
                                                sign, share)))
        if abs(new - x) > 1e-3 * x:
            return _moved(params, group, name, new)
    return params


def _moved(params: FishParams, group: str, name: str, new: float) -> FishParams:
    """``params`` with one CORRECTIONS parameter at ``new``. The pulse moves at
    constant impulse (force x pulse); a decision interval shorter than the pulse's
    span (``pulse_span``) shortens the pulse to fit, at constant impulse too."""
    a = params.accelerate
    pulse = a.pulse_time
    if (group, name) == ("accelerate", "pulse_time"):
        pulse = new
    elif (group, name) == ("selection", "decision_interval") and pulse > 0:
        params = params.replace(group, decision_interval=new)
        pulse = max(min(pulse, _longest_pulse(new, params.actuator.ramp_time)), MIN_PULSE_S)
    else:
        return params.replace(group, **{name: new})
    return params.replace("accelerate", pulse_time=pulse,
                          force=_clip("accelerate", "force", a.force * a.pulse_time / pulse))


def _longest_pulse(interval: float, ramp: float) -> float:
    """The longest pulse whose span fits ``interval`` (inverse of ``pulse_span``)."""
    return max(interval - ramp, interval / 2.0)


def _bounded(params: FishParams, group: str, name: str, value: float) -> float:
    """``value`` kept consistent with the rest: a decision interval of at least one
    60 Hz step and, with a thrust pulse, at least the shortest pulse and its fade; a
    pulse no longer than the interval less its fade; a preferred wall distance of at
    least MIN_WALL_BL; a turn jitter of at least MIN_JITTER; a turn variety of at most
    MAX_TURN_VARIETY."""
    ramp = params.actuator.ramp_time
    pulse = params.accelerate.pulse_time
    if (group, name) == ("selection", "decision_interval"):
        return max(value, 1.0 / 60.0, pulse_span(MIN_PULSE_S, ramp) if pulse > 0 else 0.0)
    if (group, name) == ("accelerate", "pulse_time"):
        return max(min(value, _longest_pulse(params.selection.decision_interval, ramp)),
                   MIN_PULSE_S)
    if (group, name) == ("habitat", "wall_distance"):
        return max(value, MIN_WALL_BL)
    if (group, name) == ("actuator", "turn_jitter"):
        return max(value, MIN_JITTER)
    if (group, name) == ("accelerate", "a_phi"):
        return min(value, MAX_TURN_VARIETY)
    return value


def fit(rec: Recording, base: FishParams, *, seed: int = 0, rounds: int = ROUNDS,
        name: str = "Fitted", progress: Progress | None = None,
        candidates: int = CANDIDATES) -> FitResult:
    """``candidates`` fits (``refine``), the first with ``seed``, the others with seeds
    CANDIDATE_STRIDE apart; the one whose windows look likest to the recording's is kept
    (``likeness``: LIKENESS_SIMS simulations each of the sample's fish, at most
    MAX_SIM_FISH, for its length, at most LIKENESS_S; the same seeds for every one).
    The statistics leave a family of presets that meet them all (a wide turn variety
    with a heavy body, or a narrow one with a light body), which the blind test tells
    apart; the windows' own AUCs rank them as it does. ``progress(fraction, text)`` is
    called after each simulation; returning False stops early (the best preset so far
    is returned). Same seed, same preset; one candidate is ``refine`` alone."""
    if not 1 <= candidates <= MAX_CANDIDATES:
        raise ValueError(f"candidates {candidates}: must be 1..{MAX_CANDIDATES}")
    sample = sample_windows(rec)
    real = likeness.recording_features(sample) if candidates > 1 else None
    frames = int(LIKENESS_S * sample.fps) + 1  # simulated as long, at most
    judged = replace(sample, position=sample.position[:frames, :MAX_SIM_FISH])
    seeds = [LIKENESS_SEED + seed * LIKENESS_SIMS + j for j in range(LIKENESS_SIMS)]
    results, distances = [], []
    for k in range(candidates):
        share = _Share(progress, k, candidates)
        results.append(refine(rec, base, seed=seed + k * CANDIDATE_STRIDE, rounds=rounds,
                              name=name, progress=share))
        if share.stopped:  # a stopped candidate is kept only if it is the first
            break
        if real is not None:
            distances.append(likeness.simulated_distance(results[-1].params, judged, real,
                                                         seeds))
    best = min(range(len(distances)), key=distances.__getitem__, default=0)  # 1st nearest
    return replace(results[best], likeness=distances)


class _Share:
    """A candidate's share of the progress bar; remembers a request to stop."""

    def __init__(self, progress: Progress | None, k: int, count: int) -> None:
        self.progress, self.k, self.count, self.stopped = progress, k, count, False

    def __call__(self, fraction: float, text: str) -> bool:
        if self.progress is None:
            return True
        label = f"fit {self.k + 1}/{self.count}, {text}" if self.count > 1 else text
        if self.progress((self.k + fraction) / self.count, label) is False:
            self.stopped = True
        return not self.stopped


def refine(rec: Recording, base: FishParams, *, seed: int = 0, rounds: int = ROUNDS,
           name: str = "Fitted", progress: Progress | None = None) -> FitResult:
    """Direct estimate, then up to ``rounds`` corrected simulations; the best is kept.

    Each round corrects the last one, which may be worse than the best: a step that
    moves one statistic often moves another, which a later step restores. After
    PATIENCE rounds since the best that are at least LOST worse than it (the fit has
    wandered off), it goes back to the best, and the parameters that strayed from it take
    half steps from there (their ``DAMPING`` halved each time; the others keep theirs);
    STALL rounds without a new best end it. ``progress(fraction,
    text)`` is called after each simulation; returning False stops early (the best
    preset so far is returned). Same seed, same preset.
    """
    sample = sample_windows(rec)
    target = analysis.topview_metrics(sample.position, sample.fps, sample.arena)
    params = direct_estimate(rec, base, name, seed)
    stats_fitted, corrections = ((STATS + tuple(BEAT_TOLERANCES), BEAT_CORRECTIONS)
                                 if beats(params) else (STATS, CORRECTIONS))
    history: list[tuple[FishParams, dict]] = []
    best: tuple[float, FishParams, dict] | None = None
    lost, measured, best_round = 0, [], 0
    damping: dict[Line, float] = {}
    resting: set[Line] = set()  # the lines that strayed, until the next best
    for i in range(rounds + 1):
        stats = simulated_stats(params, rec, seed)
        history.append((params, stats))
        measured.append(stats)
        s = score(stats, target, stats_fitted)
        if best is None or s < best[0]:
            best, lost, best_round = (s, params, stats), 0, i
            resting.clear()
        elif s >= best[0] + LOST:
            lost += 1
        done = (all(not aimed(k, stats[k], target[k]) > DONE for k in stats_fitted)
                or i - best_round >= STALL)
        stop = progress is not None and progress((i + 1) / (rounds + 1),
                                                 f"round {i}: score {s:.2f}") is False
        if done or stop or i == rounds:
            break
        if lost >= PATIENCE:  # back to the best; the next secant starts from it
            for line in _strayed(best[1], params, corrections):
                damping[line] = damping.get(line, DAMPING) / 2.0
                resting.add(line)
            params, lost = best[1], 0
            history.append((best[1], best[2]))
        nxt = correct(params, history, target, damping, corrections, resting)
        if nxt is params:
            break
        params = nxt
    assert best is not None
    _, params, after = best
    return FitResult(params, target, measured[0], after, measured)


def _strayed(best: FishParams, now: FishParams,
             corrections: tuple[Correction, ...]) -> list[Line]:
    """The correction lines whose parameter ``now`` has moved away from ``best``."""
    return [(g, n) for g, n, _, _ in corrections if _value(now, g, n) != _value(best, g, n)]


def table(result: FitResult) -> str:
    """The recording's statistics against the direct estimate's and the fitted ones."""
    lines = [f"{'statistic':<18} {'recording':>10} {'before':>10} {'after':>10}  within",
             "-" * 62]
    for k in STATS + (tuple(BEAT_TOLERANCES) if beats(result.params) else ()):
        r, b, a = result.target[k], result.before[k], result.after[k]
        m = mismatch(k, a, r)
        ok = "n/a" if not math.isfinite(m) else ("yes" if m <= 1.0 else "no")
        lines.append(f"{k:<18} {r:>10.3g} {b:>10.3g} {a:>10.3g}  {ok}")
    b, a = result.before["contained_share"], result.after["contained_share"]
    ok = "yes" if a <= CONTAINED_LIMIT else f"no (limit {CONTAINED_LIMIT:g})"
    lines.append(f"{'held at a wall':<18} {'':>10} {b:>10.3g} {a:>10.3g}  {ok}")
    return "\n".join(lines)
