"""Beyond the paper: where in the tank a fish likes to be, as steering biases.

Every function returns a desired world heading per fish (3, n, unit) and a weight
(n,) >= 0, the form of the schooling bias: the step adds weight * heading to the
free-swimming bias and aims the force by min(|bias|, 1) of the error. Arrays are
(3, n) columns of the whole school, one per fish (the simulation's layout), and (n,)
per-fish values; the tank is in its own
frame (x, y along the glass, z up, origin at the centre; ``matrix`` maps it to the
world). The laws, with c in [-1, 1] how far the fish is from where it wants to be:

- H1, holding a distance d* to a surface with outward normal n (glass, rock):
  c = clip((delta - d*) / s, -1, 1) and heading unit((1 - |c|) t + c m), t the
  heading along the surface (forward minus its part along n), m the direction to
  the surface: too far, it swims at the surface; too close, away; at d*, along it.
- H2, the depth band [z0 - w/2, z0 + w/2] (shares of the tank height H): c is the
  distance outside the band in body lengths, clipped, and the heading
  unit(f_h + c up), a climb or dive of up to 45 degrees from the horizontal heading.
- H3, bottom affinity: the same with the height above the sand, d* = 1 BL.
- H4, braking at the glass: the speed toward a pane is at most the gap left to the
  containment over a brake time (a speed limit, not a bias).

Equation codes (R, C, H): docs/MODEL.md#equation-codes.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

_EPS = 1e-12
_LEVEL = np.array([[1.0], [1.0], [0.0]])  # keeps a column's x and y
_UP = np.array([[0.0], [0.0], [1.0]])
_X = np.array([[1.0], [0.0], [0.0]])
CLOSING = 0.05  # H4: the cosine toward a pane above which a fish swims toward it


class Box(Protocol):
    """A tank: ``matrix`` (4, 4) rigid tank-to-world frame, ``size`` (3,) inner edges
    (a cylinder's diameter twice and its height), ``shape`` "box" or "cylinder"."""

    matrix: np.ndarray
    size: np.ndarray
    shape: str


def _round(tank: Box) -> bool:
    return getattr(tank, "shape", "box") == "cylinder"


def radial(local: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from the axis (n,) and outward unit normal (3, n, level) of tank-frame
    points in a cylinder; on the axis, the level heading of ``f`` stands in."""
    r = np.hypot(local[0], local[1])
    n = local * _LEVEL
    at_axis = r < 1e-12
    if at_axis.any():
        n[:, at_axis] = _horizontal(f[:, at_axis])
    return r, _unit(n)


class Distances(Protocol):
    """Obstacles: ``sample(points)`` at points (3, n) gives distance (n,) and unit outward
    gradient (3, n)."""

    def sample(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


def _unit(v: np.ndarray) -> np.ndarray:
    # np.linalg.norm(v, axis=0, keepdims=True) as it computes it, without its wrapper
    return v / np.maximum(np.sqrt(np.add.reduce(v * v, axis=0, keepdims=True)), _EPS)


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Column by column dot products (n,) of u and v (3, n)."""
    return np.einsum("ij,ij->j", u, v)


def _local(tank: Box, pos: np.ndarray, fwd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and forward axes (3, n) in the tank frame."""
    RT = tank.inverse
    return RT @ (pos - tank.matrix[:3, 3:]), RT @ fwd


def _horizontal(f: np.ndarray) -> np.ndarray:
    """The level heading (3, n) of forward axes f (the frame's x where f is vertical)."""
    h = f * _LEVEL
    flat = _dot(h, h) < 1e-12
    h[:, flat] = _X
    return _unit(h)


def hold_distance(fwd: np.ndarray, normal: np.ndarray, distance: np.ndarray,
                  preferred: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """H1: the heading (3, n) that holds ``preferred`` from a surface (normal outward).

    ``distance`` (n,) is from the surface along ``normal`` (3, n, unit), ``scale`` the
    distance error at which the fish heads straight at (or away from) the surface.
    Facing the surface squarely, it turns to the horizontal side normal x up.
    """
    t = fwd - _dot(fwd, normal) * normal
    square = _dot(t, t) < 1e-12
    if square.any():
        side = np.cross(normal[:, square], [0.0, 0.0, 1.0], axisa=0, axisc=0)
        side[:, _dot(side, side) < 1e-12] = _X
        t[:, square] = side
    c = np.clip((distance - preferred) / np.maximum(scale, _EPS), -1.0, 1.0)
    return _unit((1.0 - np.abs(c)) * _unit(t) - c * normal)


def wall_following(tank: Box, pos: np.ndarray, fwd: np.ndarray, length: np.ndarray,
                   wall_distance: np.ndarray, weight: np.ndarray, view_range: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Swim along the nearest glass at ``wall_distance`` body lengths (H1).

    Only the side walls are glass (a box's four panes, a cylinder's round one). A fish
    follows the nearest pane when it sees it: closer than its view range (or twice the
    preferred distance, whichever is more); in a box's corner, the other panes closer
    than d* push it inward. Heading
    (3, n) in the world and weight (n,); weight 0 where off or no pane is in range.
    """
    local, f = _local(tank, pos, fwd)
    if _round(tank):
        return _round_following(tank, local, f, length, wall_distance, weight, view_range)
    half = tank.size[:2, None] / 2.0
    gaps = np.concatenate([half - local[:2], half + local[:2]])  # (4, n)
    k = np.argmin(gaps, axis=0)  # +x, +y, -x, -y
    fish = np.arange(pos.shape[1])
    delta = gaps[k, fish]
    normal = np.zeros_like(local)
    normal[k % 2, fish] = np.where(k < 2, 1.0, -1.0)
    pref = wall_distance * length
    heading = hold_distance(f, -normal, delta, pref, np.maximum(pref, length))
    # In a corner the other panes closer than d* push inward too, so that following
    # one pane never runs the fish into the next.
    inward = np.maximum(pref - gaps, 0.0) / np.maximum(pref, _EPS)
    inward[k, fish] = 0.0
    heading[:2] += inward[2:] - inward[:2]
    engaged = (pref > 0) & (delta < np.maximum(view_range, 2.0 * pref))
    return tank.rotation @ _unit(heading), weight * engaged


def _round_following(tank: Box, local: np.ndarray, f: np.ndarray, length: np.ndarray,
                     wall_distance: np.ndarray, weight: np.ndarray, view_range: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """H1 along a cylinder's round glass: the distance R - r, the normal radial."""
    r, out = radial(local, f)
    delta = tank.size[0] / 2.0 - r
    pref = wall_distance * length
    heading = hold_distance(f, -out, delta, pref, np.maximum(pref, length))
    engaged = (pref > 0) & (delta < np.maximum(view_range, 2.0 * pref))
    return tank.rotation @ heading, weight * engaged


def wall_trigger(view_range: np.ndarray, wall_distance: np.ndarray, length: np.ndarray,
                 facing: np.ndarray) -> np.ndarray:
    """Distance at which a tank face becomes a wall to turn from (target swimming).

    ``facing`` is the cosine between the forward axis and the face's outward normal,
    per face and fish ((3, n) for the loop's three axes, or (n,)). Without
    wall-following: the view range, as today. With it: where the fish would reach the
    face within the view range along its heading (view * facing), but no closer than
    midway between the preferred distance and the hard containment at half a body
    length: a fish swimming along the glass is left to follow it, one heading into it
    still turns away in time.
    """
    pref = wall_distance * length
    near = np.maximum(view_range * facing, 0.5 * (pref + 0.5 * length))
    return np.where(pref > 0, np.minimum(view_range, near), view_range)


def glass_speed_limit(tank: Box, pos: np.ndarray, fwd: np.ndarray, length: np.ndarray,
                      brake_time: np.ndarray) -> np.ndarray:
    """H4: the highest speed (n,) at which the fish can still stop before the glass.

    The speed toward a pane, u cos(angle to its outward normal), is limited to the gap
    left before the hard containment (half a body length from the glass) over
    ``brake_time``: the pectoral fins brake the fish as it nears the glass. inf where
    the fish swims away from or along the glass, or ``brake_time`` is 0 (off).
    """
    local, f = _local(tank, pos, fwd)
    if _round(tank):  # one round pane: the gap R - r and the cosine toward its normal
        r, normal = radial(local, f)
        gap = tank.size[0] / 2.0 - r - 0.5 * length
        return glass_limit(gap[None], _dot(normal, f)[None], brake_time)
    gap = tank.size[:2, None] / 2.0 - np.abs(local[:2]) - 0.5 * length
    out = np.sign(local[:2]) * f[:2]  # cosine toward each pane the fish is nearer
    return glass_limit(gap, out, brake_time)


def glass_limit(gap: np.ndarray, out: np.ndarray, brake_time: np.ndarray) -> np.ndarray:
    """H4 from the gaps to the x and y panes nearer (2, n) and the cosines toward them
    (2, n) (``glass_speed_limit``, for a step that has them in the tank frame)."""
    closing = (out > CLOSING) & (brake_time > 0)
    safe = np.where(closing, out * brake_time, 1.0)
    limit = np.where(closing, np.maximum(gap, 0.0) / safe, np.inf)
    return limit.min(axis=0)


def depth_band(tank: Box, pos: np.ndarray, fwd: np.ndarray, length: np.ndarray,
               centre: np.ndarray, width: np.ndarray, weight: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Return to the depth band, shares of the tank height from the bottom (H2).

    Weight (n,) grows from 0 at the band's edge to ``weight`` one body length out;
    width 0 is off.
    """
    local, f = _local(tank, pos, fwd)
    height = tank.size[2]
    share = local[2] / height + 0.5
    below = np.maximum(centre - width / 2.0 - share, 0.0)
    above = np.maximum(share - centre - width / 2.0, 0.0)
    c = np.clip((below - above) * height / length, -1.0, 1.0)
    heading = _unit(_horizontal(f) + c * _UP)
    return tank.rotation @ heading, weight * np.abs(c) * (width > 0)


def bottom_affinity(tank: Box, pos: np.ndarray, fwd: np.ndarray, length: np.ndarray,
                    affinity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Down to the sand and along it, one body length above the bottom (H3).

    The heading dives (up to 45 degrees) while higher, levels at 1 BL and climbs
    below it; its weight is ``affinity`` throughout (0 = off).
    """
    local, f = _local(tank, pos, fwd)
    above = local[2] + tank.size[2] / 2.0
    c = np.clip((above - length) / length, -1.0, 1.0)
    heading = _unit(_horizontal(f) - c * _UP)
    return tank.rotation @ heading, np.array(affinity, dtype=float)


def cover_affinity(obstacles: Distances, pos: np.ndarray, fwd: np.ndarray,
                   length: np.ndarray, affinity: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Toward the rocks and around them one body length from the surface (H1).

    The distance and outward normal come from the obstacles' signed-distance grid;
    weight ``affinity`` (0 = off).
    """
    d, normal = obstacles.sample(pos)
    heading = hold_distance(fwd, normal, d, length, length)
    return heading, np.array(affinity, dtype=float)
