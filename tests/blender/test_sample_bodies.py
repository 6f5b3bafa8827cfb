"""The baked sample aquarium: no two fish meshes intersect and no fish slides sideways
(issue 19), measured in Blender on the evaluated (deformed) meshes and the baked keys."""

import numpy as np
import pytest
from blender_env import ROOT

from tests.simulation import slide_angles_of_axes

bpy = pytest.importorskip("bpy")
bvhtree = pytest.importorskip("mathutils.bvhtree")

SAMPLE = ROOT / "sample_blend" / "aquarium.blend"
SLIDE_P99, SLIDE_MAX = 20.0, 45.0  # degrees, while faster than 1 body length per second


def _fish(scene):
    """(armature, body mesh object) of each fish of the sample's school."""
    arms = [o for o in bpy.data.collections["School"].objects if o.type == "ARMATURE"]
    return [(a, next(c for c in a.children if c.type == "MESH")) for a in arms]


def _world_mesh(obj, depsgraph):
    """World vertices (v, 3) and polygons of obj's evaluated (deformed) mesh."""
    ev = obj.evaluated_get(depsgraph)
    mesh = ev.to_mesh()
    try:
        co = np.empty(3 * len(mesh.vertices))
        mesh.vertices.foreach_get("co", co)
        polys = [tuple(p.vertices) for p in mesh.polygons]
    finally:
        ev.to_mesh_clear()
    m = np.array(obj.matrix_world)
    return co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3], polys


def _overlaps(meshes):
    """Pairs (i, j) whose meshes intersect: bounding spheres first, then BVH trees."""
    centres = [0.5 * (v.min(axis=0) + v.max(axis=0)) for v, _ in meshes]
    radii = [float(np.sqrt(((v - c) ** 2).sum(axis=1).max())) for (v, _), c in
             zip(meshes, centres, strict=True)]
    trees, hits = {}, []
    for i in range(len(meshes)):
        for j in range(i + 1, len(meshes)):
            if np.linalg.norm(centres[i] - centres[j]) > radii[i] + radii[j]:
                continue
            for k in (i, j):
                if k not in trees:
                    trees[k] = bvhtree.BVHTree.FromPolygons(meshes[k][0].tolist(),
                                                            meshes[k][1])
            if trees[i].overlap(trees[j]):
                hits.append((i, j))
    return hits


def _bake_and_measure(lf):
    """Bake the sample; its intersecting (frame, fish, fish) and slide angles."""
    bpy.ops.wm.open_mainfile(filepath=str(SAMPLE))
    scene = bpy.context.scene
    lf.bake.bake(scene)
    fish = _fish(scene)
    assert len(fish) >= 10
    pos, axes, touching = [], [], []
    for f in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(f)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        meshes = [_world_mesh(body, depsgraph) for _, body in fish]
        touching += [(f, fish[i][0].name, fish[j][0].name) for i, j in _overlaps(meshes)]
        mats = [np.array(arm.matrix_world) for arm, _ in fish]
        pos.append([m[:3, 3] for m in mats])
        # The sample's model faces +X (its head at +X of the rig, test_sample_blend).
        axes.append([m[:3, 0] / np.linalg.norm(m[:3, 0]) for m in mats])
    v, polys = meshes[0]  # the check itself finds a mesh 1 mm from a copy of itself
    assert _overlaps([(v, polys), (v + [0.0, 0.001, 0.0], polys)]) == [(0, 1)]
    lengths = np.array([max(body.dimensions) for _, body in fish])
    fps = scene.render.fps / scene.render.fps_base
    ang = slide_angles_of_axes(np.array(pos), np.array(axes), lengths, fps)
    assert len(ang) > 0
    print(f"{len(touching)} fish-pair-frames intersect (e.g. {touching[:3]}); slide p99 "
          f"{np.percentile(ang, 99):.1f}, max {ang.max():.1f} degrees over {len(ang)} "
          "fast fish-frames")
    return touching, ang


def test_the_baked_sample_has_no_intersecting_meshes_and_swims_head_first(lf):
    """Issue 19's bounds on the baked sample: no two deformed meshes meet in any frame;
    while faster than 1 BL/s a fish moves under 20 degrees off its axis in 99% of the
    fish-frames and under 45 degrees in every one."""
    touching, ang = _bake_and_measure(lf)
    assert touching == [], f"{len(touching)} fish-pair-frames intersect: {touching[:5]}"
    assert np.percentile(ang, 99) < SLIDE_P99
    assert ang.max() < SLIDE_MAX
