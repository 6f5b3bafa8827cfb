"""analyze and compare on a real recording and a simulation, end to end, with figures."""

from __future__ import annotations

import json

import pytest

from lifefish_addon import cli
from tests.optional import require
from tests.recordings import LARGE, recording


@pytest.mark.slow
def test_analyze_and_compare_recordings_and_simulations(tmp_path, capsys):
    require("matplotlib", "matplotlib")
    rec = recording(LARGE, tmp_path)
    sim = tmp_path / "p4.npz"
    assert cli.main(["simulate", "--preset", "p4", "--fish", "3", "--seconds", "20",
                     "--fps", "32", "--out", str(sim)]) == 0
    for src in (rec, sim):
        out = tmp_path / f"an_{src.stem}"
        assert cli.main(["analyze", str(src), "--out", str(out)]) == 0
        m = json.loads((out / "metrics.json").read_text())
        assert set(m["topview"]) >= {"speed_median", "burst_rate", "spectrum_slope"}
        for fig in ("topview.png", "distributions.png", "welch.png"):
            assert (out / fig).read_bytes()[:4] == b"\x89PNG"
    capsys.readouterr()
    out = tmp_path / "cmp"
    assert cli.main(["compare", str(rec), str(sim), "--out", str(out)]) == 0
    table = json.loads((out / "table.json").read_text())
    row = next(r for r in table["rows"] if r["metric"] == "speed_median")
    assert row["difference"][0] == pytest.approx(row["values"][1] - row["values"][0])
    assert "| speed_median | BL/s |" in (out / "table.md").read_text()
    for fig in ("distributions.png", "spectra.png", "occupancy.png"):
        assert (out / fig).stat().st_size > 10_000
