"""Per-fish parameter arrays: the presets of a school stacked, with individual variety,
in one typed run context (``Traits``: a group per parameter group, angles in radians)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from types import SimpleNamespace

import numpy as np

from . import rng
from .params import GROUPS, FishParams

DEG = math.pi / 180.0  # presets give angles in degrees
FULL_TURN = 360.0 * DEG
_VARIETY_COUNTER = 1 << 40  # counters reserved for per-fish variety factors


def unique(fish: list[FishParams]) -> tuple[list[FishParams], np.ndarray]:
    """Distinct parameter sets and, per fish, the index of its set."""
    index: dict[FishParams, int] = {}
    which = np.array([index.setdefault(f, len(index)) for f in fish], dtype=np.int64)
    return list(index), which


class Group(SimpleNamespace):
    """One parameter group's per-fish arrays (N,), by field name (``P.fin.body_length``)."""


@dataclass(frozen=True)
class Traits:
    """The school's parameters, one array (N,) per field, grouped as in ``params.GROUPS``,
    in SI units with every angle in radians (a field in "deg" is converted here, once;
    "deg/(rad/s)" becomes rad per rad/s; "deg/deg" is a ratio and stays). ``cum`` holds
    the cumulative rows of the two Markov matrices, (N, mode, from, to)."""

    selection: Group
    accelerate: Group
    glide: Group
    brake: Group
    senses: Group
    posture: Group
    actuator: Group
    fin: Group
    individual: Group
    schooling: Group
    obstacle: Group
    startle: Group
    goal: Group
    body: Group
    collision: Group
    habitat: Group
    cum: np.ndarray

    def field(self, name: str) -> np.ndarray:
        """A field's per-fish array by its name (names are unique across the groups)."""
        for gname in GROUPS:
            group = getattr(self, gname)
            if hasattr(group, name):
                return getattr(group, name)
        raise KeyError(f"no parameter field named {name!r}")

    def subset(self, index) -> Traits:
        """The same traits for the fish ``index`` picks (a slice or an index array)."""
        groups = {g: Group(**{k: v[index] for k, v in vars(getattr(self, g)).items()})
                  for g in GROUPS}
        return Traits(**groups, cum=self.cum[index])


ANGLE_UNITS = ("deg", "deg/(rad/s)")  # fields converted to radians by per_fish


def per_fish(fish: list[FishParams], keys: np.ndarray) -> Traits:
    """Per-fish parameter arrays, with each fish's individual variety applied."""
    sets, which = unique(fish)
    a: dict[str, np.ndarray] = {}
    home: dict[str, tuple[str, str]] = {}
    for gname in GROUPS:
        for f in fields(GROUPS[gname]):
            a[f.name] = np.asarray([getattr(getattr(fp, gname), f.name) for fp in sets],
                                   dtype=np.float64)[which]
            home[f.name] = (gname, f.metadata.get("unit", ""))
    var = a["variety"]
    for slot, name in enumerate(("force", "mass", "max_speed", "max_angular_speed",
                                 "a_phi", "body_length")):
        factor = 1.0 + var * rng.symmetric(keys, _VARIETY_COUNTER, slot)
        a[name] = a[name] * factor
        if name == "force":  # T2's own turn force: the same fish, the same strength
            a["turn_force"] = a["turn_force"] * factor
    a["a_phi"] = np.minimum(a["a_phi"], 89.0)
    mats = np.stack([a["free_matrix"], a["target_matrix"]], axis=1)
    groups: dict[str, Group] = {g: Group() for g in GROUPS}
    for name, value in a.items():
        gname, unit = home[name]
        setattr(groups[gname], name, value * DEG if unit in ANGLE_UNITS else value)
    return Traits(**groups, cum=np.cumsum(mats, axis=3))
