"""Beyond the paper: a fish that a hard constraint pushes turns toward where it goes.

The constraints (``constraints.py``) move a fish's centre where the soft steering failed;
on their own they slide it sideways (pressed against another body, it would move up to
90 degrees off its body axis). C7 turns the body as well:

- C7: with d the step's realised displacement (the swim, speed dt f, plus every push),
  its climb held within the pitch limit (``reachable``), u = d / |d| and beta the angle
  between the axis f and u, a fish that another fish pushed (its body or the minimum
  distance; the glass and the rocks alone turn none) moving faster than ``SLIP_SPEED``
  body lengths per second with beta above the slip limit alpha (``collision.max_slip``)
  turns, in the plane of f and u, to beta' = max(alpha, beta - omega dt):
  f' = cos(beta') u + sin(beta') unit(f - (f . u) u), omega = ``TURN_RATE``. Its yaw and
  pitch become those of f' (pitch within its limit); its centre stays where the
  constraints put it. A turn that would bring the body nearer another than the skin
  (and nearer than before) is not made, and a turn rate opposed to the turn stops
  (``stop_opposed``): the push stops a turn into what pushed it.
- With C7 on, the bodies' and the minimum distance's pushes are shared by who closed the
  gap (C6b, ``collision.closing_share``) and leave the thinner skin ``SKIN``: the fish
  that swam into another takes the push. The minimum distance (a rule of the school,
  not a body) moves a fish at most max(``PUSH_FLOOR`` L, ``PUSH_SLANT`` u) dt a step:
  no push on its own carries a fish more than 30 degrees off its swim, and a still fish
  is nudged, not thrown (the rest of the distance is made up over the next steps).

Arrays are (3, n), one column per fish, as in the state.

Equation codes (R, C, H): docs/MODEL.md#equation-codes.
"""

from __future__ import annotations

import numpy as np

SKIN = 0.2  # the bodies' skin (collision.SKIN 0.3) while C7 is on: thinner, so that the
# school packs as close as the meshes allow
SLIP_SPEED = 0.5  # BL/s of realised motion below which a push turns nothing (C7)
TURN_RATE = 10.5  # rad/s, the most C7 turns a fish (10 degrees a step at 60 Hz)
PUSH_FLOOR = 0.5  # BL/s: the minimum distance moves a fish at most this fast ...
PUSH_SLANT = 0.577  # ... or tan(30 degrees) of its own speed, whichever is more (C6b)
TURN_EPS = 1e-9  # rad: a smaller turn (a pitch held at its limit) is rounding, no turn
_UP = np.array([0.0, 0.0, 1.0])


def follow(fwd: np.ndarray, motion: np.ndarray, least: np.ndarray, cos_max: np.ndarray,
           cap: float) -> tuple[np.ndarray, np.ndarray]:
    """The turned axes f' (3, n) and which fish turned (n,) (C7).

    ``fwd`` are the unit axes f, ``motion`` the displacements d, ``least`` (n,) the
    displacement below which nothing turns, ``cos_max`` (n,) the cosine of the slip
    limit alpha (below -1: never), ``cap`` the largest turn (radians). Fish that need
    no turn keep f.
    """
    dist = np.sqrt(np.einsum("ij,ij->j", motion, motion))
    u = motion / np.maximum(dist, 1e-300)
    c = np.einsum("ij,ij->j", fwd, u)
    turned = (dist > least) & (c < cos_max)
    if not turned.any():
        return fwd, turned
    f, u, c = fwd[:, turned], u[:, turned], c[turned]
    side = f - c * u  # the part of f across the motion
    norm = np.sqrt(np.einsum("ij,ij->j", side, side))
    back = norm < 1e-9  # f exactly against the motion: turn about the vertical
    if back.any():
        across = np.cross(u[:, back], _UP, axisa=0, axisc=0)
        flat = np.einsum("ij,ij->j", across, across) < 1e-18
        across[:, flat] = np.array([[0.0], [1.0], [0.0]])
        side[:, back] = across
        norm[back] = np.sqrt(np.einsum("ij,ij->j", across, across))
    beta = np.arccos(np.clip(c, -1.0, 1.0))
    beta = np.maximum(np.arccos(cos_max[turned]), beta - cap)
    out = fwd.copy()
    out[:, turned] = np.cos(beta) * u + np.sin(beta) * (side / norm)
    return out, turned


def reachable(motion: np.ndarray, max_pitch: np.ndarray) -> np.ndarray:
    """Displacements (3, n) with their climb held within +-``max_pitch`` of level: the
    nearest direction a fish can point its body along (straight up or down: none)."""
    rise = np.tan(max_pitch) * np.hypot(motion[0], motion[1])
    return np.stack([motion[0], motion[1], np.clip(motion[2], -rise, rise)])


def stop_opposed(rate: np.ndarray, turn: np.ndarray, turned: np.ndarray) -> None:
    """A pushed fish's turn rate (n,), in place, set to 0 where C7 turns it (``turn``,
    radians, for the fish ``turned``) the other way by more than rounding (``TURN_EPS``):
    the push stops a turn into what pushed it, so the fish does not turn back into it at
    the next step."""
    rate[turned & (rate * turn < 0.0) & (np.abs(turn) > TURN_EPS)] = 0.0


def angles(fwd: np.ndarray, yaw: np.ndarray, max_pitch: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Yaw (continuous with ``yaw``, unwrapped) and pitch (within +-``max_pitch``) of
    unit axes ``fwd`` (3, m)."""
    new = np.arctan2(fwd[1], fwd[0])
    yaw_out = yaw + (new - yaw + np.pi) % (2.0 * np.pi) - np.pi
    pitch = np.arcsin(np.clip(fwd[2], -1.0, 1.0))
    return yaw_out, np.clip(pitch, -max_pitch, max_pitch)
