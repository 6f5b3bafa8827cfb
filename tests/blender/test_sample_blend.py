"""Tests for the sample aquarium builder (run with a bpy-enabled Python)."""

import importlib.util
import itertools
import math
import os

import pytest

# Only the bpy environments can run this module; the numpy-only core run skips it.
bpy = pytest.importorskip("bpy", reason="needs the bpy module (Blender as a Python module)")
Vector = pytest.importorskip("mathutils").Vector

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BUILDER = os.path.join(REPO_ROOT, "sample_blend", "build_aquarium.py")

BONES = (
    "head",
    "spine.001",
    "spine.002",
    "spine.003",
    "caudal_fin",
    "pectoral_fin.L",
    "pectoral_fin.R",
)
TANK_LO = Vector((-0.45, -0.225, 0.0))
TANK_HI = Vector((0.45, 0.225, 0.45))


@pytest.fixture(scope="module")
def blend_path(tmp_path_factory):
    """Build the scene into a temp file and open the saved result."""
    spec = importlib.util.spec_from_file_location("build_aquarium", BUILDER)
    builder = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(builder)
    out = tmp_path_factory.mktemp("aquarium") / "aquarium.blend"
    builder.build(str(out))
    bpy.ops.wm.open_mainfile(filepath=str(out))
    return out


def school_armatures():
    """Armature objects of the School collection."""
    objs = bpy.data.collections["School"].objects
    return [o for o in objs if o.type == "ARMATURE"]


def evaluated_coords(obj):
    """Vertex positions of obj's evaluated (deformed) mesh."""
    bpy.context.view_layer.update()
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    coords = [v.co.copy() for v in mesh.vertices]
    ev.to_mesh_clear()
    return coords


def inside_tank(p, margin=0.0):
    """True when world point p lies inside the tank, margin from walls."""
    return all(
        lo + margin <= c <= hi - margin for c, lo, hi in zip(p, TANK_LO, TANK_HI, strict=True)
    )


def test_file_written_small(blend_path):
    """The saved .blend exists and stays well below 3 MB."""
    assert blend_path.is_file()
    assert os.path.getsize(blend_path) < 3 * 1024 * 1024


def test_tank_volume(blend_path):
    """Tank is an unrotated, unscaled 0.9 x 0.45 x 0.45 box on z=0."""
    tank = bpy.data.objects["Tank"]
    assert tank.type == "MESH"
    for got, want in zip(tank.dimensions, (0.9, 0.45, 0.45), strict=True):
        assert got == pytest.approx(want, abs=1e-6)
    assert tuple(tank.location) == pytest.approx((0.0, 0.0, 0.225), abs=1e-6)
    assert tuple(tank.rotation_euler) == pytest.approx((0, 0, 0))
    assert tuple(tank.scale) == pytest.approx((1, 1, 1))
    assert tank.active_material is not None
    water = bpy.data.objects["Water"]
    assert water.active_material.name == "Water"
    assert "Glass" in bpy.data.objects


def test_school_inside_tank(blend_path):
    """12 rigged fish, spaced apart and fully inside the tank."""
    fish = school_armatures()
    assert len(fish) == 12
    assert "SapphireDevil" in {f.name for f in fish}
    for arm in fish:
        assert set(BONES) <= set(arm.data.bones.keys())
        assert inside_tank(arm.matrix_world.translation, margin=0.06)
        assert abs(arm.rotation_euler.x) < 1e-9
        assert abs(arm.rotation_euler.y) < 1e-9
        body = bpy.data.objects[arm.name + ".Body"]
        assert body.parent is arm
        assert body.modifiers["Armature"].object is arm
        for corner in body.bound_box:
            assert inside_tank(body.matrix_world @ Vector(corner))
        assert {pb.rotation_mode for pb in arm.pose.bones} == {"XYZ"}
    centres = [f.matrix_world.translation for f in fish]
    for i, a in enumerate(centres):
        for b in centres[i + 1 :]:
            assert (a - b).length > 0.1


def test_copies_share_mesh(blend_path):
    """Body copies share one mesh; the fish stays low-poly."""
    bodies = [bpy.data.objects[a.name + ".Body"] for a in school_armatures()]
    assert len({b.data.name for b in bodies}) == 1
    assert len(bodies[0].data.vertices) < 3000


def test_bone_chain_orientation(blend_path):
    """Spine bones form a connected head-to-tail chain with Z up."""
    bones = bpy.data.objects["SapphireDevil"].data.bones
    chain = ["head", "spine.001", "spine.002", "spine.003", "caudal_fin"]
    for parent, child in itertools.pairwise(chain):
        assert bones[child].parent.name == parent
        assert bones[child].use_connect
    assert bones["head"].head_local.x > bones["caudal_fin"].tail_local.x
    for name in BONES:
        z_axis = bones[name].matrix_local.col[2].xyz
        assert z_axis.z > 0.95, name
    for name in chain:
        assert abs(bones[name].matrix_local.col[1].x + 1) < 1e-6


def test_caudal_fin_swings_tail(blend_path):
    """Rotating caudal_fin about local Z moves tail verts, not the head."""
    arm = bpy.data.objects["SapphireDevil"]
    body = bpy.data.objects["SapphireDevil.Body"]
    rest = evaluated_coords(body)
    xs = [c.x for c in rest]
    pb = arm.pose.bones["caudal_fin"]
    pb.rotation_euler = (0.0, 0.0, 0.5)
    try:
        posed = evaluated_coords(body)
    finally:
        pb.rotation_euler = (0.0, 0.0, 0.0)
    moved = [(a - b).length for a, b in zip(rest, posed, strict=True)]
    tail = [m for m, x in zip(moved, xs, strict=True) if x < min(xs) + 0.008]
    head = [m for m, x in zip(moved, xs, strict=True) if x > max(xs) - 0.02]
    assert max(tail) > 0.005
    assert sum(tail) / len(tail) > 0.002
    assert max(head) < 0.001
    sideways = [
        abs(a.y - b.y) for a, b, x in zip(rest, posed, xs, strict=True) if x < min(xs) + 0.008
    ]
    assert max(sideways) > 0.004


def test_spine_bends_progressively(blend_path):
    """Bending spine.002 moves the tail more than the mid body."""
    arm = bpy.data.objects["SapphireDevil"]
    body = bpy.data.objects["SapphireDevil.Body"]
    rest = evaluated_coords(body)
    pb = arm.pose.bones["spine.002"]
    pb.rotation_euler = (0.0, 0.0, 0.3)
    try:
        posed = evaluated_coords(body)
    finally:
        pb.rotation_euler = (0.0, 0.0, 0.0)

    def mean_move(lo, hi):
        sel = [(a - b).length for a, b in zip(rest, posed, strict=True) if lo <= a.x < hi]
        return sum(sel) / len(sel)

    xs = [c.x for c in rest]
    assert mean_move(min(xs), min(xs) + 0.01) > mean_move(-0.01, 0.0) > 0.0
    assert mean_move(max(xs) - 0.01, max(xs) + 1) < 1e-6


def test_food_and_obstacles(blend_path):
    """Three food pellets in the upper half; rocks in Decor and Obstacles."""
    food = bpy.data.collections["Food"].objects
    assert len(food) == 3
    for pellet in food:
        assert inside_tank(pellet.location)
        assert pellet.location.z > 0.225
    rocks = bpy.data.collections["Obstacles"].objects
    assert len(rocks) >= 3
    decor = bpy.data.collections["Decor"].objects
    assert all(r.name in decor for r in rocks)
    assert "Sand" in decor


def test_scene_settings(blend_path):
    """Front camera, render size and frame range."""
    scene = bpy.context.scene
    assert scene.camera.name == "Camera"
    forward = scene.camera.matrix_world.to_3x3() @ Vector((0, 0, -1))
    assert forward.y > 0.9
    assert scene.camera.location.y < -0.225
    assert scene.camera.location.z > 0.225
    assert (scene.render.resolution_x, scene.render.resolution_y) == (640, 360)
    assert (scene.frame_start, scene.frame_end) == (1, 240)
    assert scene.render.fps == 24
    assert scene.cycles.samples == 16
    assert any(o.type == "LIGHT" for o in scene.objects)
    assert scene.world is not None
    assert math.isclose(scene.render.fps_base, 1.0)


def test_close_camera_starts_past_the_front_pane(blend_path):
    """The clip's camera: every ray of its view starts in the water (its near clip past
    the front pane and the water's face), and no more than 1 cm beyond that face."""
    scene = bpy.context.scene
    cam = bpy.data.objects["CloseCamera"]
    water = bpy.data.objects["Water"]
    front = min((water.matrix_world @ Vector(c)).y for c in water.bound_box)
    to_world = cam.matrix_world.to_3x3()
    depths = []
    for corner in cam.data.view_frame(scene=scene):  # camera space, looking down -z
        d = to_world @ corner
        t = (front - cam.location.y) / d.y
        depths.append(t * -corner.z)  # planar depth of the ray's crossing of the face
    near = cam.data.clip_start
    assert max(depths) < near < max(depths) + 0.01, (depths, near)
    assert scene.camera.data.clip_start < 0.2  # the wide shot keeps its glass


def test_lifefish_settings_stored(blend_path):
    """The .blend carries the LifeFish scene and fish settings (read back as raw
    properties, so this holds whether or not the add-on is registered)."""
    scene = bpy.context.scene
    st = scene.get("lifefish") if not hasattr(scene, "lifefish") else None
    if st is None:
        st = scene.lifefish
        tank, food, obstacles = st.tank, st.food, st.obstacles
    else:
        tank, food, obstacles = st["tank"], st["food"], st["obstacles"]
    assert tank.name == "Tank" and food.name == "Food" and obstacles.name == "Obstacles"
    fish = sorted(school_armatures(), key=lambda o: o.name)
    assert len(fish) == 12
    seeds = []
    for o in fish:
        lf = o.lifefish if hasattr(o, "lifefish") else None
        get = (lambda k, lf=lf: getattr(lf, k)) if lf is not None else \
            (lambda k, o=o: o["lifefish"][k])
        assert get("enabled")
        assert get("preset") == "sapphire_devil"
        assert get("fin_bone") == "caudal_fin"
        seeds.append(get("seed"))
        if lf is not None:  # the preset's values, not the defaults
            assert lf.params.body.spine_amplitude == pytest.approx(12.0)
            assert lf.params.fin.body_length == pytest.approx(0.065, abs=0.02)
    assert seeds == list(range(12))


def _source(socket):
    """The node feeding an input socket (None when unlinked)."""
    return socket.links[0].from_node if socket.is_linked else None


def _reaches_random(node, depth=4):
    """Whether ``node`` is, or is fed through at most ``depth`` nodes by, an Object
    Info node's Random output."""
    if node is None or depth < 0:
        return False
    for inp in node.inputs:
        for link in inp.links:
            if link.from_node.type == "OBJECT_INFO" and link.from_socket.name == "Random":
                return True
            if _reaches_random(link.from_node, depth - 1):
                return True
    return False


@pytest.mark.parametrize("material", ["SapphireBlue", "TailYellow"])
def test_colour_varies_per_fish_within_the_species_range(blend_path, material):
    """Object Info > Random drives the hue (within +-0.05) and the value (within
    +-0.3) of a Hue/Saturation/Value node that gives the body its base colour."""
    mat = bpy.data.materials[material]
    nodes = mat.node_tree.nodes
    base = nodes["Principled BSDF"].inputs["Base Color"]
    hsv = _source(base)
    assert hsv is not None and hsv.type == "HUE_SAT"
    for socket, centre, bound in (("Hue", 0.5, 0.05), ("Value", 1.0, 0.3)):
        remap = _source(hsv.inputs[socket])
        assert remap is not None and remap.type == "MAP_RANGE"
        lo, hi = (remap.inputs[k].default_value for k in ("To Min", "To Max"))
        assert centre - bound <= lo < centre < hi <= centre + bound, socket
        assert remap.clamp and not remap.inputs["From Min"].is_linked
        assert (remap.inputs["From Min"].default_value,
                remap.inputs["From Max"].default_value) == (0.0, 1.0)
        assert _reaches_random(remap), socket
    assert hsv.inputs["Saturation"].default_value == pytest.approx(1.0)
    # every fish is its own object with the material, so each draws its own Random
    bodies = [bpy.data.objects[a.name + ".Body"] for a in school_armatures()]
    assert len({b.name for b in bodies}) == 12
    assert all(material in b.data.materials for b in bodies)
