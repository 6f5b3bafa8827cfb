"""The simulator core: determinism, sampling, the Markov chain, fin, tank, P1-P4, food."""

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lifefish_addon.core import analysis
from lifefish_addon.core.params import FishParams, ParamError, load_preset
from lifefish_addon.core.simulate import Food, SimConfig, Tank, simulate

TANK = Tank(np.eye(4), np.array([0.9, 0.45, 0.45]))


def run(preset="sapphire_devil", n=3, seconds=10.0, fps=24.0, seed=0, **kw):
    fp = load_preset(preset) if isinstance(preset, str) else preset
    cfg = SimConfig(tank=kw.pop("tank", TANK), fps=fps,
                    n_frames=int(math.floor(seconds * fps + 1e-9)) + 1, seed=seed,
                    food=kw.pop("food", None), dt=kw.pop("dt", 1 / 60),
                    sense_interval=kw.pop("sense_interval", 0.0))
    return simulate([fp] * n, cfg, **kw)


def test_core_imports_without_bpy():
    code = ("import sys, lifefish_addon.core.simulate, lifefish_addon.core.analysis, "
            "lifefish_addon.cli; assert 'bpy' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_same_seed_identical_other_seed_different():
    a, b, c = run(seed=5), run(seed=5), run(seed=6)
    for k, v in a.arrays().items():
        assert np.array_equal(v, b.arrays()[k]), k
    assert not np.allclose(a.position, c.position)


@pytest.mark.slow
def test_fifty_fish_ten_minutes_never_leave_tank():
    res = run("sapphire_devil", n=50, seconds=600, fps=12)
    local = TANK.to_local(res.position)
    assert np.all(np.abs(local) <= TANK.size / 2)
    assert np.all(np.isfinite(res.position))


def _stats(preset):
    res = run(preset, n=10, seconds=60, seed=3)
    acc = analysis.accelerations(res.speed, res.fps)
    turn = analysis.turn_rates(res.quaternion, res.fps)
    free = res.mode[1:] == 0  # turning other than wall avoidance
    return float(np.std(acc)), float(turn[free].mean())


@pytest.mark.slow
def test_patterns_separate_as_table_2_says():
    s = {p: _stats(p) for p in ("p1", "p2", "p3", "p4")}
    for sudden in ("p3", "p4"):
        for calm in ("p1", "p2"):
            assert s[sudden][0] >= 2 * s[calm][0], (sudden, calm, s)
    for complex_ in ("p2", "p4"):
        for simple in ("p1", "p3"):
            assert s[complex_][1] >= 2 * s[simple][1], (complex_, simple, s)


def test_bad_inputs_are_clear_errors():
    with pytest.raises(ParamError, match="outside the tank"):
        run(n=1, initial_position=[[5.0, 0, 0]])
    with pytest.raises(ParamError, match="larger than the tank"):
        run(load_preset("p4").replace("fin", body_length=1.0), n=1)
    with pytest.raises(ParamError, match="shorter than the simulation step"):
        run(load_preset("p4").replace("selection", decision_interval=0.005), n=1)
    with pytest.raises(ParamError, match="n_frames"):
        SimConfig(tank=TANK, n_frames=0)
    with pytest.raises(ParamError, match="fps"):
        SimConfig(tank=TANK, fps=0.0)


def test_npz_contract(tmp_path):
    out = tmp_path / "s.npz"
    from lifefish_addon.cli import main
    assert main(["simulate", "--preset", "p2", "--fish", "4", "--seconds", "3", "--fps", "24",
                 "--seed", "7", "--out", str(out)]) == 0
    d = np.load(out)
    T, N = 73, 4
    assert d["time"].shape == (T,) and d["position"].shape == (T, N, 3)
    assert d["quaternion"].shape == (T, N, 4)
    for k in ("speed", "module", "mode", "fin_angle"):
        assert d[k].shape == (T, N), k
    assert d["tank_matrix"].shape == (4, 4) and d["tank_size"].shape == (3,)
    assert d["body_length"].shape == (N,)
    assert '"P2"' in str(d["params"])
    assert set(np.unique(d["module"])) <= {0, 1, 2, 3}
    assert np.allclose(np.linalg.norm(d["quaternion"], axis=2), 1.0)


def test_cli_errors_are_one_line_exit_2(tmp_path, capsys):
    from lifefish_addon.cli import main
    bad = tmp_path / "bad.json"
    bad.write_text('{"accelerate": {"force": -1}}')
    for argv in (["simulate", "--preset", str(bad), "--out", "x.npz"],
                 ["simulate", "--fish", "0", "--out", "x.npz"],
                 ["simulate", "--tank", "1,2", "--out", "x.npz"],
                 ["simulate", "--bogus"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("lifefish: error:") and "\n" not in err
