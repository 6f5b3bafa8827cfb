"""The tank a recording's fish are simulated in, and where they start (the fit and the
blind test alike): an upright cylinder for a round arena that holds the tracks, else a
box of the arena's size."""

from __future__ import annotations

import numpy as np

from .simulate import Tank
from .tracks import Recording, holds


def round_arena(rec: Recording) -> tuple[float, float, float] | None:
    """(cx, cy, r) in BL of a round arena that holds its tracks, else None: the border is
    a circle (``Recording.round_arena``) that holds them (``tracks.holds``: a border
    that does not enclose the tracks is not the water's edge; the fit keeps to the box
    that bounds it)."""
    circle = rec.round_arena()
    if circle is None:
        return None
    xy = rec.position[..., :2].reshape(-1, 2)
    xy = xy[np.isfinite(xy[:, 0])]
    return circle if xy.size and holds(rec.arena, xy) else None


def tank_for(rec: Recording, view_range: float = 0.0) -> Tank:
    """A tank of the arena's shape and size: an upright cylinder for a round arena that
    holds its tracks (``round_arena``), else a box. 3D data: as deep as the heights
    used; top view: as deep as wide and more than twice the view range, so the level
    fish, started at mid depth, never see floor or ceiling."""
    w, h = rec.arena_size_m()
    circle = round_arena(rec)
    if circle is not None:
        w = h = 2.0 * circle[2] * rec.body_length_m
    if rec.position.shape[-1] == 3:
        z = rec.position[..., 2]
        depth = max(float(np.nanmax(z) - np.nanmin(z)) * rec.body_length_m,
                    2.0 * rec.body_length_m)
    else:
        depth = max(4.0 * rec.body_length_m, 2.2 * view_range, min(w, h))
    if circle is not None:
        return Tank.cylinder(np.eye(4), w / 2.0, depth)
    return Tank(np.eye(4), np.array([w, h, depth]))


def start_positions(tank: Tank, n: int, seed: int, body_length: float,
                    level: bool) -> np.ndarray:
    """Start positions (n, 3) of a simulation in ``tank``: drawn within 0.8 of its
    half-size less a body length, the square of draws mapped onto the disc of a round
    tank (radius by radius); ``level``: at mid-depth (a top view: the floor stays out
    of view)."""
    start = np.random.default_rng(seed).uniform(-0.8, 0.8, (n, 3))
    if tank.round:
        start[:, :2] *= (np.abs(start[:, :2]).max(axis=1)
                         / np.maximum(np.hypot(start[:, 0], start[:, 1]), 1e-12))[:, None]
    start *= tank.size / 2 - body_length
    if level:
        start[:, 2] = 0.0
    return start
