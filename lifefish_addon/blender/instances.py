"""Instanced schools: the bake target that draws a crowd as instances of one model.

A school bakes into one mesh object whose vertices are its pose cache
(``core.crowd.pack``: every fish's position, rotation and tail phase on every frame, and
each fish's size and colour random) and whose Geometry Nodes modifier instances the
model on ``n`` points: each point samples its fish's pose at the scene frame, blending
the frames either side of a sub-frame (smooth motion blur), and picks the pre-posed copy
of the model nearest its tail phase. Everything is plain mesh attributes and built-in
nodes, so the file plays and renders without the add-on.

The school object keeps a JSON record (``RECORD``, an ID property) of what the bake made
and hid, so that clearing removes exactly that.
"""

from __future__ import annotations

import json
import math

import bpy
import numpy as np
from mathutils import Matrix

from ..core import crowd, mapping
from .world import size_undone

RECORD = "lifefish_school"  # ID property of a school object: what its bake made and hid
RANDOM_ATTR, EULER_ATTR, PHASE_ATTR = "lf_random", "lf_euler", "lf_phase"
MATERIAL = "LifeFish School"  # made for models without a material: colour by lf_random
TAIL_SWING = 0.25  # the tail tip's swing, in model lengths per unit sin(max fin angle)


# --- the model and its posed copies --------------------------------------------------

def family() -> dict:
    """Parent name -> child objects, built once (``children_recursive`` walks every
    object of the file per call: quadratic for a school)."""
    out: dict = {}
    for o in bpy.data.objects:
        if o.parent is not None:
            out.setdefault(o.parent.name, []).append(o)
    return out


def descendants(obj, kids: dict) -> list:
    out, todo = [], list(kids.get(obj.name, ()))
    while todo:
        o = todo.pop()
        out.append(o)
        todo += kids.get(o.name, ())
    return out


def _parts(fish, kids: dict | None = None) -> list:
    """The meshes that draw a fish: itself, or an armature's mesh children."""
    if fish.type == "MESH":
        return [fish]
    return sorted((c for c in descendants(fish, family() if kids is None else kids)
                   if c.type == "MESH"), key=lambda c: c.name)


def _placeholder(length: float):
    """A small fish-shaped mesh (+X forward) for empties, ``length`` long."""
    h, w = 0.12 * length, 0.05 * length
    verts = [(length / 2, 0, 0), (0, w, 0), (0, -w, 0), (0, 0, h), (0, 0, -h),
             (-length / 2, 0, 0), (-0.62 * length, 0, 1.5 * h), (-0.62 * length, 0, -1.5 * h)]
    faces = [(0, 1, 3), (0, 3, 2), (0, 2, 4), (0, 4, 1), (5, 3, 1), (5, 2, 3), (5, 4, 2),
             (5, 1, 4), (5, 6, 7)]
    me = bpy.data.meshes.new("LifeFish Placeholder")
    me.from_pydata(verts, [], faces)
    return me


def model_mesh(fish, job, unit_scale: float):
    """The fish's model as one mesh in its body frame (+X forward, +Z up), at rest, with
    the object's scale: what an instance at the fish's pose draws."""
    import bmesh

    fix = mapping.quat_to_matrix(mapping.body_to_model(
        np.array([[1.0, 0, 0, 0]]), job.forward, job.up)[0])
    # a keyed bake's size on it: the model at its own scale
    scale = np.array(fish.matrix_world.to_scale()) * size_undone(fish)
    basis = Matrix(fix.tolist()).to_4x4() @ Matrix.Diagonal((*scale, 1.0))
    parts = _parts(fish)
    if not parts:
        return _placeholder(job.params.fin.body_length / unit_scale)  # body frame already
    rest = fish.type == "ARMATURE" and fish.data.pose_position != "REST"
    if rest:
        fish.data.pose_position = "REST"
    try:
        bpy.context.view_layer.update()
        dg = bpy.context.evaluated_depsgraph_get()
        inv = fish.matrix_world.inverted()
        bm, materials = bmesh.new(), []
        for part in parts:
            me = bpy.data.meshes.new_from_object(part.evaluated_get(dg),
                                                 preserve_all_data_layers=True, depsgraph=dg)
            me.transform(basis @ inv @ part.matrix_world)
            start = len(bm.faces)
            bm.from_mesh(me)
            bm.faces.ensure_lookup_table()
            for f in bm.faces[start:]:
                f.material_index += len(materials)
            materials += list(me.materials) or [None]
            bpy.data.meshes.remove(me)
    finally:
        if rest:
            fish.data.pose_position = "POSE"
    out = bpy.data.meshes.new(f"{fish.name} Model")
    bm.to_mesh(out)
    bm.free()
    for m in materials:
        out.materials.append(m)
    return out


def _school_material():
    """A material coloured per instance by ``lf_random`` (Attribute node, Instancer)."""
    mat = bpy.data.materials.get(MATERIAL)
    if mat is not None:
        return mat
    mat = bpy.data.materials.new(MATERIAL)
    if bpy.app.version < (5, 0, 0):  # 5.0: always node-based (use_nodes deprecated)
        mat.use_nodes = True
    nt = mat.node_tree
    bsdf = next(n for n in nt.nodes if n.type == "BSDF_PRINCIPLED")
    attr = nt.nodes.new("ShaderNodeAttribute")
    attr.attribute_type, attr.attribute_name = "INSTANCER", RANDOM_ATTR
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color = (0.05, 0.25, 0.8, 1.0)
    ramp.color_ramp.elements[1].color = (0.9, 0.55, 0.1, 1.0)
    nt.links.new(attr.outputs["Fac"], ramp.inputs["Fac"])
    nt.links.new(ramp.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def posed_copies(name: str, model, poses: int, amplitude: float):
    """A collection (not in the scene) of ``poses`` objects: the model bent at tail
    phases 2 pi k / poses (``core.crowd.bend``), named so they sort in phase order."""
    coll = bpy.data.collections.new(f"{name} Poses")
    co = np.empty(3 * len(model.vertices))
    model.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    extent = (float(co[:, 0].min()), float(co[:, 0].max())) if len(co) else None
    if not any(m is not None for m in model.materials):
        model.materials.clear()
        model.materials.append(_school_material())
    for k, phase in enumerate(crowd.pose_phases(poses)):
        me = model.copy()
        me.name = f"{name} Pose {k:02d}"
        me.vertices.foreach_set("co", crowd.bend(co, float(phase), amplitude,
                                                 extent=extent).ravel())
        me.update()
        coll.objects.link(bpy.data.objects.new(me.name, me))
    return coll


# --- the node tree -------------------------------------------------------------------

def _available(sockets, name: str):
    """The socket called ``name`` that is shown (nodes keep hidden ones per type)."""
    found = [s for s in sockets if s.name == name and getattr(s, "enabled", True)]
    if not found:
        raise KeyError(name)
    return found[0]


class _Tree:
    """A small node-building helper (sockets found by name, shown ones only)."""

    def __init__(self, name: str):
        self.tree = bpy.data.node_groups.new(name, "GeometryNodeTree")
        self.x = 0

    def node(self, idname: str, **props):
        n = self.tree.nodes.new(idname)
        for k, v in props.items():
            setattr(n, k, v)
        n.location = (self.x, 0)
        self.x += 180
        return n

    def link(self, out, node, name_or_index, value=None):
        sock = node.inputs[name_or_index] if isinstance(name_or_index, int) else \
            _available(node.inputs, name_or_index)
        if out is None:
            sock.default_value = value
        else:
            self.tree.links.new(out, sock)

    def math(self, op: str, a, b=None, c=None):
        n = self.node("ShaderNodeMath", operation=op)
        for k, v in enumerate((a, b, c)):
            if v is not None:
                self.link(None if isinstance(v, (int, float)) else v, n, k,
                          float(v) if isinstance(v, (int, float)) else None)
        return n.outputs[0]

    def sample(self, geometry, value, index, data_type: str):
        n = self.node("GeometryNodeSampleIndex", data_type=data_type, domain="POINT")
        self.link(geometry, n, "Geometry")
        self.link(value, n, "Value")
        self.link(index, n, "Index")
        return _available(n.outputs, "Value")

    def mix(self, a, b, factor, data_type: str):
        n = self.node("ShaderNodeMix", data_type=data_type)
        self.link(factor, n, "Factor")
        self.link(a, n, "A")
        self.link(b, n, "B")
        return _available(n.outputs, "Result")

    def attribute(self, name: str, data_type: str):
        n = self.node("GeometryNodeInputNamedAttribute", data_type=data_type)
        self.link(None, n, "Name", name)
        return _available(n.outputs, "Attribute")

    def store(self, geometry, name: str, value, data_type: str):
        n = self.node("GeometryNodeStoreNamedAttribute", data_type=data_type,
                      domain="INSTANCE")
        self.link(geometry, n, "Geometry")
        self.link(None, n, "Name", name)
        self.link(value, n, "Value")
        return n.outputs[0]


def school_tree(name: str, count: int, frames: int, frame_start: float, fps: float,
                poses, n_poses: int, step: int = 1):
    """The school's node tree: ``count`` points posed from the cache (``frames`` poses,
    one every ``step`` scene frames) at the scene frame, each an instance of the posed
    copy nearest its tail phase."""
    t = _Tree(name)
    tree = t.tree
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    cache = t.node("NodeGroupInput").outputs[0]
    frame = _available(t.node("GeometryNodeInputSceneTime").outputs, "Frame")
    index = t.node("GeometryNodeInputIndex").outputs[0]
    f = t.math("MINIMUM", t.math("MAXIMUM", t.math(
        "DIVIDE", t.math("SUBTRACT", frame, frame_start), float(step)), 0.0),
        float(frames - 1))
    f0 = t.math("FLOOR", f)
    f1 = t.math("MINIMUM", t.math("ADD", f0, 1.0), float(frames - 1))
    frac = t.math("SUBTRACT", f, f0)
    i0 = t.math("ADD", t.math("MULTIPLY", t.math("ADD", f0, 1.0), float(count)), index)
    i1 = t.math("ADD", t.math("MULTIPLY", t.math("ADD", f1, 1.0), float(count)), index)
    pos_field = t.node("GeometryNodeInputPosition").outputs[0]
    p0 = t.sample(cache, pos_field, i0, "FLOAT_VECTOR")
    p1 = t.sample(cache, pos_field, i1, "FLOAT_VECTOR")
    euler = t.attribute(EULER_ATTR, "FLOAT_VECTOR")
    rot = t.mix(t.sample(cache, euler, i0, "FLOAT_VECTOR"),
                t.sample(cache, euler, i1, "FLOAT_VECTOR"), frac, "VECTOR")
    phase = t.attribute(PHASE_ATTR, "FLOAT")
    ph = t.mix(t.sample(cache, phase, i0, "FLOAT"), t.sample(cache, phase, i1, "FLOAT"),
               frac, "FLOAT")
    pick = t.math("WRAP", t.math("FLOOR", t.math("MULTIPLY_ADD", ph,
                                                 n_poses / (2 * math.pi), 0.5)),
                  float(n_poses), 0.0)
    const = t.node("ShaderNodeSeparateXYZ")
    t.link(t.sample(cache, pos_field, index, "FLOAT_VECTOR"), const, "Vector")
    points = t.node("GeometryNodePoints")
    t.link(None, points, "Count", int(count))
    t.link(t.mix(p0, p1, frac, "VECTOR"), points, "Position")
    info = t.node("GeometryNodeCollectionInfo", transform_space="ORIGINAL")
    t.link(None, info, "Collection", poses)
    t.link(None, info, "Separate Children", True)
    t.link(None, info, "Reset Children", True)
    inst = t.node("GeometryNodeInstanceOnPoints")
    t.link(points.outputs[0], inst, "Points")
    t.link(info.outputs[0], inst, "Instance")
    t.link(None, inst, "Pick Instance", True)
    t.link(pick, inst, "Instance Index")
    t.link(rot, inst, "Rotation")
    t.link(const.outputs["X"], inst, "Scale")
    vel = t.node("ShaderNodeVectorMath", operation="SUBTRACT")
    t.link(p1, vel, 0)
    t.link(p0, vel, 1)
    vel_s = t.node("ShaderNodeVectorMath", operation="SCALE")
    t.link(vel.outputs[0], vel_s, 0)
    t.link(None, vel_s, "Scale", float(fps) / step)
    geo = t.store(inst.outputs[0], RANDOM_ATTR, const.outputs["Y"], "FLOAT")
    geo = t.store(geo, "velocity", vel_s.outputs[0], "FLOAT_VECTOR")
    out = t.node("NodeGroupOutput")
    tree.links.new(geo, out.inputs[0])
    return tree


# --- writing and clearing schools ----------------------------------------------------

def _group_key(obj, kids: dict):
    """Fish drawn by the same model share a school (linked duplicates: Add School)."""
    if obj.type == "EMPTY":
        return ("EMPTY",)
    parts = tuple(sorted(p.data.name for p in _parts(obj, kids) if p is not obj))
    return (obj.type, obj.data.name, parts)


def groups(jobs, indices) -> list[list[int]]:
    """The instanced fish (job indices) by model, each group in job order."""
    out: dict = {}
    kids = family()
    for i in indices:
        out.setdefault(_group_key(jobs[i].obj, kids), []).append(i)
    return list(out.values())


def _hide_state(obj) -> list:
    return [bool(obj.hide_render), bool(obj.hide_viewport)]


def _drawn(fish, kids: dict) -> list:
    """The fish and its children: what the school replaces on screen."""
    return [fish, *descendants(fish, kids)]


def schools(objects) -> list:
    """The instanced school objects among ``objects``."""
    return [o for o in objects if RECORD in o.keys()]


def _record(obj) -> dict:
    try:
        return json.loads(obj[RECORD])
    except (ValueError, TypeError):
        return {}


class SchoolWriter:
    """Builds the instanced schools of a bake, all or nothing.

    ``build`` makes every school object (new datablocks only, nothing else changes),
    ``commit`` replaces the previous schools of these fish and hides the fish the
    schools now draw, ``rollback`` removes what ``build`` made.
    """

    def __init__(self, plan, res, indices):
        self.plan, self.res, self.indices = plan, res, list(indices)
        self.made: list = []  # (object, record)

    def build(self) -> None:
        p = self.plan
        frames = len(crowd.cached_frames(len(p.frames), p.cache_step))
        for group in groups(p.jobs, self.indices):
            tmpl = p.jobs[group[0]]
            model = model_mesh(tmpl.obj, tmpl, p.unit_scale)
            try:
                co = np.empty(3 * len(model.vertices))
                model.vertices.foreach_get("co", co)
                length = float(np.ptp(co[0::3])) if len(co) else 0.0
                amp = TAIL_SWING * length * math.sin(math.radians(
                    tmpl.params.fin.fin_max_angle))
                parts = crowd.chunks(len(group), frames)
                for k, part in enumerate(parts):
                    name = f"{tmpl.obj.name} School" + (f".part{k + 1}" if len(parts) > 1
                                                        else "")
                    self._school(name, [group[c] for c in part], model, amp)
            finally:
                bpy.data.meshes.remove(model)

    def _school(self, name: str, idx: list, model, amplitude: float) -> None:
        p, res = self.plan, self.res
        tmpl = p.jobs[idx[0]]
        ix = np.array(idx)
        ref = tmpl.params.fin.body_length
        seeds = np.array([p.jobs[i].seed for i in idx])
        keep = crowd.cached_frames(len(p.frames), p.cache_step)[:, None]
        cache = crowd.pack(res.position[keep, ix] / p.unit_scale, res.quaternion[keep, ix],
                           res.fin_phase[keep, ix], res.body_length[ix] / ref,
                           crowd.fish_random(seeds, p.seed))
        me = bpy.data.meshes.new(f"{name} Cache")
        obj = bpy.data.objects.new(name, me)
        record = {"name": name, "fish": [p.jobs[i].obj.name for i in idx],
                  "frames": [int(p.frames[0]), int(p.frames[-1])], "hidden": {}}
        self.made.append((obj, record))  # removed by rollback from here on
        poses = posed_copies(name, model, p.poses, amplitude)
        record["poses"] = poses.name
        obj[RECORD] = json.dumps(record)
        me.vertices.add(cache.points)
        me.vertices.foreach_set("co", cache.position.ravel())
        me.attributes.new(EULER_ATTR, "FLOAT_VECTOR", "POINT").data.foreach_set(
            "vector", cache.euler.ravel())
        me.attributes.new(PHASE_ATTR, "FLOAT", "POINT").data.foreach_set("value", cache.phase)
        tree = school_tree(f"{name} Nodes", cache.count, cache.frames, float(p.frames[0]),
                           p.fps, poses, p.poses, p.cache_step)
        record["tree"] = tree.name
        obj[RECORD] = json.dumps(record)
        obj.modifiers.new("LifeFish School", "NODES").node_group = tree
        inside = [p.scene.collection, *p.scene.collection.children_recursive]
        colls = [c for c in tmpl.obj.users_collection if c in inside] or [p.scene.collection]
        colls[0].objects.link(obj)

    def commit(self) -> None:
        """Replace the earlier schools of these fish; hide the fish the schools draw."""
        names = {n for _obj, rec in self.made for n in rec["fish"]}
        old = [o for o in schools(bpy.data.objects) if o not in [m for m, _ in self.made]
               and names & set(_record(o).get("fish", []))]
        before = {}
        for o in old:
            before.update(_record(o).get("hidden", {}))
        kids = family()
        by_name = {j.obj.name: j.obj for j in self.plan.jobs}
        hide = {}
        for obj, rec in self.made:
            for name in rec["fish"]:
                fish = by_name.get(name)
                for d in _drawn(fish, kids) if fish is not None else ():
                    rec["hidden"][d.name] = before.get(d.name, _hide_state(d))
                    hide[d.name] = (True, True)
            obj[RECORD] = json.dumps(rec)
        set_hidden(hide)
        hidden = {d for _, r in self.made for d in r["hidden"]}
        for o in old:
            _remove(o, restore=[n for n in _record(o).get("hidden", {}) if n not in hidden])
        for obj, rec in self.made:  # the replaced schools' names are free now
            _rename(obj, rec)
        self.made = []

    def rollback(self) -> None:
        for obj, _rec in reversed(self.made):
            _remove(obj, restore=())
        self.made = []


def set_hidden(states: dict) -> None:
    """Object name -> (hide_render, hide_viewport), for thousands at once: one
    ``foreach_set`` over the file's objects (setting them one by one rebuilds the
    dependency graph each time: quadratic), then one plain set so that Blender sees
    the change."""
    if not states:
        return
    objs = bpy.data.objects
    names = [o.name for o in objs]
    for prop, k in (("hide_render", 0), ("hide_viewport", 1)):
        flags = np.zeros(len(objs), bool)
        objs.foreach_get(prop, flags)
        for i, n in enumerate(names):
            if n in states:
                flags[i] = states[n][k]
        objs.foreach_set(prop, flags)
    last = objs.get(next(iter(states)))
    if last is not None:  # a real set tags the relations and redraws
        value = last.hide_viewport
        last.hide_viewport = not value
        last.hide_viewport = value


def _rename(obj, rec: dict) -> None:
    """Give a school and what its bake made their intended names (a re-bake builds the
    new school beside the old one, so Blender numbered them)."""
    name = rec["name"]
    tree = bpy.data.node_groups.get(rec["tree"])
    poses = bpy.data.collections.get(rec["poses"])
    obj.name = name
    obj.data.name = f"{name} Cache"
    tree.name = f"{name} Nodes"
    for k, o in enumerate(sorted(poses.objects, key=lambda o: o.name)):
        o.name = o.data.name = f"{name} Pose {k:02d}"
    poses.name = f"{name} Poses"
    rec["tree"], rec["poses"] = tree.name, poses.name
    obj[RECORD] = json.dumps(rec)


def _remove(obj, restore) -> None:
    """Delete a school object and what its bake made; un-hide the ``restore`` objects."""
    rec = _record(obj)
    set_hidden({name: rec["hidden"][name] for name in restore})
    me = obj.data
    tree = bpy.data.node_groups.get(rec.get("tree", ""))
    poses = bpy.data.collections.get(rec.get("poses", ""))
    bpy.data.objects.remove(obj)
    if me is not None and me.users == 0:
        bpy.data.meshes.remove(me)
    if tree is not None and tree.users == 0:
        bpy.data.node_groups.remove(tree)
    if poses is not None:
        for o in list(poses.objects):
            pm = o.data
            bpy.data.objects.remove(o)
            if pm.users == 0:
                bpy.data.meshes.remove(pm)
        if poses.users == 0:
            bpy.data.collections.remove(poses)


def write(plan, res, indices) -> list:
    """Build and commit the schools of the instanced fish (job ``indices``)."""
    w = SchoolWriter(plan, res, indices)
    try:
        w.build()
    except BaseException:
        w.rollback()
        raise
    made = [o for o, _ in w.made]
    w.commit()
    return made


def clear(objects) -> list[str]:
    """Remove the schools among ``objects`` and show the fish they drew again."""
    out = []
    for o in schools(objects):
        out.append(o.name)
        _remove(o, restore=list(_record(o).get("hidden", {})))
    return out

