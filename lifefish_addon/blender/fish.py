"""The fish side of a bake: collecting the fish and discovering their rigs."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import re
from dataclasses import dataclass, field
from functools import lru_cache

import bpy
import numpy as np

from ..core import mapping, rig
from ..core.params import FishParams, ParamError
from .errors import BakeError
from .props import params_to_dict

FISH_TYPES = {"ARMATURE", "MESH", "EMPTY"}
FIN_WORDS = ("caudal", "tail", "fin")
NOT_CAUDAL = ("pectoral", "dorsal", "anal", "pelvic", "ventral", "adipose")
SPINE_WORD, HEAD_WORD, PECTORAL_WORD = "spine", "head", "pectoral"
LOC, ROT, SCALE = "location", "rotation_quaternion", "scale"
OBJECT_CHANNELS = [(LOC, i) for i in range(3)] + [(ROT, i) for i in range(4)]
SCALE_CHANNELS = [(SCALE, i) for i in range(3)]  # keyed once (Size from Mesh)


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
    model: Model | None = None  # what its mesh says (None: nothing to read)
    fin_tilt: float = 0.0  # degrees between the fin's swing axis and the model's up
    size: float | None = None  # Size from Mesh: the scale factor to key (None: no key)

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


@dataclass(frozen=True)
class Model:
    """What a fish's mesh says about it: the reading in its own space, and the read
    length, width and height in metres (world scale and unit scale applied)."""

    reading: rig.RigReading
    length: float
    width: float
    height: float

    @property
    def thickness(self) -> float:
        """The body's diameter as a round capsule sees it: its larger cross extent."""
        return max(self.width, self.height)

    def summary(self) -> str:
        r = self.reading
        return (f"Forward {rig.label(r.forward)}, Up {rig.label(r.up)}, "
                f"{1000 * self.length:.1f} x {1000 * self.width:.1f} x "
                f"{1000 * self.height:.1f} mm")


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
    matrix = tuple(map(tuple, obj.data.bones[name].matrix_local))
    if axis == "AUTO":
        job.fin_index, job.fin_sign, job.fin_tilt = _fin_axis(matrix, job.forward, job.up)
    else:
        job.fin_index = "XYZ".index(axis[-1])
        job.fin_sign = -1.0 if axis.startswith("NEG") else 1.0
        job.fin_tilt = rig.tilt(np.array(matrix), job.fin_index, job.forward, job.up)
    job.fin_bone = name


@lru_cache(maxsize=256)
def _fin_axis(matrix: tuple, forward: str, up: str) -> tuple[int, float, float]:
    """``rig.swing`` once per rig (a school shares its armature)."""
    return rig.swing(np.array(matrix), forward, up)


def fin_problem(obj, job: FishJob) -> str | None:
    """The clause of a fin that swings in a tilted plane (``rig.tilt_problem``)."""
    if job.fin_bone is None:
        return None
    auto_fixes = obj.lifefish.fin_axis != "AUTO" and _fin_axis(
        tuple(map(tuple, obj.data.bones[job.fin_bone].matrix_local)), job.forward,
        job.up)[2] <= rig.TILT_TOLERANCE
    return rig.tilt_problem(job.fin_bone, job.fin_tilt, auto_fixes)


def resolve_axes(obj, model: Model | None) -> tuple[str, str, list[str]]:
    """Forward and up for the bake (Auto: the model's, else +X and +Z) and the clauses
    of explicit settings the model disagrees with (``rig.problems``)."""
    lf = obj.lifefish
    fwd = None if lf.forward_axis == "AUTO" else lf.forward_axis
    up = None if lf.up_axis == "AUTO" else lf.up_axis
    r = None if model is None else model.reading
    clauses = [] if r is None else rig.problems(r, fwd, up)
    forward = fwd or (r.forward if r else "POS_X")
    if up is None:
        up = next(a for a in ((r.up,) if r else ()) + ("POS_Z", "POS_Y")
                  if a[-1] != forward[-1])
    if forward[-1] == up[-1]:
        how = "" if fwd else f" (Forward Auto reads {rig.label(forward)} from the mesh)"
        raise BakeError(f"Fish '{obj.name}': forward ({forward}) and up ({up}) must be "
                        f"different axes{how}: fix them in LifeFish > Fish")
    return forward, up, clauses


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


# --- reading the model ---------------------------------------------------------------

def _meshes(obj, kids: dict | None = None) -> list:
    """The meshes that draw a fish: itself when a mesh, else its mesh children
    (``kids``: parent name -> children, made once for a school)."""
    if obj.type == "MESH":
        return [obj]
    if kids is None:
        return [c for c in obj.children_recursive if c.type == "MESH"]
    out, todo = [], list(kids.get(obj.name, ()))
    while todo:
        c = todo.pop()
        out += [c] if c.type == "MESH" else []
        todo += kids.get(c.name, ())
    return sorted(out, key=lambda c: c.name)


def _children(objects) -> dict:
    kids: dict = {}
    for o in objects:
        if o.parent is not None:
            kids.setdefault(o.parent.name, []).append(o)
    return kids


@contextlib.contextmanager
def undeformed(fish, kids: dict, view_layer):
    """The meshes of the armature fish among ``fish`` undeformed for a while (their
    Armature modifiers off: the rest shape, whatever the pose or its keys), then as
    they were. The view layer is evaluated either way (fish just made by Add School
    have no evaluated meshes yet)."""
    mods = [x for o in fish if o.type == "ARMATURE" for m in _meshes(o, kids)
            for x in m.modifiers if x.type == "ARMATURE" and x.object == o
            and x.show_viewport]
    try:
        for x in mods:
            x.show_viewport = False
        view_layer.update()
        yield
    finally:
        if mods:
            for x in mods:
                x.show_viewport = True
            view_layer.update()


def _mesh_points(ev, exact: bool) -> np.ndarray:
    if not exact:
        return np.array([tuple(c) for c in ev.bound_box], float)
    me = ev.to_mesh()
    try:
        co = np.empty(3 * len(me.vertices), np.float32)
        me.vertices.foreach_get("co", co)
    finally:
        ev.to_mesh_clear()
    return co.reshape(-1, 3).astype(np.float64)


def _relative(child, obj) -> np.ndarray:
    """The child's matrix in ``obj``'s space, from the local transforms down the chain
    (exact, and the same on every frame); from world matrices where a link is not a
    plain object parent or has constraints."""
    m, c = np.eye(4), child
    while c is not None and c != obj:
        if c.parent_type != "OBJECT" or len(c.constraints):
            return np.linalg.inv(np.array(obj.matrix_world)) @ np.array(child.matrix_world)
        m = np.array(c.matrix_parent_inverse) @ np.array(c.matrix_basis) @ m
        c = c.parent
    return m


def _parts(obj, exact: bool, kids: dict | None):
    """(meshes, their matrices in the fish's space, a key shared by linked copies)."""
    meshes = _meshes(obj, kids)
    try:
        rels = [_relative(m, obj) for m in meshes]
    except np.linalg.LinAlgError:
        return None
    key = (getattr(obj.data, "name", ""), obj.type, exact, tuple(
        (m.data.name, tuple(np.round(r, 9).ravel()), tuple(x.name for x in m.modifiers))
        for m, r in zip(meshes, rels)))
    return meshes, rels, key


def _points(obj, meshes, rels, depsgraph, exact: bool):
    pts = []
    for m, rel in zip(meshes, rels):
        p = _mesh_points(m.evaluated_get(depsgraph), exact)
        if len(p):
            pts.append(p @ rel[:3, :3].T + rel[:3, 3])
    if not pts and obj.type == "ARMATURE" and len(obj.data.bones):
        pts = [np.array([tuple(v) for b in obj.data.bones for v in (b.head_local,
                                                                    b.tail_local)])]
    out = np.concatenate(pts) if pts else None
    return out if out is not None and len(out) >= 2 else None


def model_points(obj, depsgraph, exact: bool = True):
    """The fish's evaluated mesh vertices in its own space (``exact=False``: bound box
    corners); an armature without meshes: its bones' ends; None when nothing to read.
    """
    parts = _parts(obj, exact, None)
    return None if parts is None else _points(obj, *parts[:2], depsgraph, exact)


def fin_tip(obj) -> np.ndarray | None:
    """The caudal fin bone's tail end in armature space (None: no armature or fin)."""
    if obj.type != "ARMATURE":
        return None
    try:
        return np.array(obj.data.bones[find_fin_bone(obj)].tail_local)
    except BakeError:
        return None


def read_model(obj, points, matrix: np.ndarray, unit: float,
               cache: dict | None = None) -> Model | None:
    """What the fish's ``points`` say, placed by its rest world ``matrix`` (4x4, Blender
    units) with ``unit`` metres per Blender unit; None without points.

    ``cache`` keeps the readings of a school's copies (the same points, fin and up).
    """
    if points is None:
        return None
    m = np.asarray(matrix, float)[:3, :3]
    try:
        world_up = np.linalg.solve(m, [0.0, 0.0, 1.0])
    except np.linalg.LinAlgError:
        return None
    cache = {} if cache is None else cache
    fin_key = ("fin", getattr(obj.data, "name", ""), obj.type, obj.lifefish.fin_bone)
    if fin_key not in cache:
        cache[fin_key] = fin_tip(obj)
    tip = cache[fin_key]
    key = (id(points), None if tip is None else tuple(tip),
           tuple(np.round(world_up / np.linalg.norm(world_up), 6)))
    if key not in cache:
        cache[key] = rig.read(points, tip, world_up)
    r = cache[key]
    scale = np.linalg.norm(m, axis=0) * unit
    along = {a: scale["XYZ".index(a[-1])] for a in (r.forward, r.up)}
    side = scale[3 - "XYZ".index(r.forward[-1]) - "XYZ".index(r.up[-1])]
    return Model(r, r.length * along[r.forward], r.width * side, r.height * along[r.up])


def read_models(objects, view_layer, matrix_of, unit: float) -> list:
    """What each fish's meshes say (``Model`` or None), read in the rest shape.

    ``matrix_of(obj)`` is the fish's rest world matrix; linked copies are read once.
    """
    objects = list(objects)
    kids = _children(view_layer.objects)
    parts = [_parts(o, True, kids) for o in objects]
    first: dict = {}  # one fish per rig is read, its copies share its points
    for i, pr in enumerate(parts):
        if pr is not None:
            first.setdefault(pr[2], i)
    with undeformed([objects[i] for i in first.values()], kids, view_layer):
        dg = view_layer.depsgraph
        points = {k: _points(objects[i], *parts[i][:2], dg, True)
                  for k, i in first.items()}
    reads: dict = {}
    return [None if pr is None else read_model(o, points[pr[2]], matrix_of(o), unit, reads)
            for o, pr in zip(objects, parts)]


def grouped(problems: dict) -> list[str]:
    """One line per clause: 'Fish 'A', 'B' and 3 more: clause'."""
    out = []
    for clause, names in problems.items():
        who = ", ".join(f"'{n}'" for n in names[:3])
        more = f" and {len(names) - 3} more" if len(names) > 3 else ""
        out.append(f"Fish {who}{more}: {clause}")
    return out
