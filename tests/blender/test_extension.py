"""Build, validate and install the extension zip; register and unregister cleanly."""

import zipfile

import pytest

bpy = pytest.importorskip("bpy")

from blender_env import ADDON, enable_addon  # noqa: E402

OPERATORS = ("bake", "clear_bake", "add_school", "preset_load", "preset_add",
             "preset_remove")


def lifefish_types():
    return sorted(n for n in dir(bpy.types) if n.startswith("LIFEFISH_"))


def test_zip_is_built_by_blender_and_holds_the_package(addon_zip):
    names = zipfile.ZipFile(addon_zip).namelist()
    assert "blender_manifest.toml" in names
    assert "blender/bake.py" in names and "core/params.py" in names
    assert "presets/p4.json" in names and "presets/sapphire_devil.json" in names
    assert not any("__pycache__" in n for n in names)


def test_installed_copy_registers_operators_and_panels(lf):
    assert lf.pkg.__name__ == ADDON
    assert "/extensions/user_default/lifefish/" in lf.pkg.__file__.replace("\\", "/")
    for op in OPERATORS:
        assert hasattr(bpy.ops.lifefish, op)
        assert getattr(bpy.ops.lifefish, op).get_rna_type() is not None
    panels = [n for n in lifefish_types() if "_PT_" in n]
    assert "LIFEFISH_PT_scene" in panels and "LIFEFISH_PT_fish" in panels
    for g in ("selection", "accelerate", "glide", "cruise", "brake", "senses", "posture",
              "actuator", "fin"):
        assert f"LIFEFISH_PT_params_{g}" in panels
    pt = bpy.types.LIFEFISH_PT_scene
    assert pt.bl_category == "LifeFish" and pt.bl_region_type == "UI"
    assert bpy.ops.lifefish.bake.get_rna_type().bl_rna.identifier  # F3-searchable ops


def test_generated_properties_carry_ranges_units_and_tooltips(lf):
    pg = lf.props.GROUP_CLASSES["accelerate"].bl_rna.properties
    for group, name, default, meta in lf.params.param_table():
        p = lf.props.GROUP_CLASSES[group].bl_rna.properties[name]
        assert meta["doc"].rstrip(".")[:30] in p.description
        if meta.get("matrix"):
            assert p.array_length == 16
            continue
        assert p.hard_min == pytest.approx(meta["lo"]) and p.hard_max == pytest.approx(
            meta["hi"])
        assert p.default == pytest.approx(default)
        if meta["unit"]:
            assert meta["unit"] in p.description
    assert "N" in pg["force"].name


def test_disable_and_reenable_leave_nothing_behind(lf):
    import addon_utils

    assert hasattr(bpy.types.Scene, "lifefish")
    addon_utils.disable(ADDON, default_set=True, handle_error=_raise)
    assert not hasattr(bpy.types.Scene, "lifefish")
    assert not hasattr(bpy.types.Object, "lifefish")
    assert lifefish_types() == []
    assert not any(c.is_registered for c in lf.pkg.blender.classes)
    assert not hasattr(bpy.ops.lifefish, "bake") or _unregistered("bake")
    enable_addon()
    assert hasattr(bpy.types.Scene, "lifefish") and "LIFEFISH_PT_fish" in lifefish_types()
    assert bpy.context.scene.lifefish.sim_rate == 60
    bpy.ops.lifefish.bake.get_rna_type()


def _unregistered(op):
    try:
        getattr(bpy.ops.lifefish, op).get_rna_type()
    except KeyError:
        return True
    return False


def _raise(ex):
    raise ex


def test_operators_are_in_a_menu_for_f3_search(lf):
    funcs = bpy.types.VIEW3D_MT_object_animation.draw._draw_funcs
    assert lf.pkg.blender.ui.menu_func in funcs
    for op in (lf.ops.LIFEFISH_OT_bake, lf.ops.LIFEFISH_OT_clear_bake,
               lf.ops.LIFEFISH_OT_add_school, lf.ops.LIFEFISH_OT_preset_load):
        assert {"REGISTER", "UNDO"} <= op.bl_options
        assert op.__doc__  # the tooltip / search description


def test_file_from_an_older_version_opens_and_bakes(lf, tmp_path):
    """A file saved by an older add-on (other, missing and extra settings) loads and bakes."""
    import addon_utils
    import scenes
    from bpy.props import FloatProperty, IntProperty, PointerProperty

    scenes.short_range(end=6)
    tank = scenes.tank()
    scenes.armature_fish()
    addon_utils.disable(ADDON, default_set=True, handle_error=_raise)
    old_scene = type("OLDLF_PG_scene", (bpy.types.PropertyGroup,), {"__annotations__": {
        "tank": PointerProperty(type=bpy.types.Object), "seed": IntProperty(),
        "sim_step": FloatProperty()}})
    old_fish = type("OLDLF_PG_fish", (bpy.types.PropertyGroup,), {"__annotations__": {
        "enabled": bpy.props.BoolProperty(), "seed": IntProperty(),
        "legacy_speed": FloatProperty()}})
    for c in (old_scene, old_fish):
        bpy.utils.register_class(c)
    bpy.types.Scene.lifefish = PointerProperty(type=old_scene)
    bpy.types.Object.lifefish = PointerProperty(type=old_fish)
    scene = bpy.context.scene
    scene.lifefish.tank, scene.lifefish.seed, scene.lifefish.sim_step = tank, 3, 0.01
    fish = bpy.data.objects["Fish"]
    fish.lifefish.enabled, fish.lifefish.seed, fish.lifefish.legacy_speed = True, 2, 0.5
    path = tmp_path / "old.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    del bpy.types.Scene.lifefish, bpy.types.Object.lifefish
    for c in (old_scene, old_fish):
        bpy.utils.unregister_class(c)
    enable_addon()
    bpy.ops.wm.open_mainfile(filepath=str(path))
    fish = bpy.data.objects["Fish"]
    assert bpy.context.scene.lifefish.seed == 3 and fish.lifefish.seed == 2
    assert bpy.context.scene.lifefish.tank.name == "Tank" and fish.lifefish.enabled
    assert fish.lifefish.params.fin.body_length == pytest.approx(0.065)  # new: default
    assert bpy.ops.lifefish.bake() == {"FINISHED"}


class FakeLayout:
    """Stands in for a UILayout headless: records props and checks they exist."""

    def __init__(self, log):
        self.log = log

    def __getattr__(self, name):
        if name in ("row", "column", "box", "grid_flow", "split"):
            return lambda *a, **k: FakeLayout(self.log)
        if name == "prop":
            def prop(owner, attr, **kw):
                assert attr in owner.bl_rna.properties, attr
                self.log.append(attr)
            return prop
        if name in ("operator", "menu", "label", "separator"):
            def call(*a, **k):
                self.log.append((name, a[0] if a else k.get("text")))
                return type("Props", (), {})()
            return call
        return None

    def __setattr__(self, name, value):
        object.__setattr__(self, name, value)


def test_panels_draw_every_parameter(lf):
    import types

    import scenes

    scenes.tank()
    fish = scenes.armature_fish()
    bpy.context.view_layer.objects.active = fish
    log = []
    ui = lf.pkg.blender.ui
    for cls in ui.classes:
        if hasattr(cls, "draw") and issubclass(cls, bpy.types.Panel):
            panel = types.SimpleNamespace(layout=FakeLayout(log))
            cls.draw(panel, bpy.context)
    drawn = {x for x in log if isinstance(x, str)}
    for _group, name, _d, meta in lf.params.param_table():
        if not meta.get("matrix"):
            assert name in drawn
    assert {"tank", "food", "seed", "sim_rate", "fin_bone", "forward_axis", "up_axis",
            "fin_axis", "free_matrix", "target_matrix"} <= drawn
    assert ("menu", "LIFEFISH_MT_presets") in log
    assert ("operator", "lifefish.bake") in log
    texts = " ".join(str(x[1]) for x in log if isinstance(x, tuple))
    assert "Cruise holds the speed" in texts
    menu = types.SimpleNamespace(layout=FakeLayout(log))
    ui.LIFEFISH_MT_presets.draw(menu, bpy.context)
    assert ("operator", "lifefish.preset_load") in log
    assert lf.props.fin_bone_search(fish.lifefish, bpy.context, "CAU") == ["caudal_fin"]
