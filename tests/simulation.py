"""Runs and tanks the tests share: the sample tank, a run of one preset, a cylinder.

``run`` simulates ``n`` copies of one preset (a name or a FishParams) for ``seconds`` at
``fps``; keyword arguments set the tank, food, step, sensing interval and the world's
obstacles, predator and goal, and the rest go to ``simulate`` (start poses).
"""

from __future__ import annotations

import math

import numpy as np

from lifefish_addon.core.params import load_preset
from lifefish_addon.core.simulate import SimConfig, Tank, simulate
from lifefish_addon.core.traits import per_fish

TANK = Tank(np.eye(4), np.array([0.9, 0.45, 0.45]))  # the sample tank, 90 x 45 x 45 cm
L = 0.035  # a zebrafish's body length (m), in the round tank
R = 0.15  # the round tank's radius (m)


def run(preset="sapphire_devil", n=3, seconds=10.0, fps=24.0, seed=0, **kw):
    fp = load_preset(preset) if isinstance(preset, str) else preset
    world = {k: kw.pop(k) for k in ("obstacles", "predator", "goal") if k in kw}
    cfg = SimConfig(tank=kw.pop("tank", TANK), fps=fps,
                    n_frames=int(math.floor(seconds * fps + 1e-9)) + 1, seed=seed,
                    food=kw.pop("food", None), dt=kw.pop("dt", 1 / 60),
                    sense_interval=kw.pop("sense_interval", 0.0), **world)
    return simulate([fp] * n, cfg, **kw)


def ones(n, v=1.0):
    return np.full(n, v)


def cylinder(radius=R, height=0.12, rot=False):
    m = np.eye(4)
    if rot:  # turned about its axis and moved: the frame maps it
        a = 0.9
        m[:3, :3] = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
        m[:3, 3] = [0.4, -1.0, 0.2]
    return Tank.cylinder(m, radius, height)


def tetra_school(n=30, seed=1):
    """``n`` neon tetras at random in a 20 cm cube, heading anywhere: positions and
    headings (n, 3) and their per-fish parameters."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-0.1, 0.1, (n, 3))
    fwd = rng.normal(size=(n, 3))
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    P = per_fish([load_preset("neon_tetra")] * n, np.arange(n, dtype=np.uint64))
    return pos, fwd, P
