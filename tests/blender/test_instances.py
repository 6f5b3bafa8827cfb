"""Instanced schools (blender/instances.py): they animate as simulated, beat out of
step, play and render without the add-on, and survive a USD round trip."""

import importlib
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import addon_utils  # noqa: E402  (after bpy)
import scenes  # noqa: E402
from blender_env import ADDON, enable_addon  # noqa: E402

N_FISH = 6


def school_scene(lf, n=N_FISH, frames=24, bake_as="INSTANCE", length=0.065, preset=None):
    """A tank and ``n`` linked-duplicate armature fish (Add School), all ``bake_as``."""
    scenes.short_range(end=frames)
    scenes.tank()
    tmpl = scenes.armature_fish("Fish", location=(0, 0, 0.2), length=length)
    if preset is not None:
        scenes.load_preset(lf, tmpl, preset)
    bpy.context.view_layer.objects.active = tmpl
    tmpl.select_set(True)
    assert bpy.ops.lifefish.add_school(count=n - 1) == {"FINISHED"}
    fish = sorted((o for o in bpy.data.objects if o.lifefish.enabled), key=lambda o: o.name)
    for o in fish:
        o.lifefish.bake_as = bake_as
    return fish


def simulated(lf, fish):
    """The bake's own simulation of these fish (deterministic): (plan, result)."""
    p = lf.bake.plan(bpy.context.scene, fish)
    return p, lf.bake.simulate_plan(p)


def school_objects():
    inst = importlib.import_module(ADDON + ".blender.instances")
    return inst.schools(bpy.data.objects)


def instances_at(frame, school_name, subframe=0.0):
    """{fish index: (matrix (4, 4), pose object name)} of a school's instances."""
    bpy.context.scene.frame_set(frame, subframe=subframe)
    dg = bpy.context.evaluated_depsgraph_get()
    out = {}
    for inst in dg.object_instances:
        if inst.is_instance and inst.parent is not None and inst.parent.name == school_name:
            out[inst.persistent_id[0]] = (np.array(inst.matrix_world), inst.object.name)
    return out


@pytest.fixture
def baked(lf):
    fish = school_scene(lf)
    p, res = simulated(lf, fish)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    (school,) = school_objects()
    return fish, p, res, school


def test_instances_animate_as_simulated(lf, baked):
    fish, p, res, school = baked
    assert all(o.hide_render and o.hide_viewport for o in fish)
    assert not any(o.animation_data for o in fish)  # no keys: the school draws them
    seen = []
    for f in (1, 12, 24):
        got = instances_at(f, school.name)
        assert sorted(got) == list(range(N_FISH))
        pos = np.array([got[i][0][:3, 3] for i in range(N_FISH)])
        assert np.abs(pos - res.position[f - 1]).max() < 1e-4
        for i in range(N_FISH):
            m = got[i][0][:3, :3]
            size = np.linalg.norm(m, axis=0)
            assert np.allclose(size, res.body_length[i] / p.jobs[i].params.fin.body_length,
                               rtol=1e-4)
            rot = lf.mapping.quat_to_matrix(res.quaternion[f - 1, i])
            assert np.abs(m / size - rot).max() < 1e-4
        seen.append(pos)
    assert np.abs(seen[0] - seen[2]).max() > 0.01  # they swim


def test_sub_frames_blend_the_frames_either_side(lf, baked):
    _fish, _p, res, school = baked
    got = instances_at(5, school.name, subframe=0.25)
    pos = np.array([got[i][0][:3, 3] for i in range(N_FISH)])
    want = 0.75 * res.position[4] + 0.25 * res.position[5]
    assert np.abs(pos - want).max() < 1e-4


def test_cache_step_keeps_every_other_frame(lf):
    fish = school_scene(lf, frames=25)
    bpy.context.scene.lifefish.instance_step = 2
    _p, res = simulated(lf, fish)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    (school,) = school_objects()
    assert len(school.data.vertices) == (12 + 1 + 1) * N_FISH  # 13 poses + constants
    for f in (1, 9, 25):  # cached: exact
        got = instances_at(f, school.name)
        pos = np.array([got[i][0][:3, 3] for i in range(N_FISH)])
        assert np.abs(pos - res.position[f - 1]).max() < 1e-4
    got = instances_at(10, school.name)  # between two cached frames: their blend
    pos = np.array([got[i][0][:3, 3] for i in range(N_FISH)])
    assert np.abs(pos - (res.position[8] + res.position[10]) / 2).max() < 1e-4
    assert np.abs(pos - res.position[9]).max() < 2e-3  # ... close to the true pose


def test_tails_beat_out_of_step(lf, baked):
    fish, p, res, school = baked
    crowd = importlib.import_module(ADDON + ".core.crowd")
    k = bpy.context.scene.lifefish.instance_poses
    for f in (3, 17):
        got = instances_at(f, school.name)
        names = [got[i][1] for i in range(N_FISH)]
        want = crowd.pose_index(np.unwrap(res.fin_phase, axis=0)[f - 1], k)
        assert names == [f"{school.name} Pose {j:02d}" for j in want]
        assert len(set(names)) > 1  # not in step
    poses = [o for o in bpy.data.objects if o.name.startswith(f"{school.name} Pose ")]
    assert len(poses) == k
    tails = [min(o.data.vertices, key=lambda v: v.co.x).co.y for o in poses]
    assert np.ptp(tails) > 0.002  # the copies are bent: the tail swings


def test_plays_without_the_addon(lf, baked, tmp_path):
    _fish, _p, _res, school = baked
    name = school.name
    before = {f: instances_at(f, name) for f in (2, 20)}
    path = tmp_path / "school.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    addon_utils.disable(ADDON, default_set=True)
    try:
        assert not hasattr(bpy.types.Object, "lifefish")
        bpy.ops.wm.open_mainfile(filepath=str(path))
        for f, want in before.items():
            got = instances_at(f, name)
            assert sorted(got) == sorted(want)
            for i in want:
                assert np.abs(got[i][0] - want[i][0]).max() < 1e-6
                assert got[i][1] == want[i][1]
    finally:
        enable_addon()


def _render(path):
    scene = bpy.context.scene
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(str(path))
    try:
        return np.array(img.pixels[:]).reshape(img.size[1], img.size[0], img.channels)
    finally:
        bpy.data.images.remove(img)


@pytest.mark.slow  # two renders each: the full tier, not --quick
@pytest.mark.parametrize("engine", ["CYCLES", "EEVEE"])
def test_renders_the_same_without_the_addon(lf, tmp_path, engine):
    fish = school_scene(lf, length=0.15)
    scene = bpy.context.scene
    scene.lifefish.tank.hide_render = True
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    sun = scenes.link(bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN")))
    sun.data.energy = 4.0
    cam = scenes.link(bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera")))
    cam.location, cam.rotation_euler = (0.0, -1.1, 0.25), (math.radians(88), 0, 0)
    scene.camera = cam
    r = scene.render
    if engine == "CYCLES":
        r.engine = "CYCLES"
        scene.cycles.samples, scene.cycles.device = 1, "CPU"
    else:  # BLENDER_EEVEE_NEXT in 4.2-4.5, BLENDER_EEVEE from 5.0
        r.engine = "BLENDER_EEVEE_NEXT" if bpy.app.version < (5, 0, 0) else "BLENDER_EEVEE"
        scene.eevee.taa_render_samples = 1
    r.resolution_x = r.resolution_y = 32
    r.resolution_percentage = 100
    scene.frame_set(10)
    blend = tmp_path / "render.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    with_addon = _render(tmp_path / "with.png")
    (school,) = school_objects()
    school.hide_render = True
    empty = _render(tmp_path / "empty.png")
    assert np.abs(with_addon - empty).max() > 0.05  # the school is in the picture
    assert all(o.hide_render for o in fish)  # ... drawn by the school alone
    addon_utils.disable(ADDON, default_set=True)
    try:
        bpy.ops.wm.open_mainfile(filepath=str(blend))
        without = _render(tmp_path / "without.png")
    finally:
        enable_addon()
    assert np.abs(with_addon - without).max() < 1e-6


@pytest.mark.parametrize("instancing", [False, True])
def test_usd_round_trip(lf, baked, tmp_path, instancing):
    """Default: each instance is written as its own mesh prim; Instancing (5.0: a
    UsdGeomPointInstancer, imported back as a point cloud instancing the poses)."""
    _fish, _p, res, school = baked
    bpy.context.scene.frame_set(7)
    want = res.position[6]
    path = tmp_path / "school.usdc"
    assert bpy.ops.wm.usd_export(filepath=str(path), use_instancing=instancing) == \
        {"FINISHED"}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert bpy.ops.wm.usd_import(filepath=str(path)) == {"FINISHED"}
    bpy.context.view_layer.update()
    dg = bpy.context.evaluated_depsgraph_get()
    pos = [np.array(i.matrix_world.translation) for i in dg.object_instances
           if i.object.type == "MESH" and "_Pose_" in i.object.name]  # names sanitised
    assert len(pos) == N_FISH, [i.object.name for i in dg.object_instances]
    got = np.array(pos)
    d = np.linalg.norm(got[:, None] - want[None], axis=-1)
    assert np.sort(d.min(axis=0)).max() < 1e-3  # every fish is there, within 1 mm


def test_clear_removes_the_school_and_shows_the_fish(lf, baked):
    fish, _p, _res, school = baked
    name = school.name
    assert bpy.ops.lifefish.clear_bake() == {"FINISHED"}
    assert name not in bpy.data.objects and not school_objects()
    assert not [c for c in bpy.data.collections if c.name.startswith(name)]
    assert not [t for t in bpy.data.node_groups if t.name.startswith(name)]
    assert not any(o.hide_render or o.hide_viewport for o in fish)


def test_rebake_replaces_the_school(lf, baked):
    fish, _p, _res, school = baked
    name = school.name
    bpy.context.scene.lifefish.seed = 5
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    (again,) = school_objects()
    assert again.name == name
    assert len([o for o in bpy.data.objects if " Pose " in o.name]) == \
        bpy.context.scene.lifefish.instance_poses
    assert bpy.ops.lifefish.clear_bake() == {"FINISHED"}
    assert not any(o.hide_render or o.hide_viewport for o in fish)


def test_mixed_school_heroes_keyed_crowd_instanced(lf):
    fish = school_scene(lf, frames=48, preset="neon_tetra")  # schooling: they see all
    heroes = fish[:2]
    for o in heroes:
        o.lifefish.bake_as = "KEYS"
    _p, res = simulated(lf, fish)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    (school,) = school_objects()
    got = instances_at(9, school.name)
    assert sorted(got) == list(range(N_FISH - 2))
    crowd_pos = np.array([got[i][0][:3, 3] for i in range(N_FISH - 2)])
    assert np.abs(crowd_pos - res.position[8, 2:]).max() < 1e-4
    hero_pos = scenes.locations(heroes)  # keyed: one simulation with the crowd in it
    assert np.abs(hero_pos - res.position[:, :2]).max() < 1e-4
    assert all(not o.hide_render for o in heroes)
    assert all(o.hide_render for o in fish[2:])
    for o in fish[2:]:  # without the crowd the heroes swim otherwise: they saw it
        o.lifefish.enabled = False
    _p, alone = simulated(lf, heroes)
    assert np.abs(alone.position - res.position[:, :2]).max() > 1e-3


def test_modal_bake_job_writes_the_school(lf):
    fish = school_scene(lf)
    fish[0].lifefish.bake_as = "KEYS"
    job = lf.bake.BakeJob(bpy.context.scene)
    job.start(threaded=False)
    while job.update(budget=0.01) not in ("done", "failed", "cancelled"):
        pass
    assert job.state == "done", job.error
    assert job.result.instanced == N_FISH - 1 and len(job.result.schools) == 1
    assert "as instances in 1 school object" in job.result.message()
    (school,) = school_objects()
    assert len(instances_at(4, school.name)) == N_FISH - 1
    assert fish[0].animation_data is not None


def _fish_positions():
    return np.array([np.array(o.matrix_world.translation) for o in bpy.data.objects
                     if o.lifefish.enabled])


@pytest.mark.slow  # 3000 objects: the full tier, not --quick
def test_add_school_fills_thousands_without_a_cap(lf):
    scenes.tank(half=(1.0, 0.5, 0.5), location=(0, 0, 0.5))
    tmpl = scenes.armature_fish("Fish", location=(0, 0, 0.5), length=0.03)
    scenes.load_preset(lf, tmpl, "neon_tetra")
    bpy.context.view_layer.objects.active = tmpl
    assert bpy.ops.lifefish.add_school(count=3000) == {"FINISHED"}
    pos = _fish_positions()
    assert len(pos) == 3001
    new = pos[[o.name != "Fish" for o in bpy.data.objects if o.lifefish.enabled]]
    assert np.all(np.abs(new - [0, 0, 0.5]) <= [1.0, 0.5, 0.5])
    grid = np.floor(new / 0.036).astype(int)  # spacing 1.2 x 3 cm: one per cell at most
    assert len(np.unique(grid, axis=0)) > 0.3 * len(new)
    d = np.linalg.norm(new[:400, None] - new[None, :], axis=-1)
    d[np.arange(400), np.arange(400)] = np.inf
    assert d.min() >= 1.2 * 0.03 - 1e-6  # no two overlap


def test_add_school_at_a_density_inside_a_volume(lf):
    scenes.tank(half=(0.45, 0.225, 0.225), location=(0, 0, 0.225))
    ball = scenes.sphere("Reef", location=(0.1, 0, 0.225), radius=0.2, collection="Reefs")
    tmpl = scenes.armature_fish("Fish", location=(-0.4, 0, 0.225), length=0.02)
    scenes.load_preset(lf, tmpl, "neon_tetra")
    bpy.context.view_layer.objects.active = tmpl
    assert bpy.ops.lifefish.add_school(density=8000.0, volume=ball.name) == {"FINISHED"}
    new = _fish_positions()[1:]
    r = np.linalg.norm(new - [0.1, 0, 0.225], axis=1)
    assert r.max() < 0.2
    inside = 4 / 3 * math.pi * 0.2 ** 3  # m^3; 8000 / m^3 in a sphere of 0.0335 m^3
    assert abs(len(new) / inside - 8000) < 0.15 * 8000
    with pytest.raises(RuntimeError, match="lower the density"):  # too dense: refused
        bpy.ops.lifefish.add_school(density=1e6)
    assert len(_fish_positions()) == len(new) + 1  # ... and nothing added


def _world_bodies(heroes, school_name, frame):
    """Every fish's (position, forward) in world space at ``frame``: the heroes from their
    keys, the crowd from the school's evaluated instances (in crowd order)."""
    bpy.context.scene.frame_set(frame)
    hero = [np.array(o.matrix_world) for o in heroes]
    got = instances_at(frame, school_name)
    crowd = [got[i][0] for i in range(len(got))]
    m = np.array(hero + crowd)
    fwd = m[:, :3, 0] / np.linalg.norm(m[:, :3, 0], axis=1, keepdims=True)  # rigs face +X
    return m[:, :3, 3], fwd


@pytest.mark.slow
def test_a_hundred_heroes_and_a_thousand_instanced_never_intersect(lf):
    """Issue 20: 100 keyed heroes and 1000 instanced fish from one bake; measured on what
    Blender draws (keys and instances), no body enters another, heroes and crowd alike."""
    from lifefish_addon.core import collision

    scenes.short_range(end=24)
    scenes.tank(half=(0.5, 0.3, 0.25), location=(0, 0, 0.25))
    tmpl = scenes.armature_fish("Fish", location=(0, 0, 0.25), length=0.03)
    scenes.load_preset(lf, tmpl, "neon_tetra")
    bpy.context.view_layer.objects.active = tmpl
    assert bpy.ops.lifefish.add_school(count=1099) == {"FINISHED"}
    fish = sorted((o for o in bpy.data.objects if o.lifefish.enabled), key=lambda o: o.name)
    for k, o in enumerate(fish):
        o.lifefish.bake_as = "KEYS" if k < 100 else "INSTANCE"
    p, res = simulated(lf, fish)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    (school,) = school_objects()
    heroes = [j.obj for j in p.jobs if j.obj.lifefish.bake_as == "KEYS"]
    order = [k for k, j in enumerate(p.jobs) if j.obj.lifefish.bake_as == "KEYS"] + \
        [k for k, j in enumerate(p.jobs) if j.obj.lifefish.bake_as != "KEYS"]
    assert len(heroes) == 100 and len(order) == 1100
    length = res.body_length[order]
    thick = np.array([p.jobs[k].params.collision.thickness for k in order])
    assert thick.min() > 0.0
    closest = []
    for f in range(1, 25):
        pos, fwd = _world_bodies(heroes, school.name, f)
        assert np.abs(pos - res.position[f - 1, order]).max() < 1e-4  # what was simulated
        pos, fwd = pos.T, fwd.T  # per-object rows as the core's (3, n) columns
        i, j, gap = collision.intersecting(pos, fwd, length, thick)
        assert gap.size == 0 or gap.min() > -1e-5, (f, i[:5], j[:5], gap.min())
        a, b, r = collision.capsules(pos, fwd, length, thick)
        hi, cj = np.meshgrid(np.arange(100), np.arange(100, 1100), indexing="ij")
        g, _, _ = collision.gaps(a, b, r, hi.ravel(), cj.ravel())
        closest.append(g.min())
    # heroes swim among the crowd: a hero passes within half a body length of a crowd fish
    assert min(closest) < 0.5 * length.mean()
