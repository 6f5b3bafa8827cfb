"""Issue 19, what is simulated is rendered: a Size from Mesh fish swims at its model's
length times its Variety size factor, and the bake keys its scale once (at the first
baked frame) so that it renders that long, under a parent scaled 2x as well."""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import rigs  # noqa: E402
import scenes  # noqa: E402

FRAMES = 8


def school(lf, variety, copies=5):
    """The animator's rig (under an empty scaled 2x) and its Add School copies."""
    scenes.short_range(end=FRAMES)
    obj, _parent, _tank = rigs.animator_rig()
    obj.lifefish.params.individual.variety = variety
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.lifefish.add_school(count=copies) == {"FINISHED"}
    return sorted((o for o in bpy.data.objects if o.lifefish.enabled), key=lambda o: o.name)


def rendered_lengths(fish, frame):
    """Each fish's evaluated world-space mesh length along its forward axis (+Y) at
    ``frame``, its armature at rest (the tail's swing left out)."""
    scene = bpy.context.scene
    scene.frame_set(frame)
    for o in fish:
        o.data.pose_position = "REST"
    try:
        bpy.context.view_layer.update()
        dg = bpy.context.evaluated_depsgraph_get()
        out = []
        for o in fish:
            fwd = np.array(o.matrix_world)[:3, 1]
            fwd /= np.linalg.norm(fwd)
            pts = []
            for c in o.children_recursive:
                ev = c.evaluated_get(dg)
                mw = np.array(ev.matrix_world)
                co = np.array([tuple(v.co) for v in ev.data.vertices])
                pts.append(co @ mw[:3, :3].T + mw[:3, 3])
            s = np.concatenate(pts) @ fwd
            out.append(float(s.max() - s.min()))
        return np.array(out)
    finally:
        for o in fish:
            o.data.pose_position = "POSE"


def simulated_lengths(lf, fish):
    """Each fish's simulated body length (m), from the bake's own plan."""
    p = lf.bake.plan(bpy.context.scene, fish)
    return lf.bake.simulate_plan(p).body_length


def scale_keys(obj):
    curves = lf_curves(obj)
    return {fc.array_index: [tuple(k.co) for k in fc.keyframe_points]
            for fc in curves if fc.data_path == "scale"}


def lf_curves(obj):
    from importlib import import_module

    from blender_env import ADDON
    curves = import_module(ADDON + ".blender.keys").channelbag_fcurves(obj)
    return [] if curves is None else list(curves)


def test_variety_sizes_are_rendered_as_simulated(lf):
    fish = school(lf, 0.15)
    scale_before = [tuple(o.scale) for o in fish]
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    simulated = simulated_lengths(lf, fish)
    for frame in (1, FRAMES):
        rendered = rendered_lengths(fish, frame)
        np.testing.assert_allclose(rendered, simulated, rtol=0.01)
    assert np.all(np.abs(simulated / rigs.WORLD_LENGTH - 1) <= 0.15 + 1e-9)
    assert np.ptp(rendered) > 0.05 * rigs.WORLD_LENGTH  # sizes an animator can see
    for o, before in zip(fish, scale_before):
        k = scale_keys(o)
        assert sorted(k) == [0, 1, 2]
        assert all(len(v) == 1 and v[0][0] == 1.0 for v in k.values())  # one key, frame 1
        ratio = np.array([k[i][0][1] for i in range(3)]) / np.array(before)
        assert np.ptp(ratio) < 1e-6  # the fish's own scale times one factor


def test_variety_zero_renders_the_mesh_length_and_keys_no_scale(lf):
    fish = school(lf, 0.0, copies=2)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    np.testing.assert_allclose(simulated_lengths(lf, fish), rigs.WORLD_LENGTH, rtol=1e-6)
    np.testing.assert_allclose(rendered_lengths(fish, 1), rigs.WORLD_LENGTH, rtol=0.01)
    assert all(scale_keys(o) == {} for o in fish)


def test_rebake_and_clear_handle_the_scale_key(lf):
    fish = school(lf, 0.15, copies=2)
    before = [tuple(o.scale) for o in fish]
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    first = [scale_keys(o) for o in fish]
    bpy.context.scene.frame_set(FRAMES)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}  # the size is not compounded
    assert [scale_keys(o) for o in fish] == first
    fish[0].lifefish.params.individual.variety = 0.0  # re-baked without a size: key gone
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    assert scale_keys(fish[0]) == {} and tuple(fish[0].scale) == pytest.approx(before[0])
    assert bpy.ops.lifefish.clear_bake() == {"FINISHED"}
    for o, b in zip(fish, before):
        assert scale_keys(o) == {}
        assert tuple(o.scale) == pytest.approx(b, abs=1e-7)
        assert o.animation_data is None
    np.testing.assert_allclose(rendered_lengths(fish, 1), rigs.WORLD_LENGTH, rtol=0.01)


def test_a_fish_with_its_own_scale_keys_keeps_them(lf):
    fish = school(lf, 0.15, copies=1)
    own = fish[1]
    own.keyframe_insert("scale", index=2, frame=5)
    res = lf.bake.bake(bpy.context.scene)
    assert any(f"'{own.name}'" in w and "scale is animated" in w for w in res.warnings)
    assert scale_keys(own) == {2: [(5.0, pytest.approx(own.scale[2]))]}
    assert scale_keys(fish[0]) != {}
    np.testing.assert_allclose(simulated_lengths(lf, [own]), rigs.WORLD_LENGTH, rtol=1e-6)
    assert bpy.ops.lifefish.clear_bake() == {"FINISHED"}
    assert sorted(scale_keys(own)) == [2] and scale_keys(fish[0]) == {}


@pytest.mark.parametrize("baked_before", [False, True])
def test_a_failed_bake_leaves_scale_and_keys_as_they_were(lf, monkeypatch, baked_before):
    fish = school(lf, 0.15, copies=2)
    if baked_before:
        assert bpy.ops.lifefish.bake() == {"FINISHED"}
        bpy.context.scene.lifefish.seed = 4  # other sizes
    keys_before = scenes.all_keys()
    state = [(tuple(o.scale), o.lifefish.baked_scale, tuple(o.lifefish.rest_scale))
             for o in fish]
    real = lf.keys.write_channel
    calls = []

    def flaky(obj, path, *a, **k):
        calls.append(path)
        if obj == fish[-1] and path == "scale":
            raise OSError("disk on fire")
        return real(obj, path, *a, **k)

    monkeypatch.setattr(lf.keys, "write_channel", flaky)
    with pytest.raises(RuntimeError, match="Bake failed and nothing was changed"):
        bpy.ops.lifefish.bake()
    assert calls.count("scale") > 3  # the earlier fish's scale was keyed, then undone
    assert scenes.key_differences(keys_before, scenes.all_keys()) == []
    assert [(tuple(o.scale), o.lifefish.baked_scale, tuple(o.lifefish.rest_scale))
            for o in fish] == state


def test_an_instanced_rebake_draws_the_model_at_its_own_size(lf):
    """A fish keyed (its size on its scale) and then baked as an instance: the school's
    model is drawn from its own scale, so the instance's size factor is not doubled."""
    from importlib import import_module

    from blender_env import ADDON
    instances = import_module(ADDON + ".blender.instances")
    fish = school(lf, 0.15, copies=1)
    obj = fish[1]
    scene = bpy.context.scene

    def drawn_length():
        job = lf.bake.plan(scene, [obj]).jobs[0]
        me = instances.model_mesh(obj, job, 1.0)
        try:
            co = np.array([tuple(v.co) for v in me.vertices])
            return float(np.ptp(co[:, 0]))  # the body frame's +X is forward
        finally:
            bpy.data.meshes.remove(me)

    before = drawn_length()
    assert before == pytest.approx(rigs.WORLD_LENGTH, rel=1e-3)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    assert obj.lifefish.baked_scale and abs(obj.scale[0] / obj.lifefish.rest_scale[0] - 1) > 1e-3
    assert drawn_length() == pytest.approx(before, rel=1e-6)
