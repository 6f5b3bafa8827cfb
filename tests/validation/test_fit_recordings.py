"""Fits of whole recordings (core/fit.py), judged by what they reach (tests/judge.py):
the P4 chain recovered, the command deterministic, better than the direct estimate, and
the shipped zebrafish preset moving like the recording."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lifefish_addon import cli
from lifefish_addon.core import fit, tracks
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.simulate import SimConfig, Tank, simulate
from tests.judge import REACHABLE, missed
from tests.recordings import LARGE, recording

BLM = 0.035


@pytest.fixture(scope="module")
def large(tmp_path_factory):
    path = recording(LARGE, tmp_path_factory.mktemp("rec"))
    return path, tracks.load_tracks(path, body_length_m=BLM)


@pytest.mark.slow
def test_recovers_the_p4_transition_matrix():
    """P4 run in a tank too big for its walls to be seen; the modules it sampled at the
    output rate go through the fit's bout / interval / counting path. (The speed-trace
    labels alone agree with P4's modules on about half the samples: at max speed the
    accelerate module holds speed like cruise, and glide drag vanishes at low speed.)"""
    p4 = load_preset("p4")
    fps = 32
    cfg = SimConfig(tank=Tank(np.eye(4), np.full(3, 20.0)), fps=fps, n_frames=fps * 120 + 1,
                    seed=3)
    res = simulate([p4] * 20, cfg)
    assert res.transition_counts[1].sum() == 0  # free swimming only
    interval, counts = fit.estimate_chain(res.module.astype(np.int8), fps)
    assert interval == pytest.approx(p4.selection.decision_interval)
    got = np.array(fit.matrix_from_counts(counts, prior=0.0))
    assert np.abs(got - np.array(p4.selection.free_matrix)).max() <= 0.05


@pytest.mark.slow
def test_fit_command_is_deterministic_and_its_preset_loads(large, tmp_path, capsys):
    path, _ = large
    outs = []
    for k in range(2):
        out = tmp_path / f"zf{k}.json"
        code = cli.main(["fit", str(path), "--out", str(out), "--seed", "4", "--rounds", "3",
                         "--name", "Zebrafish fit"])
        assert code == 0
        outs.append(out.read_bytes())
    captured = capsys.readouterr()
    assert "statistic" in captured.out and "before" in captured.out
    assert "fit [" in captured.err and "100%" in captured.err
    assert outs[0] == outs[1]
    fitted = load_preset(tmp_path / "zf0.json")
    assert fitted.name == "Zebrafish fit" and fitted.fin.body_length == BLM
    assert json.loads(outs[0])["selection"]["decision_interval"] > 0
    npz = tmp_path / "zf.npz"
    assert cli.main(["simulate", "--preset", str(tmp_path / "zf0.json"), "--seconds", "3",
                     "--out", str(npz)]) == 0
    other = tmp_path / "seed5.json"
    assert cli.main(["fit", str(path), "--out", str(other), "--seed", "5", "--rounds", "3",
                     "--name", "Zebrafish fit"]) == 0
    assert other.read_bytes() != outs[0]


@pytest.mark.slow
def test_fit_improves_on_the_direct_estimate(large):
    _, rec = large
    result = fit.fit(rec, load_preset("sapphire_devil"))
    assert fit.score(result.after, result.target) < fit.score(result.before, result.target)
    within = [k for k in fit.STATS
              if fit.mismatch(k, result.after[k], result.target[k]) <= 1.0]
    assert set(REACHABLE[LARGE]) <= set(within)
    assert result.after["contained_share"] <= fit.CONTAINED_LIMIT
    # burst and coast: with the thrust pulse the skewness of the recording the preset
    # is fitted to is reached (before it the fit stayed at -1.1 to -1.5), and the turn rate
    assert {"accel_skewness", "turn_rate_median"} <= set(within)
    assert result.params.accelerate.pulse_time > 0


@pytest.mark.slow
def test_the_shipped_zebrafish_preset_moves_like_the_recording(large):
    """presets/zebrafish.json, simulated in the recording's arena, reaches all eight
    statistics of the recording, on most of three seeds (its parameters are data, so only
    the simulation's last bits vary from CPU to CPU)."""
    _, rec = large
    assert missed(load_preset("zebrafish"), rec, fit.STATS) == {}
