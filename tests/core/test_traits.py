"""Per-fish parameter arrays (core/traits.py): the presets of a school stacked, each
fish's individual variety drawn from its own key, and the chains' cumulative rows."""

import numpy as np

from lifefish_addon.core import rng
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.traits import per_fish, unique

VARIED = ("force", "mass", "max_speed", "max_angular_speed", "a_phi", "body_length")


def test_a_school_of_two_presets_is_stacked_per_fish():
    p4, tetra = load_preset("p4"), load_preset("neon_tetra")
    sets, which = unique([p4, tetra, p4, p4])
    assert sets == [p4, tetra] and which.tolist() == [0, 1, 0, 0]
    P = per_fish([p4.replace("individual", variety=0.0),
                  tetra.replace("individual", variety=0.0)], rng.fish_keys(0, np.arange(2)))
    assert P["body_length"].tolist() == [p4.fin.body_length, tetra.fin.body_length]
    assert P["view_range"].tolist() == [p4.senses.view_range, tetra.senses.view_range]
    assert P["cum"].shape == (2, 2, 4, 4)
    np.testing.assert_allclose(P["cum"][..., -1], 1.0, atol=1e-12)
    np.testing.assert_allclose(P["cum"][0, 1, 0], np.cumsum(p4.selection.target_matrix[0]))


def test_variety_scales_each_fish_within_its_share_and_follows_its_key():
    fp = load_preset("sapphire_devil").replace("individual", variety=0.15)
    keys = rng.fish_keys(2, np.arange(200))
    P = per_fish([fp] * 200, keys)
    base = per_fish([fp.replace("individual", variety=0.0)] * 200, keys)
    for name in VARIED:
        ratio = P[name] / base[name]
        if name == "a_phi":
            assert np.all(P[name] <= 89.0)
            ratio = ratio[base[name] * 1.15 <= 89.0]
        assert np.all(np.abs(ratio - 1) <= 0.15 + 1e-12), name
        assert np.ptp(ratio) > 0.2, name  # spread over the range
    np.testing.assert_array_equal(P["decision_interval"], base["decision_interval"])
    few = per_fish([fp] * 5, keys[:5])
    np.testing.assert_array_equal(few["force"], P["force"][:5])  # a fish's own draw
