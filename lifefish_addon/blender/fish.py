"""The fish side of a bake: collecting the fish and discovering their rigs."""

from __future__ import annotations

import dataclasses
import json
import re
from dataclasses import dataclass, field
from functools import lru_cache

import bpy
import numpy as np

from ..core import mapping
from ..core.params import FishParams, ParamError
from .errors import BakeError
from .props import params_to_dict

FISH_TYPES = {"ARMATURE", "MESH", "EMPTY"}
FIN_WORDS = ("caudal", "tail", "fin")
NOT_CAUDAL = ("pectoral", "dorsal", "anal", "pelvic", "ventral", "adipose")
SPINE_WORD, HEAD_WORD, PECTORAL_WORD = "spine", "head", "pectoral"
LOC, ROT = "location", "rotation_quaternion"
OBJECT_CHANNELS = [(LOC, i) for i in range(3)] + [(ROT, i) for i in range(4)]


@dataclass
class FishJob:
    """One fish to bake, with everything resolved before simulating."""

    obj: object
    params: FishParams
    seed: int
    forward: str
    up: str
    fin_bone: str | None = None
    fin_index: int = -1
    fin_sign: float = 1.0
    parent_space: np.ndarray | None = None  # (4,4) or (T,4,4), Blender units
    start_matrix: np.ndarray = field(default_factory=lambda: np.eye(4))
    bones: list = field(default_factory=list)  # BoneChannel: spine, head, pectoral
    delta_location: np.ndarray = field(default_factory=lambda: np.zeros(3))
    delta_quaternion: np.ndarray = field(default_factory=lambda: np.array([1.0, 0, 0, 0]))

    @property
    def fin_path(self) -> str | None:
        return None if self.fin_bone is None else fin_data_path(self.fin_bone)


@dataclass
class BoneChannel:
    """One body bone to key: ``sign * res.extra[source][:, fish(, column)]``.

    ``source`` is 'spine_angle' (with ``column`` 0..2, front to rear), 'head_angle' or
    'pectoral_angle'; ``index`` is the bone's Euler component.
    """

    bone: str
    source: str
    index: int
    sign: float
    column: int = -1

    @property
    def path(self) -> str:
        return fin_data_path(self.bone)


def fin_data_path(bone: str) -> str:
    return f'pose.bones["{bpy.utils.escape_identifier(bone)}"].rotation_euler'


def kind(obj) -> str:
    """'a camera', 'a light', ... for messages."""
    t = obj.type.lower().replace("_", " ")
    return f"an {t}" if t[0] in "aeiou" else f"a {t}"


# --- collecting and checking ---------------------------------------------------------

def collect(scene, selected=None) -> tuple[list, list[str]]:
    """The fish to bake: enabled fish of the scene, or of ``selected`` when given."""
    warnings: list[str] = []
    pool = list(scene.objects) if selected is None else list(selected)
    fish = [o for o in pool if o.lifefish.enabled]
    others = [] if selected is None else [o for o in pool if not o.lifefish.enabled]
    tank = scene.lifefish.tank
    for o in others:
        parent_is_fish = o.parent is not None and o.parent.lifefish.enabled
        if o.type not in FISH_TYPES:
            warnings.append(f"'{o.name}' is {kind(o)}, not a fish: ignored")
        elif not parent_is_fish and o != tank:
            warnings.append(f"'{o.name}' is not a LifeFish fish (tick Fish in the "
                            "LifeFish panel to make it one): ignored")
    if not fish:
        where = "selected" if selected is not None else "enabled"
        hint = (" ".join(warnings) + " ") if warnings else ""
        raise BakeError(f"Nothing to bake: no {where} fish. {hint}Make a fish by "
                        "selecting an armature or mesh and ticking Fish in the LifeFish "
                        "panel, or use Add School.")
    for o in fish:
        if o.type not in FISH_TYPES:
            raise BakeError(f"'{o.name}' is {kind(o)} and cannot be a fish: untick Fish "
                            "on it (fish are armatures, meshes or empties)")
        if o.library is not None or (o.override_library is not None
                                     and o.override_library.is_system_override):
            lib = o.library.filepath if o.library else o.override_library.reference.name
            raise BakeError(f"Fish '{o.name}' is linked from '{lib}' and read-only: make "
                            "it local or an editable library override (Object > Library "
                            "Override > Make) to bake it")
        if o.name not in scene.objects:
            raise BakeError(f"Fish '{o.name}' is not in scene '{scene.name}'")
    names = {o.name for o in fish}
    for o in fish:
        p = o.parent
        while p is not None:
            if p.name in names:
                raise BakeError(f"Fish '{o.name}' is parented to fish '{p.name}', which "
                                "is baked too: unparent it (Alt+P, Keep Transform)")
            p = p.parent
    actions: dict = {}
    for o in fish:
        act = o.animation_data.action if o.animation_data else None
        if act is not None:
            if act.name in actions:
                raise BakeError(f"Fish '{o.name}' and '{actions[act.name]}' share the "
                                f"action '{act.name}': make it single-user (Object > "
                                "Relations > Make Single User > Object Animation)")
            actions[act.name] = o.name
    return sorted(fish, key=lambda o: o.name), warnings


def looks_like_fin(name: str) -> int:
    """Score of a bone name as the caudal fin (0: not at all)."""
    n = name.lower()
    if any(w in n for w in NOT_CAUDAL):
        return 0
    for score, word in zip((3, 2, 1), FIN_WORDS):
        if word in n:
            return score
    return 0


def find_fin_bone(obj) -> str:
    """The caudal-fin bone of an armature fish: the chosen one, or found by name."""
    bones = obj.data.bones
    chosen = obj.lifefish.fin_bone
    if chosen:
        if chosen not in bones:
            raise BakeError(f"Fin bone '{chosen}' is not in armature '{obj.name}' (bones: "
                            f"{', '.join(b.name for b in bones) or 'none'}): choose one "
                            "in LifeFish > Fish > Fin Bone")
        return chosen
    scored = [(looks_like_fin(b.name), len(b.parent_recursive), b.name) for b in bones]
    scored = [s for s in scored if s[0] > 0]
    if not scored:
        raise BakeError(f"Armature '{obj.name}' has no bone that looks like a caudal fin "
                        f"(bones: {', '.join(b.name for b in bones) or 'none'}): choose "
                        "the fin bone in LifeFish > Fish > Fin Bone, or rename it to "
                        "contain 'caudal' or 'tail'")
    return max(scored)[2]


def fish_params(obj) -> FishParams:
    """The fish's validated parameters (a school sharing settings validates them once)."""
    try:
        fp = _validated(json.dumps(params_to_dict(obj.lifefish.params)))
    except ParamError as e:
        raise BakeError(f"Fish '{obj.name}': {e}") from None
    return dataclasses.replace(fp, name=obj.lifefish.preset or obj.name)


@lru_cache(maxsize=256)
def _validated(text: str) -> FishParams:
    return FishParams.from_dict(json.loads(text))


def _fin_for(obj, job: FishJob) -> None:
    name = find_fin_bone(obj)
    axis = obj.lifefish.fin_axis
    if axis == "AUTO":
        bone = obj.data.bones[name]
        job.fin_index, job.fin_sign = _fin_axis(tuple(map(tuple, bone.matrix_local)),
                                                job.forward, job.up)
    else:
        job.fin_index = "XYZ".index(axis[-1])
        job.fin_sign = -1.0 if axis.startswith("NEG") else 1.0
    job.fin_bone = name


@lru_cache(maxsize=256)
def _fin_axis(matrix: tuple, forward: str, up: str) -> tuple[int, float]:
    """``mapping.fin_axis`` once per rig (a school shares its armature)."""
    return mapping.fin_axis(np.array(matrix), forward, up)


def bone_side(name: str) -> int:
    """+1 for a left bone (.L, _L, -L, Left), -1 for a right one, 0 when neither."""
    n = name.lower()
    if re.search(r"[._\- ]l$", n) or "left" in n:
        return 1
    if re.search(r"[._\- ]r$", n) or "right" in n:
        return -1
    return 0


def body_bones(obj, job: FishJob) -> list[BoneChannel]:
    """The spine, head and pectoral bones this fish's Body parameters move.

    Spine: bones named like 'spine' (not the fin), front to rear by rest position
    along the model's forward axis, at most 3 (spread over the rig's chain when it has
    more); they swing about the fin's axis rule. Head: the frontmost 'head' bone, a yaw
    about its up-aligned axis. Pectoral: 'pectoral' bones with a side, spread outward.
    """
    body = job.params.body
    bones = obj.data.bones
    fwd = mapping.axis_vector(job.forward)
    taken = {job.fin_bone}
    out: list[BoneChannel] = []

    def front(b):
        return -float(np.asarray(b.head_local) @ fwd)

    if body.spine_amplitude > 0 or body.turn_bend > 0:
        spine = sorted((b for b in bones if SPINE_WORD in b.name.lower()
                        and b.name not in taken), key=lambda b: (front(b), b.name))
        if len(spine) > 3:
            spine = [spine[i] for i in np.round(np.linspace(0, len(spine) - 1, 3)).astype(int)]
        cols = mapping.spine_columns(len(spine))
        for b, col in zip(spine, cols):
            index, sign = mapping.fin_axis(np.array(b.matrix_local), job.forward, job.up)
            out.append(BoneChannel(b.name, "spine_angle", index, sign, col))
            taken.add(b.name)
    if body.spine_amplitude > 0 and body.head_yaw > 0:
        heads = sorted((b for b in bones if HEAD_WORD in b.name.lower()
                        and b.name not in taken), key=lambda b: (front(b), b.name))
        if heads:
            b = heads[0]
            index, sign = mapping.yaw_axis(np.array(b.matrix_local), job.forward, job.up)
            out.append(BoneChannel(b.name, "head_angle", index, sign))
            taken.add(b.name)
    if body.pectoral_amplitude > 0:
        for b in sorted(bones, key=lambda b: b.name):
            side = bone_side(b.name)
            if PECTORAL_WORD in b.name.lower() and side and b.name not in taken:
                index, sign = mapping.pectoral_axis(np.array(b.matrix_local), job.forward,
                                                    job.up, side)
                out.append(BoneChannel(b.name, "pectoral_angle", index, sign))
                taken.add(b.name)
    return out
