"""An animator's own rig, as issue 19 found it, and what its bake looks like.

The rig faces +Y with Z up; its bones are body_root, body_mid, body_rear and tail_ctrl;
its mesh is 0.08 m long in the world; it is parented under an empty rotated 30 degrees
and scaled 2x, in a rotated, non-uniformly scaled tank.
"""

import math

import bpy
import numpy as np
import scenes

BONES = ("body_root", "body_mid", "body_rear", "tail_ctrl")
WORLD_LENGTH = 0.08  # m, the mesh's length in the world
PARENT_SCALE = 2.0


def fish_mesh(name, length, forward=(0, 1, 0)):
    """A closed fish-like body along ``forward`` (head at +): a blunt, wide head, a
    body tapering to a thin, tall caudal fin."""
    f = np.array(forward, float)
    up = np.array([0.0, 0.0, 1.0])
    left = np.cross(up, f)
    stations = [(0.5, 0.06, 0.07), (0.3, 0.1, 0.11), (0.0, 0.09, 0.1),
                (-0.3, 0.04, 0.06), (-0.38, 0.012, 0.04), (-0.5, 0.005, 0.1)]
    verts = []
    for u, w, h in stations:
        for sw, sh in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
            verts.append(tuple(f * u * length + left * sw * w * length / 2
                               + up * sh * h * length))
    faces = [(0, 1, 2, 3), tuple(range(len(verts) - 1, len(verts) - 5, -1))]
    for s in range(len(stations) - 1):
        a, b = 4 * s, 4 * s + 4
        faces += [(a + k, a + (k + 1) % 4, b + (k + 1) % 4, b + k) for k in range(4)]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    return me


def animator_rig(name="Guppy", roll_degrees=0.0, location=(0.0, 0.0, 0.0)):
    """The rig of issue 19 (see the module), in its tank; returns (rig, parent, tank)."""
    tank = scenes.tank(half=(0.3, 0.2, 0.15), location=(0.05, 0.02, 0.2),
                       rotation_euler=(0.0, 0.0, math.radians(20)), scale=(1.5, 1.0, 0.8))
    parent = scenes.link(bpy.data.objects.new(name + "Holder", None))
    parent.location = (0.05, 0.0, 0.2)
    parent.rotation_euler = (0.0, 0.0, math.radians(30))
    parent.scale = (PARENT_SCALE,) * 3
    length = WORLD_LENGTH / PARENT_SCALE
    arm = bpy.data.armatures.new(name + "Rig")
    obj = scenes.link(bpy.data.objects.new(name, arm))
    obj.parent = parent
    obj.location = location
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    ys = np.linspace(0.5, -0.5, len(BONES) + 1) * length
    prev = None
    for nm, y0, y1 in zip(BONES, ys, ys[1:]):
        eb = arm.edit_bones.new(nm)
        eb.head, eb.tail = (0.0, y0, 0.0), (0.0, y1, 0.0)
        eb.align_roll((0.0, 0.0, 1.0))
        if nm == "tail_ctrl":
            eb.roll += math.radians(roll_degrees)
        eb.parent, eb.use_connect = prev, prev is not None
        prev = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    body = scenes.link(bpy.data.objects.new(name + "Body", fish_mesh(name + "Mesh", length)))
    tail = [v.index for v in body.data.vertices if v.co.y < -0.25 * length]
    body.vertex_groups.new(name="body_root").add(
        [i for i in range(len(body.data.vertices)) if i not in tail], 1.0, "REPLACE")
    body.vertex_groups.new(name="tail_ctrl").add(tail, 1.0, "REPLACE")
    body.parent = obj
    body.modifiers.new("Armature", "ARMATURE").object = obj
    obj.lifefish.enabled = True
    return obj, parent, tank


def figures(obj, forward=(0.0, 1.0, 0.0), up=(0.0, 0.0, 1.0)):
    """(median, 95th percentile) degrees between the model's true forward axis and its
    motion over the baked frames (frames moving under 0.2 body lengths a second left
    out), and the tilt in degrees of the tail bone's swing plane off the true up."""
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base
    mats, tips = [], []
    for f in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(f)
        mats.append(np.array(obj.matrix_world))
        pb = obj.pose.bones["tail_ctrl"]
        tips.append(np.array(pb.tail - pb.head))
    mats = np.array(mats)
    pos = mats[:, :3, 3]
    vel = (pos[2:] - pos[:-2]) * fps / 2
    axis = np.einsum("tij,j->ti", mats[1:-1, :3, :3], forward)
    speed = np.linalg.norm(vel, axis=1)
    keep = speed > 0.2 * WORLD_LENGTH
    cos = np.sum(axis[keep] * vel[keep], 1) / (np.linalg.norm(axis[keep], axis=1)
                                                * speed[keep])
    ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    tips = np.array(tips)
    tips = tips / np.linalg.norm(tips, axis=1, keepdims=True)
    _u, _s, vt = np.linalg.svd(tips)  # the plane through the bone's head
    normal = vt[-1]
    tilt = math.degrees(math.acos(min(1.0, abs(float(normal @ up)))))
    swing = np.degrees(np.ptp(np.arctan2(tips @ np.cross(up, forward), -tips @ forward)))
    return float(np.median(ang)), float(np.percentile(ang, 95)), tilt, float(swing)


def bake_rig(lf, frames: int, roll=0.0, body_length=WORLD_LENGTH, **settings):
    """Bake the animator's rig over ``frames`` with these Fish settings; returns (rig,
    the bake's result, the warnings about the rig)."""
    scenes.short_range(end=frames)
    obj, _parent, _tank = animator_rig(roll_degrees=roll)
    obj.lifefish.params.fin.body_length = body_length
    for k, v in settings.items():
        setattr(obj.lifefish, k, v)
    bpy.context.view_layer.update()
    result = lf.bake.bake(bpy.context.scene)
    return obj, result, [w for w in result.warnings if w.startswith("Fish '")]
