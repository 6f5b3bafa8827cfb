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
    headings as the core's (3, n) columns and their per-fish parameters."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-0.1, 0.1, (n, 3))
    fwd = rng.normal(size=(n, 3))
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    P = per_fish([load_preset("neon_tetra")] * n, np.arange(n, dtype=np.uint64))
    return np.ascontiguousarray(pos.T), np.ascontiguousarray(fwd.T), P


SLIDE_SCHOOLS = [("neon_tetra", 40, (0.6, 0.3, 0.3)), ("sapphire_devil", 12, (0.6, 0.3, 0.35)),
                 ("zebrafish", 15, (0.5, 0.3, 0.2))]  # issue 19's crowded runs


def angles_to_motion(positions, mid_axes, lengths, fps):
    """Degrees between the unit body axes between frames ``mid_axes`` (T-1, N, 3) and
    the motion (position difference at ``fps``), in the fish-frames faster than one body
    length (``lengths`` (N,)) per second."""
    v = np.diff(positions, axis=0) * fps
    speed = np.linalg.norm(v, axis=-1)
    cos = np.sum(v * mid_axes, -1) / np.maximum(speed, 1e-12)
    fast = speed > lengths[None, :]
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))[fast]


def slide_angles(res):
    """``angles_to_motion`` of a run, its body axis between two frames the normalised sum
    of theirs (as the baked sample's, ``slide_angles_of_axes``; an average of yaw and
    pitch misplaces it when a steeply pitched fish turns)."""
    axes = np.stack([np.cos(res.pitch) * np.cos(res.yaw), np.cos(res.pitch) * np.sin(res.yaw),
                     np.sin(res.pitch)], -1)
    return slide_angles_of_axes(res.position, axes, res.body_length, res.fps)


def slide_angles_of_axes(positions, axes, lengths, fps):
    """``angles_to_motion`` of per-frame positions and unit axes (T, N, 3), the body
    axis between two frames their normalised sum."""
    mid = axes[1:] + axes[:-1]
    return angles_to_motion(positions, mid / np.linalg.norm(mid, axis=-1, keepdims=True),
                            lengths, fps)


def pushed_school(preset, n, size, seconds, max_slip=None):
    """``n`` fish of a preset in a box of ``size`` (m), each with its own seed (0..n-1),
    ``max_slip`` (degrees) as given or the preset's."""
    p = load_preset(preset)
    if max_slip is not None:
        p = p.replace("collision", max_slip=max_slip)
    cfg = SimConfig(tank=Tank(np.eye(4), np.array(size)), fps=24,
                    n_frames=int(24 * seconds) + 1)
    return simulate([p] * n, cfg, fish_seeds=list(range(n)))


def open_water(fish, n: int = 3):
    """``n`` copies of ``fish`` for 200 frames at 50 fps in a 1 x 1 x 0.5 m box (seed 3)."""
    cfg = SimConfig(tank=Tank(np.eye(4), np.array([1.0, 1.0, 0.5])), fps=50, n_frames=200,
                    seed=3)
    return simulate([fish] * n, cfg)
