"""Issue 5 on the Blender side: clear messages, nothing damaged, odd scenes work."""

from types import SimpleNamespace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import scenes  # noqa: E402


def bake_error(match):
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.lifefish.bake()


def simulate_direct(lf, fish, tank, fps=None, params=None, unit=1.0):
    sim, mp = lf.simulate, lf.mapping
    scene = bpy.context.scene
    co = np.array([v.co for v in tank.data.vertices])
    t = sim.Tank.from_box(mp.to_metres(np.array(tank.matrix_world), unit), co.min(0),
                          co.max(0))
    cfg = sim.SimConfig(tank=t, fps=fps or scene.render.fps / scene.render.fps_base,
                        n_frames=scene.frame_end - scene.frame_start + 1,
                        seed=scene.lifefish.seed, dt=1 / scene.lifefish.sim_rate)
    mats = [np.array(o.matrix_world) for o in fish]
    yp = [mp.forward_yaw_pitch(m[:3, 0]) for m in mats]
    return sim.simulate(params or [lf.params.FishParams() for _ in fish], cfg,
                        fish_seeds=[o.lifefish.seed for o in fish],
                        initial_position=np.array([m[:3, 3] for m in mats]) * unit,
                        initial_yaw=[y for y, _ in yp], initial_pitch=[p for _, p in yp])


def world_track(obj, frames):
    out = []
    for f in frames:
        bpy.context.scene.frame_set(int(f))
        out.append(np.array(obj.matrix_world))
    return np.array(out)


# --- clear messages, nothing changed -------------------------------------------------

def test_nothing_to_bake(lf):
    scenes.tank()
    bake_error("Nothing to bake: no enabled fish")


def test_camera_selected(lf):
    scenes.tank()
    cam = scenes.link(bpy.data.objects.new("Camera", bpy.data.cameras.new("Cam")))
    cam.select_set(True)
    with pytest.raises(RuntimeError, match="'Camera' is a camera, not a fish"):
        bpy.ops.lifefish.bake(selected_only=True)
    cam.lifefish.enabled = True
    bake_error("'Camera' is a camera and cannot be a fish")
    light = scenes.link(bpy.data.objects.new("Lamp", bpy.data.lights.new("L", "POINT")))
    light.lifefish.enabled = True
    cam.lifefish.enabled = False
    bake_error("'Lamp' is a light")
    assert len(bpy.data.actions) == 0


def test_armature_without_fin_bone_lists_its_bones(lf):
    scenes.short_range(end=6)
    scenes.tank()
    fish = scenes.armature_fish(fin="bone3")
    bake_error(r"no bone that looks like a caudal fin \(bones: head, spine.001, bone3\)")
    assert fish.animation_data is None
    fish.lifefish.fin_bone = "nope"
    bake_error("Fin bone 'nope' is not in armature 'Fish'")
    fish.lifefish.fin_bone = "bone3"
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    assert scenes.fcurve_values(fish, 'pose.bones["bone3"].rotation_euler', 2) is not None


def test_mesh_and_empty_fish_bake_transforms_only_and_say_so(lf):
    scenes.short_range(end=6)
    scenes.tank()
    fish = scenes.empty_fish()
    me = scenes.link(bpy.data.objects.new("Mesh", scenes.box_mesh("M", (0.02, 0.01, 0.01))))
    me.location = (0.1, 0, 0.2)
    me.lifefish.enabled = True
    res = lf.bake.bake(bpy.context.scene)
    assert sum("has no armature: baked location and rotation only" in w
               for w in res.warnings) == 2
    for o in (fish, me):
        assert scenes.fcurve_values(o, "location", 0)[0].tolist() == list(range(1, 7))
        assert len(scenes.all_keys([o])) == 7 + 1  # and the take tag (write.TAKE_TAG)


@pytest.mark.parametrize("case", ["missing", "deleted", "unlinked", "zero", "flat_scale",
                                  "not_mesh"])
def test_bad_tank(lf, case):
    scenes.short_range(end=6)
    tank = scenes.tank()
    fish = scenes.armature_fish()
    st = bpy.context.scene.lifefish
    if case == "missing":
        st.tank = None
        msg = "No tank: choose the tank object"
    elif case == "deleted":
        bpy.data.objects.remove(tank)
        msg = "No tank"
    elif case == "unlinked":
        bpy.context.scene.collection.objects.unlink(tank)
        msg = "Tank 'Tank' is not in scene"
    elif case == "zero":
        tank.data = scenes.box_mesh("flat", (0.4, 0.2, 0.0))
        msg = "zero or negative size"
    elif case == "flat_scale":
        tank.scale = (1, 0, 1)
        msg = "zero or negative size"
    else:
        empty = scenes.link(bpy.data.objects.new("Box", None))
        st.tank = empty
        msg = "Tank 'Box' is an empty, not a mesh"
    bake_error(msg)
    assert fish.animation_data is None and not fish.lifefish.baked


def test_fish_outside_or_larger_than_the_tank(lf):
    scenes.short_range(end=6)
    scenes.tank()
    fish = scenes.armature_fish(location=(2, 0, 0.2))
    bake_error("Fish 'Fish' is outside the tank 'Tank'")
    fish.location = (0, 0, 0.2)
    fish.lifefish.size_from_mesh = False  # the Body Length parameter, not the mesh's
    lf.props.set_params(fish.lifefish.params,
                        lf.params.FishParams().replace("fin", body_length=0.6))
    bake_error("fish 'Fish' .*larger than the tank")
    assert fish.animation_data is None


def test_bad_frame_range_and_frame_rate(lf):
    scenes.tank()
    scenes.armature_fish()
    st = bpy.context.scene.lifefish
    st.use_frame_range, st.frame_start, st.frame_end = True, 10, 5
    bake_error("Frame range 10-5 ends before it starts")
    with pytest.raises(lf.errors.BakeError, match="not usable"):
        lf.world.scene_fps(SimpleNamespace(render=SimpleNamespace(fps=0, fps_base=1.0)))


@pytest.mark.parametrize("where,value,msg", [
    ("accelerate.force", float("nan"), "accelerate.force = nan: must be a finite"),
    ("selection.decision_interval", 0.005, "shorter than the simulation step"),
])
def test_bad_parameters(lf, where, value, msg):
    scenes.short_range(end=6)
    scenes.tank()
    fish = scenes.armature_fish()
    group, name = where.split(".")
    setattr(getattr(fish.lifefish.params, group), name, value)
    bake_error(msg)
    assert fish.animation_data is None


def test_matrix_row_not_summing_to_one_is_reported_not_renormalised(lf):
    scenes.short_range(end=6)
    scenes.tank()
    fish = scenes.armature_fish()
    m = fish.lifefish.params.selection.free_matrix
    m[0] = 0.9
    bake_error(r"row 0 \(accelerate\) sums to 1.6, not 1")
    assert fish.lifefish.params.selection.free_matrix[0] == pytest.approx(0.9)


def test_linked_library_fish_is_read_only(lf, tmp_path):
    scenes.short_range(end=6)
    scenes.armature_fish("LibFish")
    lib = tmp_path / "lib.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(lib))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    from blender_env import enable_addon
    enable_addon()
    scenes.short_range(end=6)
    scenes.tank()
    with bpy.data.libraries.load(str(lib), link=True) as (src, dst):
        dst.objects = ["LibFish"]
    obj = dst.objects[0]
    scenes.link(obj)
    assert obj.library is not None and obj.lifefish.enabled
    bake_error("Fish 'LibFish' is linked from .*lib.blend' and read-only")
    assert obj.animation_data is None


# --- odd but valid scenes ------------------------------------------------------------

def test_fps_base_1001(lf):
    scenes.short_range(end=30, fps=30, fps_base=1.001)
    tank = scenes.tank()
    fish = scenes.armature_fish()
    res = simulate_direct(lf, [fish], tank, fps=30 / 1.001)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    f, v = scenes.fcurve_values(fish, "location", 0)
    assert f.tolist() == list(range(1, 31))
    np.testing.assert_allclose(v, res.position[:, 0, 0], atol=2e-6)


def test_unit_scale_centimetres(lf):
    """Scene in centimetres (unit scale 0.01): a 90 cm tank is 90 units wide."""
    scenes.short_range(end=24)
    bpy.context.scene.unit_settings.scale_length = 0.01
    tank = scenes.tank(half=(45, 22.5, 22.5), location=(0, 0, 22.5))
    fish = scenes.armature_fish(location=(0, 0, 20), length=6.5)
    res = simulate_direct(lf, [fish], tank, unit=0.01)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    for k in range(3):
        v = scenes.fcurve_values(fish, "location", k)[1]
        np.testing.assert_allclose(v, res.position[:, 0, k] / 0.01, rtol=1e-6, atol=1e-4)
    assert np.ptp(scenes.fcurve_values(fish, "location", 0)[1]) > 0.5  # moved > 5 mm


def test_parented_fish_world_motion_is_right(lf):
    scenes.short_range(end=20)
    tank = scenes.tank()
    parent = scenes.link(bpy.data.objects.new("Rig", None))
    parent.location = (0.05, -0.02, 0.1)
    parent.rotation_euler = (0, 0, 0.7)
    parent.scale = (2, 2, 2)
    parent.keyframe_insert("location", frame=1)
    parent.location = (0.1, 0.05, 0.1)
    parent.keyframe_insert("location", frame=20)
    fish = scenes.armature_fish()
    fish.parent = parent
    fish.matrix_parent_inverse = parent.matrix_world.inverted()
    bpy.context.scene.frame_set(1)
    res = simulate_direct(lf, [fish], tank)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    m = world_track(fish, range(1, 21))
    np.testing.assert_allclose(m[:, :3, 3], res.position[:, 0], atol=1e-5)
    rot = m[:, :3, :3] / np.linalg.norm(m[:, :3, :3], axis=1, keepdims=True)
    np.testing.assert_allclose(rot, lf.mapping.quat_to_matrix(res.quaternion[:, 0]),
                               atol=1e-5)
    assert not parent.lifefish.baked and len(scenes.all_keys([parent])) == 3


@pytest.mark.parametrize("scale", [(1, 1, 1), (1.5, 0.8, 1.2), (-1, 1, 1)])
def test_rotated_scaled_mirrored_tank(lf, scale):
    scenes.short_range(end=48)
    tank = scenes.tank(half=(0.3, 0.15, 0.15), location=(1, 2, 0.3),
                       rotation_euler=(0, 0, 0.6), scale=scale)
    bpy.context.view_layer.update()
    centre = np.array(tank.matrix_world.translation)
    fish = scenes.armature_fish(location=tuple(centre))
    res = simulate_direct(lf, [fish], tank)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    loc = np.array([scenes.fcurve_values(fish, "location", k)[1] for k in range(3)]).T
    np.testing.assert_allclose(loc, res.position[:, 0], atol=2e-6)
    inv = np.linalg.inv(np.array(tank.matrix_world))
    local = loc @ inv[:3, :3].T + inv[:3, 3]
    assert np.all(np.abs(local) <= np.array([0.3, 0.15, 0.15]) + 1e-6)


def test_static_and_animated_food(lf):
    scenes.short_range(start=5, end=28)
    scenes.tank()
    fish = scenes.armature_fish()
    food = bpy.data.collections.new("Food")
    bpy.context.scene.collection.children.link(food)
    for k, x in enumerate((-0.2, 0.2)):
        pellet = bpy.data.objects.new(f"Pellet{k}", None)
        pellet.location = (x, 0.05, 0.4)
        food.objects.link(pellet)
    pellet.keyframe_insert("location", frame=5)
    pellet.location.z = 0.05
    pellet.keyframe_insert("location", frame=28)
    bpy.context.scene.lifefish.food = food
    bpy.context.scene.frame_set(17)
    p = lf.bake.plan(bpy.context.scene, [fish])
    assert p.food.positions.shape == (24, 2, 3)
    np.testing.assert_allclose(p.food.positions[[0, -1], 1, 2], [0.4, 0.05], atol=1e-6)
    np.testing.assert_allclose(p.food.positions[:, 0], [[-0.2, 0.05, 0.4]] * 24, atol=1e-6)
    assert p.food.times[-1] == pytest.approx(23 / 24)
    assert bpy.context.scene.frame_current == 17  # the sampling sweep is undone
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    assert scenes.fcurve_values(fish, "location", 0)[0].tolist() == list(range(5, 29))


def test_constraints_are_reported(lf):
    scenes.short_range(end=6)
    scenes.tank()
    fish = scenes.armature_fish()
    fish.constraints.new("LIMIT_ROTATION")
    res = lf.bake.bake(bpy.context.scene)
    assert any("has constraints" in w for w in res.warnings)


# --- guarantees ----------------------------------------------------------------------

def _state(objs):
    return {o.name: (o.rotation_mode, tuple(o.location), o.lifefish.baked,
                     tuple(o.lifefish.baked_range),
                     o.animation_data is None,
                     tuple(pb.rotation_mode for pb in o.pose.bones) if o.pose else ())
            for o in objs}


@pytest.mark.parametrize("baked_before", [False, True])
def test_failure_mid_bake_leaves_everything_as_before(lf, monkeypatch, baked_before):
    scenes.short_range(end=12)
    scenes.tank()
    fish = [scenes.armature_fish(f"F{i}", location=(0.1 * i - 0.1, 0, 0.2))
            for i in range(3)]
    fish[1].rotation_mode = "XYZ"
    fish[1].keyframe_insert("scale", frame=4)
    fish[2].keyframe_insert("location", frame=40)
    if baked_before:
        bpy.ops.lifefish.bake()
        bpy.context.scene.lifefish.seed = 3
    keys_before, state_before = scenes.all_keys(), _state(fish)
    n_actions = len(bpy.data.actions)
    real = lf.keys.write_channel
    calls = []

    def flaky(*a, **k):
        calls.append(a[1])
        if len(calls) == 17:  # the second fish's last channel (9 per fish: + spine.001)
            raise OSError("disk on fire")
        return real(*a, **k)

    monkeypatch.setattr(lf.keys, "write_channel", flaky)
    with pytest.raises(RuntimeError, match="Bake failed and nothing was changed"):
        bpy.ops.lifefish.bake()
    assert len(calls) == 17
    assert scenes.key_differences(keys_before, scenes.all_keys()) == []
    assert _state(fish) == state_before
    assert len(bpy.data.actions) == n_actions


def test_undo_after_bake_restores_and_redo_repeats(lf):
    scenes.short_range(end=12)
    scenes.tank()
    fish = scenes.armature_fish()
    assert "UNDO" in lf.ops.LIFEFISH_OT_bake.bl_options
    win = bpy.context.window_manager.windows[0]
    bpy.ops.ed.undo_push(message="before bake")
    bpy.ops.lifefish.bake()
    baked = scenes.all_keys()
    bpy.ops.ed.undo_push(message="Bake LifeFish")  # what the UI does after an UNDO op
    with bpy.context.temp_override(window=win, screen=win.screen):
        bpy.ops.ed.undo()
    fish = bpy.data.objects["Fish"]
    assert fish.animation_data is None and not fish.lifefish.baked
    assert scenes.all_keys() == {}
    with bpy.context.temp_override(window=win, screen=win.screen):
        bpy.ops.ed.redo()
    assert bpy.data.objects["Fish"].lifefish.baked
    assert scenes.key_differences(baked, scenes.all_keys()) == []
