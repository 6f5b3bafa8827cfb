"""The parameter tree and preset files: validation, round trips, hostile input."""

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lifefish_addon.core.params import (
    MAX_PRESET_BYTES,
    Accelerate,
    FishParams,
    ParamError,
    list_presets,
    load_preset,
    param_table,
    parse_preset,
    save_preset,
)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, -0.1, 11.0])
def test_bad_scalar_names_field_value_and_range(value):
    with pytest.raises(ParamError) as e:
        Accelerate(force=value)
    msg = str(e.value)
    assert "accelerate.force" in msg and "[0, 10] N" in msg


def test_negative_mass_rejected():
    with pytest.raises(ParamError, match=r"accelerate.mass = -1.0"):
        FishParams.from_dict({"accelerate": {"mass": -1}})


def test_matrix_row_not_summing_to_one_is_reported_not_renormalised():
    rows = [[0.25] * 4] * 3 + [[0.5, 0.5, 0.5, 0.0]]
    with pytest.raises(ParamError, match=r"free_matrix row 3 \(brake\) sums to 1.5"):
        FishParams.from_dict({"selection": {"free_matrix": rows}})


def test_matrix_negative_entry_rejected():
    rows = [[0.25] * 4] * 3 + [[1.2, -0.2, 0.0, 0.0]]
    with pytest.raises(ParamError, match=r"target_matrix\[3\]\[1\] = -0.2.*negative"):
        FishParams.from_dict({"selection": {"target_matrix": rows}})


def test_matrix_wrong_shape_rejected():
    with pytest.raises(ParamError, match="4x4"):
        FishParams.from_dict({"selection": {"free_matrix": [[1, 0, 0]]}})


def test_unknown_keys_are_errors_missing_keys_defaults():
    with pytest.raises(ParamError, match="unknown key.*'forse'"):
        FishParams.from_dict({"accelerate": {"forse": 1.0}})
    with pytest.raises(ParamError, match="unknown key.*'extra'"):
        FishParams.from_dict({"extra": {}})
    fp = FishParams.from_dict({"accelerate": {"force": 0.002}})
    assert fp.accelerate.force == 0.002
    assert fp.accelerate.mass == Accelerate().mass


def test_round_trip_through_json(tmp_path):
    fp = load_preset("p4").replace("fin", body_length=0.07)
    path = save_preset(fp, tmp_path / "mine.json")
    assert load_preset(path) == fp
    assert json.loads(path.read_text())["fin"]["body_length"] == 0.07


def test_shipped_presets_exist_and_load():
    names = set(list_presets())
    assert {"p1", "p2", "p3", "p4", "sapphire_devil"} <= names
    sd = load_preset("sapphire_devil")
    assert 0.06 <= sd.fin.body_length <= 0.07
    # The default moves like P4: bursts (brake present) and varied turns.
    p4 = load_preset("p4")
    assert sd.selection == p4.selection and sd.accelerate == p4.accelerate


def test_param_table_covers_every_paper_parameter():
    names = {f"{g}.{n}" for g, n, _, _ in param_table()}
    for required in ("accelerate.force", "accelerate.a_theta", "accelerate.a_phi",
                     "accelerate.mass", "accelerate.body_radius", "glide.c_d", "glide.rho",
                     "glide.area_v", "glide.area_w", "brake.b_v", "brake.b_w",
                     "selection.decision_interval", "selection.free_matrix",
                     "selection.target_matrix", "fin.body_length", "fin.stride",
                     "fin.fin_max_angle", "senses.fov", "senses.view_range",
                     "senses.memory_time", "posture.posture_bias",
                     "actuator.max_speed", "actuator.max_angular_speed"):
        assert required in names
    for _, _, _, meta in param_table():
        assert meta["doc"] and meta["label"]


@pytest.mark.parametrize("text, match", [
    ("{not json", "not valid JSON"),
    ('{"accelerate": {"force": "0.1"}}', "expected a number"),
    ('{"accelerate": {"force": NaN}}', "NaN is not allowed"),
    ('{"accelerate": {"force": Infinity}}', "Infinity is not allowed"),
    ('{"accelerate": {"force": true}}', "boolean"),
    ('[1, 2, 3]', "top level must be a JSON object"),
    ('{"accelerate": 5}', "must be a JSON object"),
    ('{"__import__": "os"}', "unknown key"),
    ('"__import__(\'os\').system(\'echo hi\')"', "top level must be a JSON object"),
    ('{"name": 5}', "must be text"),
])
def test_bad_preset_text_gives_clear_error(text, match):
    with pytest.raises(ParamError, match=match):
        parse_preset(text, "bad.json")


def test_huge_preset_rejected(tmp_path):
    big = tmp_path / "big.json"
    big.write_text('{"name": "' + "x" * (MAX_PRESET_BYTES + 10) + '"}')
    with pytest.raises(ParamError, match="too large"):
        load_preset(big)


def test_missing_preset_lists_shipped_names():
    with pytest.raises(ParamError, match="not found.*p1.*sapphire_devil"):
        load_preset("no_such_preset")


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_fuzz_random_bytes_only_raise_param_error(data):
    try:
        parse_preset(data, "fuzz")
    except ParamError as e:
        assert str(e).startswith("fuzz")


_json = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=False) | st.integers() | st.text(max_size=8),
    lambda c: st.lists(c, max_size=5) | st.dictionaries(st.text(max_size=8), c, max_size=5),
    max_leaves=20)


@settings(max_examples=300, deadline=None)
@given(group=st.sampled_from(["selection", "accelerate", "glide", "fin", "senses"]),
       key=st.sampled_from(["force", "free_matrix", "fov", "stride", "decision_interval",
                            "mass", "zzz"]),
       value=_json)
def test_fuzz_mutated_presets_never_crash(group, key, value):
    d = load_preset("p4").to_dict()
    d[group][key] = value
    try:
        fp = parse_preset(json.dumps(d), "mutated")
    except ParamError:
        return
    assert isinstance(fp, FishParams)


def test_paper_presets_have_new_behaviours_off():
    for name in ("p1", "p2", "p3", "p4"):
        fp = load_preset(name)
        assert fp.schooling.separation == fp.schooling.alignment == 0
        assert fp.schooling.attraction == 0
        assert fp.startle.distance == 0 and fp.goal.weight == 0
        assert fp.body.spine_amplitude == 0 and fp.body.pectoral_amplitude == 0
        assert fp.body.turn_bend == 0 and fp.body.bank == 0
