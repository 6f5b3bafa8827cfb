"""Issue 19, the rig reads itself: every row of the failure table is either read right
from the mesh or gives one warning line naming the fish and the fix."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import rigs  # noqa: E402
import scenes  # noqa: E402

FRAMES = 72  # 3 s at 24 fps


def bake_rig(lf, roll=0.0, body_length=rigs.WORLD_LENGTH, **settings):
    """Bake the animator's rig with these Fish settings; returns (rig, rig warnings)."""
    obj, _result, warnings = rigs.bake_rig(lf, FRAMES, roll, body_length, **settings)
    return obj, warnings


def test_auto_reads_the_rig_right(lf):
    obj, warnings = bake_rig(lf)
    assert warnings == []
    median, p95, tilt, swing = rigs.figures(obj)
    assert median < 3 and p95 < 10  # head first
    assert tilt < 2 and swing > 20  # the tail beats side to side, level


def test_explicit_right_settings_bake_as_auto(lf):
    obj, _ = bake_rig(lf)
    auto = scenes.all_keys([obj])
    bpy.ops.lifefish.clear_bake()
    obj.lifefish.forward_axis, obj.lifefish.up_axis = "POS_Y", "POS_Z"
    obj.lifefish.fin_axis = "NEG_Z"  # +Z would swing the fin to the right first
    result = lf.bake.bake(bpy.context.scene)
    assert [w for w in result.warnings if w.startswith("Fish '")] == []
    assert scenes.key_differences(auto, scenes.all_keys([obj])) == []


def one_line(warnings, *words):
    (line,) = warnings
    assert "\n" not in line and line.startswith("Fish 'Guppy': ")
    for w in words:
        assert w in line, line
    return line


def test_forward_plus_x_on_a_plus_y_model_warns(lf):
    obj, warnings = bake_rig(lf, forward_axis="POS_X")
    one_line(warnings, "Forward is +X", "longest along Y", "sideways",
             "set Forward to +Y or Auto")
    assert rigs.figures(obj)[0] > 60  # as set: sideways, but said


def test_forward_minus_y_warns_tail_first(lf):
    obj, warnings = bake_rig(lf, forward_axis="NEG_Y")
    one_line(warnings, "Forward is -Y", "head is at +Y", "tail fin bone", "tail first",
             "set Forward to +Y or Auto")
    assert rigs.figures(obj)[0] > 150


def test_up_plus_x_warns_on_its_side(lf):
    _obj, warnings = bake_rig(lf, up_axis="POS_X")
    one_line(warnings, "Up is +X", "model's up is +Z", "on its side", "set Up to +Z or Auto")


def test_rolled_fin_bone_warns_with_the_tilt(lf):
    obj, warnings = bake_rig(lf, roll=37.0)
    one_line(warnings, "fin bone 'tail_ctrl'", "tilted 37 degrees", "roll the bone")
    tilt = rigs.figures(obj)[2]
    assert tilt == pytest.approx(37, abs=2)  # what the warning says is what it does
    panel = lf.pkg.blender.ui._model_lines(obj, bpy.context)
    assert panel[1] == "Fin 'tail_ctrl' swings about its Z, tilted 37 deg"


def test_explicit_fin_axis_off_up_warns_to_use_auto(lf):
    _obj, warnings = bake_rig(lf, fin_axis="POS_X")
    one_line(warnings, "tilted 90 degrees", "set Fin Axis to Auto")


def test_body_length_is_the_mesh_length_by_default(lf):
    obj, warnings = bake_rig(lf, body_length=0.065)
    assert warnings == []
    job = lf.bake.plan(bpy.context.scene, [obj]).jobs[0]
    assert job.params.fin.body_length == pytest.approx(rigs.WORLD_LENGTH, rel=1e-6)
    assert job.params.collision.thickness == pytest.approx(0.22, rel=1e-5)  # 17.6 mm


def test_body_length_off_the_mesh_warns(lf):
    _obj, warnings = bake_rig(lf, body_length=0.065, size_from_mesh=False)
    one_line(warnings, "Body Length is 0.065 m", "model is 0.08 m long", "-19%",
             "set Caudal Fin > Body Length to 0.08")


def test_body_length_within_ten_percent_is_fine(lf):
    obj, warnings = bake_rig(lf, body_length=0.075, size_from_mesh=False)
    assert warnings == []
    job = lf.bake.plan(bpy.context.scene, [obj]).jobs[0]
    assert job.params.fin.body_length == pytest.approx(0.075)
    assert job.params.collision.thickness == pytest.approx(0.25)  # the parameter's


def test_a_school_of_copies_gets_one_line(lf):
    scenes.short_range(end=6)
    obj, _parent, _tank = rigs.animator_rig()
    obj.lifefish.forward_axis = "NEG_Y"
    obj.lifefish.params.fin.body_length = rigs.WORLD_LENGTH
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.lifefish.add_school(count=4) == {"FINISHED"}
    result = lf.bake.bake(bpy.context.scene)
    lines = [w for w in result.warnings if w.startswith("Fish '")]
    assert len(lines) == 1, lines
    line = lines[0]
    assert line.startswith("Fish 'Guppy', 'Guppy.001', 'Guppy.002' and 2 more: Forward is")


def test_read_at_rest_after_a_bake_and_pose_kept(lf):
    obj, _ = bake_rig(lf)
    scene = bpy.context.scene
    scene.frame_set(30)
    before = {b.name: np.array(b.matrix) for b in obj.pose.bones}
    bpy.context.view_layer.update()
    posed = lf.pkg.blender.ui._model_lines(obj, bpy.context)[0]  # the swung tail
    assert posed != "Mesh: Forward +Y, Up +Z, 80.0 x 8.0 x 17.6 mm", posed
    job = lf.bake.plan(scene, [obj]).jobs[0]
    assert (job.forward, job.up) == ("POS_Y", "POS_Z")
    assert job.model.length == pytest.approx(rigs.WORLD_LENGTH, rel=1e-4)
    assert job.model.width == pytest.approx(0.008, rel=1e-4)  # the rest shape's
    (body,) = obj.children
    assert body.modifiers["Armature"].show_viewport  # read undeformed, then put back
    bpy.context.view_layer.update()
    for b in obj.pose.bones:
        np.testing.assert_allclose(np.array(b.matrix), before[b.name], atol=1e-6)


def test_panel_shows_what_the_mesh_says(lf):
    obj, _parent, _tank = rigs.animator_rig()
    bpy.context.view_layer.update()
    lines = lf.pkg.blender.ui._model_lines(obj, bpy.context)
    assert lines == ["Mesh: Forward +Y, Up +Z, 80.0 x 8.0 x 17.6 mm",
                     "Fin 'tail_ctrl' swings about its Z, tilted 0 deg"]


def test_mesh_fish_reads_its_head_from_its_shape(lf):
    scenes.short_range(end=24)
    scenes.tank()
    me = rigs.fish_mesh("MinusX", 0.065, forward=(-1, 0, 0))
    obj = scenes.link(bpy.data.objects.new("MinusX", me))
    obj.location = (0.0, 0.0, 0.2)
    obj.rotation_euler = (0.0, 0.0, math.radians(50))
    obj.lifefish.enabled = True
    bpy.context.view_layer.update()
    job = lf.bake.plan(bpy.context.scene, [obj]).jobs[0]
    assert (job.forward, job.up) == ("NEG_X", "POS_Z")
    assert job.model.reading.head_from == "shape"
    assert job.model.length == pytest.approx(0.065, rel=1e-4)


def test_auto_forward_with_up_along_it_is_an_error(lf):
    scenes.short_range(end=6)
    obj, _parent, _tank = rigs.animator_rig()
    obj.lifefish.up_axis = "NEG_Y"
    with pytest.raises(lf.errors.BakeError, match="Forward Auto reads \\+Y from the mesh"):
        lf.bake.bake(bpy.context.scene)


def world_length(obj):
    """The rendered length: the fish's evaluated meshes along its world forward axis."""
    bpy.context.view_layer.update()
    dg = bpy.context.evaluated_depsgraph_get()
    fwd = np.array(obj.matrix_world)[:3, 1]  # the model's +Y
    fwd /= np.linalg.norm(fwd)
    pts = []
    for c in obj.children_recursive:
        ev = c.evaluated_get(dg)
        pts += [np.array(ev.matrix_world @ v.co) for v in ev.data.vertices]
    s = np.array(pts) @ fwd
    return float(s.max() - s.min())


def test_add_school_copies_keep_the_size_and_the_bake_varies_it(lf):
    """Copies are made at the template's size; their Variety sizes are the bake's
    (keyed as scale: test_size_variety.py)."""
    from importlib import import_module

    scenes.short_range(end=6)
    obj, _parent, _tank = rigs.animator_rig()
    obj.lifefish.params.individual.variety = 0.15
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.lifefish.add_school(count=6) == {"FINISHED"}
    fish = sorted((o for o in bpy.data.objects if o.lifefish.enabled), key=lambda o: o.name)
    for o in fish:
        assert world_length(o) == pytest.approx(rigs.WORLD_LENGTH, rel=1e-5)
    p = lf.bake.plan(bpy.context.scene, fish)
    rng = import_module(lf.pkg.__name__ + ".core.rng")
    traits = import_module(lf.pkg.__name__ + ".core.traits")
    keys = rng.fish_keys(p.seed, np.array([j.seed for j in p.jobs]))
    simulated = traits.per_fish([j.params for j in p.jobs], keys).fin.body_length
    np.testing.assert_allclose([j.size for j in p.jobs], simulated / rigs.WORLD_LENGTH,
                               rtol=1e-6)
    assert np.ptp(simulated) > 0.05 * rigs.WORLD_LENGTH


def test_without_size_from_mesh_add_school_keeps_the_size(lf):
    scenes.short_range(end=6)
    obj, _parent, _tank = rigs.animator_rig()
    obj.lifefish.params.individual.variety = 0.15
    obj.lifefish.size_from_mesh = False
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.lifefish.add_school(count=3) == {"FINISHED"}
    for o in bpy.data.objects:
        if o.lifefish.enabled:
            assert world_length(o) == pytest.approx(rigs.WORLD_LENGTH, rel=1e-5)


def test_a_model_scaled_larger_than_the_tank_is_refused(lf):
    scenes.short_range(end=6)
    scenes.tank()
    fish = scenes.armature_fish()
    fish.scale = (0.6 / 0.065,) * 3  # a 0.6 m model
    with pytest.raises(lf.errors.BakeError, match="fish 'Fish' .*larger than the tank"):
        lf.bake.bake(bpy.context.scene)
    assert fish.animation_data is None
