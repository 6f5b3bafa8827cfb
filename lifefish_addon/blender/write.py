"""Writing a bake's keys all or nothing, and clearing them: the channels a bake owns,
the state it saves and restores.

The keys are held as exporters want them: one action per fish, assigned as its active
action (and slot), used by no other fish, no NLA tracks; and each action carries the take
tag (``TAKE_TAG``) that keeps it off every other object in an FBX file."""

from __future__ import annotations

import json
import time
from typing import Protocol

import numpy as np

from ..core.simulate import SimCancelled
from . import keys
from .fish import LOC, OBJECT_CHANNELS, ROT, SCALE_CHANNELS, FishJob, fin_data_path


class Plan(Protocol):
    """What writing reads of a bake's plan (``bake.Plan``; not imported: bake imports
    this module)."""

    jobs: list
    frames: np.ndarray
    interpolation: str


# One F-curve, on a path no object has, that ties each fish's action to its fish in FBX
# files. Blender's FBX exporter, at its default (All Actions), writes for every animated
# object every action in the file whose F-curves all resolve on that object, besides its
# own: every fish's action fits every fish of a school of like rigs (and a transforms-only
# action fits any animated object), so each fish got every fish's motion, and Blender's
# importer then plays the first one it reads. An object's own assigned action is taken
# without that check, so this F-curve keeps a fish's action off every other object and
# costs nothing else (it animates no property; glTF and USD ignore it).
TAKE_TAG = ('["lifefish_own_take"]', 0)
TAKE_GROUP = "LifeFish"


# --- writing (all or nothing) --------------------------------------------------------

def baked_bones(obj) -> list[dict]:
    """Records of the body bones (spine, head, pectoral) a previous bake keyed.

    Each is {'bone', 'index', 'mode', 'euler', 'quaternion', 'axis_angle'}: the channel
    and the bone's own pose before the first bake. Files baked before body bones
    existed have none.
    """
    text = obj.lifefish.baked_bones
    if not text:
        return []
    try:
        return list(json.loads(text))
    except ValueError:
        return []


def owned_channels(obj) -> list[tuple[str, int]]:
    """The channels a previous bake of this object wrote."""
    lf = obj.lifefish
    if not lf.baked:
        return []
    out = [*OBJECT_CHANNELS, TAKE_TAG]
    if lf.baked_scale:  # one key, at the baked range's first frame
        out += SCALE_CHANNELS
    if lf.baked_fin_bone and lf.baked_fin_index >= 0:
        out.append((fin_data_path(lf.baked_fin_bone), lf.baked_fin_index))
    out += [(fin_data_path(r["bone"]), int(r["index"])) for r in baked_bones(obj)]
    return out


_STATE_PROPS = ("baked", "baked_range", "baked_fin_bone", "baked_fin_index",
                "created_action", "prev_rotation_mode", "prev_bone_rotation_mode",
                "rest_location", "rest_quaternion", "rest_euler", "rest_axis_angle",
                "rest_bone_euler", "baked_bones", "baked_scale", "rest_scale")
_TRANSFORM = ("rotation_mode", "location", "rotation_quaternion", "rotation_euler",
              "rotation_axis_angle", "scale")


def _grab(owner, names) -> dict:
    out = {}
    for n in names:
        v = getattr(owner, n)
        out[n] = tuple(v) if hasattr(v, "__len__") and not isinstance(v, str) else v
    return out


def _save_state(obj, bones=()) -> dict:
    """The settings and transforms a write may change (the given pose bones only)."""
    state = {"lf": _grab(obj.lifefish, _STATE_PROPS), "obj": _grab(obj, _TRANSFORM),
             "bones": {}}
    if obj.type == "ARMATURE" and obj.pose is not None:
        for name in bones:
            pb = obj.pose.bones.get(name)
            if pb is not None:
                state["bones"][name] = _grab(pb, _TRANSFORM)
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


def _bone_record(pb, index: int) -> dict:
    return {"bone": pb.name, "index": int(index), "mode": pb.rotation_mode,
            "euler": list(pb.rotation_euler), "quaternion": list(pb.rotation_quaternion),
            "axis_angle": list(pb.rotation_axis_angle)}


def _restore_record(obj, rec: dict) -> None:
    """Put a body bone back into its own rotation mode and pose."""
    pb = obj.pose.bones.get(rec["bone"]) if obj.pose else None
    if pb is None:
        return
    pb.rotation_mode = rec["mode"]
    pb.rotation_euler = rec["euler"]
    pb.rotation_quaternion = rec["quaternion"]
    pb.rotation_axis_angle = rec["axis_angle"]


def _touched_bones(obj, job: FishJob) -> set:
    lf = obj.lifefish
    names = {b.bone for b in job.bones} | {r["bone"] for r in baked_bones(obj)}
    names |= {n for n in (job.fin_bone, lf.baked_fin_bone) if n}
    return names


def _write_fish(job: FishJob, chans: dict, frames: np.ndarray,
                interpolation: str = "BEZIER") -> None:
    obj, lf = job.obj, job.obj.lifefish
    old_owned = owned_channels(obj)
    old_range = [tuple(lf.baked_range)] if lf.baked else []
    old_records = {r["bone"]: r for r in baked_bones(obj)} if lf.baked else {}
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
    records = []
    for b in job.bones:
        pb = obj.pose.bones[b.bone]
        rec = old_records.get(b.bone)
        rec = dict(rec, index=b.index) if rec is not None else _bone_record(pb, b.index)
        records.append(rec)
        pb.rotation_mode = "XYZ"
    obj.rotation_mode = "QUATERNION"
    curves = keys.channelbag_fcurves(obj, create=True)
    for (path, index), values in chans.items():
        if path in (LOC, ROT):
            group = "Object Transforms"
        else:
            group = path.split('"')[1] if '"' in path else None
        keys.write_channel(obj, path, index, frames, values, replace_ranges=old_range,
                           group=group, curves=curves, interpolation=interpolation)
    for path, index in old_owned:  # a bone channel of an earlier bake no longer baked
        if (path, index) not in chans and (path, index) not in (TAKE_TAG, *SCALE_CHANNELS):
            keys.remove_range(obj, path, index, *old_range[0])
    _write_scale(obj, job.size, frames[0], curves)
    ends = np.unique(frames[[0, -1]])  # the tag spans the bake, as the action does
    keys.write_channel(obj, *TAKE_TAG, ends, np.zeros(len(ends)), replace_ranges=old_range,
                       group=TAKE_GROUP, curves=curves)
    if lf.baked and lf.baked_fin_bone and lf.baked_fin_bone != job.fin_bone:
        _restore_bone(obj)
    new_names = {r["bone"] for r in records}
    for name, rec in old_records.items():
        if name not in new_names and name != job.fin_bone:
            _restore_record(obj, rec)
    lf.baked = True
    lf.baked_range = (int(frames[0]), int(frames[-1]))
    lf.baked_fin_bone = job.fin_bone or ""
    lf.baked_fin_index = job.fin_index if job.fin_bone else -1
    lf.baked_bones = json.dumps(records) if records else ""


def _write_scale(obj, size: float | None, first: float, curves) -> None:
    """Key the object's scale once, at the first baked frame: its own scale (before any
    bake) times the fish's size factor; or, with no ``size``, take an earlier bake's
    scale key away and put its own scale back. Only the add-on's one key is replaced
    (the caller checked the channel has no user keys)."""
    lf = obj.lifefish
    old = [(lf.baked_range[0],) * 2] if lf.baked_scale else []
    if not lf.baked_scale:
        lf.rest_scale = obj.scale
    if size is None:
        if lf.baked_scale:
            for path, index in SCALE_CHANNELS:
                keys.remove_range(obj, path, index, *old[0])
            obj.scale = lf.rest_scale
            lf.baked_scale = False
        return
    value = np.array(lf.rest_scale) * size
    at = np.array([first], float)
    for path, index in SCALE_CHANNELS:
        keys.write_channel(obj, path, index, at, value[index:index + 1],
                           replace_ranges=old, group="Object Transforms", curves=curves)
    obj.scale = value
    lf.baked_scale = True


def _restore_bone(obj) -> None:
    lf = obj.lifefish
    pb = obj.pose.bones.get(lf.baked_fin_bone) if obj.pose else None
    if pb is not None and lf.prev_bone_rotation_mode:
        pb.rotation_mode = "XYZ"
        pb.rotation_euler = lf.rest_bone_euler
        pb.rotation_mode = lf.prev_bone_rotation_mode


class Writer:
    """Writes every fish's keys, a few fish at a time, all or nothing.

    ``step`` writes fish until a time budget is spent (None: all of them); ``commit``
    keeps the result, ``rollback`` puts every fish back as it was before the first step.
    """

    def __init__(self, plan: Plan, channels: list[dict]):
        self.plan, self.channels = plan, channels
        self.done: list = []
        self.next = 0
        self.closed = False

    @property
    def finished(self) -> bool:
        return self.next >= len(self.plan.jobs)

    @property
    def fraction(self) -> float:
        return self.next / max(1, len(self.plan.jobs))

    def step(self, budget: float | None = None) -> float:
        """Write more fish (at least one); returns the fraction written so far."""
        t0 = time.perf_counter()
        jobs = self.plan.jobs
        while self.next < len(jobs):
            job, chans = jobs[self.next], self.channels[self.next]
            obj = job.obj
            wanted = sorted(set(owned_channels(obj)) | set(chans) | {TAKE_TAG}
                            | (set(SCALE_CHANNELS) if job.size is not None else set()))
            snap = keys.snapshot(obj, wanted)
            self.done.append((obj, snap, _save_state(obj, _touched_bones(obj, job))))
            _write_fish(job, chans, self.plan.frames, self.plan.interpolation)
            self.next += 1
            if budget is not None and time.perf_counter() - t0 >= budget:
                break
        return self.fraction

    def commit(self) -> None:
        keys.discard_all([snap for _obj, snap, _state in self.done])
        self.done, self.closed = [], True

    def rollback(self) -> None:
        try:
            keys.restore_all([snap for _obj, snap, _state in self.done])
        finally:
            for obj, _snap, state in reversed(self.done):
                _load_state(obj, state)
            self.done, self.closed = [], True


def write(plan: Plan, channels: list[dict], progress=None) -> None:
    """Write every fish's keys; on any error (or a progress callback returning False:
    SimCancelled) put everything back and re-raise."""

    w = Writer(plan, channels)
    try:
        while not w.finished:
            f = w.step(0.1 if progress is not None else None)
            if progress is not None and progress(f) is False:
                raise SimCancelled("bake cancelled while writing keys")
    except BaseException:
        w.rollback()
        raise
    w.commit()


def clear(objects) -> list[str]:
    """Remove exactly the keys the bake wrote and restore each fish's own transform."""
    cleared: list[str] = []
    unused: list = []  # emptied actions, deleted together at the end
    for obj in objects:
        lf = obj.lifefish
        if not lf.baked or obj.library is not None:
            continue
        lo, hi = lf.baked_range
        for path, index in owned_channels(obj):
            keys.remove_range(obj, path, index, lo, hi)
        if lf.baked_fin_bone:
            _restore_bone(obj)
        for rec in baked_bones(obj):
            _restore_record(obj, rec)
        obj.rotation_mode = "QUATERNION"
        obj.location = lf.rest_location
        obj.rotation_quaternion = lf.rest_quaternion
        obj.rotation_euler = lf.rest_euler
        obj.rotation_axis_angle = lf.rest_axis_angle
        obj.rotation_mode = lf.prev_rotation_mode or "QUATERNION"
        if obj.rotation_mode != "QUATERNION":  # the mode change converted the values
            obj.rotation_euler = lf.rest_euler
            obj.rotation_axis_angle = lf.rest_axis_angle
        if lf.baked_scale:
            obj.scale = lf.rest_scale
        ad = obj.animation_data
        if lf.created_action and ad is not None and ad.action is not None \
                and keys.action_is_empty(obj):
            action = ad.action
            ad.action = None
            if action.users == 0:
                unused.append(action)
            if not len(ad.drivers) and not len(ad.nla_tracks):
                obj.animation_data_clear()
        lf.baked = False
        lf.baked_fin_bone = ""
        lf.baked_fin_index = -1
        lf.baked_bones = ""
        lf.created_action = False
        lf.baked_scale = False
        cleared.append(obj.name)
    keys.remove_ids(unused)
    return cleared
