"""Bake the sample aquarium, export it with Blender's own exporters, re-import each file
into an empty file and compare every fish with the original (the README's Exporting
figures). Run it with the bpy venv of a line:

    .venv-bpy501/bin/python tools/export_roundtrip.py [CASE ...]

Prints one line per case: export seconds (wall and CPU), the largest world-position error
of any fish at the first, middle and last frame, how many fish move and how many tails
swing. The sample's lights are deleted first: Blender 5.0.1's FBX importer fails on its
Cycles lights. Uses a temporary user profile and folder, never a real one.
"""

import os
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="lifefish-export-")
sys.path[:0] = [str(ROOT / "tools"), str(ROOT)]

import bpy  # noqa: E402
import build_extension  # noqa: E402
import numpy as np  # noqa: E402

ONE_TAKE = {"bake_anim_use_all_actions": False, "bake_anim_use_nla_strips": False}
CASES = {  # name: (format, export settings, import settings)
    "fbx": ("fbx", {}, {}),
    "fbx_one_take": ("fbx", ONE_TAKE, {"anim_offset": 0.0}),
    "fbx_one_take_offset1": ("fbx", ONE_TAKE, {}),
    "gltf": ("gltf", {}, {}),
    "gltf_active_actions": ("gltf", {"export_animation_mode": "ACTIVE_ACTIONS"}, {}),
    "usd": ("usd", {}, {}),
    "usd_animation": ("usd", {"export_animation": True}, {}),
}
EXT = {"fbx": "fbx", "gltf": "glb", "usd": "usdc"}
TAIL = "caudal_fin"


def _find(name: str, fmt: str):
    """The object carrying a fish's world transform, and its rig (see test_export.py)."""
    if fmt == "usd":
        prim = name.replace(".", "_")
        found = [o for o in bpy.data.objects
                 if o.type == "EMPTY" and re.sub(r"\.\d{3}$", "", o.name) == prim]
        obj = found[0] if len(found) == 1 else None
    else:
        obj = bpy.data.objects.get(name)
    rigs = [] if obj is None else [o for o in (obj, *obj.children) if o.type == "ARMATURE"]
    return obj, (rigs[0] if rigs else None)


def _motion(fish, frames, fmt):
    out = {}
    for f in frames:
        bpy.context.scene.frame_set(f)
        for name in fish:
            obj, rig = _find(name, fmt)
            pos = None if obj is None else np.array(obj.matrix_world.translation)
            tail = None if rig is None else np.array(
                rig.pose.bones[TAIL].matrix_basis.to_quaternion())
            out[(name, f)] = (pos, tail)
    return out


def _angle(a, b) -> float:
    return float(2 * np.arccos(min(1.0, abs(float(np.dot(a, b))))))


def _roundtrip(blend: Path, out: Path, case: str):
    fmt, settings, import_settings = CASES[case]
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    t, c = time.perf_counter(), time.process_time()
    {"fbx": bpy.ops.export_scene.fbx, "gltf": bpy.ops.export_scene.gltf,
     "usd": bpy.ops.wm.usd_export}[fmt](filepath=str(out), **settings)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    bpy.ops.wm.read_factory_settings(use_empty=True)
    {"fbx": bpy.ops.import_scene.fbx, "gltf": bpy.ops.import_scene.gltf,
     "usd": bpy.ops.wm.usd_import}[fmt](filepath=str(out), **import_settings)
    return wall, cpu


def main(cases) -> int:
    tmp = Path(tempfile.mkdtemp(prefix="lifefish-export-"))
    zip_path = build_extension.build(tmp)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default",
                                             enable_on_install=True)
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blend" / "aquarium.blend"))
    scene = bpy.context.scene
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    fish = sorted(o.name for o in scene.objects if o.lifefish.enabled)
    bpy.data.batch_remove([o for o in bpy.data.objects if o.type == "LIGHT"])
    frames = (scene.frame_start, (scene.frame_start + scene.frame_end) // 2, scene.frame_end)
    blend = tmp / "baked.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    want = _motion(fish, frames, "blend")
    for case in cases:
        fmt = CASES[case][0]
        wall, cpu = _roundtrip(blend, tmp / f"{case}.{EXT[fmt]}", case)
        got = _motion(fish, frames, fmt)
        err = max(np.inf if got[k][0] is None else np.linalg.norm(got[k][0] - want[k][0])
                  for k in want)
        ends = [(got[(n, frames[0])], got[(n, frames[-1])]) for n in fish]
        moving = sum(a[0] is not None and np.linalg.norm(a[0] - b[0]) > 1e-3 for a, b in ends)
        tails = sum(got[(n, frames[0])][1] is not None and max(
            _angle(got[(n, frames[0])][1], got[(n, f)][1]) for f in frames) > 1e-3
            for n in fish)
        print(f"bpy {bpy.app.version_string} {case}: export {wall:.1f} s wall, {cpu:.1f} s "
              f"CPU; max error {1000 * err:.3f} mm; {moving}/{len(fish)} fish move, "
              f"{tails}/{len(fish)} tails swing (load {os.getloadavg()[0]:.1f})", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:] or list(CASES)))
