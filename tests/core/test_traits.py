"""Per-fish parameter arrays (core/traits.py): the presets of a school stacked, each
fish's individual variety drawn from its own key, and the chains' cumulative rows."""

import numpy as np
import pytest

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
    assert P.fin.body_length.tolist() == [p4.fin.body_length, tetra.fin.body_length]
    assert P.senses.view_range.tolist() == [p4.senses.view_range, tetra.senses.view_range]
    assert P.cum.shape == (2, 2, 4, 4)
    np.testing.assert_allclose(P.cum[..., -1], 1.0, atol=1e-12)
    np.testing.assert_allclose(P.cum[0, 1, 0], np.cumsum(p4.selection.target_matrix[0]))


def test_variety_scales_each_fish_within_its_share_and_follows_its_key():
    fp = load_preset("sapphire_devil").replace("individual", variety=0.15)
    keys = rng.fish_keys(2, np.arange(200))
    P = per_fish([fp] * 200, keys)
    base = per_fish([fp.replace("individual", variety=0.0)] * 200, keys)
    for name in VARIED:
        ratio = P.field(name) / base.field(name)
        if name == "a_phi":  # radians in the run context, at most 89 degrees
            assert np.all(P.field(name) <= np.radians(89.0) + 1e-12)
            ratio = ratio[base.field(name) * 1.15 <= np.radians(89.0)]
        assert np.all(np.abs(ratio - 1) <= 0.15 + 1e-12), name
        assert np.ptp(ratio) > 0.2, name  # spread over the range
    np.testing.assert_array_equal(P.selection.decision_interval, base.selection.decision_interval)
    few = per_fish([fp] * 5, keys[:5])
    np.testing.assert_array_equal(few.accelerate.force, P.accelerate.force[:5])  # a fish's own draw


def test_a_set_turn_force_shares_each_fishs_force_factor():
    """T2's own turn force is a force of the same fish: the variety scales it by the
    force's factor, so a turn force equal to the force stays equal fish by fish."""
    fp = load_preset("zebrafish").replace("individual", variety=0.3)
    fp = fp.replace("accelerate", turn_force=fp.accelerate.force)
    P = per_fish([fp] * 50, rng.fish_keys(3, np.arange(50)))
    assert np.ptp(P.accelerate.force) > 0.0
    np.testing.assert_array_equal(P.accelerate.turn_force, P.accelerate.force)
    off = per_fish([fp.replace("accelerate", turn_force=0.0)] * 50,
                   rng.fish_keys(3, np.arange(50)))
    assert np.all(off.accelerate.turn_force == 0.0)


def test_angles_are_radians_once_and_fields_are_found_by_name():
    fp = load_preset("neon_tetra").replace("individual", variety=0.0)
    P = per_fish([fp] * 3, rng.fish_keys(0, np.arange(3)))
    np.testing.assert_allclose(P.senses.fov, np.radians(fp.senses.fov), rtol=1e-15)
    np.testing.assert_allclose(P.posture.max_pitch, np.radians(fp.posture.max_pitch),
                               rtol=1e-15)
    assert P.posture.posture_bias[0] == fp.posture.posture_bias  # a ratio stays
    assert P.field("distance") is P.startle.distance  # the startle's, not the goal's
    assert P.field("radius") is P.goal.radius
    one = P.subset(np.array([2]))
    assert one.fin.body_length.shape == (1,) and one.cum.shape == (1, 2, 4, 4)
    with pytest.raises(KeyError, match="no parameter field named 'nope'"):
        P.field("nope")
