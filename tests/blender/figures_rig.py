"""The failure table of issue 19, measured (run on its own, it asserts nothing):

    python -m pytest -q -s tests/blender/figures_rig.py

Per row: median and 95th percentile degrees between the body axis and the motion,
the tail's swing-plane tilt and its peak-to-peak swing, and the bake's rig warnings.
"""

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
    scenes.short_range(end=120)
    obj, _parent, _tank = rigs.animator_rig(roll_degrees=roll)
    obj.lifefish.params.fin.body_length = length
    for k, v in settings.items():
        setattr(obj.lifefish, k, v)
    bpy.context.view_layer.update()
    result = lf.bake.bake(bpy.context.scene)
    median, p95, tilt, swing = rigs.figures(obj)
    said = [w for w in result.warnings if w.startswith("Fish '")]
    print(f"\nROW | {label} | {median:.1f} | {p95:.1f} | {tilt:.1f} | {swing:.0f} | "
          f"{' / '.join(said) or '-'}")
