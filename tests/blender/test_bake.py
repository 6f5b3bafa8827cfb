"""Add a school, bake it, and check the keys against the simulator itself."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import scenes  # noqa: E402


def make_school(lf, count=3, **tank_kw):
    tank = scenes.tank(**tank_kw)
    tmpl = scenes.armature_fish("Fish")
    bpy.context.view_layer.objects.active = tmpl
    tmpl.select_set(True)
    assert bpy.ops.lifefish.add_school(count=count) == {"FINISHED"}
    fish = sorted((o for o in bpy.data.objects if o.lifefish.enabled), key=lambda o: o.name)
    return tank, fish


def expected(lf, fish, tank, params=None):
    """simulate() called directly with what the scene holds."""
    sim, mp = lf.simulate, lf.mapping
    scene = bpy.context.scene
    co = np.array([v.co for v in tank.data.vertices])
    t = sim.Tank.from_box(np.array(tank.matrix_world), co.min(0), co.max(0))
    cfg = sim.SimConfig(tank=t, fps=scene.render.fps / scene.render.fps_base,
                        n_frames=scene.frame_end - scene.frame_start + 1,
                        seed=scene.lifefish.seed, dt=1 / scene.lifefish.sim_rate,
                        sense_interval=scene.lifefish.sense_interval / 1000)
    mats = [np.array(o.matrix_world) for o in fish]
    yaw_pitch = [mp.forward_yaw_pitch(m[:3, 0]) for m in mats]
    return sim.simulate(params or [lf.params.FishParams() for _ in fish], cfg,
                        fish_seeds=[o.lifefish.seed for o in fish],
                        initial_position=np.array([m[:3, 3] for m in mats]),
                        initial_yaw=np.array([y for y, _ in yaw_pitch]),
                        initial_pitch=np.array([p for _, p in yaw_pitch]))


FIN = 'pose.bones["caudal_fin"].rotation_euler'


def test_add_school_places_fish_inside_without_overlap(lf):
    tank, fish = make_school(lf, count=8)
    assert len(fish) == 9
    new = [o for o in fish if o.name != "Fish"]
    assert len({o.lifefish.seed for o in fish}) == 9
    assert all(o.data == fish[0].data for o in new)  # linked duplicates
    pos = np.array([o.matrix_world.translation for o in new])
    local = pos - np.array(tank.location)
    assert np.all(np.abs(local) < [0.45, 0.225, 0.225])
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(pos))
    assert d.min() >= 0.065
    for o in new:  # each copy has its own mesh child deformed by itself
        (child,) = o.children
        assert child.modifiers["Armature"].object == o


def test_bake_keys_every_frame_with_simulator_values(lf):
    scenes.short_range(end=36)
    tank, fish = make_school(lf, count=3)
    # Size from Mesh: the box mesh is 0.065 m long and 0.4 body lengths tall.
    sized = lf.params.FishParams().replace("collision", thickness=0.4)
    res = expected(lf, fish, tank, [sized] * len(fish))
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    frames = np.arange(1, 37)
    for i, o in enumerate(fish):
        assert o.rotation_mode == "QUATERNION"
        for k in range(3):
            f, v = scenes.fcurve_values(o, "location", k)
            assert np.array_equal(f, frames)
            np.testing.assert_allclose(v, res.position[:, i, k], atol=2e-6)
        for k in range(4):
            f, v = scenes.fcurve_values(o, "rotation_quaternion", k)
            assert np.array_equal(f, frames)
            np.testing.assert_allclose(v, res.quaternion[:, i, k], atol=2e-6)
        f, v = scenes.fcurve_values(o, FIN, 2)
        assert np.array_equal(f, frames)
        np.testing.assert_allclose(np.abs(v), np.abs(res.fin_angle[:, i]), atol=2e-6)
        fc = lf.keys.find_fcurve(o, "location", 0)
        assert {k.interpolation for k in fc.keyframe_points} == {"BEZIER"}
        assert {k.handle_left_type for k in fc.keyframe_points} == {"AUTO_CLAMPED"}
        # update() placed the handles: a third of the way to each neighbour in time.
        co = np.array([k.co for k in fc.keyframe_points])
        hl = np.array([k.handle_left for k in fc.keyframe_points])
        np.testing.assert_allclose(co[1:, 0] - hl[1:, 0], 1 / 3, atol=1e-5)
        assert o.pose.bones["caudal_fin"].rotation_mode == "XYZ"


def test_linear_keys_and_sensing_interval_options(lf):
    scenes.short_range(end=24)
    tank, fish = make_school(lf, count=1)
    st = bpy.context.scene.lifefish
    st.key_interpolation = "LINEAR"
    st.sense_interval = 50.0  # ms
    assert lf.bake.plan(bpy.context.scene, fish).sense_interval == 0.05
    res = expected(lf, fish, tank)  # simulate() with the scene's settings, 50 ms included
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    o = fish[0]
    f, v = scenes.fcurve_values(o, "location", 1)
    np.testing.assert_allclose(v, res.position[:, 0, 1], atol=2e-6)
    fc = lf.keys.find_fcurve(o, "location", 1)
    assert {k.interpolation for k in fc.keyframe_points} == {"LINEAR"}
    mid = (v[4] + v[5]) / 2  # halfway between two frames: the straight-line value
    assert abs(fc.evaluate(f[4] + 0.5) - mid) < 1e-6


def test_world_motion_and_fin_direction_after_evaluation(lf):
    scenes.short_range(end=30)
    tank, fish = make_school(lf, count=1)
    res = expected(lf, fish, tank)
    bpy.ops.lifefish.bake()
    scene = bpy.context.scene
    o = fish[0]
    checked = 0
    for t in range(30):
        scene.frame_set(t + 1)
        m = np.array(o.matrix_world)
        np.testing.assert_allclose(m[:3, 3], res.position[t, 0], atol=1e-5)
        fwd = lf.mapping.quat_to_matrix(res.quaternion[t, 0])[:, 0]
        np.testing.assert_allclose(m[:3, 0], fwd, atol=1e-5)
        if abs(res.fin_angle[t, 0]) > 0.1:  # a positive fin angle swings to the left
            tip = np.array(o.pose.bones["caudal_fin"].tail)
            assert np.sign(tip[1]) == np.sign(res.fin_angle[t, 0])
            checked += 1
    assert checked > 3


def test_fin_beats_faster_when_the_fish_swims_faster(lf):
    scenes.short_range(end=240, fps=60)
    scenes.tank()
    P = lf.params.FishParams()
    slow = P.replace("actuator", max_speed=0.05)
    fast = P.replace("actuator", max_speed=0.25)
    fish = [scenes.armature_fish("A", location=(-0.2, 0, 0.2)),
            scenes.armature_fish("B", location=(0.2, 0, 0.2))]
    for o, p in zip(fish, (slow, fast)):
        lf.props.set_params(o.lifefish.params, p)
    bpy.ops.lifefish.bake()
    rates = []
    for o in fish:
        loc = np.array([scenes.fcurve_values(o, "location", k)[1] for k in range(3)]).T
        speed = np.linalg.norm(np.diff(loc, axis=0), axis=1).mean() * 60
        fin = scenes.fcurve_values(o, FIN, 2)[1]
        beats = np.count_nonzero(np.diff(np.sign(fin)) != 0) / 2 / 4.0
        rates.append((speed, beats))
        # U = k F L: the beat frequency follows the keyed speed
        assert beats == pytest.approx(speed / (0.6 * 0.065), rel=0.3)
    (s0, b0), (s1, b1) = rates
    assert s1 > 1.5 * s0 and b1 > 1.5 * b0


def test_same_seed_same_keys_other_seed_other_keys(lf):
    scenes.short_range(end=24)
    make_school(lf, count=2)
    bpy.ops.lifefish.bake()
    first = scenes.all_keys()
    bpy.ops.lifefish.bake()
    assert scenes.same_keys(first, scenes.all_keys())
    bpy.context.scene.lifefish.seed = 7
    bpy.ops.lifefish.bake()
    assert not scenes.same_keys(first, scenes.all_keys())
    bpy.context.scene.lifefish.seed = 0
    bpy.ops.lifefish.bake()
    assert scenes.same_keys(first, scenes.all_keys())


def test_user_keys_survive_bake_rebake_and_clear(lf):
    scenes.short_range(end=24)
    tank, fish = make_school(lf, count=1)
    o = fish[0]
    o.rotation_mode = "XYZ"
    o.rotation_euler = (0, 0, 0.3)
    o.scale = (1, 1, 1)
    o.keyframe_insert("scale", frame=3)
    o.scale = (1.2, 1, 1)
    o.keyframe_insert("scale", frame=12)
    o.keyframe_insert("location", frame=100)  # same channel, outside the range
    o.pose.bones["head"].keyframe_insert("rotation_quaternion", frame=5)
    tank.keyframe_insert("location", frame=1)
    # An NLA strip with its own action.
    other = bpy.data.actions.new("Swim")
    track = o.animation_data.nla_tracks.new()
    strip = track.strips.new("Swim", 1, other)
    start_loc = tuple(o.location)

    def user_view():
        k = scenes.all_keys()
        names = {f.name for f in fish}
        out = {key: v for key, v in k.items() if not (key[0] in names and (
            key[1] in ("location", "rotation_quaternion") or "caudal_fin" in key[1]
            or "spine" in key[1] or "lifefish_own_take" in key[1]))}  # spine bones bend
        # into turns (Body > Turn Bend); the take tag is the bake's (write.TAKE_TAG)
        loc = {key: v for key, v in k.items() if key[0] == o.name and key[1] == "location"}
        outside = {key: v["co"][v["co"][:, 0] > 24] for key, v in loc.items()}
        return out, outside

    before, before_out = user_view()
    assert len(before) == 3 + 4 + 3  # scale xyz, head quaternion, tank location
    for step in ("bake", "rebake", "clear"):
        if step == "clear":
            assert bpy.ops.lifefish.clear_bake() == {"FINISHED"}
        else:
            assert bpy.ops.lifefish.bake() == {"FINISHED"}
        now, now_out = user_view()
        assert scenes.key_differences(before, now) == [], step
        assert all(np.array_equal(before_out[k], now_out[k]) for k in before_out), step
        assert len(o.animation_data.nla_tracks) == 1 and track.strips[0] == strip
    # After clear: only the user's own keys are left; the object's mode is restored.
    keys_left = scenes.all_keys([o])
    assert (o.name, "rotation_quaternion", 0) not in keys_left
    assert (o.name, FIN, 2) not in keys_left
    assert keys_left[(o.name, "location", 0)]["co"][:, 0].tolist() == [100.0]
    assert o.rotation_mode == "XYZ"
    assert tuple(o.rotation_euler) == pytest.approx((0, 0, 0.3))
    assert o.pose.bones["caudal_fin"].rotation_mode == "QUATERNION"
    bpy.context.scene.frame_set(50)
    assert tuple(o.location) == pytest.approx(start_loc, abs=1e-6)


def test_clear_removes_everything_the_bake_made(lf):
    scenes.short_range(end=12)
    tank, fish = make_school(lf, count=2)
    assert all(o.animation_data is None for o in fish)
    before = [np.array(o.matrix_world) for o in fish]
    bpy.ops.lifefish.bake()
    n_actions = len(bpy.data.actions)
    assert n_actions == 3
    bpy.ops.lifefish.clear_bake()
    assert len(bpy.data.actions) == 0
    assert all(o.animation_data is None and not o.lifefish.baked for o in fish)
    bpy.context.view_layer.update()
    for o, m in zip(fish, before):
        np.testing.assert_allclose(np.array(o.matrix_world), m, atol=1e-6)
        assert o.rotation_mode == "XYZ" and o.pose.bones["caudal_fin"].rotation_mode == \
            "QUATERNION"


def test_save_and_reopen_keeps_settings_and_keys(lf, tmp_path):
    scenes.short_range(end=12)
    tank, fish = make_school(lf, count=2)
    st = bpy.context.scene.lifefish
    st.seed = 5
    fish[1].lifefish.forward_axis = "POS_X"
    lf.props.set_params(fish[1].lifefish.params, lf.params.load_preset("p4"))
    fish[1].lifefish.preset = "p4"
    bpy.ops.lifefish.bake()
    keys = scenes.all_keys()
    path = tmp_path / "school.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    from blender_env import enable_addon
    enable_addon()
    bpy.ops.wm.open_mainfile(filepath=str(path))
    st = bpy.context.scene.lifefish
    assert st.tank.name == "Tank" and st.seed == 5
    f1 = bpy.data.objects["Fish.001"]
    assert f1.lifefish.enabled and f1.lifefish.preset == "p4"
    p4 = lf.params.load_preset("p4")
    got = lf.fish.fish_params(f1).to_dict()
    assert {g: got[g] for g in lf.params.GROUPS} == {g: p4.to_dict()[g]
                                                     for g in lf.params.GROUPS}
    assert scenes.same_keys(keys, scenes.all_keys())
    bpy.ops.lifefish.bake()
    assert scenes.same_keys(keys, scenes.all_keys())


def test_model_axes_minus_y_forward(lf):
    scenes.short_range(end=20)
    tank = scenes.tank()
    o = scenes.armature_fish("Turned", forward=(0, -1, 0))
    o.lifefish.forward_axis = "NEG_Y"
    bpy.ops.lifefish.bake()
    sim = lf.simulate
    co = np.array([v.co for v in tank.data.vertices])
    t = sim.Tank.from_box(np.array(tank.matrix_world), co.min(0), co.max(0))
    dt = 1 / bpy.context.scene.lifefish.sim_rate
    cfg = sim.SimConfig(tank=t, fps=24.0, n_frames=20, seed=0, dt=dt)
    res = sim.simulate([lf.params.FishParams()], cfg, fish_seeds=[0],
                       initial_position=[(0, 0, 0.2)], initial_yaw=[-math.pi / 2],
                       initial_pitch=[0.0])
    for t_ in (0, 10, 19):
        bpy.context.scene.frame_set(t_ + 1)
        m = np.array(o.matrix_world)
        fwd = lf.mapping.quat_to_matrix(res.quaternion[t_, 0])
        np.testing.assert_allclose(m[:3, :3] @ [0, -1, 0], fwd[:, 0], atol=1e-5)
        np.testing.assert_allclose(m[:3, :3] @ [0, 0, 1], fwd[:, 2], atol=1e-5)
        np.testing.assert_allclose(m[:3, 3], res.position[t_, 0], atol=1e-5)


SAMPLE = scenes.ROOT / "sample_blend" / "aquarium.blend"


@pytest.mark.skipif(not SAMPLE.is_file(), reason="sample aquarium not built yet")
def test_sample_aquarium_add_school_and_bake(lf):
    bpy.ops.wm.open_mainfile(filepath=str(SAMPLE))
    scene = bpy.context.scene
    lf.cli_bpy.adopt_conventions(scene)
    scene.frame_start, scene.frame_end = 1, 24
    tmpl = bpy.data.objects["SapphireDevil"]
    bpy.context.view_layer.objects.active = tmpl
    assert bpy.ops.lifefish.add_school(count=2) == {"FINISHED"}
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    fish = [o for o in scene.objects if o.lifefish.enabled]
    assert len(fish) >= 3
    for o in fish:
        assert o.lifefish.baked_fin_bone == "caudal_fin"
        for path, n in (("location", 3), ("rotation_quaternion", 4)):
            for k in range(n):
                assert scenes.fcurve_values(o, path, k)[0].tolist() == list(range(1, 25))
        f, v = scenes.fcurve_values(o, FIN, o.lifefish.baked_fin_index)
        assert f.tolist() == list(range(1, 25)) and np.ptp(v) > 0.05
    # The fin visibly deforms the mesh: tail vertices move in the fish's own frame.
    body = next(c for c in tmpl.children if c.type == "MESH")
    shapes = []
    for frame in (3, 9, 15, 21):
        scene.frame_set(frame)
        ev = body.evaluated_get(bpy.context.evaluated_depsgraph_get())
        co = np.array([v.co for v in ev.to_mesh().vertices])
        ev.to_mesh_clear()
        shapes.append(co)
    tail = shapes[0][:, 0] < np.percentile(shapes[0][:, 0], 10)
    spread = np.ptp([s[tail, 1].mean() for s in shapes])
    assert spread > 1e-4


def test_wall_warning_names_the_fish_only_when_it_shows(lf):
    scenes.short_range(end=24 * 10)
    tank, fish = make_school(lf, count=2)
    res = lf.bake.bake(bpy.context.scene)
    assert not any("pressed against" in w for w in res.warnings)
    blind = fish[1]  # a fish that cannot see the walls swims into them
    lf.props.set_params(blind.lifefish.params,
                        lf.fish.fish_params(blind).replace("senses", view_range=0.0))
    res = lf.bake.bake(bpy.context.scene)
    (w,) = [w for w in res.warnings if "pressed against" in w]
    assert f"'{blind.name}'" in w and "View Range" in w
    assert res.contained[res.fish.index(blind.name)] * (1 / 60) >= 0.25
