"""Reading a fish model's own axes and size from its geometry, and checking settings.

Pure numpy (the Blender layer passes the points in the rig's space): the longest axis
of the bounds is the body's length, the head the end away from the caudal fin's tip,
up the axis the rest pose holds vertical (or, failing that, the taller of the two
others: fish are narrower than they are tall), and the fin bone's swing axis the bone
axis nearest to up, with the angle its roll leaves between the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from . import rng, traits
from .mapping import axis_vector, fin_axis, model_basis
from .params import FishParams

NAMES = "XYZ"
LENGTH_TOLERANCE = 0.10  # a body length further than this from the mesh's is warned about
TILT_TOLERANCE = 10.0  # degrees of fin swing-plane tilt worth a warning
END_SHARE = 0.2  # the share of the length at each end compared for the head's width
UP_FROM_POSE = 0.5  # the rest pose names up when world up lies this far off the length


def axis_name(index: int, sign: float) -> str:
    """'POS_Y' for (1, +1), 'NEG_X' for (0, -1)."""
    return ("POS_" if sign >= 0 else "NEG_") + NAMES[index]


def label(axis: str) -> str:
    """'+Y' for 'POS_Y' (as the panel writes it)."""
    return ("+" if axis.startswith("POS") else "-") + axis[-1]


@dataclass(frozen=True)
class RigReading:
    """What a model says about itself, in its own (rig) space and units.

    ``head_from`` is 'fin' (the fin's tip is the tail), 'shape' (the wider end is the
    head) or 'none' (no telling: +); ``up_from`` is 'pose' (held vertical at rest) or
    'shape' (the taller side).
    """

    forward: str
    up: str
    length: float
    width: float
    height: float
    head_from: str
    up_from: str


def head_sign(points: np.ndarray, axis: int, side: int, tail=None) -> tuple[float, str]:
    """+1 when the head is at the + end of ``axis``, and how that was decided.

    With the fin's tip (``tail``) the head is the far end from it; without, the head
    is the end whose last ``END_SHARE`` of the length is wider along ``side`` (a
    caudal fin is thin sideways, a head is not).
    """
    x = points[:, axis]
    lo, hi = float(x.min()), float(x.max())
    mid, length = (lo + hi) / 2, hi - lo
    if tail is not None and abs(tail[axis] - mid) > 0.05 * length:
        return (-1.0 if tail[axis] > mid else 1.0), "fin"
    cut = END_SHARE * length
    widths = []
    for end in (x >= hi - cut, x <= lo + cut):
        s = points[end, side]
        widths.append(float(s.max() - s.min()) if len(s) else 0.0)
    if abs(widths[0] - widths[1]) > 0.1 * max(widths + [1e-12]):
        return (1.0 if widths[0] > widths[1] else -1.0), "shape"
    return 1.0, "none"


def up_axis(extent: np.ndarray, forward: int, world_up=None) -> tuple[int, float, str]:
    """The up axis (index, sign) of the two across ``forward``, and how it was decided.

    ``world_up`` is the world's up direction in the rig's space at rest: the axis
    nearest to it when the body is not held near vertical, else the taller side (+).
    """
    others = [i for i in range(3) if i != forward]
    if world_up is not None:
        w = np.asarray(world_up, float)
        w = w / (np.linalg.norm(w) or 1.0)
        if math.hypot(*w[others]) >= UP_FROM_POSE:
            i = max(others, key=lambda k: abs(w[k]))
            return i, float(np.sign(w[i])) or 1.0, "pose"
    i = max(others, key=lambda k: (extent[k], -k))
    return i, 1.0, "shape"


def read(points: np.ndarray, tail=None, world_up=None) -> RigReading:
    """The model's forward and up axes, length, width and height from its points.

    ``points`` (N, 3) are the model's (rest) vertices or bounds corners in the rig's
    space, ``tail`` the caudal fin bone's tip there (or None), ``world_up`` the world's
    up direction in that space at rest (or None).
    """
    p = np.asarray(points, float).reshape(-1, 3)
    if len(p) < 2:
        raise ValueError("a model needs at least two points to read its axes")
    extent = p.max(axis=0) - p.min(axis=0)
    fwd = int(np.argmax(extent))
    up, up_sign, up_from = up_axis(extent, fwd, world_up)
    side = 3 - fwd - up
    sign, head_from = head_sign(p, fwd, side, None if tail is None else np.asarray(tail))
    return RigReading(axis_name(fwd, sign), axis_name(up, up_sign), float(extent[fwd]),
                      float(extent[side]), float(extent[up]), head_from, up_from)


def tilt(bone_matrix: np.ndarray, index: int, forward: str, up: str) -> float:
    """Degrees between the bone's axis ``index`` and the model's up axis made square to
    the bone: how far a rotation about that axis tilts the swing plane off level (the
    bone's roll, as far as it turns the axis off up). 0 for a bone along up.
    """
    b = np.asarray(bone_matrix, float)[:3, :3]
    b = b / np.linalg.norm(b, axis=0)
    u = model_basis(forward, up)[:, 2]
    u = u - (u @ b[:, 1]) * b[:, 1]
    n = float(np.linalg.norm(u))
    if n < 1e-9 or index == 1:  # along up, or the bone's own length axis (a twist)
        return 0.0 if n < 1e-9 else 90.0
    return math.degrees(math.acos(min(1.0, abs(float(b[:, index] @ u)) / n)))


def swing(bone_matrix: np.ndarray, forward: str, up: str) -> tuple[int, float, float]:
    """The fin bone's Euler index and sign (``mapping.fin_axis``) and its swing plane's
    tilt in degrees (``tilt``)."""
    index, sign = fin_axis(bone_matrix, forward, up)
    return index, sign, tilt(bone_matrix, index, forward, up)


def tilt_problem(bone: str, degrees: float, auto_fixes: bool) -> str | None:
    """A clause when the fin's swing plane is tilted over ``TILT_TOLERANCE`` degrees;
    ``auto_fixes``: Fin Axis Auto would swing it level (an explicit axis was chosen)."""
    if degrees <= TILT_TOLERANCE:
        return None
    fix = "set Fin Axis to Auto" if auto_fixes else (
        "roll the bone so that its X or Z axis points up (Edit Mode: Armature > Bone "
        "Roll > Recalculate, Global +Z Axis)")
    return (f"fin bone '{bone}' turns about an axis {degrees:.0f} degrees off the fish's "
            f"up axis, so the tail swings in a plane tilted {degrees:.0f} degrees: {fix}")


def problems(reading: RigReading, forward: str | None, up: str | None) -> list[str]:
    """What is wrong with explicit Forward / Up settings (None: Auto) for this model.

    Each is a clause for a one-line warning: what the setting does and the fix.
    """
    out: list[str] = []
    if forward is not None:
        f, r = axis_vector(forward), axis_vector(reading.forward)
        if abs(f @ r) < 0.5:
            out.append(f"Forward is {label(forward)} but the model is longest along "
                       f"{reading.forward[-1]} (head at {label(reading.forward)}), so it "
                       f"swims sideways: set Forward to {label(reading.forward)} or Auto")
        elif f @ r < 0 and reading.head_from != "none":
            out.append(f"Forward is {label(forward)} but the head is at "
                       f"{label(reading.forward)} (the {_why_head(reading)}), so it "
                       f"swims tail first: set Forward to {label(reading.forward)} or Auto")
    if up is not None:
        u = axis_vector(up)
        if abs(u @ axis_vector(reading.forward)) > 0.5:
            out.append(f"Up is {label(up)}, along the model's length: set Up to "
                       f"{label(reading.up)} or Auto")
        elif abs(u @ axis_vector(reading.up)) < 0.5:
            out.append(f"Up is {label(up)} but the model's up is {label(reading.up)} "
                       f"({_why_up(reading)}), so it swims on its side: set Up to "
                       f"{label(reading.up)} or Auto")
        elif u @ axis_vector(reading.up) < 0 and reading.up_from == "pose":
            out.append(f"Up is {label(up)} but the model's up is {label(reading.up)} "
                       f"(vertical at rest), so it swims upside down: set Up to "
                       f"{label(reading.up)} or Auto")
    return out


def _why_head(r: RigReading) -> str:
    return "tail fin bone ends at the other end" if r.head_from == "fin" else \
        "wider end"


def _why_up(r: RigReading) -> str:
    return "vertical at rest" if r.up_from == "pose" else "its taller side"


def length_problem(body_length: float, mesh_length: float) -> str | None:
    """A clause when the simulated body length is over 10% off the model's (metres)."""
    if mesh_length <= 0 or abs(body_length / mesh_length - 1) <= LENGTH_TOLERANCE:
        return None
    return (f"Body Length is {body_length:.3g} m but the model is {mesh_length:.3g} m "
            f"long ({100 * (body_length / mesh_length - 1):+.0f}%), so bodies overlap or "
            f"keep apart: set Caudal Fin > Body Length to {mesh_length:.3g} or scale "
            "the model")


def size_factors(fish: list[FishParams], seed: int, fish_seeds) -> np.ndarray:
    """Each fish's own size factor, as the simulation draws it from its Variety
    (``traits.per_fish``): its simulated body length is Body Length times this."""
    keys = rng.fish_keys(seed, np.asarray(fish_seeds, dtype=np.int64))
    drawn = traits.per_fish(list(fish), keys).fin.body_length
    return drawn / np.array([f.fin.body_length for f in fish])


def sized(fish: FishParams, length: float, thickness: float) -> FishParams:
    """``fish`` (FishParams) with the model's ``length`` (m) as Body Length (each fish
    then swims at that times its own size factor, ``size_factors``) and the model's
    ``thickness`` (m) as Body Thickness in body lengths (at most 1)."""
    lo, hi = 0.001, 10.0
    if not lo <= length <= hi:
        raise ValueError(f"the model is {length:.4g} m long, outside the {lo:g}-{hi:g} m "
                         "a body length may be")
    tau = min(1.0, thickness / length)
    return replace(fish, fin=replace(fish.fin, body_length=float(length)),
                   collision=replace(fish.collision, thickness=float(tau)))
