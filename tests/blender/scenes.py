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
