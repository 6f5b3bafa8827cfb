"""Every export carries every fish: a baked school through Blender's own glTF, FBX and
USD exporters and back into an empty file, compared with the original.

The settings each exporter is given are the ones the README's Exporting section names:

- FBX: none, its defaults. The take tag (``write.TAKE_TAG``) keeps each fish's action off
  the other fish, so the default "All Actions" writes one take per fish.
- glTF: ``export_animation_mode='ACTIVE_ACTIONS'``. Its default mode ('ACTIONS') writes
  one glTF animation per action, so one per fish, and Blender's importer (like most
  players) plays only the first: one fish would move. No layout of one action per fish
  changes that.
- USD: ``export_animation=True``. Without it the USD exporter writes no animation at all.
- FBX as one take of the whole school (``bake_anim_use_all_actions=False``,
  ``bake_anim_use_nla_strips=False``: what an engine that plays one take at a time wants):
  that take's times are the scene's own (frame f at f/fps) while Blender's FBX importer
  adds its Animation Offset (``anim_offset``, 1 frame by default) meant for the per-action
  takes that start at time 0, so it is read back with ``anim_offset=0``; at 1 every fish
  is one frame late.

The scene has no lights: Blender 5.0.1's FBX importer fails on a file with Cycles lights
(the shipped sample has them), which is no matter of the animation.
"""

import importlib
import re

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import scenes  # noqa: E402
from blender_env import ADDON, enable_addon  # noqa: E402

FRAMES = (1, 12, 24)  # first, middle and last frame of the bake
NAMES = ("Fish", "Fish.001", "Fish.002")
TAIL = "caudal_fin"
FORMATS = {  # case: (format, file extension, export settings, import settings)
    "fbx": ("fbx", "fbx", {}, {}),
    "fbx_one_take": ("fbx", "fbx", {"bake_anim_use_all_actions": False,
                                    "bake_anim_use_nla_strips": False}, {"anim_offset": 0.0}),
    "gltf": ("gltf", "glb", {"export_animation_mode": "ACTIVE_ACTIONS"}, {}),
    "usd": ("usd", "usdc", {"export_animation": True}, {}),
}


def _school():
    """Three rigs like the sample's (a caudal-fin bone, a skinned body), baked."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    enable_addon()
    scenes.short_range(end=FRAMES[-1])
    scenes.tank()
    fish = []
    for k, name in enumerate(NAMES):
        obj = scenes.body_fish(name, location=(-0.2 + 0.2 * k, 0.03 * k, 0.15 + 0.04 * k))
        obj.data.name = "Fish"  # like the sample's rigs (the USD import's names clash)
        _skin(obj)
        fish.append(obj)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    return fish


def _skin(rig):
    """A box mesh bound to every bone of the rig (the tail end to the fin)."""
    length = 0.065
    me = scenes.box_mesh(rig.name + "Mesh", half=(length / 2, length / 8, length / 5))
    body = scenes.link(bpy.data.objects.new(rig.name + "Body", me))
    body.parent = rig
    body.modifiers.new("Armature", "ARMATURE").object = rig
    for bone in rig.data.bones:
        group = body.vertex_groups.new(name=bone.name)
        head, tail = bone.head_local.x, bone.tail_local.x
        near = [v.index for v in me.vertices if min(head, tail) - 1e-6 <= v.co.x
                <= max(head, tail) + 1e-6]
        if near:
            group.add(near, 1.0, "REPLACE")


def _motion(lookup):
    """{(fish, frame): (world position, tail rotation quaternion)} of the open file."""
    scene = bpy.context.scene
    out = {}
    for f in FRAMES:
        scene.frame_set(f)
        for name in NAMES:
            obj, rig = lookup(name)
            tail = rig.pose.bones[TAIL].matrix_basis.to_quaternion()
            out[(name, f)] = (np.array(obj.matrix_world.translation), np.array(tail))
    return out


def _original(name):
    obj = bpy.data.objects[name]
    return obj, obj


def _imported(fmt):
    """A lookup of the imported object that carries a fish's world transform, and its rig.

    glTF and FBX keep the object's name. USD makes the object an Xform prim named with
    '_' for '.' and the skeleton a child armature named after the armature data; where
    that name came first (as in the sample, and in this scene), Blender gives the Xform's
    empty a '.001'-style suffix."""
    def usd(name):
        prim = name.replace(".", "_")
        found = [o for o in bpy.data.objects if o.type == "EMPTY"
                 and re.sub(r"\.\d{3}$", "", o.name) == prim]
        assert len(found) == 1, f"usd: {len(found)} imported objects for fish '{name}'"
        return found[0]

    def lookup(name):
        obj = usd(name) if fmt == "usd" else bpy.data.objects.get(name)
        assert obj is not None, f"{fmt}: no imported object for fish '{name}'"
        rigs = [o for o in (obj, *obj.children) if o.type == "ARMATURE"]
        assert len(rigs) == 1, f"{fmt}: imported fish '{name}' has {len(rigs)} armatures"
        return obj, rigs[0]
    return lookup


@pytest.fixture(scope="module")
def baked(installed, tmp_path_factory):
    path = tmp_path_factory.mktemp("export") / "school.blend"
    _school()
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path, _motion(_original)


# format -> Blender's own exporter and importer operators
OPERATORS = {"fbx": ("export_scene.fbx", "import_scene.fbx"),
             "gltf": ("export_scene.gltf", "import_scene.gltf"),
             "usd": ("wm.usd_export", "wm.usd_import")}


def _operator(name: str):
    group, op = name.split(".")
    return getattr(getattr(bpy.ops, group), op)


def _export(fmt: str, path, settings: dict) -> None:
    _operator(OPERATORS[fmt][0])(filepath=str(path), **settings)


def _import(fmt: str, path, settings: dict) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    _operator(OPERATORS[fmt][1])(filepath=str(path), **settings)


def _angle(q1, q2) -> float:
    return float(2 * np.arccos(min(1.0, abs(float(np.dot(q1, q2))))))


@pytest.mark.parametrize("case", sorted(FORMATS))
def test_export_carries_every_fish(baked, tmp_path, case):
    """Re-imported into an empty file, every fish is within 1 mm of where it was at the
    first, middle and last frame, and its tail swings."""
    blend, want = baked
    fmt, ext, settings, import_settings = FORMATS[case]
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    out = tmp_path / f"school.{ext}"
    _export(fmt, out, settings)
    _import(fmt, out, import_settings)
    got = _motion(_imported(fmt))
    for name in NAMES:
        err = max(np.linalg.norm(got[(name, f)][0] - want[(name, f)][0]) for f in FRAMES)
        assert err < 1e-3, f"{case}: fish '{name}' is {1000 * err:.2f} mm off"
        swing = max(_angle(got[(name, FRAMES[0])][1], got[(name, f)][1]) for f in FRAMES)
        assert swing > 1e-3, f"{case}: the tail of fish '{name}' does not move"
    # the original moved and swung too (else the comparison above proves little)
    assert min(np.linalg.norm(want[(n, FRAMES[0])][0] - want[(n, FRAMES[-1])][0])
               for n in NAMES) > 5e-3
    assert min(max(_angle(want[(n, FRAMES[0])][1], want[(n, f)][1]) for f in FRAMES)
               for n in NAMES) > 1e-3


def _tag():
    return importlib.import_module(ADDON + ".blender.write").TAKE_TAG


def _resolves(obj, fc) -> bool:
    path = fc.data_path + (f"[{fc.array_index}]" if fc.array_index else "")
    try:
        obj.path_resolve(path)
    except ValueError:
        return False
    return True


def test_baked_layout_is_one_action_per_fish(lf):
    """One action per fish, assigned as its active action (and slot), used by no other
    fish, no NLA tracks; and no fish's action fits another fish, as FBX's All Actions
    tests it (every F-curve resolves on the object)."""
    fish = _school()
    actions = [o.animation_data.action for o in fish]
    assert all(a is not None for a in actions)
    assert len({a.name for a in actions}) == len(fish)
    for obj, action in zip(fish, actions):
        ad = obj.animation_data
        assert len(ad.nla_tracks) == 0
        assert action.users == 1
        if not lf.keys.LEGACY:
            assert ad.action_slot is not None and len(action.slots) == 1
        curves = list(lf.keys.channelbag_fcurves(obj))
        assert {(fc.data_path, fc.array_index) for fc in curves} >= \
            set(lf.fish.OBJECT_CHANNELS) | {_tag()}
        assert any(fc.data_path == f'pose.bones["{TAIL}"].rotation_euler' for fc in curves)
        for other in fish:
            if other is not obj:
                assert not all(_resolves(other, fc) for fc in curves), \
                    f"the action of '{obj.name}' fits '{other.name}'"
        # only the tag keeps it off: every animated channel resolves on the other fish
        assert all(_resolves(obj, fc) for fc in curves
                   if (fc.data_path, fc.array_index) != _tag())


def test_take_tag_goes_with_the_bake(lf):
    """Re-baking keeps one tag; Clear Bake removes it with the rest of the bake's keys,
    and a user's own keys on the fish's action stay."""
    fish = _school()
    obj = fish[0]
    obj.keyframe_insert("scale", index=0, frame=40)
    assert bpy.ops.lifefish.bake() == {"FINISHED"}
    curves = lf.keys.channelbag_fcurves(obj)
    tags = [fc for fc in curves if (fc.data_path, fc.array_index) == _tag()]
    assert len(tags) == 1
    assert [k.co[0] for k in tags[0].keyframe_points] == [FRAMES[0], FRAMES[-1]]
    assert bpy.ops.lifefish.clear_bake() == {"FINISHED"}
    left = [(fc.data_path, fc.array_index) for fc in lf.keys.channelbag_fcurves(obj)]
    assert left == [("scale", 0)]
