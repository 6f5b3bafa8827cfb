"""``python -m lifefish_addon bake|render`` as a user runs it: one line and status 2 for
a file that is not a .blend or a scene without a camera, a readable bake summary, and
Blender's render output kept in render.log."""

import os
import re
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import scenes  # noqa: E402
from blender_env import ROOT, enable_addon  # noqa: E402

SAMPLE = ROOT / "sample_blend" / "aquarium.blend"


def run_cli(tmp_path, *args):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "profile"),
               PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "lifefish_addon", *map(str, args)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


def one_error_line(run):
    assert run.returncode == 2, run.stdout[-2000:] + run.stderr[-2000:]
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lifefish: error:"), run.stderr
    assert "Traceback" not in run.stdout + run.stderr
    return lines[0]


@pytest.fixture
def text_blend(tmp_path):
    path = tmp_path / "x.blend"
    path.write_text("this is text, not a Blender file\n")
    return path


@pytest.mark.parametrize("command", ["bake", "render"])
@pytest.mark.parametrize("what", ["text", "python", "truncated"])
def test_a_file_that_is_not_a_blend_is_one_line(tmp_path, text_blend, command, what):
    """A text file named .blend, a script, and a cut-off .blend (Blender itself fails to
    read it: the process must still exit, which bpy 4.5 did not with LifeFish registered)."""
    given = {"text": text_blend, "python": ROOT / "sample_blend" / "build_aquarium.py",
             "truncated": tmp_path / "cut.blend"}[what]
    if what == "truncated":
        given.write_bytes(b"BLENDER-v405" + bytes(64))
    out = tmp_path / ("o.blend" if command == "bake" else "renders")
    line = one_error_line(run_cli(tmp_path, command, given, "--out", out))
    assert str(given.relative_to(ROOT) if what == "python" else given) in line
    assert "cannot open" in line and "saved by Blender" in line
    assert not out.exists()


def test_render_without_a_camera_is_one_line(installed, tmp_path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    enable_addon()
    scenes.tank()
    blend = tmp_path / "nocam.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    out = tmp_path / "renders"
    line = one_error_line(run_cli(tmp_path, "render", blend, "--out", out))
    assert "has no camera" in line and "add one" in line
    assert not out.exists()


def test_bake_prints_a_summary_not_a_dict(tmp_path):
    out = tmp_path / "sub" / "baked.blend"
    run = run_cli(tmp_path, "bake", SAMPLE, "--out", out)
    assert run.returncode == 0, run.stderr[-2000:]
    first = run.stdout.strip().splitlines()[0]
    assert re.fullmatch(r"baked 12 fish, frames 1-240, [\d,]+ keys in [\d.]+ s: .*baked\.blend",
                        first), run.stdout
    keys = int(re.search(r"([\d,]+) keys", first).group(1).replace(",", ""))
    assert keys >= 12 * 240 * 8  # location, rotation and the tail on every frame
    assert "{" not in run.stdout and out.is_file()
    assert all(x.startswith("  warning: ") for x in run.stdout.strip().splitlines()[1:])


@pytest.mark.slow  # three renders: the full tier, not --quick
def test_render_writes_stills_sheet_and_clip_with_blenders_output_in_a_log(tmp_path):
    baked = tmp_path / "baked.blend"
    assert run_cli(tmp_path, "bake", SAMPLE, "--out", baked).returncode == 0
    out = tmp_path / "renders"
    run = run_cli(tmp_path, "render", baked, "--out", out, "--resolution", 10,
                  "--samples", 1, "--clip-frames", 3, "--sheet", 3)
    assert run.returncode == 0, run.stderr[-2000:]
    for name in ("still_cycles.png", "contact_sheet.png", "clip.mp4", "render.log"):
        assert (out / name).is_file(), name
    log = (out / "render.log").read_text(errors="replace")
    assert "Saved:" in log and "Saved:" not in run.stdout + run.stderr  # Blender's lines
    assert "clip: frame 3/3" in run.stdout
    assert sorted(p.name for p in (out / "frames").iterdir()) == \
        ["frame_0001.png", "frame_0002.png", "frame_0003.png"]
    first, sheet = pixels(out / "frames" / "frame_0001.png"), pixels(out / "contact_sheet.png")
    h, w = first.shape[:2]
    assert sheet.shape[:2] == (round(h / 2) + 8, 3 * round(w / 2) + 16)  # 3 tiles, 4 px gaps
    # the clip's colours are the stills' (no paler fish after encoding)
    assert np.abs(pixels(out / "clip.mp4").mean((0, 1)) - first.mean((0, 1))).max() < 0.03


def pixels(path):
    """Display values (h, w, 3) of an image or a movie's first frame."""
    img = bpy.data.images.load(str(path))
    try:
        px = np.empty(img.size[0] * img.size[1] * 4, np.float32)
        img.pixels.foreach_get(px)
        return px.reshape(img.size[1], img.size[0], 4)[..., :3]
    finally:
        bpy.data.images.remove(img)


def test_readme_bake_example_runs_as_written(tmp_path):
    """The README's bake line, from a folder laid out like the clone, writes out/baked.blend."""
    line = next(x for x in (ROOT / "README.md").read_text().splitlines()
                if x.startswith("tools/lifefish bake "))
    args = line.split("#")[0].split()[1:]
    clone = tmp_path / "clone"
    clone.mkdir()
    (clone / "sample_blend").symlink_to(ROOT / "sample_blend")
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "profile"),
               PYTHONPATH=str(ROOT))
    run = subprocess.run([sys.executable, "-m", "lifefish_addon", *args], cwd=clone, env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    assert (clone / "out" / "baked.blend").is_file()
