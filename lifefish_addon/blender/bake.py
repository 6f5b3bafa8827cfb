"""Bake the school: collect fish, simulate once, map, write keys all or nothing.

Everything is computed and checked before the scene is touched; a failure while
writing puts every F-curve, rotation mode and setting back as it was.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field

import bpy
import numpy as np
from mathutils import Euler, Matrix, Quaternion, Vector

from ..core import mapping
from ..core.params import FishParams, ParamError
from . import keys
from .props import params_to_dict

FISH_TYPES = {"ARMATURE", "MESH", "EMPTY"}
FIN_WORDS = ("caudal", "tail", "fin")
NOT_CAUDAL = ("pectoral", "dorsal", "anal", "pelvic", "ventral", "adipose")
LOC, ROT = "location", "rotation_quaternion"
OBJECT_CHANNELS = [(LOC, i) for i in range(3)] + [(ROT, i) for i in range(4)]


class BakeError(Exception):
    """A problem the user can fix; the message says what is wrong and how to fix it."""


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

    @property
    def fin_path(self) -> str | None:
        return None if self.fin_bone is None else fin_data_path(self.fin_bone)


@dataclass
class Plan:
    """The checked inputs of one bake."""

    scene: object
    jobs: list
    frames: np.ndarray
    fps: float
    unit_scale: float
    tank: object
    food: object
    warnings: list = field(default_factory=list)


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
    try:
        return FishParams.from_dict({"name": obj.lifefish.preset or obj.name,
                                     **params_to_dict(obj.lifefish.params)})
    except ParamError as e:
        raise BakeError(f"Fish '{obj.name}': {e}") from None


def unit_scale(scene) -> float:
    s = scene.unit_settings.scale_length
    if not (math.isfinite(s) and s > 0):
        raise BakeError(f"Scene unit scale {s:g} is not usable: set Scene > Units > Unit "
                        "Scale to a positive number")
    return float(s)


def frame_range(scene) -> tuple[int, int]:
    st = scene.lifefish
    start, end = ((st.frame_start, st.frame_end) if st.use_frame_range
                  else (scene.frame_start, scene.frame_end))
    if end < start:
        where = "LifeFish > Scene > Custom Range" if st.use_frame_range else \
            "the scene's frame range (Output properties)"
        raise BakeError(f"Frame range {start}-{end} ends before it starts: fix {where}")
    return start, end


def scene_fps(scene) -> float:
    r = scene.render
    if r.fps <= 0 or not (r.fps_base > 0 and math.isfinite(r.fps_base)):
        raise BakeError(f"Frame rate {r.fps}/{r.fps_base:g} is not usable: set a positive "
                        "frame rate in Output properties")
    return r.fps / r.fps_base


def tank_of(scene, us: float):
    from ..core.simulate import Tank

    tank = scene.lifefish.tank
    if tank is None:
        raise BakeError("No tank: choose the tank object in LifeFish > Scene > Tank "
                        "(a box-shaped mesh around the water)")
    if tank.name not in scene.objects:
        raise BakeError(f"Tank '{tank.name}' is not in scene '{scene.name}' (deleted?): "
                        "choose the tank again in LifeFish > Scene > Tank")
    if tank.type != "MESH":
        raise BakeError(f"Tank '{tank.name}' is {kind(tank)}, not a mesh: choose a "
                        "box-shaped mesh in LifeFish > Scene > Tank")
    n = len(tank.data.vertices)
    if n == 0:
        raise BakeError(f"Tank '{tank.name}' has no vertices: give it a box mesh")
    co = np.empty(n * 3)
    tank.data.vertices.foreach_get("co", co)
    co = co.reshape(n, 3)
    try:
        return Tank.from_box(mapping.to_metres(np.array(tank.matrix_world), us),
                             co.min(axis=0), co.max(axis=0))
    except ParamError as e:
        raise BakeError(f"Tank '{tank.name}': {e}") from None


def is_animated(obj) -> bool:
    """Whether the object's world matrix may change over time."""
    while obj is not None:
        ad = obj.animation_data
        if ad is not None and (ad.action is not None or len(ad.drivers)
                               or len(ad.nla_tracks)):
            return True
        if len(obj.constraints):
            return True
        obj = obj.parent
    return False


def parent_space(obj) -> np.ndarray | None:
    if obj.parent is None:
        return None
    return np.array(obj.parent.matrix_world) @ np.array(obj.matrix_parent_inverse)


def rest_basis(obj) -> np.ndarray:
    """The fish's own transform before any bake (its current one if never baked)."""
    lf = obj.lifefish
    if not lf.baked:
        return np.array(obj.matrix_basis)
    mode = lf.prev_rotation_mode or "QUATERNION"
    if mode == "QUATERNION":
        rot = Quaternion(lf.rest_quaternion)
    elif mode == "AXIS_ANGLE":
        a = lf.rest_axis_angle
        rot = Quaternion(Vector(a[1:]), a[0])
    else:
        rot = Euler(lf.rest_euler, mode)
    loc = Vector(lf.rest_location) + obj.delta_location
    m = Matrix.LocRotScale(loc, rot.to_matrix(), Vector(obj.scale))
    return np.array(m)


def _fin_for(obj, job: FishJob) -> None:
    name = find_fin_bone(obj)
    axis = obj.lifefish.fin_axis
    if axis == "AUTO":
        bone = obj.data.bones[name]
        job.fin_index, job.fin_sign = mapping.fin_axis(np.array(bone.matrix_local),
                                                       job.forward, job.up)
    else:
        job.fin_index = "XYZ".index(axis[-1])
        job.fin_sign = -1.0 if axis.startswith("NEG") else 1.0
    job.fin_bone = name


def _sample_frames(scene, frames, objs) -> list[np.ndarray]:
    """World matrices (T, 4, 4) of objs at each frame (one frame sweep, restored)."""
    out = [np.empty((len(frames), 4, 4)) for _ in objs]
    old = (scene.frame_current, scene.frame_subframe)
    try:
        for t, f in enumerate(frames):
            scene.frame_set(int(f))
            for k, o in enumerate(objs):
                out[k][t] = np.array(o.matrix_world)
    finally:
        scene.frame_set(old[0], subframe=old[1])
    return out


def plan(scene, objects) -> Plan:
    """Check the scene and the fish; resolve everything the simulation needs."""
    from ..core.simulate import Food

    us = unit_scale(scene)
    start, end = frame_range(scene)
    fps = scene_fps(scene)
    tank = tank_of(scene, us)
    frames = np.arange(start, end + 1, dtype=np.float64)
    jobs: list[FishJob] = []
    warnings: list[str] = []
    for obj in objects:
        lf = obj.lifefish
        if lf.forward_axis[-1] == lf.up_axis[-1]:
            raise BakeError(f"Fish '{obj.name}': forward ({lf.forward_axis}) and up "
                            f"({lf.up_axis}) must be different axes: fix them in "
                            "LifeFish > Fish")
        job = FishJob(obj, fish_params(obj), int(lf.seed), lf.forward_axis, lf.up_axis)
        if obj.type == "ARMATURE":
            _fin_for(obj, job)
        else:
            mod = next((m for m in getattr(obj, "modifiers", ())
                        if m.type == "ARMATURE" and m.object is not None), None)
            hint = (f" it is deformed by armature '{mod.object.name}': make that the fish "
                    "to swing the fin" if mod else "")
            warnings.append(f"'{obj.name}' has no armature: baked location and rotation "
                            f"only, no fin.{hint}")
        if len(obj.constraints):
            warnings.append(f"'{obj.name}' has constraints: they act on top of the baked "
                            "motion")
        if any(abs(x) > 1e-9 for x in obj.delta_rotation_euler) or any(
                abs(x - 1) > 1e-9 for x in obj.delta_scale):
            warnings.append(f"'{obj.name}' has delta transforms: delta location and "
                            "quaternion are compensated, others are not")
        jobs.append(job)

    # One frame sweep for whatever moves on its own: animated parents and food.
    food_objs = []
    food_coll = scene.lifefish.food
    if food_coll is not None:
        food_objs = [o for o in food_coll.all_objects if o.name in scene.objects]
    moving_parents = [j for j in jobs if j.obj.parent is not None and is_animated(j.obj.parent)]
    moving_food = [o for o in food_objs if is_animated(o)]
    sweep = [j.obj.parent for j in moving_parents] + moving_food
    sampled = _sample_frames(scene, frames, sweep) if sweep else []
    for j in jobs:
        j.parent_space = parent_space(j.obj)
    for k, j in enumerate(moving_parents):
        j.parent_space = sampled[k] @ np.array(j.obj.matrix_parent_inverse)
    food = None
    if food_objs:
        if moving_food:
            tracks = {o.name: sampled[len(moving_parents) + k][:, :3, 3]
                      for k, o in enumerate(moving_food)}
            pos = np.stack([tracks[o.name] if o.name in tracks else
                            np.tile(np.array(o.matrix_world.translation), (len(frames), 1))
                            for o in food_objs], axis=1)
            food = Food((frames - start) / fps, pos * us)
        else:
            pos = np.array([o.matrix_world.translation for o in food_objs])
            food = Food(np.zeros(1), pos[None] * us)

    for j in jobs:
        p = j.parent_space
        p0 = np.eye(4) if p is None else (p[0] if p.ndim == 3 else p)
        j.start_matrix = p0 @ rest_basis(j.obj)
        local = tank.to_local(j.start_matrix[:3, 3] * us)
        if np.any(np.abs(local) > tank.size / 2):
            raise BakeError(f"Fish '{j.obj.name}' is outside the tank "
                            f"'{scene.lifefish.tank.name}': move it inside (or use Add "
                            "School, which places fish inside the tank)")
    return Plan(scene, jobs, frames, fps, us, tank, food, warnings)


# --- simulating and mapping ----------------------------------------------------------

def _name_fish(msg: str, jobs) -> str:
    return re.sub(r"fish (\d+)\b", lambda m: f"fish '{jobs[int(m.group(1))].obj.name}'"
                  if int(m.group(1)) < len(jobs) else m.group(0), msg)


def simulate_plan(plan: Plan, progress=None):
    """One simulate() call for the whole school."""
    from ..core.simulate import SimConfig, simulate

    st = plan.scene.lifefish
    starts = [j.start_matrix for j in plan.jobs]
    init_pos = np.array([m[:3, 3] for m in starts]) * plan.unit_scale
    yaw, pitch = zip(*(mapping.forward_yaw_pitch(
        m[:3, :3] @ mapping.axis_vector(j.forward)) for m, j in zip(starts, plan.jobs)))
    try:
        cfg = SimConfig(tank=plan.tank, fps=plan.fps, n_frames=len(plan.frames),
                        seed=int(st.seed), dt=1.0 / st.sim_rate, food=plan.food)
        return simulate([j.params for j in plan.jobs], cfg,
                        fish_seeds=[j.seed for j in plan.jobs], initial_position=init_pos,
                        initial_yaw=np.array(yaw), initial_pitch=np.array(pitch),
                        progress=progress)
    except ParamError as e:
        raise BakeError(_name_fish(str(e), plan.jobs)) from None


def channels_for(job: FishJob, res, index: int, unit_scale: float) -> dict:
    """(data path, index) -> values (T,) for one fish, in its parent's space."""
    pos = res.position[:, index] / unit_scale
    q = mapping.body_to_model(res.quaternion[:, index], job.forward, job.up)
    loc, rot = mapping.world_to_parent(pos, q, job.parent_space)
    obj = job.obj
    loc = loc - np.array(obj.delta_location)
    dq = np.array(obj.delta_rotation_quaternion)
    if not np.allclose(dq, [1, 0, 0, 0]):
        rot = mapping.quat_continuous(mapping.quat_multiply(dq * [1, -1, -1, -1], rot))
    out = {(LOC, k): loc[:, k] for k in range(3)}
    out.update({(ROT, k): rot[:, k] for k in range(4)})
    if job.fin_bone is not None:
        out[(job.fin_path, job.fin_index)] = job.fin_sign * res.fin_angle[:, index]
    return out


# --- writing (all or nothing) --------------------------------------------------------

def owned_channels(obj) -> list[tuple[str, int]]:
    """The channels a previous bake of this object wrote."""
    lf = obj.lifefish
    if not lf.baked:
        return []
    out = list(OBJECT_CHANNELS)
    if lf.baked_fin_bone and lf.baked_fin_index >= 0:
        out.append((fin_data_path(lf.baked_fin_bone), lf.baked_fin_index))
    return out


_STATE_PROPS = ("baked", "baked_range", "baked_fin_bone", "baked_fin_index",
                "created_action", "prev_rotation_mode", "prev_bone_rotation_mode",
                "rest_location", "rest_quaternion", "rest_euler", "rest_axis_angle",
                "rest_bone_euler")
_TRANSFORM = ("rotation_mode", "location", "rotation_quaternion", "rotation_euler",
              "rotation_axis_angle")


def _save_state(obj) -> dict:
    def grab(owner, names):
        return {n: (tuple(getattr(owner, n)) if hasattr(getattr(owner, n), "__len__")
                    and not isinstance(getattr(owner, n), str) else getattr(owner, n))
                for n in names}
    state = {"lf": grab(obj.lifefish, _STATE_PROPS), "obj": grab(obj, _TRANSFORM),
             "bones": {}}
    if obj.type == "ARMATURE" and obj.pose is not None:
        for pb in obj.pose.bones:
            state["bones"][pb.name] = grab(pb, _TRANSFORM)
    return state


def _load_state(obj, state: dict) -> None:
    for owner, values in ((obj.lifefish, state["lf"]), (obj, state["obj"])):
        for n, v in values.items():
            setattr(owner, n, v)
    for name, values in state["bones"].items():
        pb = obj.pose.bones.get(name)
        if pb is not None:
            for n, v in values.items():
                setattr(pb, n, v)


def _write_fish(job: FishJob, chans: dict, frames: np.ndarray) -> None:
    obj, lf = job.obj, job.obj.lifefish
    old_owned = owned_channels(obj)
    old_range = [tuple(lf.baked_range)] if lf.baked else []
    if not lf.baked:  # remember the fish's own transform, for clear and re-bake
        lf.prev_rotation_mode = obj.rotation_mode
        lf.rest_location = obj.location
        lf.rest_quaternion = obj.rotation_quaternion
        lf.rest_euler = obj.rotation_euler
        lf.rest_axis_angle = obj.rotation_axis_angle
        lf.created_action = obj.animation_data is None or obj.animation_data.action is None
        lf.prev_bone_rotation_mode = ""
    if job.fin_bone is not None:
        pb = obj.pose.bones[job.fin_bone]
        if not (lf.baked and lf.baked_fin_bone == job.fin_bone):
            lf.prev_bone_rotation_mode = pb.rotation_mode
            lf.rest_bone_euler = pb.rotation_euler
        pb.rotation_mode = "XYZ"
    obj.rotation_mode = "QUATERNION"
    for (path, index), values in chans.items():
        group = "Object Transforms" if path in (LOC, ROT) else job.fin_bone
        keys.write_channel(obj, path, index, frames, values, replace_ranges=old_range,
                           group=group)
    for path, index in old_owned:  # a fin channel of an earlier bake no longer baked
        if (path, index) not in chans:
            keys.remove_range(obj, path, index, *old_range[0])
    if lf.baked and lf.baked_fin_bone and lf.baked_fin_bone != job.fin_bone:
        _restore_bone(obj)
    lf.baked = True
    lf.baked_range = (int(frames[0]), int(frames[-1]))
    lf.baked_fin_bone = job.fin_bone or ""
    lf.baked_fin_index = job.fin_index if job.fin_bone else -1


def _restore_bone(obj) -> None:
    lf = obj.lifefish
    pb = obj.pose.bones.get(lf.baked_fin_bone) if obj.pose else None
    if pb is not None and lf.prev_bone_rotation_mode:
        pb.rotation_mode = "XYZ"
        pb.rotation_euler = lf.rest_bone_euler
        pb.rotation_mode = lf.prev_bone_rotation_mode


def write(plan: Plan, channels: list[dict], progress=None) -> None:
    """Write every fish's keys; on any error put everything back and re-raise."""
    done = []
    try:
        for k, (job, chans) in enumerate(zip(plan.jobs, channels)):
            wanted = set(owned_channels(job.obj)) | set(chans)
            done.append((job.obj, keys.snapshot(job.obj, sorted(wanted)),
                         _save_state(job.obj)))
            _write_fish(job, chans, plan.frames)
            if progress is not None:
                progress((k + 1) / len(plan.jobs))
    except BaseException:
        for obj, snap, state in reversed(done):
            keys.restore(snap)
            _load_state(obj, state)
        raise


@dataclass
class BakeResult:
    """What a bake did, for the operator's report and the command line."""

    fish: list
    frames: tuple
    warnings: list
    seconds: float
    contained: list

    def message(self) -> str:
        n = len(self.fish)
        return (f"Baked {n} fish, frames {self.frames[0]}-{self.frames[1]} "
                f"in {self.seconds:.1f} s")


def bake(scene, objects=None, *, progress=None) -> BakeResult:
    """Bake ``objects`` (default: every enabled fish of the scene)."""
    t0 = time.perf_counter()
    if objects is None:
        objects, warnings = collect(scene)
    else:
        objects, warnings = list(objects), []
    p = plan(scene, objects)
    sim_progress = None if progress is None else (lambda f: progress(0.9 * f))
    res = simulate_plan(p, sim_progress)
    chans = [channels_for(j, res, i, p.unit_scale) for i, j in enumerate(p.jobs)]
    write(p, chans, None if progress is None else (lambda f: progress(0.9 + 0.1 * f)))
    contained = [int(c) for c in res.contained_count]
    warnings = warnings + p.warnings
    if any(contained):
        warnings.append("some fish touched the tank walls and were held inside "
                        f"({sum(contained)} steps); a larger view range avoids this")
    return BakeResult([j.obj.name for j in p.jobs], (int(p.frames[0]), int(p.frames[-1])),
                      warnings, time.perf_counter() - t0, contained)


def clear(objects) -> list[str]:
    """Remove exactly the keys the bake wrote and restore each fish's own transform."""
    cleared = []
    for obj in objects:
        lf = obj.lifefish
        if not lf.baked or obj.library is not None:
            continue
        lo, hi = lf.baked_range
        for path, index in owned_channels(obj):
            keys.remove_range(obj, path, index, lo, hi)
        if lf.baked_fin_bone:
            _restore_bone(obj)
        obj.rotation_mode = "QUATERNION"
        obj.location = lf.rest_location
        obj.rotation_quaternion = lf.rest_quaternion
        obj.rotation_euler = lf.rest_euler
        obj.rotation_axis_angle = lf.rest_axis_angle
        obj.rotation_mode = lf.prev_rotation_mode or "QUATERNION"
        if obj.rotation_mode != "QUATERNION":  # the mode change converted the values
            obj.rotation_euler = lf.rest_euler
            obj.rotation_axis_angle = lf.rest_axis_angle
        ad = obj.animation_data
        if lf.created_action and ad is not None and ad.action is not None \
                and keys.action_is_empty(obj):
            action = ad.action
            ad.action = None
            if action.users == 0:
                bpy.data.actions.remove(action)
            if not len(ad.drivers) and not len(ad.nla_tracks):
                obj.animation_data_clear()
        lf.baked = False
        lf.baked_fin_bone = ""
        lf.baked_fin_index = -1
        lf.created_action = False
        cleared.append(obj.name)
    return cleared
