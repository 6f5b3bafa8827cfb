"""The demo's clip, small: the sample's close shot keeps the fish large (60 px at the
demo's 640x360), the sand and the rocks still between frames, and no ghost school."""

import importlib
import json
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from blender_env import ROOT  # noqa: E402

SAMPLE = ROOT / "sample_blend" / "aquarium.blend"
PCT = 50  # 320x180: the demo's stillness and ghosts on a smaller frame (at 25% the
# denoiser has too few pixels to hold the rocks still)


def modules(installed):
    return [importlib.import_module(f"{installed.__name__}.blender.{n}")
            for n in ("cli_bpy", "clip_check")]


def test_projection_matches_world_to_camera_view(installed):
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    _, check = modules(installed)
    bpy.ops.wm.open_mainfile(filepath=str(SAMPLE))
    scene = bpy.context.scene
    cam = bpy.data.objects["CloseCamera"]
    pts = np.array([[-0.2, 0.1, 0.3], [0.15, -0.1, 0.05], [0.0, 0.2, 0.4]])
    got = check.project(scene, cam, pts)
    w, h = check.size_px(scene)
    for p, g in zip(pts, got):
        ref = world_to_camera_view(scene, cam, Vector(p))
        # px and depth; mathutils works in float32
        np.testing.assert_allclose(g, (ref.x * w, (1 - ref.y) * h, ref.z), atol=1e-3)


@pytest.mark.slow
def test_demo_clip_keeps_the_fish_large_and_the_scenery_still(installed, tmp_path):
    cli, check = modules(installed)
    baked = cli.bake_file(SAMPLE, tmp_path / "baked.blend")["blend"]
    scene = bpy.context.scene
    scene.render.resolution_percentage = 100  # the shot itself, every 4th frame: 640x360
    cam = bpy.data.objects["CloseCamera"]
    sizes = check.fish_lengths({f: check.fish_outlines(scene, cam, f)
                                for f in range(scene.frame_start, scene.frame_end + 1, 4)})
    assert sizes["median"] >= 60 and sizes["in_view"] >= 4, sizes
    out = tmp_path / "out"
    paths = cli.render_file(baked, out, engines=(), clip_frames=(118, 120), clip_samples=1,
                            resolution_percentage=PCT, clip_camera="CloseCamera", check=True)
    m = json.loads(Path(paths["check"]).read_text())
    assert m["size"] == [320, 180]
    assert m["fish_px"]["in_view"] >= 3 and m["fish_px"]["least"] == 60 * PCT / 100
    for part in ("sand", "rocks"):
        assert m["still"][part]["pairs"] == 2
        assert m["still"][part]["mean"] < 0.5, m["summary"]
    assert m["ghost_pct"]["clip"] < 0.5 and m["ghost_pct"]["wide"] < 0.5, m["summary"]
    assert sorted(p.name for p in (out / "clip").iterdir()) == \
        ["frame_0118.png", "frame_0119.png", "frame_0120.png"]
    assert (out / "clip.mp4").read_bytes()[4:8] == b"ftyp"
