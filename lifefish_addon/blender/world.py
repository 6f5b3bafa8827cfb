"""The scene side of the simulation inputs: units, frames, tank, moving objects and
the obstacle distance grid."""

from __future__ import annotations

import hashlib
import math

import bpy
import numpy as np
from mathutils import Euler, Matrix, Quaternion, Vector

from ..core import mapping, sdf
from ..core.params import ParamError
from ..core.simulate import SdfGrid, Tank
from .errors import BakeError
from .fish import kind

MAX_SDF_CELLS = 200_000
SDF_SPACING = 0.01  # m, obstacle distance grid spacing before the cell cap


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
    matrix = np.array(tank.matrix_world)
    shape = {"BOX": "box", "CYLINDER": "cylinder"}.get(scene.lifefish.tank_shape) or \
        guess_tank_shape(co * np.linalg.norm(matrix[:3, :3], axis=0))
    try:
        return Tank.from_box(mapping.to_metres(matrix, us),
                             co.min(axis=0), co.max(axis=0), shape)
    except ParamError as e:
        raise BakeError(f"Tank '{tank.name}': {e}") from None


def guess_tank_shape(co: np.ndarray) -> str:
    """"cylinder" when a mesh's vertices (n, 3, local axes, scaled) are an upright
    cylinder's: equal
    x and y extents and every vertex off the axis on the circle that fills them (8 or
    more at distinct angles); else "box" (a box's corners lie farther out, at sqrt 2)."""
    lo, hi = co.min(axis=0), co.max(axis=0)
    half = (hi - lo)[:2] / 2.0
    if not (half.min() > 0 and half.max() <= 1.01 * half.min()):
        return "box"
    xy = co[:, :2] - (lo + hi)[:2] / 2.0
    r = np.hypot(xy[:, 0], xy[:, 1])
    ring = r > 1e-6 * half.max()  # cap centres on the axis are allowed
    angles = np.unique(np.round(np.arctan2(xy[ring, 1], xy[ring, 0]), 4))
    on_circle = np.all(np.abs(r[ring] - half.mean()) <= 0.01 * half.mean())
    return "cylinder" if on_circle and angles.size >= 8 else "box"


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


def size_undone(obj) -> np.ndarray:
    """(3,) factors that take the object's scale back to its own: ones unless a bake
    keyed its size (Size from Mesh, ``baked_scale``)."""
    lf = obj.lifefish
    if not lf.baked_scale:
        return np.ones(3)
    now = np.array(obj.scale)
    return np.divide(np.array(lf.rest_scale), now, out=np.ones(3), where=now != 0)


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
    scale = lf.rest_scale if lf.baked_scale else obj.scale  # not the keyed size
    m = Matrix.LocRotScale(loc, rot.to_matrix(), Vector(scale))
    return np.array(m)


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
    the grid's x lines, per closed mesh (open meshes are thin: unsigned distance). A grid
    made from the same meshes, tank and band in a recent bake is reused.
    """
    dg = bpy.context.evaluated_depsgraph_get()
    meshes = [m for m in (_world_mesh(o, dg) for o in coll.all_objects
                          if o.name in scene.objects and o.type in
                          {"MESH", "CURVE", "SURFACE", "META", "FONT"}) if m is not None]
    if not meshes:
        return None
    h = hashlib.blake2b(digest_size=16)
    for co, tri, closed in meshes:
        h.update(np.ascontiguousarray(co).tobytes())
        h.update(np.ascontiguousarray(tri).tobytes())
        h.update(bytes([closed]))
    for x in (tank.matrix, tank.size, np.array([us, band, SDF_SPACING, MAX_SDF_CELLS])):
        h.update(np.ascontiguousarray(x, dtype=np.float64).tobytes())
    key = h.hexdigest()
    if key not in _GRIDS:  # the animator's loop re-bakes with the same obstacles
        while len(_GRIDS) >= 4:
            _GRIDS.pop(next(iter(_GRIDS)))
        _GRIDS[key] = _build_grid(meshes, tank, us, band)
    return _GRIDS[key]


_GRIDS: dict = {}  # obstacle grids of recent bakes, by the hash of what they were made from


def _build_grid(meshes, tank, us: float, band: float):
    from mathutils.bvhtree import BVHTree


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
    # Only points within the cap of some mesh's bounding box can be nearer than the cap
    # to it: the others are the cap without a query (most of the tank, usually).
    box_lo = np.array([m[0].min(0) for m in meshes]) - cap
    box_hi = np.array([m[0].max(0) for m in meshes]) + cap
    ask = np.zeros(len(pts), dtype=bool)
    for lo, hi in zip(box_lo, box_hi):
        ask |= np.all((pts >= lo) & (pts <= hi), axis=1)
    dist = np.full(len(pts), cap)
    dist[ask] = [r[3] if r[0] is not None else cap
                 for r in map(near, pts[ask].tolist(), [cap] * int(ask.sum()))]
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
