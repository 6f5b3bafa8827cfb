"""Behaviours beyond the paper, each measured: schooling, obstacles, startle, goal, body."""

import math

import numpy as np

from lifefish_addon.core.params import load_preset
from lifefish_addon.core.simulate import Points, SdfGrid, SimConfig, Tank, simulate

TANK = Tank(np.eye(4), np.array([0.9, 0.45, 0.45]))


def run(fp, n, seconds, seed=0, fps=24, **kw):
    cfg_kw = {k: kw.pop(k) for k in ("obstacles", "predator", "goal") if k in kw}
    cfg = SimConfig(tank=kw.pop("tank", TANK), fps=fps, n_frames=int(seconds * fps) + 1,
                    seed=seed, **cfg_kw)
    return simulate([fp] * n, cfg, **kw)


def pair_min_distance(position):
    d = np.linalg.norm(position[:, :, None, :] - position[:, None, :, :], axis=3)
    n = position.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return d.min()


def test_paper_presets_have_new_behaviours_off():
    for name in ("p1", "p2", "p3", "p4"):
        fp = load_preset(name)
        assert fp.schooling.separation == fp.schooling.alignment == 0
        assert fp.schooling.attraction == 0
        assert fp.startle.distance == 0 and fp.goal.weight == 0
        assert fp.body.spine_amplitude == 0 and fp.body.pectoral_amplitude == 0
        assert fp.body.turn_bend == 0 and fp.body.bank == 0


def test_separation_keeps_fish_apart_and_school_is_tighter():
    tetra = load_preset("neon_tetra")
    res = run(tetra, 25, 30)
    min_d = pair_min_distance(res.position)
    assert min_d >= 0.5 * tetra.fin.body_length  # enforced 0.6 BL, body width ~0.2 BL
    loose = tetra.replace("schooling", separation=0.0, alignment=0.0, attraction=0.0)
    res_loose = run(loose, 25, 30)
    spread = res.position[-240:].std(axis=1).mean()
    spread_loose = res_loose.position[-240:].std(axis=1).mean()
    assert spread < 0.8 * spread_loose
    # Alignment: headings agree more in the school.
    def polarisation(r):
        f = np.stack([np.cos(r.yaw), np.sin(r.yaw)], -1)[-240:]
        return np.linalg.norm(f.mean(axis=1), axis=-1).mean()
    assert polarisation(res) > polarisation(res_loose) + 0.1
