"""S1, spontaneous startles (core/fright.py): a fish startles on its own at the stated
rate, flees a random horizontal way with the predator's fast start, calms, and is off
by default; the fit reads the rate from a recording's fastest accelerations."""

import math
from types import SimpleNamespace

import numpy as np

from lifefish_addon.core import analysis, fit, params, rng
from lifefish_addon.core.fright import Fright, off_the_glass
from lifefish_addon.core.state import FLEEING
from lifefish_addon.core.world import Tank
from tests.simulation import open_water

_TANK = Tank(np.eye(4), np.array([10.0, 10.0, 2.0]))  # the fish at its centre see no glass
_CENTRE = np.zeros((3, 50))


def _fright(rate: float, n: int, sense_dt: float, seed: int = 0) -> Fright:
    keys = rng.fish_keys(seed, np.arange(n))
    return Fright(SimpleNamespace(startle=SimpleNamespace(rate=np.full(n, rate)),
                                  senses=SimpleNamespace(view_range=np.full(n, 1.0))),
                  keys, sense_dt, _TANK)


def test_fish_startle_at_the_stated_rate_and_flee_any_horizontal_way():
    rate, n, dt, steps = 0.5, 50, 0.05, 4000
    f = _fright(rate, n, dt)
    hits, ways = [], []
    for step in range(steps):
        hit, way = f.startled(step, _CENTRE)
        hits.append(hit)
        ways.append(way[:, hit])
    count = np.sum(hits)
    expected = n * steps * -math.expm1(-rate * dt)
    assert abs(count / expected - 1.0) < 0.05  # 4,900 expected: sd 1.4%
    way = np.concatenate(ways, axis=1)
    assert np.allclose(np.linalg.norm(way, axis=0), 1.0, atol=1e-12)
    assert np.all(way[2] == 0.0)
    assert np.linalg.norm(way.mean(axis=1)) < 0.05  # no way preferred


def test_each_fish_startles_on_its_own_stream():
    a = np.array([_fright(2.0, 2, 0.1, 3).startled(k, _CENTRE[:, :2])[0] for k in range(300)])
    b = np.array([_fright(2.0, 6, 0.1, 3).startled(k, _CENTRE[:, :6])[0] for k in range(300)])
    c = np.array([_fright(2.0, 2, 0.1, 4).startled(k, _CENTRE[:, :2])[0] for k in range(300)])
    assert np.array_equal(a, b[:, :2])
    assert not np.array_equal(a, c)


def _ways(n: int) -> np.ndarray:
    angle = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.stack([np.cos(angle), np.sin(angle), np.zeros(n)])


def test_a_startled_fish_flees_off_the_glass_it_sees_not_into_it():
    n, reach = 360, np.full(360, 1.0)
    ways = _ways(n)
    box = Tank(np.eye(4), np.array([4.0, 6.0, 2.0]))
    near = np.tile([[1.5], [2.5], [0.0]], n)  # 0.5 m from the +x and the +y glass
    fled = off_the_glass(ways, near, box, reach)
    assert np.all(fled[0] <= 1e-12) and np.all(fled[1] <= 1e-12)  # away from both
    assert np.allclose(np.linalg.norm(fled, axis=0), 1.0)
    far = off_the_glass(ways, np.zeros((3, n)), box, reach)
    assert np.array_equal(far, ways)  # no glass in view: the way as drawn
    round_tank = Tank.cylinder(np.eye(4), 3.0, 2.0)
    at = np.tile([[0.0], [2.5], [0.0]], n)  # 0.5 m in from the round glass at +y
    fled = off_the_glass(ways, at, round_tank, reach)
    assert np.all(fled[1] <= 1e-12) and np.allclose(np.linalg.norm(fled, axis=0), 1.0)
    turned = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    tilted = Tank(np.block([[turned, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]),
                  box.size)  # the same box turned a quarter: the world's x is its -y
    fled = off_the_glass(ways, near, tilted, reach)
    local = turned.T @ fled
    assert np.all(local[0] <= 1e-12) and np.all(local[1] <= 1e-12)


def _onsets(fear: np.ndarray) -> np.ndarray:
    """(frame, fish) of each fright: the fear jumps (to 1; it only ever decays else)."""
    rise = np.diff(fear, axis=0) > 0.2  # sampled between steps, a jump may span two frames
    first = rise & ~np.vstack([np.zeros((1, fear.shape[1]), bool), rise[:-1]])
    return np.argwhere(first) + [1, 0]


def test_a_fish_startles_on_its_own_then_calms():
    base = params.load_preset("zebrafish")
    assert params.FishParams().startle.rate == 0 and base.startle.rate == 0
    calm = 0.15
    fp = base.replace("startle", rate=0.5, calm_time=calm)
    res = open_water(fp, n=20)
    fps = res.fps
    on = _onsets(res.extra["fear"])
    seconds = res.position.shape[1] * (res.time[-1] - res.time[0])
    assert 0.6 < len(on) / (0.5 * seconds) < 1.4  # 40 expected: sd 16%
    lead, after = int(0.1 * fps), int(0.3 * fps)
    kept = [(t, k) for t, k in on if t - lead >= 0 and t + after < len(res.time)]
    before = np.array([res.speed[t - lead:t, k].mean() for t, k in kept])
    peak = np.array([res.speed[t:t + after, k].max() for t, k in kept])
    assert np.median(peak / np.maximum(before, 1e-3)) > 1.5  # the fast start
    calmed = int(math.ceil(5 * calm * fps))
    later = [res.extra["fear"][t + calmed, k] for t, k in on if t + calmed < len(res.time)]
    assert np.median(later) < FLEEING  # calm, but for the fish frightened again
    again = open_water(fp, n=20)
    assert np.allclose(again.position, res.position, atol=1e-12)  # the same seed, the same
    assert np.allclose(open_water(base.replace("startle", calm_time=calm)).position,
                       open_water(base).position, atol=1e-12)  # off at rate 0


def test_the_startles_are_onsets_over_tracked_fish_seconds():
    fs, t = 25.0, 1000
    acc = np.random.default_rng(0).normal(0.0, 1.0, (t, 2))
    acc[100:103, 0] = 80.0  # one startle three samples long
    acc[500, 0] = 80.0
    acc[700, 1] = 80.0
    acc[:50, 1] = np.nan  # untracked: not counted as time
    onsets, seconds = analysis.startle_onsets(acc, fs)
    assert onsets == 3
    assert math.isclose(seconds, (2 * t - 50) / fs, rel_tol=1e-12)
    assert analysis.startle_onsets(acc[:, :1] * 0.0 + 1.0, fs)[0] == 0  # never varies
    assert analysis.startle_onsets(np.full((5, 1), np.nan), fs) == (0, 0.0)


def test_the_fit_starts_the_startles_at_the_recordings_rate():
    base = params.load_preset("sapphire_devil")
    d = base.to_dict()
    acc = np.random.default_rng(1).normal(0.0, 1.0, (2500, 4))
    fit._startle_estimate(d, acc, 25.0)
    assert d["startle"]["rate"] == 0.0  # none: off, and the base's flight kept
    assert d["startle"]["calm_time"] == base.startle.calm_time
    acc[[300, 900], [0, 2]] = 60.0
    fit._startle_estimate(d, acc, 25.0)
    assert d["startle"]["rate"] == 0.0  # two say nothing of a rate (MIN_STARTLES)
    acc[1700, 3] = 60.0
    fit._startle_estimate(d, acc, 25.0)
    assert math.isclose(d["startle"]["rate"], 3 / (2500 * 4 / 25.0), rel_tol=1e-9)
    assert d["startle"]["calm_time"] == fit.STARTLE_CALM_S


def test_a_fit_with_startles_gives_the_tails_to_them():
    # the kurtosis line moves the startle's boost first where the fish startle, the
    # burst variety where they do not (the boost is off with the rate)
    lines = [(g, n) for g, n, stat, _ in fit.BEAT_CORRECTIONS if stat == "accel_kurtosis"]
    assert lines == [("startle", "boost"), ("accelerate", "force_cv")]
    assert fit.OFF_AT_ZERO[("startle", "boost")] == ("startle", "rate")


def test_a_predator_and_spontaneous_startles_both_frighten():
    # the predator sweeps through at 10-12 s; spontaneous startles come at any time
    from lifefish_addon.core.simulate import Points
    from tests.simulation import run

    times = np.array([0.0, 9.0, 11.0, 12.0, 40.0])
    path = np.array([[[1.5, 0, 0]], [[0.3, 0, 0]], [[-0.3, 0, 0]], [[-1.5, 0, 0]],
                     [[-1.5, 0, 0]]])
    fp = params.load_preset("sapphire_devil").replace("startle", distance=0.12)
    fps = 24
    early = slice(0, 6 * fps)  # the predator 0.7 m off or more: only S1 frightens

    def frights(p):
        res = run(p, 20, 20, predator=Points(times, path))
        on = _onsets(res.extra["fear"])
        return on[:, 0], res

    alone, _ = frights(fp)
    both, _ = frights(fp.replace("startle", rate=0.3))
    assert not (alone < early.stop).any()  # no fright before the predator comes
    assert (both < early.stop).sum() >= 15  # 0.3/s x 20 fish x 6 s: 36 expected
    assert (alone >= 9 * fps).sum() >= 3  # the predator still startles the school (5)
    assert (both >= 9 * fps).sum() > (alone >= 9 * fps).sum()
