"""Bake the school: collect fish, simulate once, map, write keys all or nothing.

Everything is computed and checked before the scene is touched; a failure (or a
cancel) while writing puts every F-curve, rotation mode and setting back as it was.

Stages: ``plan`` (main thread: reads the scene, samples moving objects, builds the
obstacle distance grid), ``simulate_plan`` and ``map_channels`` (pure numpy, safe in a
worker thread), ``Writer`` (main thread, in chunks, all or nothing). ``bake`` runs them
in a row; ``BakeJob`` runs them for the modal operator, the simulation in a thread.
"""

from __future__ import annotations

import dataclasses
import re
import time
from dataclasses import dataclass, field

import numpy as np

from ..core import mapping, rig
from ..core.params import ParamError
from ..core.simulate import Food, SimCancelled, SimConfig, simulate
from . import instances, keys
from .errors import BakeError
from .fish import (
    LOC,
    ROT,
    SCALE,
    SCALE_CHANNELS,
    FishJob,
    _fin_for,
    body_bones,
    collect,
    fin_problem,
    fish_params,
    grouped,
    read_models,
    resolve_axes,
)
from .worker import Worker
from .world import (
    _sample_frames,
    curve_points,
    frame_range,
    is_animated,
    obstacle_collection,
    obstacle_grid,
    parent_space,
    rest_basis,
    scene_fps,
    tank_of,
    unit_scale,
)
from .write import Writer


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
    obstacles: object = None  # SdfGrid (metres) or None
    predator: object = None  # Points or None
    goal: object = None  # Points or None
    sdf_spacing: float = 0.0  # m, the obstacle grid spacing used (0: no obstacles)
    seed: int = 0  # the scene seed
    dt: float = 1.0 / 60.0  # the simulation step (s)
    sense_interval: float = 0.05  # s between two looks of the senses
    interpolation: str = "BEZIER"  # of the baked keys
    instanced: tuple = ()  # indices of the jobs baked as instances (instances.py)
    poses: int = 12  # posed copies of each instanced school's model
    cache_step: int = 1  # instanced schools cache every n-th frame


def plan(scene, objects) -> Plan:
    """Check the scene and the fish; resolve everything the simulation needs."""
    us = unit_scale(scene)
    start, end = frame_range(scene)
    fps = scene_fps(scene)
    tank = tank_of(scene, us)
    frames = np.arange(start, end + 1, dtype=np.float64)
    jobs, warnings = _plan_fish(scene, objects, us)
    food, pred, goal_pts = _plan_world(scene, jobs, frames, fps, us)
    grid, spacing = _plan_obstacles(scene, jobs, tank, us)
    _check_inside(scene, jobs, tank, us)
    st = scene.lifefish
    return Plan(scene, jobs, frames, fps, us, tank, food, warnings, obstacles=grid,
                predator=pred, goal=goal_pts, sdf_spacing=spacing, seed=int(st.seed),
                dt=1.0 / st.sim_rate, sense_interval=st.sense_interval / 1000.0,
                interpolation=st.key_interpolation,
                instanced=tuple(i for i, j in enumerate(jobs)
                                if j.obj.lifefish.bake_as == "INSTANCE"),
                poses=int(st.instance_poses), cache_step=int(st.instance_step))


def _plan_fish(scene, objects, us: float) -> tuple[list[FishJob], list[str]]:
    """Each fish's job (parameters, axes read from its model, fin and body bones) and
    the warnings about them, one line per clause with the fish it concerns."""
    jobs: list[FishJob] = []
    warnings: list[str] = []
    problems: dict[str, list[str]] = {}  # clause -> the fish it concerns
    for obj, model in zip(objects, read_models(objects, _view_layer(scene), rest_matrix,
                                               us)):
        forward, up, clauses = resolve_axes(obj, model)
        job = FishJob(obj, fish_params(obj), int(obj.lifefish.seed), forward, up,
                      model=model)
        if model is not None and not obj.lifefish.size_from_mesh:
            clauses.append(rig.length_problem(job.params.fin.body_length, model.length))
        if obj.type == "ARMATURE":
            _fin_for(obj, job)
            job.bones = body_bones(obj, job)
            clauses.append(fin_problem(obj, job))
        for c in clauses:
            if c is not None:
                problems.setdefault(c, []).append(obj.name)
        warnings += _object_warnings(obj)
        job.delta_location = np.array(obj.delta_location)
        job.delta_quaternion = np.array(obj.delta_rotation_quaternion)
        jobs.append(job)
    warnings[:0] = grouped(problems)
    warnings += _size_from_mesh(jobs, int(scene.lifefish.seed))
    return jobs, warnings


def _object_warnings(obj) -> list[str]:
    """What of the object the bake does not drive: no armature, constraints, deltas."""
    out = []
    if obj.type != "ARMATURE":
        mod = next((m for m in getattr(obj, "modifiers", ())
                    if m.type == "ARMATURE" and m.object is not None), None)
        hint = (f" it is deformed by armature '{mod.object.name}': make that the fish "
                "to swing the fin" if mod else "")
        out.append(f"'{obj.name}' has no armature: baked location and rotation "
                   f"only, no fin.{hint}")
    if len(obj.constraints):
        out.append(f"'{obj.name}' has constraints: they act on top of the baked motion")
    if any(abs(x) > 1e-9 for x in obj.delta_rotation_euler) or any(
            abs(x - 1) > 1e-9 for x in obj.delta_scale):
        out.append(f"'{obj.name}' has delta transforms: delta location and "
                   "quaternion are compensated, others are not")
    return out


def _plan_world(scene, jobs, frames: np.ndarray, fps: float, us: float):
    """Food, predator and goal as points in time, and each fish's parent space.

    One frame sweep for whatever moves on its own: animated parents, food, predator
    and goal. Nothing moves: no sweep at all (the plan is then O(fish), not O(frames)).
    """
    st = scene.lifefish
    food_objs = []
    if st.food is not None:
        food_objs = [o for o in st.food.all_objects if o.name in scene.objects]
    predator, goal = st.predator, st.goal
    for role, o in (("Predator", predator), ("Goal", goal)):
        if o is not None and o.name not in scene.objects:
            raise BakeError(f"{role} '{o.name}' is not in scene '{scene.name}' (deleted?): "
                            f"choose it again in LifeFish > Scene > {role}")
    moving_parents = [j for j in jobs if j.obj.parent is not None and is_animated(j.obj.parent)]
    movers = [o for o in food_objs if is_animated(o)]
    movers += [o for o in (predator, goal) if o is not None and is_animated(o)
               and o not in movers]
    sweep = [j.obj.parent for j in moving_parents] + movers
    sampled = _sample_frames(scene, frames, sweep) if sweep else []
    for j in jobs:
        j.parent_space = parent_space(j.obj)
    for k, j in enumerate(moving_parents):
        j.parent_space = sampled[k] @ np.array(j.obj.matrix_parent_inverse)
    tracks = {o.name: sampled[len(moving_parents) + k] for k, o in enumerate(movers)}
    times = (frames - frames[0]) / fps
    food = _points(food_objs, tracks, times, us) if food_objs else None
    pred = _points([predator], tracks, times, us) if predator is not None else None
    goal_pts = None if goal is None else _goal_points(goal, tracks, times, us)
    return food, pred, goal_pts


def _matrices(o, tracks: dict) -> np.ndarray:
    """The object's world matrices: (T, 4, 4) when it moves, else (1, 4, 4)."""
    m = tracks.get(o.name)
    return m if m is not None else np.array(o.matrix_world)[None]


def _points(objs, tracks: dict, times: np.ndarray, us: float):
    """The objects' origins as Points, in time only where one of them moves."""

    mats = [_matrices(o, tracks)[:, :3, 3] for o in objs]
    if all(len(m) == 1 for m in mats):
        return Food(np.zeros(1), np.stack(mats, axis=1) * us)
    return Food(times, np.stack([np.broadcast_to(m, (len(times), 3)) for m in mats],
                                axis=1) * us)


def _goal_points(goal, tracks: dict, times: np.ndarray, us: float):
    """The goal object's origin, or a point travelling along its curve over the baked
    frame range."""

    path = curve_points(goal)
    if path is None:
        return _points([goal], tracks, times, us)
    u = times / times[-1] if times[-1] > 0 else np.zeros(1)
    local = mapping.polyline_positions(path, u)
    m = np.broadcast_to(_matrices(goal, tracks), (len(local), 4, 4))
    world = np.einsum("tij,tj->ti", m[:, :3, :3], local) + m[:, :3, 3]
    return Food(times if len(times) > 1 else np.zeros(1), world[:, None] * us)


def _plan_obstacles(scene, jobs, tank, us: float):
    """The obstacles' distance grid (and its spacing), as far as any fish sees."""
    obstacle_coll = obstacle_collection(scene)
    if obstacle_coll is None:
        return None, 0.0
    view = max([j.params.senses.view_range for j in jobs] + [0.0])
    clear = max([j.params.obstacle.clearance * j.params.fin.body_length for j in jobs])
    grid = obstacle_grid(scene, obstacle_coll, tank, us, band=view + clear)
    return grid, 0.0 if grid is None else grid.spacing


def _check_inside(scene, jobs, tank, us: float) -> None:
    """Each fish's start matrix; a fish that starts outside the tank stops the bake."""
    for j in jobs:
        p = j.parent_space
        p0 = np.eye(4) if p is None else (p[0] if p.ndim == 3 else p)
        j.start_matrix = p0 @ rest_basis(j.obj)
        local = tank.to_local(j.start_matrix[:3, 3] * us)
        if not tank.inside(local[None])[0]:
            raise BakeError(f"Fish '{j.obj.name}' is outside the tank "
                            f"'{scene.lifefish.tank.name}': move it inside (or use Add "
                            "School, which places fish inside the tank)")


def _size_from_mesh(jobs, seed: int) -> list[str]:
    """Fish with Size from Mesh simulate at their model's length and thickness times
    their Variety's size factor, and the writer keys their scale by that factor (the
    rendered length is the simulated one). A fish whose scale the user animates keeps
    its keys and swims at its model's length (the factor undone); one warning line."""
    sized = [j for j in jobs if j.model is not None and j.obj.lifefish.size_from_mesh]
    if not sized:
        return []
    factors = rig.size_factors([j.params for j in sized], seed, [j.seed for j in sized])
    animated = []
    for j, f in zip(sized, factors):
        length, thick = j.model.length, j.model.thickness
        if _user_scale_keys(j.obj):
            animated.append(j.obj.name)
            length, thick = length / float(f), thick / float(f)
        elif abs(f - 1.0) > 1e-12:  # Variety 0: the rest scale is the size, no key
            j.size = float(f)
        try:
            j.params = rig.sized(j.params, length, thick)
        except ValueError as e:
            raise BakeError(f"Fish '{j.obj.name}': {e}: scale the model, or untick Size "
                            "from Mesh in LifeFish > Fish") from None
    return grouped({"its scale is animated (keys or a driver), so Size from Mesh keeps "
                    "it and swims the fish at its model's length, without its Variety "
                    "size: remove those keys to see the size vary": animated}) \
        if animated else []


def _user_scale_keys(obj) -> bool:
    """Whether the object's scale has keys (or a driver) that no bake of ours wrote."""
    ad = obj.animation_data
    if ad is None:
        return False
    if any(d.data_path == SCALE for d in ad.drivers):
        return True
    curves = keys.channelbag_fcurves(obj)
    lf = obj.lifefish
    own = float(lf.baked_range[0]) if lf.baked and lf.baked_scale else None
    for _path, i in SCALE_CHANNELS:
        fc = None if curves is None else curves.find(SCALE, index=i)
        if fc is not None and any(own is None or abs(k.co[0] - own) > 1e-3
                                  for k in fc.keyframe_points):
            return True
    return False


def rest_matrix(obj) -> np.ndarray:
    """The fish's world matrix before any bake (its parent's current space)."""
    p = parent_space(obj)
    return (np.eye(4) if p is None else p) @ rest_basis(obj)


def _view_layer(scene):
    import bpy

    ctx = bpy.context
    return ctx.view_layer if ctx.scene == scene and ctx.view_layer else scene.view_layers[0]


# --- simulating and mapping ----------------------------------------------------------

def _name_fish(msg: str, jobs) -> str:
    return re.sub(r"fish (\d+)\b", lambda m: f"fish '{jobs[int(m.group(1))].obj.name}'"
                  if int(m.group(1)) < len(jobs) else m.group(0), msg)


def simulate_plan(plan: Plan, progress=None):
    """One simulate() call for the whole school (pure numpy: safe in a worker thread)."""

    starts = [j.start_matrix for j in plan.jobs]
    init_pos = np.array([m[:3, 3] for m in starts]) * plan.unit_scale
    yaw, pitch = zip(*(mapping.forward_yaw_pitch(
        m[:3, :3] @ mapping.axis_vector(j.forward)) for m, j in zip(starts, plan.jobs)))
    try:
        cfg = SimConfig(tank=plan.tank, fps=plan.fps, n_frames=len(plan.frames),
                        seed=plan.seed, dt=plan.dt, sense_interval=plan.sense_interval,
                        food=plan.food,
                        obstacles=plan.obstacles, predator=plan.predator, goal=plan.goal)
        return simulate([j.params for j in plan.jobs], cfg,
                        fish_seeds=[j.seed for j in plan.jobs], initial_position=init_pos,
                        initial_yaw=np.array(yaw), initial_pitch=np.array(pitch),
                        progress=progress)
    except ParamError as e:
        raise BakeError(_name_fish(str(e), plan.jobs)) from None


def channels_for(job: FishJob, res, index: int, unit_scale: float) -> dict:
    """(data path, index) -> values (T,) for one fish, in its parent's space.

    Pure numpy (everything it needs from the scene is in the job).
    """
    pos = res.position[:, index] / unit_scale
    q = mapping.body_to_model(res.quaternion[:, index], job.forward, job.up)
    loc, rot = mapping.world_to_parent(pos, q, job.parent_space)
    dq = job.delta_quaternion
    if not np.allclose(dq, [1, 0, 0, 0]):
        rot = mapping.quat_continuous(mapping.quat_multiply(dq * [1, -1, -1, -1], rot))
    return _channels(job, res, index, loc - job.delta_location, rot)


def _channels(job: FishJob, res, index: int, loc: np.ndarray, rot: np.ndarray) -> dict:
    out = {(LOC, k): loc[:, k] for k in range(3)}
    out.update({(ROT, k): rot[:, k] for k in range(4)})
    if job.fin_bone is not None:
        out[(job.fin_path, job.fin_index)] = job.fin_sign * res.fin_angle[:, index]
    for b in job.bones:
        a = res.extra[b.source][:, index]
        out[(b.path, b.index)] = b.sign * (a[:, b.column] if a.ndim == 2 else a)
    return out


def map_channels(plan: Plan, res) -> list[dict]:
    """Every fish's channels (pure numpy), the school at once where it can be.

    Fish without a parent or delta rotation are mapped together, one set of array
    operations per forward/up axis pair; the others one by one (``channels_for``).
    """
    jobs = plan.jobs
    out: list = [None] * len(jobs)
    groups: dict = {}
    skip = set(plan.instanced)  # drawn by instances.py: no channels
    for i, j in enumerate(jobs):
        if i in skip:
            continue
        if j.parent_space is None and np.allclose(j.delta_quaternion, [1, 0, 0, 0]):
            groups.setdefault((j.forward, j.up), []).append(i)
        else:
            out[i] = channels_for(j, res, i, plan.unit_scale)
    for (forward, up), idx in groups.items():
        ix = np.array(idx)
        rot = mapping.body_to_model(res.quaternion[:, ix], forward, up)  # (T, k, 4)
        delta = np.array([jobs[i].delta_location for i in idx])
        loc = res.position[:, ix] / plan.unit_scale - delta
        for c, i in enumerate(idx):
            out[i] = _channels(jobs[i], res, i, loc[:, c], rot[:, c])
    return out


@dataclass
class BakeResult:
    """What a bake did, for the operator's report and the command line."""

    fish: list
    frames: tuple
    warnings: list
    seconds: float
    contained: list
    instanced: int = 0
    schools: list = field(default_factory=list)  # names of the school objects made

    def message(self) -> str:
        n = len(self.fish)
        crowd = (f" ({self.instanced} as instances in {len(self.schools)} school "
                 f"object{'s' if len(self.schools) != 1 else ''})" if self.instanced else "")
        return (f"Baked {n} fish{crowd}, frames {self.frames[0]}-{self.frames[1]} "
                f"in {self.seconds:.1f} s")


HELD_WARN_S = 0.25  # a fish held off the glass this long in total is worth a warning


def keyed_part(p: Plan, chans: list) -> tuple[Plan, list]:
    """The plan and channels of the keyed fish only (what ``Writer`` writes)."""
    skip = set(p.instanced)
    keep = [i for i in range(len(p.jobs)) if i not in skip]
    return dataclasses.replace(p, jobs=[p.jobs[i] for i in keep]), [chans[i] for i in keep]


def _result(p: Plan, res, warnings, t0, schools=()) -> BakeResult:
    contained = [int(c) for c in res.contained_count]
    warnings = warnings + p.warnings
    held = np.asarray(contained) * p.dt  # seconds each fish spent held by the hard limits
    worst = int(np.argmax(held))
    if held[worst] >= HELD_WARN_S:
        warnings.append(f"'{p.jobs[worst].obj.name}' pressed against the tank walls or an "
                        f"obstacle for {held[worst]:.1f} s ({np.count_nonzero(held)} fish "
                        "touched): a larger View Range (Senses) avoids this")
    return BakeResult([j.obj.name for j in p.jobs], (int(p.frames[0]), int(p.frames[-1])),
                      warnings, time.perf_counter() - t0, contained,
                      instanced=len(p.instanced), schools=[o.name for o in schools])


# Cost model of a bake, fitted to benchmarks/bench.py on the reference machine (only the
# ratios matter): seconds per simulation step, per step and fish, per key, per fish.
_STEP_S, _FISH_STEP_S, _KEY_S, _FISH_WRITE_S = 1.2e-4, 0.7e-6, 0.28e-6, 0.6e-3


def progress_shares(n_fish: int, n_steps: int, n_keys: int,
                    plan_seconds: float = 0.0) -> tuple[float, float]:
    """Shares of the progress bar for planning and for simulating (writing the keys takes
    the rest), in proportion to the time each is expected to take, so the bar moves at
    a steady pace for a 10-fish tank (all simulation) and a 5000-fish reef (mostly keys).
    """
    sim = n_steps * (_STEP_S + _FISH_STEP_S * n_fish)
    write = n_keys * _KEY_S + n_fish * _FISH_WRITE_S
    total = max(plan_seconds + sim + write, 1e-9)
    return plan_seconds / total, sim / total


def _shares(p: Plan, plan_seconds: float) -> tuple[float, float]:
    steps = int(round((len(p.frames) - 1) / p.fps / p.dt)) + 1
    channels = sum(7 + (j.fin_bone is not None) + len(j.bones) for j in p.jobs)
    return progress_shares(len(p.jobs), steps, channels * len(p.frames), plan_seconds)


def bake(scene, objects=None, *, progress=None) -> BakeResult:
    """Bake ``objects`` (default: every enabled fish of the scene), synchronously: the
    modal operator's job (``BakeJob``), run in the caller's thread.

    ``progress(fraction)`` is called along the way; returning False cancels (raises
    ``SimCancelled``) and leaves the scene as it was.
    """
    job = BakeJob(scene, objects, progress=progress)
    if job.cancelled:
        raise SimCancelled("bake cancelled")
    job.start(threaded=False)
    while job.update(None if progress is None else 0.1) in ("simulating", "writing"):
        pass
    if job.state == "done":
        return job.result
    if job.error is not None:
        raise job.error
    raise SimCancelled("bake cancelled while writing keys")


class BakeJob(Worker):
    """A bake: plan now, simulate (in a thread for the modal operator), write in chunks.

    The simulation is pure numpy and touches no bpy data, so it runs in a worker thread
    while the operator keeps the interface alive; ``cancel`` makes its progress callback
    return False (``SimCancelled``). Keys are written on the main thread by ``update``,
    a time budget at a time, all or nothing: a cancel while writing rolls back.
    ``progress(fraction)``, if given, is told each step and cancels by returning False.
    """

    name = "LifeFish bake"

    def __init__(self, scene, objects=None, warnings=(), progress=None):
        super().__init__()
        self.t0 = time.perf_counter()
        if objects is None:
            objects, found = collect(scene)
            warnings = [*warnings, *found]
        self.warnings = list(warnings)
        self._watch = progress
        self.plan = plan(scene, list(objects))
        self.plan_share, self.sim_share = _shares(self.plan, time.perf_counter() - self.t0)
        self.state = "planned"
        self.result: BakeResult | None = None
        self.error: BaseException | None = None
        self._res = self._chans = None
        self._writer: Writer | None = None
        self._tell(self.plan_share)

    def _tell(self, fraction: float) -> None:
        self.fraction = fraction
        if self._watch is not None and self._watch(fraction) is False:
            self.cancel()

    def _progress(self, f: float) -> bool:
        self._tell(self.plan_share + self.sim_share * f)
        return not self.cancelled

    def run(self) -> None:
        try:
            self._res = simulate_plan(self.plan, self._progress)
            self._chans = map_channels(self.plan, self._res)
        except BaseException as e:  # handed to the main thread by update()
            self.error = e

    def start(self, threaded: bool = True) -> None:
        self.state = "simulating"
        super().start(threaded)

    def update(self, budget: float | None = 0.05) -> str:
        """Advance: 'simulating', 'writing', then 'done', 'cancelled' or 'failed'.

        'failed' leaves the error in ``error`` (the scene unchanged). ``budget`` is the
        seconds of key writing in this call (None: all of it).
        """
        if self.state in ("done", "cancelled", "failed") or self.running:
            return self.state
        if self.error is not None:
            self.state = "cancelled" if isinstance(self.error, SimCancelled) else "failed"
            return self.state
        if not self.cancelled:
            try:
                if self._writer is None:
                    self._writer = Writer(*keyed_part(self.plan, self._chans))
                    self.state = "writing"
                f = self._writer.step(budget)
            except BaseException as e:
                return self._failed(e)
            done = self.plan_share + self.sim_share
            self._tell(done + (1 - done) * f)
        if self.cancelled:  # nothing stays
            if self._writer is not None:
                self._writer.rollback()
            self.state = "cancelled"
        elif self._writer.finished:
            try:
                made = instances.write(self.plan, self._res, self.plan.instanced) \
                    if self.plan.instanced else []
            except BaseException as e:
                return self._failed(e)
            self._writer.commit()
            self.result = _result(self.plan, self._res, self.warnings, self.t0, made)
            self.state = "done"
        return self.state

    def _failed(self, e: BaseException) -> str:
        if self._writer is not None:
            self._writer.rollback()
        self.error, self.state = e, "failed"
        return self.state

    def abort(self) -> None:
        """Stop now and leave the scene as it was (the operator being torn down)."""
        self.cancel()
        self.wait()
        if self._writer is not None and not self._writer.closed:
            self._writer.rollback()
        self.state = "cancelled"
