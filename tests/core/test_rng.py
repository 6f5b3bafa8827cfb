"""Counter-based random numbers (core/rng.py): one stream per fish, a pure function of
(key, counter, slot), so a fish's draws never depend on the rest of the school."""

import numpy as np

from lifefish_addon.core import rng
from lifefish_addon.core.params import load_preset
from tests.simulation import run


def test_normal_draws_are_standard_and_differ_by_slot_pair():
    keys = rng.fish_keys(1, np.arange(20000))
    z = rng.normal(keys, 7, (16, 17))
    assert abs(z.mean()) < 0.03 and abs(z.std() - 1.0) < 0.03
    assert abs(np.mean(z * rng.normal(keys, 7, (18, 19)))) < 0.03  # independent pairs


def test_draws_are_uniform_in_their_ranges_and_pure_functions_of_key_counter_and_slot():
    keys = rng.fish_keys(3, np.arange(1000))
    assert len(set(keys.tolist())) == 1000
    u = rng.uniform(keys, 7, 0)
    assert np.all((u >= 0) & (u < 1)) and abs(u.mean() - 0.5) < 0.03
    s = rng.symmetric(keys, 7, 0)
    np.testing.assert_allclose(s, 2 * u - 1, atol=1e-15)
    np.testing.assert_array_equal(rng.uniform(keys[:10], 7, 0), u[:10])  # fewer fish
    np.testing.assert_array_equal(rng.uniform(keys[::-1], 7, 0), u[::-1])  # other order
    assert not np.allclose(rng.uniform(keys, 8, 0), u)  # the next counter
    assert not np.allclose(rng.uniform(keys, 7, 1), u)  # another slot
    assert abs(np.corrcoef(u, rng.uniform(keys, 7, 1))[0, 1]) < 0.1
    assert not np.array_equal(rng.fish_keys(4, np.arange(10)), keys[:10])  # another seed


def test_fish_i_unchanged_when_school_grows():
    # Bodies (issue 11) make fish steer around each other: the per-fish streams are
    # checked on fish that do not meet, i.e. without bodies.
    bodiless = load_preset("sapphire_devil").replace("collision", thickness=0.0)
    small, big = run(bodiless, n=3, seconds=5), run(bodiless, n=7, seconds=5)
    assert np.array_equal(small.position, big.position[:, :3])
    assert np.array_equal(small.fin_angle, big.fin_angle[:, :3])
