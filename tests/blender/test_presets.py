"""The preset menu: shipped JSON presets, and the user's own saved/removed as JSON."""

import json

import pytest

bpy = pytest.importorskip("bpy")

import scenes  # noqa: E402
from blender_env import PROFILE  # noqa: E402


def select(obj):
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)


def test_shipped_presets_are_listed_from_the_installed_package(lf):
    names = {n: (p, user) for n, p, user in lf.presets.all_presets()}
    for n in ("p1", "p2", "p3", "p4", "sapphire_devil"):
        assert n in names and not names[n][1]
        assert "/extensions/user_default/lifefish/presets/" in str(names[n][0])


def test_loading_a_preset_sets_the_panel_values(lf):
    fish = scenes.armature_fish()
    other = scenes.armature_fish("Other")
    select(fish)
    other.select_set(True)
    assert bpy.ops.lifefish.preset_load(name="p3") == {"FINISHED"}
    p3 = lf.params.load_preset("p3")
    for o in (fish, other):
        assert o.lifefish.preset == "p3"
        got = lf.props.params_to_dict(o.lifefish.params)
        assert got == {g: p3.to_dict()[g] for g in lf.params.GROUPS}


def test_save_and_remove_a_user_preset(lf):
    fish = scenes.armature_fish()
    select(fish)
    fish.lifefish.params.actuator.max_speed = 0.123
    assert bpy.ops.lifefish.preset_add(name="Quick Fish") == {"FINISHED"}
    path = lf.presets.user_dir() / "Quick Fish.json"
    assert str(path).startswith(PROFILE) and path.is_file()
    data = json.loads(path.read_text())
    assert data["actuator"]["max_speed"] == 0.123 and data["name"] == "Quick Fish"
    assert ("Quick Fish", path, True) in lf.presets.all_presets()
    fish.lifefish.params.actuator.max_speed = 0.3
    bpy.ops.lifefish.preset_load(name="Quick Fish")
    assert fish.lifefish.params.actuator.max_speed == pytest.approx(0.123)
    assert bpy.ops.lifefish.preset_remove(name="Quick Fish") == {"FINISHED"}
    assert not path.exists()
    with pytest.raises(RuntimeError, match="shipped presets cannot be removed"):
        bpy.ops.lifefish.preset_remove(name="p4")
    with pytest.raises(RuntimeError, match="is a shipped preset"):
        bpy.ops.lifefish.preset_add(name="p4")
    with pytest.raises(RuntimeError, match="preset name"):
        bpy.ops.lifefish.preset_add(name="../escape")


@pytest.mark.parametrize("text,msg", [
    ("__import__('os').system('echo hacked')", "not valid JSON"),
    ('{"accelerate": {"force": "lots"}}', "expected a number"),
    ('{"fin": {"body_length": -1}}', "must be a finite number"),
    ('{"colour": 1}', "unknown key"),
])
def test_bad_user_preset_is_refused_and_changes_nothing(lf, text, msg):
    fish = scenes.armature_fish()
    select(fish)
    d = lf.presets.user_dir(create=True)
    (d / "bad.json").write_text(text)
    before = lf.props.params_to_dict(fish.lifefish.params)
    with pytest.raises(RuntimeError, match=f"Preset not loaded: .*{msg}"):
        bpy.ops.lifefish.preset_load(name="bad")
    assert lf.props.params_to_dict(fish.lifefish.params) == before
    assert fish.lifefish.preset == ""
    (d / "bad.json").unlink()
