"""Bake the school: collect fish, simulate once, map, write keys all or nothing.

Everything is computed and checked before the scene is touched; a failure (or a
cancel) while writing puts every F-curve, rotation mode and setting back as it was.

Stages: ``plan`` (main thread: reads the scene, samples moving objects, builds the
obstacle distance grid), ``simulate_plan`` and ``map_channels`` (pure numpy, safe in a
worker thread), ``Writer`` (main thread, in chunks, all or nothing). ``bake`` runs them
in a row; ``BakeJob`` runs them for the modal operator, the simulation in a thread.
"""

from __future__ import annotations

import json
import math
import re
import threading
import time
from dataclasses import dataclass, field

import bpy
import numpy as np
from mathutils import Euler, Matrix, Quaternion, Vector

from ..core import mapping
from ..core.params import FishParams, ParamError
from . import keys
from .props import params_to_dict

FISH_TYPES = {"ARMATURE", "MESH", "EMPTY"}
FIN_WORDS = ("caudal", "tail", "fin")
NOT_CAUDAL = ("pectoral", "dorsal", "anal", "pelvic", "ventral", "adipose")
SPINE_WORD, HEAD_WORD, PECTORAL_WORD = "spine", "head", "pectoral"
MAX_SDF_CELLS = 200_000
SDF_SPACING = 0.01  # m, obstacle distance grid spacing before the cell cap
LOC, ROT = "location", "rotation_quaternion"
OBJECT_CHANNELS = [(LOC, i) for i in range(3)] + [(ROT, i) for i in range(4)]


class BakeError(Exception):
    """A problem the user can fix; the message says what is wrong and how to fix it."""


@dataclass
class FishJob:
    """One fish to bake, with everything resolved before simulating."""

    obj: object
    params: FishParams
    seed: int
    forward: str
    up: str
    fin_bone: str | None = None
    fin_index: int = -1
    fin_sign: float = 1.0
    parent_space: np.ndarray | None = None  # (4,4) or (T,4,4), Blender units
    start_matrix: np.ndarray = field(default_factory=lambda: np.eye(4))
    bones: list = field(default_factory=list)  # BoneChannel: spine, head, pectoral
    delta_location: np.ndarray = field(default_factory=lambda: np.zeros(3))
    delta_quaternion: np.ndarray = field(default_factory=lambda: np.array([1.0, 0, 0, 0]))

    @property
    def fin_path(self) -> str | None:
        return None if self.fin_bone is None else fin_data_path(self.fin_bone)


@dataclass
class BoneChannel:
    """One body bone to key: ``sign * res.extra[source][:, fish(, column)]``.

    ``source`` is 'spine_angle' (with ``column`` 0..2, front to rear), 'head_angle' or
    'pectoral_angle'; ``index`` is the bone's Euler component.
    """

    bone: str
    source: str
    index: int
    sign: float
    column: int = -1

    @property
    def path(self) -> str:
        return fin_data_path(self.bone)


@dataclass
class Plan:
    """The checked inputs of one bake."""

    scene: object
    jobs: list
    frames: np.ndarray
    fps: float
    unit_scale: float
    tank: object
    food: object
    warnings: list = field(default_factory=list)
    obstacles: object = None  # SdfGrid (metres) or None
    predator: object = None  # Points or None
    goal: object = None  # Points or None
    sdf_spacing: float = 0.0  # m, the obstacle grid spacing used (0: no obstacles)
    seed: int = 0  # the scene seed
    dt: float = 1.0 / 60.0  # the simulation step (s)


def fin_data_path(bone: str) -> str:
    return f'pose.bones["{bpy.utils.escape_identifier(bone)}"].rotation_euler'


def kind(obj) -> str:
    """'a camera', 'a light', ... for messages."""
    t = obj.type.lower().replace("_", " ")
    return f"an {t}" if t[0] in "aeiou" else f"a {t}"


# --- collecting and checking ---------------------------------------------------------

def collect(scene, selected=None) -> tuple[list, list[str]]:
    """The fish to bake: enabled fish of the scene, or of ``selected`` when given."""
    warnings: list[str] = []
    pool = list(scene.objects) if selected is None else list(selected)
    fish = [o for o in pool if o.lifefish.enabled]
    others = [] if selected is None else [o for o in pool if not o.lifefish.enabled]
    tank = scene.lifefish.tank
    for o in others:
        parent_is_fish = o.parent is not None and o.parent.lifefish.enabled
        if o.type not in FISH_TYPES:
            warnings.append(f"'{o.name}' is {kind(o)}, not a fish: ignored")
        elif not parent_is_fish and o != tank:
            warnings.append(f"'{o.name}' is not a LifeFish fish (tick Fish in the "
                            "LifeFish panel to make it one): ignored")
    if not fish:
        where = "selected" if selected is not None else "enabled"
        hint = (" ".join(warnings) + " ") if warnings else ""
        raise BakeError(f"Nothing to bake: no {where} fish. {hint}Make a fish by "
                        "selecting an armature or mesh and ticking Fish in the LifeFish "
                        "panel, or use Add School.")
    for o in fish:
        if o.type not in FISH_TYPES:
            raise BakeError(f"'{o.name}' is {kind(o)} and cannot be a fish: untick Fish "
                            "on it (fish are armatures, meshes or empties)")
        if o.library is not None or (o.override_library is not None
                                     and o.override_library.is_system_override):
            lib = o.library.filepath if o.library else o.override_library.reference.name
            raise BakeError(f"Fish '{o.name}' is linked from '{lib}' and read-only: make "
                            "it local or an editable library override (Object > Library "
                            "Override > Make) to bake it")
        if o.name not in scene.objects:
            raise BakeError(f"Fish '{o.name}' is not in scene '{scene.name}'")
    names = {o.name for o in fish}
    for o in fish:
        p = o.parent
        while p is not None:
            if p.name in names:
                raise BakeError(f"Fish '{o.name}' is parented to fish '{p.name}', which "
                                "is baked too: unparent it (Alt+P, Keep Transform)")
            p = p.parent
    actions: dict = {}
    for o in fish:
        act = o.animation_data.action if o.animation_data else None
        if act is not None:
            if act.name in actions:
                raise BakeError(f"Fish '{o.name}' and '{actions[act.name]}' share the "
                                f"action '{act.name}': make it single-user (Object > "
                                "Relations > Make Single User > Object Animation)")
            actions[act.name] = o.name
    return sorted(fish, key=lambda o: o.name), warnings


def looks_like_fin(name: str) -> int:
    """Score of a bone name as the caudal fin (0: not at all)."""
    n = name.lower()
    if any(w in n for w in NOT_CAUDAL):
        return 0
    for score, word in zip((3, 2, 1), FIN_WORDS):
        if word in n:
            return score
    return 0


def find_fin_bone(obj) -> str:
    """The caudal-fin bone of an armature fish: the chosen one, or found by name."""
    bones = obj.data.bones
    chosen = obj.lifefish.fin_bone
    if chosen:
        if chosen not in bones:
            raise BakeError(f"Fin bone '{chosen}' is not in armature '{obj.name}' (bones: "
                            f"{', '.join(b.name for b in bones) or 'none'}): choose one "
                            "in LifeFish > Fish > Fin Bone")
        return chosen
    scored = [(looks_like_fin(b.name), len(b.parent_recursive), b.name) for b in bones]
    scored = [s for s in scored if s[0] > 0]
    if not scored:
        raise BakeError(f"Armature '{obj.name}' has no bone that looks like a caudal fin "
                        f"(bones: {', '.join(b.name for b in bones) or 'none'}): choose "
                        "the fin bone in LifeFish > Fish > Fin Bone, or rename it to "
                        "contain 'caudal' or 'tail'")
    return max(scored)[2]


def fish_params(obj) -> FishParams:
    try:
        return FishParams.from_dict({"name": obj.lifefish.preset or obj.name,
                                     **params_to_dict(obj.lifefish.params)})
    except ParamError as e:
        raise BakeError(f"Fish '{obj.name}': {e}") from None


def unit_scale(scene) -> float:
    s = scene.unit_settings.scale_length
    if not (math.isfinite(s) and s > 0):
        raise BakeError(f"Scene unit scale {s:g} is not usable: set Scene > Units > Unit "
                        "Scale to a positive number")
    return float(s)


def frame_range(scene) -> tuple[int, int]:
    st = scene.lifefish
    start, end = ((st.frame_start, st.frame_end) if st.use_frame_range
                  else (scene.frame_start, scene.frame_end))
    if end < start:
        where = "LifeFish > Scene > Custom Range" if st.use_frame_range else \
            "the scene's frame range (Output properties)"
        raise BakeError(f"Frame range {start}-{end} ends before it starts: fix {where}")
    return start, end


def scene_fps(scene) -> float:
    r = scene.render
    if r.fps <= 0 or not (r.fps_base > 0 and math.isfinite(r.fps_base)):
        raise BakeError(f"Frame rate {r.fps}/{r.fps_base:g} is not usable: set a positive "
                        "frame rate in Output properties")
    return r.fps / r.fps_base


def tank_of(scene, us: float):
    from ..core.simulate import Tank

    tank = scene.lifefish.tank
    if tank is None:
        raise BakeError("No tank: choose the tank object in LifeFish > Scene > Tank "
                        "(a box-shaped mesh around the water)")
    if tank.name not in scene.objects:
        raise BakeError(f"Tank '{tank.name}' is not in scene '{scene.name}' (deleted?): "
                        "choose the tank again in LifeFish > Scene > Tank")
    if tank.type != "MESH":
        raise BakeError(f"Tank '{tank.name}' is {kind(tank)}, not a mesh: choose a "
                        "box-shaped mesh in LifeFish > Scene > Tank")
    n = len(tank.data.vertices)
    if n == 0:
        raise BakeError(f"Tank '{tank.name}' has no vertices: give it a box mesh")
    co = np.empty(n * 3)
    tank.data.vertices.foreach_get("co", co)
    co = co.reshape(n, 3)
    try:
        return Tank.from_box(mapping.to_metres(np.array(tank.matrix_world), us),
                             co.min(axis=0), co.max(axis=0))
    except ParamError as e:
        raise BakeError(f"Tank '{tank.name}': {e}") from None


def is_animated(obj) -> bool:
    """Whether the object's world matrix may change over time."""
    while obj is not None:
        ad = obj.animation_data
        if ad is not None and (ad.action is not None or len(ad.drivers)
                               or len(ad.nla_tracks)):
            return True
        if len(obj.constraints):
            return True
        obj = obj.parent
    return False


def parent_space(obj) -> np.ndarray | None:
    if obj.parent is None:
        return None
    return np.array(obj.parent.matrix_world) @ np.array(obj.matrix_parent_inverse)


def rest_basis(obj) -> np.ndarray:
    """The fish's own transform before any bake (its current one if never baked)."""
    lf = obj.lifefish
    if not lf.baked:
        return np.array(obj.matrix_basis)
    mode = lf.prev_rotation_mode or "QUATERNION"
    if mode == "QUATERNION":
        rot = Quaternion(lf.rest_quaternion)
    elif mode == "AXIS_ANGLE":
        a = lf.rest_axis_angle
        rot = Quaternion(Vector(a[1:]), a[0])
    else:
        rot = Euler(lf.rest_euler, mode)
    loc = Vector(lf.rest_location) + obj.delta_location
    m = Matrix.LocRotScale(loc, rot.to_matrix(), Vector(obj.scale))
    return np.array(m)


def _fin_for(obj, job: FishJob) -> None:
    name = find_fin_bone(obj)
    axis = obj.lifefish.fin_axis
    if axis == "AUTO":
        bone = obj.data.bones[name]
        job.fin_index, job.fin_sign = mapping.fin_axis(np.array(bone.matrix_local),
                                                       job.forward, job.up)
    else:
        job.fin_index = "XYZ".index(axis[-1])
        job.fin_sign = -1.0 if axis.startswith("NEG") else 1.0
    job.fin_bone = name


def bone_side(name: str) -> int:
    """+1 for a left bone (.L, _L, -L, Left), -1 for a right one, 0 when neither."""
    n = name.lower()
    if re.search(r"[._\- ]l$", n) or "left" in n:
        return 1
    if re.search(r"[._\- ]r$", n) or "right" in n:
        return -1
    return 0


def body_bones(obj, job: FishJob) -> list[BoneChannel]:
    """The spine, head and pectoral bones this fish's Body parameters move.

    Spine: bones named like 'spine' (not the fin), front to rear by rest position
    along the model's forward axis, at most 3 (spread over the rig's chain when it has
    more); they swing about the fin's axis rule. Head: the frontmost 'head' bone, a yaw
    about its up-aligned axis. Pectoral: 'pectoral' bones with a side, spread outward.
    """
    body = job.params.body
    bones = obj.data.bones
    fwd = mapping.axis_vector(job.forward)
    taken = {job.fin_bone}
    out: list[BoneChannel] = []

    def front(b):
        return -float(np.asarray(b.head_local) @ fwd)

    if body.spine_amplitude > 0 or body.turn_bend > 0:
        spine = sorted((b for b in bones if SPINE_WORD in b.name.lower()
                        and b.name not in taken), key=lambda b: (front(b), b.name))
        if len(spine) > 3:
            spine = [spine[i] for i in np.round(np.linspace(0, len(spine) - 1, 3)).astype(int)]
        cols = mapping.spine_columns(len(spine))
        for b, col in zip(spine, cols):
            index, sign = mapping.fin_axis(np.array(b.matrix_local), job.forward, job.up)
            out.append(BoneChannel(b.name, "spine_angle", index, sign, col))
            taken.add(b.name)
    if body.spine_amplitude > 0 and body.head_yaw > 0:
        heads = sorted((b for b in bones if HEAD_WORD in b.name.lower()
                        and b.name not in taken), key=lambda b: (front(b), b.name))
        if heads:
            b = heads[0]
            index, sign = mapping.yaw_axis(np.array(b.matrix_local), job.forward, job.up)
            out.append(BoneChannel(b.name, "head_angle", index, sign))
            taken.add(b.name)
    if body.pectoral_amplitude > 0:
        for b in sorted(bones, key=lambda b: b.name):
            side = bone_side(b.name)
            if PECTORAL_WORD in b.name.lower() and side and b.name not in taken:
                index, sign = mapping.pectoral_axis(np.array(b.matrix_local), job.forward,
                                                    job.up, side)
                out.append(BoneChannel(b.name, "pectoral_angle", index, sign))
                taken.add(b.name)
    return out


def _sample_frames(scene, frames, objs) -> list[np.ndarray]:
    """World matrices (T, 4, 4) of objs at each frame (one frame sweep, restored)."""
    out = [np.empty((len(frames), 4, 4)) for _ in objs]
    old = (scene.frame_current, scene.frame_subframe)
    try:
        for t, f in enumerate(frames):
            scene.frame_set(int(f))
            for k, o in enumerate(objs):
                out[k][t] = np.array(o.matrix_world)
    finally:
        scene.frame_set(old[0], subframe=old[1])
    return out


def plan(scene, objects) -> Plan:
    """Check the scene and the fish; resolve everything the simulation needs."""
    from ..core.simulate import Food

    us = unit_scale(scene)
    start, end = frame_range(scene)
    fps = scene_fps(scene)
    tank = tank_of(scene, us)
    frames = np.arange(start, end + 1, dtype=np.float64)
    jobs: list[FishJob] = []
    warnings: list[str] = []
    for obj in objects:
        lf = obj.lifefish
        if lf.forward_axis[-1] == lf.up_axis[-1]:
            raise BakeError(f"Fish '{obj.name}': forward ({lf.forward_axis}) and up "
                            f"({lf.up_axis}) must be different axes: fix them in "
                            "LifeFish > Fish")
        job = FishJob(obj, fish_params(obj), int(lf.seed), lf.forward_axis, lf.up_axis)
        if obj.type == "ARMATURE":
            _fin_for(obj, job)
            job.bones = body_bones(obj, job)
        else:
            mod = next((m for m in getattr(obj, "modifiers", ())
                        if m.type == "ARMATURE" and m.object is not None), None)
            hint = (f" it is deformed by armature '{mod.object.name}': make that the fish "
                    "to swing the fin" if mod else "")
            warnings.append(f"'{obj.name}' has no armature: baked location and rotation "
                            f"only, no fin.{hint}")
        if len(obj.constraints):
            warnings.append(f"'{obj.name}' has constraints: they act on top of the baked "
                            "motion")
        if any(abs(x) > 1e-9 for x in obj.delta_rotation_euler) or any(
                abs(x - 1) > 1e-9 for x in obj.delta_scale):
            warnings.append(f"'{obj.name}' has delta transforms: delta location and "
                            "quaternion are compensated, others are not")
        job.delta_location = np.array(obj.delta_location)
        job.delta_quaternion = np.array(obj.delta_rotation_quaternion)
        jobs.append(job)

    # One frame sweep for whatever moves on its own: animated parents, food, predator
    # and goal. Nothing moves: no sweep at all (the plan is then O(fish), not O(frames)).
    st = scene.lifefish
    food_objs = []
    food_coll = st.food
    if food_coll is not None:
        food_objs = [o for o in food_coll.all_objects if o.name in scene.objects]
    predator, goal = st.predator, st.goal
    for role, o in (("Predator", predator), ("Goal", goal)):
        if o is not None and o.name not in scene.objects:
            raise BakeError(f"{role} '{o.name}' is not in scene '{scene.name}' (deleted?): "
                            f"choose it again in LifeFish > Scene > {role}")
    moving_parents = [j for j in jobs if j.obj.parent is not None and is_animated(j.obj.parent)]
    movers = [o for o in food_objs if is_animated(o)]
    movers += [o for o in (predator, goal) if o is not None and is_animated(o)
               and o not in movers]
    sweep = [j.obj.parent for j in moving_parents] + movers
    sampled = _sample_frames(scene, frames, sweep) if sweep else []
    for j in jobs:
        j.parent_space = parent_space(j.obj)
    for k, j in enumerate(moving_parents):
        j.parent_space = sampled[k] @ np.array(j.obj.matrix_parent_inverse)
    tracks = {o.name: sampled[len(moving_parents) + k] for k, o in enumerate(movers)}
    times = (frames - start) / fps

    def matrices(o):  # (T, 4, 4) when it moves, else (1, 4, 4)
        m = tracks.get(o.name)
        return m if m is not None else np.array(o.matrix_world)[None]

    def points(objs):
        mats = [matrices(o)[:, :3, 3] for o in objs]
        if all(len(m) == 1 for m in mats):
            return Food(np.zeros(1), np.stack(mats, axis=1) * us)
        return Food(times, np.stack([np.broadcast_to(m, (len(frames), 3)) for m in mats],
                                    axis=1) * us)

    food = points(food_objs) if food_objs else None
    pred = points([predator]) if predator is not None else None
    goal_pts = None
    if goal is not None:
        path = curve_points(goal)
        if path is None:
            goal_pts = points([goal])
        else:  # a goal point travels along the curve over the baked frame range
            u = times / times[-1] if times[-1] > 0 else np.zeros(1)
            local = mapping.polyline_positions(path, u)
            m = np.broadcast_to(matrices(goal), (len(local), 4, 4))
            world = np.einsum("tij,tj->ti", m[:, :3, :3], local) + m[:, :3, 3]
            goal_pts = Food(times if len(times) > 1 else np.zeros(1), world[:, None] * us)
    grid, spacing = None, 0.0
    obstacle_coll = obstacle_collection(scene)
    if obstacle_coll is not None:
        view = max([j.params.senses.view_range for j in jobs] + [0.0])
        clear = max([j.params.obstacle.clearance * j.params.fin.body_length for j in jobs])
        grid = obstacle_grid(scene, obstacle_coll, tank, us, band=view + clear)
        spacing = 0.0 if grid is None else grid.spacing

    for j in jobs:
        p = j.parent_space
        p0 = np.eye(4) if p is None else (p[0] if p.ndim == 3 else p)
        j.start_matrix = p0 @ rest_basis(j.obj)
        local = tank.to_local(j.start_matrix[:3, 3] * us)
        if np.any(np.abs(local) > tank.size / 2):
            raise BakeError(f"Fish '{j.obj.name}' is outside the tank "
                            f"'{scene.lifefish.tank.name}': move it inside (or use Add "
                            "School, which places fish inside the tank)")
    return Plan(scene, jobs, frames, fps, us, tank, food, warnings, obstacles=grid,
                predator=pred, goal=goal_pts, sdf_spacing=spacing, seed=int(st.seed),
                dt=1.0 / st.sim_rate)


def obstacle_collection(scene):
    """The obstacle collection: the chosen one, else 'Obstacles' unless the user chose."""
    st = scene.lifefish
    if st.obstacles is not None or st.obstacles_chosen:
        return st.obstacles
    return bpy.data.collections.get("Obstacles")


def curve_points(obj) -> np.ndarray | None:
    """The evaluated points (local, in order) of a curve object's first spline."""
    if obj.type != "CURVE":
        return None
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    me = ev.to_mesh()
    try:
        n = len(me.vertices)
        if n == 0:
            return None
        co = np.empty(n * 3)
        me.vertices.foreach_get("co", co)
        co = co.reshape(n, 3)
        # Follow the edges from an end so that the order is the spline's.
        if len(me.edges):
            e = np.empty(2 * len(me.edges), dtype=np.int64)
            me.edges.foreach_get("vertices", e)
            order = mapping.chain_order(e.reshape(-1, 2), n)
            co = co[order]
    finally:
        ev.to_mesh_clear()
    spline = obj.data.splines[0] if len(obj.data.splines) else None
    if spline is not None and spline.use_cyclic_u and len(co) > 2:
        co = np.vstack([co, co[:1]])
    return co


def _world_mesh(obj, dg):
    """World-space vertices (n, 3) and triangles (m, 3) of an evaluated object."""
    ev = obj.evaluated_get(dg)
    try:
        me = ev.to_mesh()
    except RuntimeError:
        return None
    try:
        me.calc_loop_triangles()
        n, m = len(me.vertices), len(me.loop_triangles)
        if n == 0 or m == 0:
            return None
        co = np.empty(n * 3)
        me.vertices.foreach_get("co", co)
        tri = np.empty(m * 3, dtype=np.int64)
        me.loop_triangles.foreach_get("vertices", tri)
        e = np.empty(len(me.loops), dtype=np.int64)
        me.loops.foreach_get("edge_index", e)
        closed = bool(len(me.edges)) and bool(np.all(
            np.bincount(e, minlength=len(me.edges)) == 2))
    finally:
        ev.to_mesh_clear()
    mw = np.array(ev.matrix_world)
    co = co.reshape(n, 3) @ mw[:3, :3].T + mw[:3, 3]
    return co, tri.reshape(m, 3), closed


def obstacle_grid(scene, coll, tank, us: float, band: float):
    """A signed-distance grid (metres) of the collection's meshes over the tank.

    Distances come from a BVH tree of every obstacle (evaluated, world space), capped
    at ``band`` (m; beyond it a fish sees no obstacle); the sign from ray parity along
    the grid's x lines, per closed mesh (open meshes are thin: unsigned distance).
    """
    from mathutils import Vector
    from mathutils.bvhtree import BVHTree

    from ..core import sdf
    from ..core.simulate import SdfGrid

    dg = bpy.context.evaluated_depsgraph_get()
    meshes = [m for m in (_world_mesh(o, dg) for o in coll.all_objects
                          if o.name in scene.objects and o.type in
                          {"MESH", "CURVE", "SURFACE", "META", "FONT"}) if m is not None]
    if not meshes:
        return None
    corners = np.array([[x, y, z] for x in (-.5, .5) for y in (-.5, .5) for z in (-.5, .5)])
    world = corners * tank.size @ tank.matrix[:3, :3].T + tank.matrix[:3, 3]  # metres
    origin, spacing, shape = sdf.grid_layout(world.min(0) / us, world.max(0) / us,
                                             SDF_SPACING / us, MAX_SDF_CELLS)
    pts = sdf.grid_points(origin, spacing, shape)
    cap = band / us + 2 * spacing
    verts = np.vstack([m[0] for m in meshes])
    offs = np.cumsum([0] + [len(m[0]) for m in meshes])
    tris = np.vstack([m[1] + o for m, o in zip(meshes, offs)])
    tree = BVHTree.FromPolygons(verts.tolist(), tris.tolist())
    near = tree.find_nearest
    dist = np.array([r[3] if r[0] is not None else cap
                     for r in map(near, pts.tolist(), [cap] * len(pts))])
    inside = np.zeros(len(pts), dtype=bool)
    ys, zs = sdf.line_coords(origin, spacing, shape)
    xs = origin[0] + spacing * np.arange(shape[0])
    jitter = spacing * np.array([1.234567e-4, 7.654321e-5])
    length = (shape[0] + 2) * spacing
    ray = Vector((1.0, 0.0, 0.0))
    start_x = origin[0] - spacing
    for co, tri, closed in meshes:
        if not closed:
            continue
        one = BVHTree.FromPolygons(co.tolist(), tri.tolist())
        lo, hi = co.min(0), co.max(0)
        hits = []
        for y, z in zip(ys, zs):
            if not (lo[1] <= y <= hi[1] and lo[2] <= z <= hi[2]):
                hits.append(())
                continue
            x, xs_hit = start_x, []
            end_x = start_x + length
            while x < end_x and len(xs_hit) < 256:
                loc, _n, _i, _d = one.ray_cast(Vector((x, y + jitter[0], z + jitter[1])),
                                               ray, end_x - x)
                if loc is None:
                    break
                xs_hit.append(float(loc[0]))
                x = max(float(loc[0]), x) + 1e-3 * spacing  # past the hit (float32)
            hits.append(xs_hit)
        inside |= sdf.inside_from_crossings(xs, hits, shape)
    values = sdf.signed(dist, inside).reshape(shape) * us
    return SdfGrid(origin * us, spacing * us, values)


# --- simulating and mapping ----------------------------------------------------------

def _name_fish(msg: str, jobs) -> str:
    return re.sub(r"fish (\d+)\b", lambda m: f"fish '{jobs[int(m.group(1))].obj.name}'"
                  if int(m.group(1)) < len(jobs) else m.group(0), msg)


def simulate_plan(plan: Plan, progress=None):
    """One simulate() call for the whole school (pure numpy: safe in a worker thread)."""
    from ..core.simulate import SimConfig, simulate

    starts = [j.start_matrix for j in plan.jobs]
    init_pos = np.array([m[:3, 3] for m in starts]) * plan.unit_scale
    yaw, pitch = zip(*(mapping.forward_yaw_pitch(
        m[:3, :3] @ mapping.axis_vector(j.forward)) for m, j in zip(starts, plan.jobs)))
    try:
        cfg = SimConfig(tank=plan.tank, fps=plan.fps, n_frames=len(plan.frames),
                        seed=plan.seed, dt=plan.dt, food=plan.food,
                        obstacles=plan.obstacles, predator=plan.predator, goal=plan.goal)
        return simulate([j.params for j in plan.jobs], cfg,
                        fish_seeds=[j.seed for j in plan.jobs], initial_position=init_pos,
                        initial_yaw=np.array(yaw), initial_pitch=np.array(pitch),
                        progress=progress)
    except ParamError as e:
        raise BakeError(_name_fish(str(e), plan.jobs)) from None


def channels_for(job: FishJob, res, index: int, unit_scale: float) -> dict:
    """(data path, index) -> values (T,) for one fish, in its parent's space.

    Pure numpy (everything it needs from the scene is in the job).
    """
    pos = res.position[:, index] / unit_scale
    q = mapping.body_to_model(res.quaternion[:, index], job.forward, job.up)
    loc, rot = mapping.world_to_parent(pos, q, job.parent_space)
    loc = loc - job.delta_location
    dq = job.delta_quaternion
    if not np.allclose(dq, [1, 0, 0, 0]):
        rot = mapping.quat_continuous(mapping.quat_multiply(dq * [1, -1, -1, -1], rot))
    out = {(LOC, k): loc[:, k] for k in range(3)}
    out.update({(ROT, k): rot[:, k] for k in range(4)})
    if job.fin_bone is not None:
        out[(job.fin_path, job.fin_index)] = job.fin_sign * res.fin_angle[:, index]
    for b in job.bones:
        a = res.extra[b.source][:, index]
        out[(b.path, b.index)] = b.sign * (a[:, b.column] if a.ndim == 2 else a)
    return out


def map_channels(plan: Plan, res) -> list[dict]:
    """Every fish's channels (pure numpy)."""
    return [channels_for(j, res, i, plan.unit_scale) for i, j in enumerate(plan.jobs)]


# --- writing (all or nothing) --------------------------------------------------------

def baked_bones(obj) -> list[dict]:
    """Records of the body bones (spine, head, pectoral) a previous bake keyed.

    Each is {'bone', 'index', 'mode', 'euler', 'quaternion', 'axis_angle'}: the channel
    and the bone's own pose before the first bake. Files baked before body bones
    existed have none.
    """
    text = obj.lifefish.baked_bones
    if not text:
        return []
    try:
        return list(json.loads(text))
    except ValueError:
        return []


def owned_channels(obj) -> list[tuple[str, int]]:
    """The channels a previous bake of this object wrote."""
    lf = obj.lifefish
    if not lf.baked:
        return []
    out = list(OBJECT_CHANNELS)
    if lf.baked_fin_bone and lf.baked_fin_index >= 0:
        out.append((fin_data_path(lf.baked_fin_bone), lf.baked_fin_index))
    out += [(fin_data_path(r["bone"]), int(r["index"])) for r in baked_bones(obj)]
    return out


_STATE_PROPS = ("baked", "baked_range", "baked_fin_bone", "baked_fin_index",
                "created_action", "prev_rotation_mode", "prev_bone_rotation_mode",
                "rest_location", "rest_quaternion", "rest_euler", "rest_axis_angle",
                "rest_bone_euler", "baked_bones")
_TRANSFORM = ("rotation_mode", "location", "rotation_quaternion", "rotation_euler",
              "rotation_axis_angle")


def _grab(owner, names) -> dict:
    out = {}
    for n in names:
        v = getattr(owner, n)
        out[n] = tuple(v) if hasattr(v, "__len__") and not isinstance(v, str) else v
    return out


def _save_state(obj, bones=()) -> dict:
    """The settings and transforms a write may change (the given pose bones only)."""
    state = {"lf": _grab(obj.lifefish, _STATE_PROPS), "obj": _grab(obj, _TRANSFORM),
             "bones": {}}
    if obj.type == "ARMATURE" and obj.pose is not None:
        for name in bones:
            pb = obj.pose.bones.get(name)
            if pb is not None:
                state["bones"][name] = _grab(pb, _TRANSFORM)
    return state


def _load_state(obj, state: dict) -> None:
    for owner, values in ((obj.lifefish, state["lf"]), (obj, state["obj"])):
        for n, v in values.items():
            setattr(owner, n, v)
    for name, values in state["bones"].items():
        pb = obj.pose.bones.get(name)
        if pb is not None:
            for n, v in values.items():
                setattr(pb, n, v)


def _bone_record(pb, index: int) -> dict:
    return {"bone": pb.name, "index": int(index), "mode": pb.rotation_mode,
            "euler": list(pb.rotation_euler), "quaternion": list(pb.rotation_quaternion),
            "axis_angle": list(pb.rotation_axis_angle)}


def _restore_record(obj, rec: dict) -> None:
    """Put a body bone back into its own rotation mode and pose."""
    pb = obj.pose.bones.get(rec["bone"]) if obj.pose else None
    if pb is None:
        return
    pb.rotation_mode = rec["mode"]
    pb.rotation_euler = rec["euler"]
    pb.rotation_quaternion = rec["quaternion"]
    pb.rotation_axis_angle = rec["axis_angle"]


def _touched_bones(obj, job: FishJob) -> set:
    lf = obj.lifefish
    names = {b.bone for b in job.bones} | {r["bone"] for r in baked_bones(obj)}
    names |= {n for n in (job.fin_bone, lf.baked_fin_bone) if n}
    return names


def _write_fish(job: FishJob, chans: dict, frames: np.ndarray) -> None:
    obj, lf = job.obj, job.obj.lifefish
    old_owned = owned_channels(obj)
    old_range = [tuple(lf.baked_range)] if lf.baked else []
    old_records = {r["bone"]: r for r in baked_bones(obj)} if lf.baked else {}
    if not lf.baked:  # remember the fish's own transform, for clear and re-bake
        lf.prev_rotation_mode = obj.rotation_mode
        lf.rest_location = obj.location
        lf.rest_quaternion = obj.rotation_quaternion
        lf.rest_euler = obj.rotation_euler
        lf.rest_axis_angle = obj.rotation_axis_angle
        lf.created_action = obj.animation_data is None or obj.animation_data.action is None
        lf.prev_bone_rotation_mode = ""
    if job.fin_bone is not None:
        pb = obj.pose.bones[job.fin_bone]
        if not (lf.baked and lf.baked_fin_bone == job.fin_bone):
            lf.prev_bone_rotation_mode = pb.rotation_mode
            lf.rest_bone_euler = pb.rotation_euler
        pb.rotation_mode = "XYZ"
    records = []
    for b in job.bones:
        pb = obj.pose.bones[b.bone]
        rec = old_records.get(b.bone)
        rec = dict(rec, index=b.index) if rec is not None else _bone_record(pb, b.index)
        records.append(rec)
        pb.rotation_mode = "XYZ"
    obj.rotation_mode = "QUATERNION"
    curves = keys.channelbag_fcurves(obj, create=True)
    for (path, index), values in chans.items():
        if path in (LOC, ROT):
            group = "Object Transforms"
        else:
            group = path.split('"')[1] if '"' in path else None
        keys.write_channel(obj, path, index, frames, values, replace_ranges=old_range,
                           group=group, curves=curves)
    for path, index in old_owned:  # a bone channel of an earlier bake no longer baked
        if (path, index) not in chans:
            keys.remove_range(obj, path, index, *old_range[0])
    if lf.baked and lf.baked_fin_bone and lf.baked_fin_bone != job.fin_bone:
        _restore_bone(obj)
    new_names = {r["bone"] for r in records}
    for name, rec in old_records.items():
        if name not in new_names and name != job.fin_bone:
            _restore_record(obj, rec)
    lf.baked = True
    lf.baked_range = (int(frames[0]), int(frames[-1]))
    lf.baked_fin_bone = job.fin_bone or ""
    lf.baked_fin_index = job.fin_index if job.fin_bone else -1
    lf.baked_bones = json.dumps(records) if records else ""


def _restore_bone(obj) -> None:
    lf = obj.lifefish
    pb = obj.pose.bones.get(lf.baked_fin_bone) if obj.pose else None
    if pb is not None and lf.prev_bone_rotation_mode:
        pb.rotation_mode = "XYZ"
        pb.rotation_euler = lf.rest_bone_euler
        pb.rotation_mode = lf.prev_bone_rotation_mode


class Writer:
    """Writes every fish's keys, a few fish at a time, all or nothing.

    ``step`` writes fish until a time budget is spent (None: all of them); ``commit``
    keeps the result, ``rollback`` puts every fish back as it was before the first step.
    """

    def __init__(self, plan: Plan, channels: list[dict]):
        self.plan, self.channels = plan, channels
        self.done: list = []
        self.next = 0
        self.closed = False

    @property
    def finished(self) -> bool:
        return self.next >= len(self.plan.jobs)

    @property
    def fraction(self) -> float:
        return self.next / max(1, len(self.plan.jobs))

    def step(self, budget: float | None = None) -> float:
        """Write more fish (at least one); returns the fraction written so far."""
        t0 = time.perf_counter()
        jobs = self.plan.jobs
        while self.next < len(jobs):
            job, chans = jobs[self.next], self.channels[self.next]
            obj = job.obj
            wanted = sorted(set(owned_channels(obj)) | set(chans))
            snap = keys.snapshot(obj, wanted)
            self.done.append((obj, snap, _save_state(obj, _touched_bones(obj, job))))
            _write_fish(job, chans, self.plan.frames)
            self.next += 1
            if budget is not None and time.perf_counter() - t0 >= budget:
                break
        return self.fraction

    def commit(self) -> None:
        for _obj, snap, _state in self.done:
            snap.discard()
        self.done, self.closed = [], True

    def rollback(self) -> None:
        for obj, snap, state in reversed(self.done):
            keys.restore(snap)
            _load_state(obj, state)
        self.done, self.closed = [], True


def write(plan: Plan, channels: list[dict], progress=None) -> None:
    """Write every fish's keys; on any error (or a progress callback returning False:
    SimCancelled) put everything back and re-raise."""
    from ..core.simulate import SimCancelled

    w = Writer(plan, channels)
    try:
        while not w.finished:
            f = w.step(0.1 if progress is not None else None)
            if progress is not None and progress(f) is False:
                raise SimCancelled("bake cancelled while writing keys")
    except BaseException:
        w.rollback()
        raise
    w.commit()


@dataclass
class BakeResult:
    """What a bake did, for the operator's report and the command line."""

    fish: list
    frames: tuple
    warnings: list
    seconds: float
    contained: list

    def message(self) -> str:
        n = len(self.fish)
        return (f"Baked {n} fish, frames {self.frames[0]}-{self.frames[1]} "
                f"in {self.seconds:.1f} s")


def _result(p: Plan, res, warnings, t0) -> BakeResult:
    contained = [int(c) for c in res.contained_count]
    warnings = warnings + p.warnings
    if any(contained):
        warnings.append("some fish touched the tank walls or obstacles and were held "
                        f"out ({sum(contained)} steps); a larger view range avoids this")
    return BakeResult([j.obj.name for j in p.jobs], (int(p.frames[0]), int(p.frames[-1])),
                      warnings, time.perf_counter() - t0, contained)


# Shares of the progress bar: planning, simulating (with mapping), writing.
PLAN_SHARE, SIM_SHARE = 0.02, 0.73


def bake(scene, objects=None, *, progress=None) -> BakeResult:
    """Bake ``objects`` (default: every enabled fish of the scene), synchronously.

    ``progress(fraction)`` is called along the way; returning False cancels (raises
    ``SimCancelled``) and leaves the scene as it was.
    """
    t0 = time.perf_counter()
    if objects is None:
        objects, warnings = collect(scene)
    else:
        objects, warnings = list(objects), []
    p = plan(scene, objects)
    if progress is not None and progress(PLAN_SHARE) is False:
        from ..core.simulate import SimCancelled
        raise SimCancelled("bake cancelled")
    sim_progress = None if progress is None else \
        (lambda f: progress(PLAN_SHARE + SIM_SHARE * f))
    res = simulate_plan(p, sim_progress)
    chans = map_channels(p, res)
    done = PLAN_SHARE + SIM_SHARE
    write(p, chans, None if progress is None else (lambda f: progress(done + (1 - done) * f)))
    return _result(p, res, warnings, t0)


class BakeJob:
    """A bake for the modal operator: plan now, simulate in a thread, write in chunks.

    The simulation is pure numpy and touches no bpy data, so it runs in a worker thread
    while the operator keeps the interface alive; ``cancel`` makes its progress callback
    return False (``SimCancelled``). Keys are written on the main thread by ``update``,
    a time budget at a time, all or nothing: a cancel while writing rolls back.
    """

    def __init__(self, scene, objects=None, warnings=()):
        self.t0 = time.perf_counter()
        if objects is None:
            objects, found = collect(scene)
            warnings = [*warnings, *found]
        self.warnings = list(warnings)
        self.plan = plan(scene, list(objects))
        self.fraction = PLAN_SHARE
        self.state = "planned"
        self.result: BakeResult | None = None
        self.error: BaseException | None = None
        self._cancel = threading.Event()
        self._res = self._chans = None
        self._writer: Writer | None = None
        self._thread: threading.Thread | None = None

    def _progress(self, f: float) -> bool:
        self.fraction = PLAN_SHARE + SIM_SHARE * f
        return not self._cancel.is_set()

    def _run(self) -> None:
        try:
            self._res = simulate_plan(self.plan, self._progress)
            self._chans = map_channels(self.plan, self._res)
        except BaseException as e:  # handed to the main thread by update()
            self.error = e

    def start(self, threaded: bool = True) -> None:
        self.state = "simulating"
        if threaded:
            self._thread = threading.Thread(target=self._run, name="LifeFish bake",
                                            daemon=True)
            self._thread.start()
        else:
            self._run()

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def wait(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def update(self, budget: float = 0.05) -> str:
        """Advance: 'simulating', 'writing', then 'done', 'cancelled' or 'failed'.

        'failed' leaves the error in ``error`` (the scene unchanged).
        """
        from ..core.simulate import SimCancelled

        if self.state in ("done", "cancelled", "failed"):
            return self.state
        if self._thread is not None and self._thread.is_alive():
            return self.state
        if self.error is not None:
            self.state = "cancelled" if isinstance(self.error, SimCancelled) else "failed"
            return self.state
        if self.cancelled:
            if self._writer is not None:
                self._writer.rollback()
            self.state = "cancelled"
            return self.state
        try:
            if self._writer is None:
                self._writer = Writer(self.plan, self._chans)
                self.state = "writing"
            f = self._writer.step(budget)
        except BaseException as e:
            self._writer.rollback()
            self.error, self.state = e, "failed"
            return self.state
        done = PLAN_SHARE + SIM_SHARE
        self.fraction = done + (1 - done) * f
        if self._writer.finished:
            self._writer.commit()
            self.result = _result(self.plan, self._res, self.warnings, self.t0)
            self.state = "done"
        return self.state

    def abort(self) -> None:
        """Stop now and leave the scene as it was (the operator being torn down)."""
        self.cancel()
        self.wait()
        if self._writer is not None and not self._writer.closed:
            self._writer.rollback()
        self.state = "cancelled"


def clear(objects) -> list[str]:
    """Remove exactly the keys the bake wrote and restore each fish's own transform."""
    cleared = []
    for obj in objects:
        lf = obj.lifefish
        if not lf.baked or obj.library is not None:
            continue
        lo, hi = lf.baked_range
        for path, index in owned_channels(obj):
            keys.remove_range(obj, path, index, lo, hi)
        if lf.baked_fin_bone:
            _restore_bone(obj)
        for rec in baked_bones(obj):
            _restore_record(obj, rec)
        obj.rotation_mode = "QUATERNION"
        obj.location = lf.rest_location
        obj.rotation_quaternion = lf.rest_quaternion
        obj.rotation_euler = lf.rest_euler
        obj.rotation_axis_angle = lf.rest_axis_angle
        obj.rotation_mode = lf.prev_rotation_mode or "QUATERNION"
        if obj.rotation_mode != "QUATERNION":  # the mode change converted the values
            obj.rotation_euler = lf.rest_euler
            obj.rotation_axis_angle = lf.rest_axis_angle
        ad = obj.animation_data
        if lf.created_action and ad is not None and ad.action is not None \
                and keys.action_is_empty(obj):
            action = ad.action
            ad.action = None
            if action.users == 0:
                bpy.data.actions.remove(action)
            if not len(ad.drivers) and not len(ad.nla_tracks):
                obj.animation_data_clear()
        lf.baked = False
        lf.baked_fin_bone = ""
        lf.baked_fin_index = -1
        lf.baked_bones = ""
        lf.created_action = False
        cleared.append(obj.name)
    return cleared
