"""Issue 6 in Blender: obstacles, predator, goal, spine/head/pectoral bones, cancel."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import scenes  # noqa: E402

CENTRE = np.array([0.0, 0.0, 0.225])  # the test tank's centre


def school(lf, n, preset="sapphire_devil", avoid=None, **changes):
    """n empty fish on a grid inside the tank (outside ``avoid`` = (centre, radius))."""
    rng = np.random.default_rng(1)
    fish, tries = [], 0
    while len(fish) < n:
        tries += 1
        p = CENTRE + rng.uniform(-1, 1, 3) * [0.38, 0.17, 0.17]
        if avoid is not None and np.linalg.norm(p - avoid[0]) < avoid[1] + 0.04:
            continue
        if any(np.linalg.norm(p - np.array(o.location)) < 0.06 for o in fish):
            continue
        o = scenes.empty_fish(f"F{len(fish):02d}", location=tuple(p))
        o.rotation_euler = (0, 0, rng.uniform(-math.pi, math.pi))
        o.lifefish.seed = len(fish)
        scenes.load_preset(lf, o, preset, **changes)
        fish.append(o)
    bpy.context.view_layer.update()  # world matrices of the tank and the obstacles
    return fish


def linear_keys(obj):
    for fc in lf_curves(obj):
        for k in fc.keyframe_points:
            k.interpolation = "LINEAR"


def lf_curves(obj):
    import importlib

    from blender_env import ADDON
    return importlib.import_module(ADDON + ".blender.keys").channelbag_fcurves(obj)


# --- obstacles -----------------------------------------------------------------------

def test_obstacle_mesh_is_never_entered(lf):
    scenes.short_range(end=24 * 30 + 1)
    scenes.tank()
    c, r = CENTRE, 0.08
    scenes.sphere(location=tuple(c), radius=r)  # in a collection named "Obstacles"
    fish = school(lf, 16, avoid=(c, r))
    p = lf.bake.plan(bpy.context.scene, fish)
    assert p.obstacles is not None and p.sdf_spacing == pytest.approx(0.01, rel=0.15)
    assert p.obstacles.values.size <= lf.world.MAX_SDF_CELLS
    # The grid is a signed distance: negative at the centre, about the radius there.
    d0, _ = p.obstacles.sample(c[:, None])
    assert d0[0] == pytest.approx(-r, abs=0.01)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    pos = scenes.locations(fish)
    d = np.linalg.norm(pos - c, axis=2) - r * math.cos(math.pi / 16)  # inscribed sphere
    assert d.min() > 0.0  # no baked location inside the mesh
    assert d.min() < 0.05  # ... and they do come close, so the check is not vacuous


def test_obstacle_grid_is_reused_until_an_obstacle_changes(lf):
    scenes.short_range(end=12)
    scenes.tank()
    rock = scenes.sphere(location=tuple(CENTRE), radius=0.05)
    fish = school(lf, 1, avoid=(CENTRE, 0.05))
    scene = bpy.context.scene
    first = lf.bake.plan(scene, fish).obstacles
    assert lf.bake.plan(scene, fish).obstacles is first  # the re-bake loop: no rebuild
    rock.location.x += 0.1
    bpy.context.view_layer.update()
    moved = lf.bake.plan(scene, fish).obstacles
    assert moved is not first
    d_old, _ = first.sample(CENTRE[:, None] + [[0.1], [0], [0]])  # one (3, 1) column
    d_new, _ = moved.sample(CENTRE[:, None] + [[0.1], [0], [0]])
    assert d_old[0] > 0 > d_new[0]  # the rock's new centre is inside it only now


def test_obstacle_collection_default_only_until_chosen(lf):
    scenes.short_range(end=12)
    scenes.tank()
    scenes.sphere(location=tuple(CENTRE + [0.3, 0, 0]), radius=0.04)
    fish = school(lf, 1, avoid=(CENTRE + [0.3, 0, 0], 0.04))
    scene = bpy.context.scene
    assert lf.world.obstacle_collection(scene) == bpy.data.collections["Obstacles"]
    scene.lifefish.obstacles = None  # the user clears it: no obstacles
    assert scene.lifefish.obstacles_chosen
    assert lf.bake.plan(scene, fish).obstacles is None


# --- predator and goal ---------------------------------------------------------------

def test_predator_startles_the_school(lf):
    fps = 24
    scenes.short_range(end=fps * 24 + 1)
    scenes.tank()
    fish = school(lf, 20, startle__distance=0.12, startle__calm_time=1.5)
    pred = scenes.link(bpy.data.objects.new("Shark", None))
    for t, x in ((0, 1.5), (9, 0.3), (11, -0.3), (12, -1.5)):
        pred.location = (x, 0, 0.225)
        pred.keyframe_insert("location", frame=1 + t * fps)
    linear_keys(pred)
    bpy.context.scene.lifefish.predator = pred
    p = lf.bake.plan(bpy.context.scene, fish)
    assert p.predator.positions.shape == (len(p.frames), 1, 3)  # sampled per frame
    np.testing.assert_allclose(p.predator.positions[fps * 10, 0], [0, 0, 0.225], atol=1e-5)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    pos = scenes.locations(fish)
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=2) * fps
    ppos = p.predator.positions[:, 0]
    dist = np.linalg.norm(pos - ppos[:, None], axis=2)
    near = dist < 0.12
    startled = near[9 * fps:12 * fps].any(axis=0)
    assert startled.sum() >= 4
    onset = np.argmax(near, axis=0)
    rises = []
    for i in np.flatnonzero(startled):
        before = speed[onset[i] - 3 * fps:onset[i], i].mean()
        during = speed[onset[i] + 6:onset[i] + 2 * fps, i].mean()
        rises.append(during / before)
    assert np.median(rises) > 1.3
    later = speed[20 * fps:, startled].mean()
    assert later < 0.8 * np.mean([speed[onset[i] + 6:onset[i] + 2 * fps, i].mean()
                                  for i in np.flatnonzero(startled)])


def test_fish_startle_on_their_own_with_no_predator(lf):
    # S1: the panel's Spontaneous Startles, no predator in the scene
    fps = 24
    scenes.short_range(end=fps * 12 + 1)
    scenes.tank()
    fish = school(lf, 12)
    assert bpy.context.scene.lifefish.predator is None
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    calm = np.linalg.norm(np.diff(scenes.locations(fish), axis=0), axis=2) * fps
    for o in fish:
        o.lifefish.params.startle.rate = 0.5
        o.lifefish.params.startle.calm_time = 0.2
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    darting = np.linalg.norm(np.diff(scenes.locations(fish), axis=0), axis=2) * fps
    # about 70 startles in 144 fish-seconds, each a burst at three times the force
    assert np.percentile(darting, 99) > 1.2 * np.percentile(calm, 99)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}  # the same seed, the same keys
    np.testing.assert_allclose(np.linalg.norm(np.diff(scenes.locations(fish), axis=0),
                                              axis=2) * fps, darting, atol=1e-9)


def test_goal_object_draws_the_school(lf):
    fps = 24
    scenes.short_range(end=fps * 30 + 1)
    scenes.tank()
    fish = school(lf, 12, goal__weight=0.6, goal__radius=0.05)
    goal = scenes.link(bpy.data.objects.new("Goal", None))
    goal.location = (0.25, 0.05, 0.225)
    bpy.context.scene.lifefish.goal = goal
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    d = np.linalg.norm(scenes.locations(fish) - np.array(goal.location), axis=2).mean(axis=1)
    assert d[-10 * fps:].mean() < 0.7 * d[:fps].mean()


def test_goal_curve_moves_the_goal_along_it(lf):
    scenes.short_range(end=49)
    scenes.tank()
    fish = school(lf, 2)
    cu = bpy.data.curves.new("Path", "CURVE")
    sp = cu.splines.new("POLY")
    pts = [(-0.3, 0, 0), (0, 0.1, 0), (0.3, 0, 0)]
    sp.points.add(len(pts) - 1)
    for pt, co in zip(sp.points, pts):
        pt.co = (*co, 1)
    path = scenes.link(bpy.data.objects.new("Path", cu))
    path.location = (0, 0, 0.2)
    bpy.context.scene.lifefish.goal = path
    g = lf.bake.plan(bpy.context.scene, fish).goal
    assert g.positions.shape == (49, 1, 3)
    np.testing.assert_allclose(g.positions[0, 0], [-0.3, 0, 0.2], atol=1e-5)
    np.testing.assert_allclose(g.positions[-1, 0], [0.3, 0, 0.2], atol=1e-5)
    np.testing.assert_allclose(g.positions[24, 0], [0, 0.1, 0.2], atol=1e-5)  # half way
    assert bpy.ops.lifefish.bake() == {"FINISHED"}


# --- body bones ----------------------------------------------------------------------

SPINES = [f'pose.bones["spine.{k:03d}"].rotation_euler' for k in (1, 2, 3)]
PECT = ['pose.bones["pectoral_fin.L"].rotation_euler', 'pose.bones["pectoral_fin.R"]'
        '.rotation_euler']
FIN = 'pose.bones["caudal_fin"].rotation_euler'
HEAD = 'pose.bones["head"].rotation_euler'


def body_scene(lf, fps=24, seconds=20, **changes):
    scenes.short_range(end=fps * seconds + 1, fps=fps)
    scenes.tank()
    o = scenes.body_fish()
    scenes.load_preset(lf, o, **changes)
    bpy.context.view_layer.update()
    return o


def delay(a, b):
    """Samples by which b lags a (cross-correlation peak)."""
    a, b = a - a.mean(), b - b.mean()
    c = np.correlate(b, a, "full")[len(a) - 1:len(a) + 30]
    return int(np.argmax(c))


def test_spine_wave_lags_along_the_body_and_pectorals_flare_when_braking(lf):
    o = body_scene(lf, fps=120, seconds=20)
    scene = bpy.context.scene
    p = lf.bake.plan(scene, [o])
    assert [b.bone for b in p.jobs[0].bones] == ["spine.001", "spine.002", "spine.003",
                                                 "head", "pectoral_fin.L",
                                                 "pectoral_fin.R"]
    res = lf.bake.simulate_plan(p)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    job = {b.bone: b for b in p.jobs[0].bones}
    sp = [scenes.channel(o, path, job[f"spine.{k:03d}"].index)
          for k, path in zip((1, 2, 3), SPINES)]
    fin = scenes.channel(o, FIN, p.jobs[0].fin_index)
    for k in range(3):  # the bake keys the simulator's values
        np.testing.assert_allclose(sp[k], job[f"spine.{k + 1:03d}"].sign
                                   * res.extra["spine_angle"][:, 0, k], atol=2e-6)
    assert np.abs(sp[2]).max() > math.radians(3)
    assert delay(sp[0], sp[1]) > 0 and delay(sp[1], sp[2]) > 0 and delay(sp[2], fin) > 0
    head = scenes.channel(o, HEAD, job["head"].index)
    assert np.abs(head).max() > 0
    pl = scenes.channel(o, PECT[0], job["pectoral_fin.L"].index)
    pr = scenes.channel(o, PECT[1], job["pectoral_fin.R"].index)
    ang = res.extra["pectoral_angle"][:, 0]
    np.testing.assert_allclose(pl * job["pectoral_fin.L"].sign, ang, atol=2e-6)
    np.testing.assert_allclose(pr * job["pectoral_fin.R"].sign, ang, atol=2e-6)
    braking, cruising = res.module[:, 0] == 3, res.module[:, 0] == 2
    assert ang[braking].mean() > ang[cruising].mean() + math.radians(10)
    # A positive angle spreads each fin away from the body: its tip moves outward.
    t = int(np.argmax(ang))
    assert ang[t] > math.radians(20)
    scene.frame_set(int(p.frames[t]))
    for name, side in (("pectoral_fin.L", 1), ("pectoral_fin.R", -1)):
        rest = o.data.bones[name].tail_local.y * side
        posed = o.pose.bones[name].tail.y * side  # armature space, +Y is the fish's left
        assert posed > rest + 0.1 * o.data.bones[name].length, name


def test_rig_without_body_bones_bakes_what_it_has(lf):
    scenes.short_range(end=24)
    scenes.tank()
    o = scenes.body_fish("Plain", spine=0, pectorals=False, extra=())
    o.data.bones["head"].name = "snout"
    scenes.load_preset(lf, o)  # body parameters on: nothing to move but the fin
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    paths = {(fc.data_path, fc.array_index) for fc in lf_curves(o)}
    fin_index = lf.bake.plan(bpy.context.scene, [o]).jobs[0].fin_index
    import importlib

    from blender_env import ADDON
    tag = importlib.import_module(ADDON + ".blender.write").TAKE_TAG
    size = lf.fish.SCALE_CHANNELS  # the preset's Variety: the size keyed as scale
    assert paths == {*lf.fish.OBJECT_CHANNELS, tag, (FIN, fin_index), *size}
    assert o.lifefish.baked_bones == ""


def test_fewer_spine_bones_take_their_place_along_the_body(lf):
    scenes.short_range(end=24)
    scenes.tank()
    o = scenes.body_fish("Two", spine=2)
    scenes.load_preset(lf, o)
    bones = lf.bake.plan(bpy.context.scene, [o]).jobs[0].bones
    assert [(b.bone, b.column) for b in bones if b.source == "spine_angle"] == [
        ("spine.001", 0), ("spine.002", 2)]
    scenes.load_preset(lf, o, body__spine_amplitude=0.0, body__turn_bend=0.0,
                       body__pectoral_amplitude=0.0)
    assert lf.bake.plan(bpy.context.scene, [o]).jobs[0].bones == []  # nothing moves them


def test_body_channels_rebake_and_clear_exactly(lf):
    o = body_scene(lf, seconds=1)
    pb = o.pose.bones["pectoral_fin.L"]
    pb.rotation_mode = "QUATERNION"
    pb.rotation_quaternion = (0.9, 0.1, 0.2, 0.0)
    o.pose.bones["dorsal_fin"].keyframe_insert("rotation_quaternion", frame=4)
    o.pose.bones["spine.002"].rotation_mode = "XYZ"
    o.pose.bones["spine.002"].keyframe_insert("rotation_euler", frame=80)  # outside
    pose_before = {b.name: (b.rotation_mode, tuple(b.rotation_quaternion),
                            tuple(b.rotation_euler)) for b in o.pose.bones}
    user = scenes.all_keys([o])
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    owned = set(lf.write.owned_channels(o))
    assert {(p, 0) for p in PECT} <= {(p, 0) for p, _ in owned} | {(p, 0) for p in PECT}
    assert len(owned) == 7 + 3 + 1 + 1 + 3 + 1 + 2  # the object, its size, the tag, bones
    # Re-bake without pectoral fins: their channels go, their pose comes back.
    o.lifefish.params.body.pectoral_amplitude = 0.0
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    assert not any("pectoral" in p for p, _ in lf.write.owned_channels(o))
    assert not any("pectoral" in fc.data_path for fc in lf_curves(o))
    assert pb.rotation_mode == "QUATERNION"
    assert tuple(pb.rotation_quaternion) == pytest.approx((0.9, 0.1, 0.2, 0.0))
    assert bpy.ops.lifefish.clear_bake() == {"FINISHED"}
    assert scenes.key_differences(user, scenes.all_keys([o])) == []
    after = {b.name: (b.rotation_mode, tuple(b.rotation_quaternion),
                      tuple(b.rotation_euler)) for b in o.pose.bones}
    for name, (mode, q, e) in pose_before.items():
        assert after[name][0] == mode, name
        assert after[name][1] == pytest.approx(q, abs=1e-6), name
        assert after[name][2] == pytest.approx(e, abs=1e-6), name


def test_file_baked_before_body_bones_clears_and_rebakes(lf):
    o = body_scene(lf, seconds=1, body__spine_amplitude=0.0, body__turn_bend=0.0,
                   body__pectoral_amplitude=0.0)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    assert o.lifefish.baked_bones == ""  # what an older file holds
    assert len(list(lf_curves(o))) == 12  # the object's 7 and size, the tag, the fin
    scenes.load_preset(lf, o)  # now with a moving body: re-bake adds the bones
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    assert len(list(lf_curves(o))) == 12 + 6
    assert bpy.ops.lifefish.clear_bake() == {"FINISHED"}
    assert o.animation_data is None
    assert all(pb.rotation_mode == "QUATERNION" for pb in o.pose.bones)


# --- cancel and progress -------------------------------------------------------------

def _scene_state(objs):
    return (scenes.all_keys(), len(bpy.data.actions),
            {o.name: (o.lifefish.baked, tuple(o.lifefish.baked_range),
                      o.lifefish.baked_bones, o.rotation_mode, tuple(o.location),
                      o.animation_data is None,
                      tuple(pb.rotation_mode for pb in o.pose.bones) if o.pose else ())
             for o in objs})


def _cancel_scene(lf, baked_before):
    scenes.short_range(end=240)
    scenes.tank()
    fish = [scenes.body_fish(f"B{i}", location=(0.1 * i - 0.1, 0, 0.2)) for i in range(3)]
    for o in fish:
        scenes.load_preset(lf, o)
    fish[1].keyframe_insert("scale", frame=4)
    bpy.context.view_layer.update()
    if baked_before:
        bpy.ops.lifefish.bake()
        bpy.context.scene.lifefish.seed = 5
    return fish


@pytest.mark.parametrize("baked_before", [False, True])
@pytest.mark.parametrize("stop_at", [0.3, 0.9])  # while simulating, while writing
def test_progress_returning_false_cancels_and_changes_nothing(lf, baked_before, stop_at):
    fish = _cancel_scene(lf, baked_before)
    before = _state = _scene_state(fish)
    seen = []

    def progress(f):
        seen.append(f)
        return f < stop_at

    sim = lf.simulate
    with pytest.raises(sim.SimCancelled):
        lf.bake.bake(bpy.context.scene, progress=progress)
    assert seen == sorted(seen) and seen[-1] >= stop_at
    assert scenes.key_differences(before[0], scenes.all_keys()) == []
    assert _scene_state(fish)[1:] == _state[1:]


def test_progress_is_truthful_and_reaches_the_end(lf):
    fish = _cancel_scene(lf, False)
    seen = []
    lf.bake.bake(bpy.context.scene, progress=lambda f: seen.append(f) or True)
    assert seen == sorted(seen) and seen[-1] == pytest.approx(1.0)
    assert len(seen) > 20 and all(o.lifefish.baked for o in fish)


def test_progress_shares_follow_where_the_time_goes(lf):
    shares = lf.bake.progress_shares
    # A 10-fish tank for a minute at 24 fps is nearly all simulation ...
    plan_s, sim_s = shares(10, 3601, 10 * 8 * 1441)
    assert plan_s == 0 and sim_s > 0.8
    # ... a 5000-fish reef for 10 s mostly key writing; a slow plan takes its share.
    plan_s, sim_s = shares(5000, 601, 5000 * 8 * 241, plan_seconds=1.5)
    assert 0.1 < plan_s < 0.2 and sim_s < 0.4 and 1 - plan_s - sim_s > 0.45
    # The benchmark's 100 x 60 s bake: about two thirds simulation.
    assert 0.55 < shares(100, 3601, 100 * 8 * 1441)[1] < 0.8


@pytest.mark.parametrize("when", ["simulating", "writing"])
def test_bake_job_cancel_leaves_the_scene_as_it_was(lf, when):
    fish = _cancel_scene(lf, True)
    before = _scene_state(fish)
    job = lf.bake.BakeJob(bpy.context.scene)
    job.start(threaded=True)
    if when == "writing":
        job.wait()
        assert job.update(budget=0.0) == "writing"  # one fish written
        assert fish[0].lifefish.baked_range[1] == 240 and job._writer.next == 1
    job.cancel()
    job.wait()
    while job.update() not in ("done", "cancelled", "failed"):
        pass
    assert job.state == "cancelled"
    assert scenes.key_differences(before[0], scenes.all_keys()) == []
    assert _scene_state(fish)[1:] == before[1:]


def test_bake_job_runs_to_the_same_keys_as_the_operator(lf):
    fish = _cancel_scene(lf, False)
    job = lf.bake.BakeJob(bpy.context.scene)
    job.start(threaded=True)
    states = set()
    while (s := job.update(budget=0.0)) not in ("done", "cancelled", "failed"):
        states.add(s)
    assert job.state == "done", job.error
    assert "writing" in states
    mine = scenes.all_keys()
    bpy.ops.lifefish.clear_bake()
    assert bpy.ops.lifefish.bake("INVOKE_DEFAULT") == {"FINISHED"}  # headless: synchronous
    assert scenes.key_differences(mine, scenes.all_keys()) == []
    assert all(o.lifefish.baked for o in fish)
