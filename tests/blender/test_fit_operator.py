"""Fit Preset from Tracks...: a recording in, a user preset out, loaded into the fish."""

import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
pytestmark = pytest.mark.slow  # renders and fits: the full tier, not --quick

import scenes  # noqa: E402


def select(obj):
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)


def p4_tracks_csv(lf, path, n_fish=4, seconds=20.0, fps=25.0):
    """A top-view recording in metres: LifeFish's own P4 run, written as track,frame,x,y."""
    cfg = lf.simulate.SimConfig(tank=lf.simulate.Tank(np.eye(4), np.array([0.9, 0.6, 0.3])),
                                fps=fps, n_frames=int(seconds * fps) + 1, seed=2)
    res = lf.simulate.simulate([lf.params.load_preset("p4")] * n_fish, cfg)
    lines = ["track,frame,x,y"]
    for k in range(n_fish):
        lines += [f"f{k},{i},{x:.6f},{y:.6f}"
                  for i, (x, y) in enumerate(res.position[:, k, :2])]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_fit_saves_a_user_preset_and_loads_it_into_the_fish(lf, tmp_path):
    fish, other = scenes.armature_fish(), scenes.armature_fish("Other")
    select(fish)
    other.select_set(True)
    csv = p4_tracks_csv(lf, tmp_path / "p4 tank.csv")
    assert bpy.ops.lifefish.fit_preset(filepath=str(csv), fps=25.0, body_length_m=0.065,
                                       rounds=2, seed=1, candidates=2) == {"FINISHED"}
    path = lf.presets.user_dir() / "p4 tank.json"
    saved = lf.params.load_preset(path)
    assert json.loads(path.read_text())["name"] == "p4 tank"
    assert saved.fin.body_length == pytest.approx(0.065)
    assert "p4 tank.csv" in saved.description
    assert ("p4 tank", path, True) in lf.presets.all_presets()
    for o in (fish, other):
        assert o.lifefish.preset == "p4 tank"
        got = lf.props.params_to_dict(o.lifefish.params)
        want = saved.to_dict()
        assert got["selection"]["decision_interval"] == pytest.approx(
            want["selection"]["decision_interval"])
        assert got["accelerate"]["force"] == pytest.approx(want["accelerate"]["force"])
        np.testing.assert_allclose(got["selection"]["free_matrix"],
                                   want["selection"]["free_matrix"], atol=1e-6)


def test_bad_tracks_change_nothing(lf, tmp_path):
    fish = scenes.armature_fish()
    select(fish)
    before = lf.props.params_to_dict(fish.lifefish.params)
    saved = dict(lf.presets.user_presets())
    bad = tmp_path / "bad.csv"
    bad.write_text("track,frame,x\nf0,0,1.0\n")
    with pytest.raises(RuntimeError, match="Fit not started: bad.csv: missing column"):
        bpy.ops.lifefish.fit_preset(filepath=str(bad), fps=25.0)
    short = tmp_path / "short.csv"
    short.write_text("track,frame,x,y\n" + "".join(f"f0,{i},{i / 100},0\n" for i in range(30)))
    with pytest.raises(RuntimeError, match="at least 2 s"):
        bpy.ops.lifefish.fit_preset(filepath=str(short), fps=25.0)
    assert lf.props.params_to_dict(fish.lifefish.params) == before
    assert fish.lifefish.preset == ""
    assert lf.presets.user_presets() == saved


def test_a_cancelled_fit_job_gives_no_preset(lf, tmp_path):
    tr = __import__(lf.params.__name__.rpartition(".")[0] + ".tracks", fromlist=["x"])
    rec = tr.load_tracks(p4_tracks_csv(lf, tmp_path / "t.csv"), body_length_m=0.065, fps=25.0)
    job = lf.ops.FitJob(rec, lf.params.load_preset("p4"), 0, 5, "cancelled", 3)
    job.cancel()
    job.start(threaded=True)
    job.wait(120)
    assert not job.running and job.result is None and job.error is None
    done = lf.ops.FitJob(rec, lf.params.load_preset("p4"), 0, 1, "done", 2)
    done.start(threaded=True)
    done.wait(120)
    assert done.result is not None and done.fraction == pytest.approx(1.0)
