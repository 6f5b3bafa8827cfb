"""Issue 19, colour variety: the sample's body material, on a fish and its Add School
copy, renders each in its own colour (Object Info > Random differs per object)."""

import numpy as np
import pytest
from blender_env import ROOT

bpy = pytest.importorskip("bpy")
Matrix = pytest.importorskip("mathutils").Matrix

import scenes  # noqa: E402

SAMPLE = ROOT / "sample_blend" / "aquarium.blend"
N = 4  # the fish and three copies, in a row
W, H = 16 * N, 16


def _render(tmp_path):
    """A 64 x 16 Cycles frame from above (transparent film): (H, W, 4) floats."""
    scene = bpy.context.scene
    cam = scenes.link(bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam")))
    cam.data.type, cam.data.ortho_scale = "ORTHO", 0.1 * N
    cam.location = (0.0, 0.0, 1.0)
    scene.camera = cam
    world = bpy.data.worlds.new("White")
    if world.node_tree is None:  # bpy < 5.0
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (1, 1, 1, 1)
    scene.world = world
    scene.render.engine = "CYCLES"
    scene.cycles.device, scene.cycles.samples, scene.cycles.use_denoising = "CPU", 16, False
    scene.render.resolution_x, scene.render.resolution_y = W, H
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGBA"
    scene.render.filepath = str(tmp_path / "two_fish.png")
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(str(tmp_path / "two_fish.png"))
    px = np.empty(W * H * 4, np.float32)
    img.pixels.foreach_get(px)
    return px.reshape(H, W, 4)


def test_add_school_copies_render_in_their_own_colours(lf, tmp_path):
    with bpy.data.libraries.load(str(SAMPLE), link=False) as (src, dst):
        dst.materials = ["SapphireBlue"]
    mat = dst.materials[0]
    tank = scenes.tank()
    me = scenes.box_mesh("FishMesh", half=(0.04, 0.02, 0.002))
    me.materials.append(mat)
    fish = scenes.link(bpy.data.objects.new("Fish", me))
    fish.location = (0.0, 0.0, 0.2)
    fish.lifefish.enabled = True
    bpy.context.view_layer.objects.active = fish
    assert bpy.ops.lifefish.add_school(count=N - 1) == {"FINISHED"}
    school = [fish] + sorted((o for o in bpy.data.objects
                              if o.lifefish.enabled and o != fish), key=lambda o: o.name)
    assert len(school) == N and all(o.data == fish.data for o in school)  # linked copies
    for k, o in enumerate(school):
        o.matrix_world = Matrix.Translation((0.1 * (k - (N - 1) / 2), 0.0, 0.2))
    tank.hide_render = True  # the camera looks at the fish only
    px = _render(tmp_path)
    slots = [px[:, 16 * k:16 * (k + 1)] for k in range(N)]
    covered = np.logical_and.reduce([s[..., 3] > 0.99 for s in slots])  # the same spot
    assert covered.sum() >= 40
    means = np.array([s[covered][:, :3].mean(0) for s in slots])
    spread = np.abs(means[:, None] - means[None]).max(axis=2)  # (N, N) colour distances
    assert spread.max() > 0.05, means  # the copies differ, by more than noise
    assert len({tuple(np.round(m, 2)) for m in means}) >= 3, means
    for s in slots:  # and each stays the species' blue to yellow: its blue end is blue
        c = s[covered][:, :3]
        assert np.count_nonzero(c[:, 2] > c[:, 0] + 0.1) > 0.3 * len(c)


def test_add_school_on_the_sample_gives_each_copy_its_own_body_object(lf):
    """The sample's rendered mesh is the rig's child: each copy's child is an object of
    its own (Object Info > Random is per object), on the one shared mesh."""
    bpy.ops.wm.open_mainfile(filepath=str(SAMPLE))
    tmpl = bpy.data.objects["SapphireDevil"]
    bpy.context.view_layer.objects.active = tmpl
    before = set(bpy.data.objects)
    assert bpy.ops.lifefish.add_school(count=3) == {"FINISHED"}
    new = [o for o in bpy.data.objects if o not in before and o.type == "ARMATURE"]
    bodies = [c for o in new for c in o.children if c.type == "MESH"]
    assert len(new) == 3 and len(bodies) == 3
    names = {c.name for c in bodies} | {c.name for c in tmpl.children}
    assert len(names) == 4  # four objects, four Random values
    assert {c.data for c in bodies} == {tmpl.children[0].data}
    assert "SapphireBlue" in bodies[0].data.materials
