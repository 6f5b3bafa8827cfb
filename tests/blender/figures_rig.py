"""The failure table of issue 19, measured (run on its own, it asserts nothing):

    python -m pytest -q -s tests/blender/figures_rig.py

Per row: median and 95th percentile degrees between the body axis and the motion,
the tail's swing-plane tilt and its peak-to-peak swing, and the bake's rig warnings.
"""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import rigs  # noqa: E402
import scenes  # noqa: E402

ROWS = [  # label, Fish settings, bone roll (deg), body length (m)
    ("defaults", {}, 0.0, 0.08),
    ("Forward +X on the +Y model", {"forward_axis": "POS_X"}, 0.0, 0.08),
    ("Forward -Y", {"forward_axis": "NEG_Y"}, 0.0, 0.08),
    ("Up +X (Forward +Y)", {"forward_axis": "POS_Y", "up_axis": "POS_X"}, 0.0, 0.08),
    ("bone roll 37, Fin Axis Auto, Forward +Y", {"forward_axis": "POS_Y"}, 37.0, 0.08),
    ("bone roll 37, Fin Axis Auto, defaults", {}, 37.0, 0.08),
    ("Body Length 0.065 (Forward +Y)", {"forward_axis": "POS_Y"}, 0.0, 0.065),
    ("right settings (Forward +Y, Up +Z)", {"forward_axis": "POS_Y", "up_axis": "POS_Z"},
     0.0, 0.08),
]


@pytest.mark.parametrize("row", ROWS, ids=[r[0] for r in ROWS])
def test_row(lf, row):
    label, settings, roll, length = row
    obj, _result, said = rigs.bake_rig(lf, 120, roll, length, **settings)
    median, p95, tilt, swing = rigs.figures(obj)
    print(f"\nROW | {label} | {median:.1f} | {p95:.1f} | {tilt:.1f} | {swing:.0f} | "
          f"{' / '.join(said) or '-'}")


def capsule_overlap(mats, length, radius, forward=(0.0, 1.0, 0.0), samples=41):
    """Deepest overlap (m) of the rendered bodies, each a capsule of the mesh's length
    and thickness along the model's true forward axis, over all frames and pairs."""
    h = length / 2 - radius
    u = np.linspace(-h, h, samples)
    axis = np.einsum("tnij,j->tni", mats[:, :, :3, :3], forward)
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    pts = mats[:, :, None, :3, 3] + axis[:, :, None] * u[None, None, :, None]
    worst = 0.0
    n = mats.shape[1]
    for i in range(n):
        for j in range(i + 1, n):
            d = np.linalg.norm(pts[:, i, :, None] - pts[:, j, None], axis=-1)
            worst = max(worst, float(2 * radius - d.min()))
    return worst


@pytest.mark.parametrize("size_from_mesh", [False, True], ids=["parameter", "mesh"])
def test_school_overlap(lf, size_from_mesh):
    scenes.short_range(end=120)
    obj, _parent, _tank = rigs.animator_rig()
    obj.lifefish.params.fin.body_length = 0.065  # the preset's, on the 0.08 m model
    obj.lifefish.size_from_mesh = size_from_mesh
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.lifefish.add_school(count=11) == {"FINISHED"}
    fish = sorted((o for o in bpy.data.objects if o.lifefish.enabled), key=lambda o: o.name)
    job = lf.bake.plan(bpy.context.scene, fish).jobs[0]
    lf.bake.bake(bpy.context.scene)
    scene = bpy.context.scene
    mats = []
    for f in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(f)
        mats.append([np.array(o.matrix_world) for o in fish])
    r = job.model.thickness / 2
    worst = capsule_overlap(np.array(mats), job.model.length, r)
    print(f"\nOVERLAP | Size from Mesh {size_from_mesh} | simulated L "
          f"{1000 * job.params.fin.body_length:.1f} mm, thickness "
          f"{job.params.collision.thickness:.3f} BL | rendered capsule L "
          f"{1000 * job.model.length:.1f} mm, d {2000 * r:.1f} mm | deepest overlap "
          f"{1000 * max(worst, 0):.1f} mm")
