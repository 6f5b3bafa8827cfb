"""Layer 3, motion selection (core/selection.py): the Markov chain of stage 1 and the
module draws of stage 2."""

import numpy as np

from lifefish_addon.core import rng
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.selection import Selection
from lifefish_addon.core.simulate import Tank
from lifefish_addon.core.state import ACCELERATE, CRUISE, School
from lifefish_addon.core.traits import per_fish
from tests.simulation import run


def test_markov_transitions_match_matrix_chi_square():
    fp = load_preset("p4").replace("senses", view_range=0.0)
    big = Tank(np.eye(4), np.array([500.0, 500.0, 500.0]))
    res = run(fp, n=40, seconds=120, tank=big)
    counts = res.transition_counts
    assert counts[1].sum() == 0  # nothing seen: free swimming only
    crit = {1: 10.83, 2: 13.82, 3: 16.27}  # chi-square critical values at p = 0.001
    for i, row in enumerate(np.array(fp.selection.free_matrix)):
        obs = counts[0, i]
        assert obs.sum() > 1000
        nz = row > 0
        exp = row[nz] * obs.sum()
        chi2 = float(((obs[nz] - exp) ** 2 / exp).sum())
        assert chi2 < crit[nz.sum() - 1], (i, obs, exp, chi2)
        assert obs[~nz].sum() == 0


def _selection(preset="p4", n=4000, seed=5):
    """A Selection over ``n`` copies of a preset and a fresh school, every fish due at
    step 0, as the simulation makes them."""
    fish = [load_preset(preset)] * n
    keys = rng.fish_keys(seed, np.arange(n))
    P = per_fish(fish, keys)
    return Selection(P, keys, 1 / 60, 600), School(n, 0), P


def test_stage_one_draws_each_module_at_its_rows_frequency_in_each_mode():
    """One decision of 4000 fish cruising: the share that picks each module is the free
    chain's cruise row (mode free) or the target chain's (mode target), within four
    binomial standard deviations; the transition counts record them by mode."""
    fp = load_preset("p4")
    for mode, matrix in ((False, fp.selection.free_matrix),
                         (True, fp.selection.target_matrix)):
        sel, s, _ = _selection()
        s.mode[:] = mode
        sel.decide(s, 0)
        row = np.array(matrix[CRUISE])
        got = np.bincount(s.module, minlength=4) / s.n
        sd = np.sqrt(row * (1 - row) / s.n)
        assert np.all(np.abs(got - row) <= 4 * sd + 1e-12), (mode, got, row)
        np.testing.assert_array_equal(s.counts[int(mode), CRUISE], np.bincount(s.module,
                                                                               minlength=4))
        assert s.counts[int(not mode)].sum() == 0
        assert s.acc.tolist() == (s.module == ACCELERATE).tolist()
    assert not np.allclose(fp.selection.free_matrix[CRUISE], fp.selection.target_matrix[CRUISE])


def test_stage_two_draws_lie_within_the_modules_ranges_and_fill_them():
    """R(a_theta) and R(a_phi) are uniform on +-a (radians): within the range, spread
    over it, centred; the next decision falls one decision interval later."""
    sel, s, P = _selection()
    sel.decide(s, 0)
    for drawn, a in ((s.r_theta, P.accelerate.a_theta), (s.r_phi, P.accelerate.a_phi)):
        assert np.all(a > 0)
        assert np.all(np.abs(drawn) <= a)
        share = drawn / a
        assert share.min() < -0.95 and share.max() > 0.95
        assert abs(share.mean()) < 0.05  # uniform on [-1, 1): sd of the mean 0.009
        assert abs(np.mean(np.abs(share)) - 0.5) < 0.03
    steps = round(load_preset("p4").selection.decision_interval * 60)
    assert np.all(s.next_decision == steps) and s.next_due == steps
    assert np.all(s.decision_count == 1)


def test_a_startle_forces_the_burst_and_is_not_counted_as_a_transition():
    sel, s, _ = _selection(n=50)
    s.burst[:25] = True
    sel.decide(s, 0)
    assert np.all(s.module[:25] == ACCELERATE) and not s.burst.any()
    assert s.counts.sum() == 25  # only the fish that chose


def test_the_same_fish_and_decision_draw_the_same_whatever_the_school():
    """A draw depends on the fish's key and its decision count only."""
    big, s_big, _ = _selection(n=300)
    small, s_small, _ = _selection(n=30)
    big.decide(s_big, 0)
    small.decide(s_small, 0)
    np.testing.assert_array_equal(s_big.module[:30], s_small.module)
    np.testing.assert_array_equal(s_big.r_phi[:30], s_small.r_phi)


def _intervals(cv: float, interval: float = 0.5, n: int = 2000, steps: int = 1200):
    """Seconds between the first five decisions of ``n`` fish with rhythm variety
    ``cv`` (B2), pooled over the fish (the first few: a run's end would cut the long
    intervals short)."""
    fish = [load_preset("p4").replace("selection", decision_interval=interval,
                                      interval_cv=cv)] * n
    keys = rng.fish_keys(3, np.arange(n))
    sel, s = Selection(per_fish(fish, keys), keys, 1 / 60, steps), School(n, 0)
    times = [[] for _ in range(n)]
    for step in range(steps):
        due = np.flatnonzero(s.next_decision == step)
        if due.size:
            sel.decide(s, step)
            for i in due:
                times[i].append(step)
    assert min(len(t) for t in times) >= 5
    return np.concatenate([np.diff(t[:5]) for t in times]) / 60.0


def test_the_rhythm_draws_intervals_of_the_stated_mean_and_variety():
    """B2: without a rhythm variety every interval is the decision interval; with one
    the intervals have that mean and coefficient of variation (within 5%, over 8000
    intervals; the 60 Hz rounding adds at most half a step), and each fish draws its
    own."""
    fixed = _intervals(0.0)
    np.testing.assert_allclose(fixed, 0.5, atol=1e-12)
    for cv in (0.3, 0.8):
        x = _intervals(cv)
        assert abs(x.mean() / 0.5 - 1.0) < 0.05, (cv, x.mean())
        assert abs(x.std() / x.mean() / cv - 1.0) < 0.05, (cv, x.std() / x.mean())
        assert np.all(x >= 1 / 60 - 1e-12)
        assert np.unique(x).size > 20  # the fish do not share one beat


def test_the_burst_variety_draws_each_decisions_force_of_the_stated_mean_and_cv():
    """B3: without a burst variety every decision's force is the force (scale exactly
    1); with one the scales have mean 1 and that CV (within 5%, over 12000 decisions),
    one per decision, and each fish draws its own."""
    n, steps = 2000, 200
    for cv in (0.0, 0.5):
        fish = [load_preset("p4").replace("selection", decision_interval=0.5)
                .replace("accelerate", force_cv=cv)] * n
        keys = rng.fish_keys(3, np.arange(n))
        sel, s = Selection(per_fish(fish, keys), keys, 1 / 60, steps), School(n, 0)
        drawn = []
        for step in range(steps):
            if np.any(s.next_decision == step):
                sel.decide(s, step)
                drawn.append(s.f_scale.copy())
        x = np.concatenate(drawn)
        assert x.size >= 12000
        if cv == 0.0:
            np.testing.assert_array_equal(x, 1.0)
            continue
        assert abs(x.mean() - 1.0) < 0.05 and abs(x.std() / cv - 1.0) < 0.05
        assert np.unique(drawn[0]).size == n  # one draw per fish
        assert not np.array_equal(drawn[0], drawn[1])  # a new draw each decision
