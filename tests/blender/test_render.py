"""Headless render with Cycles and EEVEE, glTF export, and the command-line helpers.

One baked scene is rendered once per session (EEVEE's first frame is slow headless).
"""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
pytestmark = pytest.mark.slow  # renders and fits: the full tier, not --quick

import scenes  # noqa: E402
from blender_env import enable_addon  # noqa: E402


def build_scene(path, frames=12, bake=True):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    enable_addon()
    scene = bpy.context.scene
    scenes.short_range(end=frames)
    tank = scenes.tank()
    tank.display_type = "WIRE"
    tank.hide_render = True
    fish = scenes.armature_fish("Fish", location=(0, 0, 0.2), length=0.12)
    mat = bpy.data.materials.new("Blue")
    mat.diffuse_color = (0.05, 0.2, 1.0, 1.0)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = \
        (0.05, 0.2, 1.0, 1.0)
    fish.children[0].data.materials.append(mat)
    sun = scenes.link(bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN")))
    sun.data.energy = 4.0
    sun.rotation_euler = (0.6, 0.2, 0.0)
    cam = scenes.link(bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera")))
    cam.location = (0.0, -0.7, 0.25)
    cam.rotation_euler = (math.radians(88), 0, 0)
    scene.camera = cam
    world = bpy.data.worlds.new("World")
    world.color = (0.02, 0.02, 0.03)
    scene.world = world
    r = scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = 64, 36, 100
    if bake:
        bpy.ops.lifefish.bake()
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.fixture(scope="module")
def rendered(installed, tmp_path_factory):
    d = tmp_path_factory.mktemp("render")
    blend = build_scene(d / "baked.blend")
    cli = __import__(installed.__name__ + ".blender.cli_bpy", fromlist=["x"])
    paths = cli.render_file(blend, d / "out", engines=("CYCLES", "EEVEE"), still_frame=6,
                            clip_frames=(1, 4), samples=2, clip_samples=1)
    return blend, paths


def pixels(path):
    img = bpy.data.images.load(str(path))
    try:
        px = np.array(img.pixels[:]).reshape(img.size[1], img.size[0], img.channels)
    finally:
        bpy.data.images.remove(img)
    return px[..., :3]


@pytest.mark.parametrize("key", ["cycles_still", "eevee_still"])
def test_still_is_not_blank(rendered, key):
    px = pixels(rendered[1][key])
    assert px.shape == (36, 64, 3)
    assert px.std() > 0.01  # not one flat colour
    blue = px[..., 2] - px[..., 0]
    assert blue.max() > 0.05  # the blue fish is in view


def test_clip_is_an_mp4(rendered):
    path = rendered[1]["clip"]
    data = open(path, "rb").read()
    assert len(data) > 1000 and data[4:8] == b"ftyp"


def test_baked_file_needs_no_addon_to_play_or_render(rendered, tmp_path):
    """A plain bpy with a fresh profile (no LifeFish) sees the same motion and frame."""
    blend, paths = rendered
    script = (
        "import bpy, json, sys\n"
        f"bpy.ops.wm.open_mainfile(filepath={str(blend)!r})\n"
        "s = bpy.context.scene\n"
        "assert not hasattr(bpy.types.Scene, 'lifefish')\n"
        "out = {}\n"
        "for f in (2, 9):\n"
        "    s.frame_set(f)\n"
        "    out[f] = [list(r) for r in bpy.data.objects['Fish'].matrix_world]\n"
        "s.render.engine = 'CYCLES'; s.cycles.samples = 2; s.cycles.device = 'CPU'\n"
        "import _cycles  # denoise exactly when render_file does\n"
        "s.cycles.use_denoising = bool(getattr(_cycles, 'with_openimagedenoise', False))\n"
        "s.frame_set(6)\n"
        f"s.render.filepath = {str(tmp_path / 'plain.png')!r}\n"
        "s.render.image_settings.file_format = 'PNG'\n"
        "bpy.ops.render.render(write_still=True)\n"
        "print('JSON' + json.dumps(out))\n")
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "profile"))
    run = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    line = next(x for x in run.stdout.splitlines() if x.startswith("JSON"))
    plain = json.loads(line[4:])
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    s = bpy.context.scene
    for f in (2, 9):
        s.frame_set(f)
        np.testing.assert_allclose(plain[str(f)], np.array(bpy.data.objects["Fish"].matrix_world),
                                   atol=1e-6)
    assert not np.allclose(plain["2"], plain["9"])
    np.testing.assert_allclose(pixels(tmp_path / "plain.png"),
                               pixels(paths["cycles_still"]), atol=0.02)


def test_gltf_export_carries_the_animation(rendered, tmp_path):
    blend, _ = rendered
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    out = tmp_path / "school.gltf"
    bpy.ops.export_scene.gltf(filepath=str(out), export_format="GLTF_SEPARATE",
                              export_animations=True)
    g = json.loads(out.read_text())
    nodes = [n.get("name") for n in g["nodes"]]
    assert g.get("animations")
    targets = {(nodes[c["target"]["node"]], c["target"]["path"])
               for a in g["animations"] for c in a["channels"]}
    assert ("Fish", "translation") in targets and ("Fish", "rotation") in targets
    assert ("caudal_fin", "rotation") in targets
    acc = g["accessors"]
    times = [acc[s["input"]] for a in g["animations"] for s in a["samplers"]]
    assert max(t["max"][0] - t["min"][0] for t in times) == pytest.approx(11 / 24, abs=1e-3)


def test_cli_bake_file(installed, tmp_path):
    src = build_scene(tmp_path / "school.blend", bake=False)
    cli = __import__(installed.__name__ + ".blender.cli_bpy", fromlist=["x"])
    out = cli.bake_file(src, tmp_path / "baked.blend", seed=4)
    assert out["fish"] == ["Fish"] and out["frames"] == (1, 12)
    assert out["blend"] == str(tmp_path / "baked.blend")
    bpy.ops.wm.open_mainfile(filepath=out["blend"])
    fish = bpy.data.objects["Fish"]
    assert bpy.context.scene.lifefish.seed == 4 and fish.lifefish.baked
    assert scenes.fcurve_values(fish, "location", 0)[0].tolist() == list(range(1, 13))


def test_cli_bake_file_adopts_the_sample_conventions(installed, tmp_path):
    """A file with 'Tank', 'Food' and 'School' but no LifeFish settings still bakes."""
    build_scene(tmp_path / "plain.blend", bake=False)
    s = bpy.context.scene
    school = bpy.data.collections.new("School")
    s.collection.children.link(school)
    food = bpy.data.collections.new("Food")
    s.collection.children.link(food)
    pellet = bpy.data.objects.new("Pellet", None)
    pellet.location = (0.2, 0.05, 0.3)
    food.objects.link(pellet)
    fish = bpy.data.objects["Fish"]
    school.objects.link(fish)
    fish.lifefish.enabled = False
    s.lifefish.tank = None
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "plain.blend"))
    cli = __import__(installed.__name__ + ".blender.cli_bpy", fromlist=["x"])
    out = cli.bake_file(tmp_path / "plain.blend")
    assert out["fish"] == ["Fish"]
    assert any("using object 'Tank'" in w for w in out["warnings"])
    assert bpy.context.scene.lifefish.food.name == "Food"


def test_cli_bake_file_reports_clear_errors(installed, tmp_path):
    cli = __import__(installed.__name__ + ".blender.cli_bpy", fromlist=["x"])
    errors = __import__(installed.__name__ + ".blender.errors", fromlist=["x"])
    with pytest.raises(errors.BakeError, match="no such .blend file"):
        cli.bake_file(tmp_path / "missing.blend")
