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
PCT = 25  # 160x90: the demo's fish length and stillness, scaled down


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
        np.testing.assert_allclose(g, (ref.x * w, (1 - ref.y) * h, ref.z), atol=1e-6)


@pytest.mark.slow
def test_demo_clip_keeps_the_fish_large_and_the_scenery_still(installed, tmp_path):
    cli, _ = modules(installed)
    baked = cli.bake_file(SAMPLE, tmp_path / "baked.blend")["blend"]
    out = tmp_path / "out"
    paths = cli.render_file(baked, out, engines=(), clip_frames=(118, 120), clip_samples=1,
                            resolution_percentage=PCT, clip_camera="CloseCamera", check=True)
    m = json.loads(Path(paths["check"]).read_text())
    assert m["size"] == [160, 90]
    assert m["fish_px"]["in_view"] >= 3
    assert m["fish_px"]["median"] >= 60 * PCT / 100
    for part in ("sand", "rocks"):
        assert m["still"][part]["pairs"] == 2
        assert m["still"][part]["mean"] < 0.5, m["summary"]
    assert m["ghost_pct"]["clip"] < 0.5 and m["ghost_pct"]["wide"] < 0.5, m["summary"]
    assert sorted(p.name for p in (out / "clip").iterdir()) == \
        ["frame_0118.png", "frame_0119.png", "frame_0120.png"]
    assert (out / "clip.mp4").read_bytes()[4:8] == b"ftyp"
