"""The benchmark's layer table (benchmarks/bench.py): what each row switches off."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("bench", ROOT / "benchmarks" / "bench.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


def test_layer_rows_switch_off_one_layer_after_another():
    rows = bench._layer_variants()
    first, last = rows[0][1], rows[-1][1]
    assert first.collision.thickness > 0 and first.collision.avoidance > 0
    assert first.habitat.wall_distance > 0 and first.actuator.ramp_time > 0
    assert last.collision.thickness == 0 and last.actuator.ramp_time == 0
    h = last.habitat
    assert h.wall_distance == h.wall_brake == h.depth_weight == h.bottom_affinity == \
        h.cover_affinity == 0
    for (_, a), (_, b) in zip(rows, rows[1:]):  # each row differs from the one above
        assert a != b


def test_layer_table_gives_each_row_its_share_of_the_shipped():
    row = {"case": "layers", "fish": 100, "seconds": 60.0,
           "rows": [["shipped", 2.0], ["bodies off", 0.5]]}
    text = bench.markdown([row])
    assert "| shipped | 2.00 | 100% |" in text and "| bodies off | 0.50 | 25% |" in text
