"""Small test scenes built with bpy: a box tank, armature and empty fish."""

import importlib
from pathlib import Path

import bpy
import numpy as np
from blender_env import ADDON

ROOT = Path(__file__).resolve().parents[2]


def link(obj):
    bpy.context.scene.collection.objects.link(obj)
    return obj


def box_mesh(name="TankMesh", half=(0.45, 0.225, 0.225)):
    hx, hy, hz = half
    verts = [(x, y, z) for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4),
             (1, 5, 7, 3)]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    return me


def tank(scene=None, half=(0.45, 0.225, 0.225), location=(0, 0, 0.225), **transform):
    scene = scene or bpy.context.scene
    obj = link(bpy.data.objects.new("Tank", box_mesh(half=half)))
    obj.location = location
    for k, v in transform.items():
        setattr(obj, k, v)
    scene.lifefish.tank = obj
    return obj


def armature_fish(name="Fish", location=(0, 0, 0.2), fin="caudal_fin", length=0.065,
                  forward=(1, 0, 0)):
    """An armature with head/spine/fin bones along ``forward`` and a deformed mesh."""
    arm = bpy.data.armatures.new(name + "Rig")
    obj = link(bpy.data.objects.new(name, arm))
    obj.location = location
    view = bpy.context.view_layer
    view.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    f = np.array(forward, float)
    pts = [0.5, 0.15, -0.2, -0.5]
    names = ["head", "spine.001", fin]
    prev = None
    for k, nm in enumerate(names):
        eb = arm.edit_bones.new(nm)
        eb.head = tuple(f * pts[k] * length)
        eb.tail = tuple(f * pts[k + 1] * length)
        eb.roll = 0.0
        if prev is not None:
            eb.parent = prev
            eb.use_connect = True
        prev = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    me = box_mesh(name + "Mesh", half=(length / 2, length / 8, length / 5))
    body = link(bpy.data.objects.new(name + "Body", me))
    body.parent = obj
    mod = body.modifiers.new("Armature", "ARMATURE")
    mod.object = obj
    obj.lifefish.enabled = True
    return obj


def empty_fish(name="Empty", location=(0, 0, 0.2)):
    obj = link(bpy.data.objects.new(name, None))
    obj.location = location
    obj.lifefish.enabled = True
    return obj


def short_range(scene=None, start=1, end=24, fps=24, fps_base=1.0):
    scene = scene or bpy.context.scene
    scene.frame_start, scene.frame_end = start, end
    scene.render.fps, scene.render.fps_base = fps, fps_base


def _keys():
    """The installed extension's F-curve module."""
    return importlib.import_module(ADDON + ".blender.keys")


def fcurve_values(obj, path, index):
    """(frames, values) of a channel of the object's action, or None."""
    import importlib

    from blender_env import ADDON  # noqa: F401  (the keys module is the installed one)

    keys = importlib.import_module(ADDON + ".blender.keys")
    fc = keys.find_fcurve(obj, path, index)
    if fc is None:
        return None
    n = len(fc.keyframe_points)
    co = np.empty(2 * n, np.float32)
    fc.keyframe_points.foreach_get("co", co)
    co = co.reshape(n, 2)
    return co[:, 0], co[:, 1]


def all_keys(objects=None):
    """Every F-curve key of every object: {(obj, path, index): co array}."""
    keys = _keys()
    out = {}
    for o in objects or bpy.data.objects:
        curves = keys.channelbag_fcurves(o)
        if curves is None:
            continue
        for fc in curves:
            out[(o.name, fc.data_path, fc.array_index)] = {
                k: v.copy() for k, v in keys.read_keys(fc).items()}
    return out


def key_differences(a, b):
    """Where two all_keys() results differ (empty when identical)."""
    out = [("missing", k) for k in a.keys() - b.keys()]
    out += [("extra", k) for k in b.keys() - a.keys()]
    out += [(n, k) for k in a.keys() & b.keys() for n in a[k]
            if not np.array_equal(a[k][n], b[k][n])]
    return sorted(out, key=str)


def same_keys(a, b):
    return not key_differences(a, b)


def body_fish(name="Body", location=(0, 0, 0.2), length=0.065, spine=3, pectorals=True,
              extra=("dorsal_fin",), forward=(1, 0, 0)):
    """A rig like the sample's: head, spine.001.., caudal_fin, pectoral_fin.L/.R."""
    from mathutils import Vector

    arm = bpy.data.armatures.new(name + "Rig")
    obj = link(bpy.data.objects.new(name, arm))
    obj.location = location
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    f = Vector(forward).normalized()
    side = Vector((0, 0, 1)).cross(f)  # the fish's left
    chain = ["head", *[f"spine.{k:03d}" for k in range(1, spine + 1)], "caudal_fin"]
    xs = np.linspace(0.5, -0.5, len(chain) + 1) * length
    prev = None
    for nm, x0, x1 in zip(chain, xs, xs[1:]):
        eb = arm.edit_bones.new(nm)
        eb.head, eb.tail = f * x0, f * x1
        eb.align_roll((0, 0, 1))
        eb.parent, eb.use_connect = prev, prev is not None
        prev = eb
    anchor = arm.edit_bones[chain[1]]
    if pectorals:
        for s, nm in ((1, "pectoral_fin.L"), (-1, "pectoral_fin.R")):
            eb = arm.edit_bones.new(nm)
            eb.head = f * 0.2 * length + side * s * 0.08 * length
            eb.tail = eb.head - f * 0.12 * length + side * s * 0.05 * length \
                - Vector((0, 0, 0.02 * length))
            eb.align_roll((0, 0, 1))
            eb.parent = anchor
    for nm in extra:
        eb = arm.edit_bones.new(nm)
        eb.head = f * 0.1 * length + Vector((0, 0, 0.1 * length))
        eb.tail = eb.head + Vector((0, 0, 0.1 * length)) - f * 0.1 * length
        eb.parent = anchor
    bpy.ops.object.mode_set(mode="OBJECT")
    obj.lifefish.enabled = True
    return obj


def load_preset(lf, obj, name="sapphire_devil", **changes):
    """Load a shipped preset into a fish, then set 'group.name' values."""
    lf.props.set_params(obj.lifefish.params, lf.params.load_preset(name))
    obj.lifefish.preset = name
    for key, value in changes.items():
        group, field = key.split("__")
        setattr(getattr(obj.lifefish.params, group), field, value)


def sphere(name="Rock", location=(0, 0, 0.225), radius=0.08, collection="Obstacles"):
    """A closed UV-sphere mesh in a collection (made if missing)."""
    import bmesh

    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=32, v_segments=16, radius=radius)
    me = bpy.data.meshes.new(name)
    bm.to_mesh(me)
    bm.free()
    obj = bpy.data.objects.new(name, me)
    coll = bpy.data.collections.get(collection)
    if coll is None:
        coll = bpy.data.collections.new(collection)
        bpy.context.scene.collection.children.link(coll)
    coll.objects.link(obj)
    obj.location = location
    return obj


def channel(obj, path, index):
    """Values (T,) of a channel, or None."""
    fv = fcurve_values(obj, path, index)
    return None if fv is None else fv[1]


def locations(objs):
    """Baked world locations (T, N, 3) of unparented fish, from their keys."""
    return np.stack([np.stack([channel(o, "location", k) for k in range(3)], -1)
                     for o in objs], axis=1)
