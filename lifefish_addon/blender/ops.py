"""Operators: add school, bake, clear bake, the preset menu's load/add/remove, and fit."""

from __future__ import annotations

import math
import traceback
from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, FloatProperty, FloatVectorProperty, IntProperty, StringProperty
from bpy.types import Operator
from mathutils import Matrix

from ..core.crowd import fill_spots
from ..core.fit import CANDIDATES, MAX_CANDIDATES, fit
from ..core.params import ParamError
from ..core.simulate import SimCancelled
from ..core.tracks import TrackError, load_tracks
from . import bake, instances, presets
from .errors import BakeError
from .fish import FISH_TYPES, collect, fish_params
from .props import set_params
from .worker import Worker
from .world import size_undone, tank_of, unit_scale
from .write import clear


def _fish_targets(context) -> list:
    """The active object and the selected fish, for preset loading."""
    objs = [o for o in context.selected_objects if o.lifefish.enabled]
    act = context.active_object
    if act is not None and act not in objs:
        objs.insert(0, act)
    return [o for o in objs if o.type in FISH_TYPES and o.library is None]


class _Progress:
    """window_manager.progress_* plus a status-bar and header text, all optional headless."""

    def __init__(self, context, title: str):
        self.wm, self.title = context.window_manager, title
        self.ws = getattr(context, "workspace", None)
        self.area = getattr(context, "area", None)
        if self.wm is not None:
            self.wm.progress_begin(0, 1000)
        self(0.0)

    def __call__(self, fraction: float, note: str = "") -> bool:
        text = f"{self.title}: {100 * fraction:.0f}%{note}"
        if self.wm is not None:
            self.wm.progress_update(int(1000 * fraction))
        if self.ws is not None:
            self.ws.status_text_set(text)
        if self.area is not None:
            self.area.header_text_set(text)
        return True

    def end(self) -> None:
        if self.wm is not None:
            self.wm.progress_end()
        if self.ws is not None:
            self.ws.status_text_set(None)
        if self.area is not None:
            self.area.header_text_set(None)


class _SceneOperator:
    """Undoable, and available whenever there is a scene."""

    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None


class _TimerModal:
    """A modal run driven by a 0.1 s window timer, with its progress display."""

    def _run_modal(self, context, title: str) -> set:
        self._progress = _Progress(context, title)
        self._timer = context.window_manager.event_timer_add(0.1, window=context.window)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _finish(self, context) -> None:
        context.window_manager.event_timer_remove(self._timer)
        self._progress.end()


class LIFEFISH_OT_bake(_SceneOperator, _TimerModal, Operator):
    """Simulate the school once and key every enabled fish on every frame (Esc cancels)"""

    bl_idname = "lifefish.bake"
    bl_label = "Bake LifeFish"

    selected_only: BoolProperty(name="Selected Only", default=False,
                                description="Bake only the selected fish")

    def _targets(self, context):
        if self.selected_only:
            return collect(context.scene, context.selected_objects)
        return None, []

    def _failed(self, e) -> set:

        if isinstance(e, BakeError):
            self.report({"ERROR"}, str(e))
        elif isinstance(e, SimCancelled):
            self.report({"WARNING"}, "Bake cancelled: nothing was changed")
        else:  # a bug: the scene was restored, say so plainly
            traceback.print_exception(type(e), e, e.__traceback__)
            self.report({"ERROR"}, f"Bake failed and nothing was changed: {e!r} (details "
                        "in the system console; please report it)")
        return {"CANCELLED"}

    def _done(self, result, warnings) -> set:
        for w in warnings + result.warnings:
            self.report({"WARNING"}, w)
        self.report({"INFO"}, result.message())
        return {"FINISHED"}

    def execute(self, context):
        """Synchronous bake (scripts, headless, redo)."""
        progress = _Progress(context, "Baking LifeFish")
        try:
            objs, warnings = self._targets(context)
            result = bake.bake(context.scene, objs, progress=progress)
        except Exception as e:
            return self._failed(e)
        finally:
            progress.end()
        return self._done(result, warnings)

    def invoke(self, context, event):
        """Interactive bake: simulate in a thread, Esc cancels, keys written in chunks."""
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            objs, warnings = self._targets(context)
            self._job = bake.BakeJob(context.scene, objs, warnings)
            self._job.start(threaded=True)
        except Exception as e:
            return self._failed(e)
        return self._run_modal(context, "Baking LifeFish")

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel()
        elif event.type != "TIMER":
            return {"RUNNING_MODAL"}  # the scene must not change under the bake
        state = job.update(budget=0.05)
        if state in ("simulating", "writing", "planned"):
            self._progress(job.fraction, " (Esc to cancel)" if not job.cancelled
                           else " (cancelling)")
            return {"RUNNING_MODAL"}
        self._finish(context)
        if state == "done":
            return self._done(job.result, [])
        if state == "cancelled":
            self.report({"WARNING"}, "Bake cancelled: nothing was changed")
            return {"CANCELLED"}
        return self._failed(job.error)

    def cancel(self, context):
        """Blender tears the operator down (file closed, window gone): undo the bake."""
        self._job.abort()
        self._finish(context)


class LIFEFISH_OT_clear_bake(_SceneOperator, Operator):
    """Remove exactly the keys the bake wrote and restore each fish's own transform"""

    bl_idname = "lifefish.clear_bake"
    bl_label = "Clear LifeFish Bake"

    selected_only: BoolProperty(name="Selected Only", default=False,
                                description="Clear only the selected fish")

    def execute(self, context):
        pool = context.selected_objects if self.selected_only else context.scene.objects
        cleared = clear([o for o in pool if o.lifefish.baked])
        cleared += instances.clear(list(pool))  # instanced schools: the objects and copies
        if not cleared:
            self.report({"WARNING"}, "Nothing to clear: no baked fish"
                        + (" selected" if self.selected_only else ""))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Cleared the bake of {len(cleared)} fish")
        return {"FINISHED"}


def _mesh_search(self, context, edit_text):
    """Mesh object names, for the Add School volume field."""
    return [o.name for o in bpy.data.objects
            if o.type == "MESH" and edit_text.lower() in o.name.lower()]


class LIFEFISH_OT_add_school(Operator):
    """Add fish as linked duplicates of the active fish, inside the tank, not overlapping"""

    bl_idname = "lifefish.add_school"
    bl_label = "Add School"
    bl_options = {"REGISTER", "UNDO"}

    count: IntProperty(name="Count", default=12, min=1, soft_max=5000,
                       description="How many fish to add (Density 0)")
    density: FloatProperty(name="Density (fish/m³)", default=0.0, min=0.0,
                           soft_max=20000.0,
                           description="Fill the tank (or the volume) with this many fish "
                                       "per cubic metre instead of adding Count; 0: Count")
    volume: StringProperty(name="Volume", default="", search=_mesh_search,
                           description="A closed mesh the fish are placed inside (within "
                                       "the tank); empty: the whole tank")

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None or obj.type not in FISH_TYPES:
            cls.poll_message_set("Select a template fish (an armature or mesh) first")
            return False
        return True

    def invoke(self, context, event):
        self.count = context.scene.lifefish.school_count
        return self.execute(context)

    def execute(self, context):
        scene, tmpl = context.scene, context.active_object
        try:
            if tmpl.library is not None:
                raise BakeError(f"Template '{tmpl.name}' is linked from a library: "
                                     "make it local first")
            us = unit_scale(scene)
            tank = tank_of(scene, us)
            params = fish_params(tmpl)
            spots = self._spots(scene, tmpl, tank, us, params.fin.body_length)
        except (BakeError, ParamError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        seed = 1 + max([o.lifefish.seed for o in scene.objects if o.lifefish.enabled]
                       + [tmpl.lifefish.seed])
        base = _rest_world(tmpl)
        base[:3, 3] = 0
        made = []
        for k, (pos, yaw) in enumerate(spots):
            new = _duplicate(tmpl)
            m = Matrix.Translation(pos) @ Matrix.Rotation(yaw, 4, "Z") @ \
                Matrix(base.tolist())
            new.matrix_world = m
            new.lifefish.enabled = True
            new.lifefish.seed = seed + k
            made.append(new)
        for o in context.selected_objects:
            o.select_set(False)
        for o in made:
            o.select_set(True)
        self.report({"INFO"}, f"Added {len(made)} fish from '{tmpl.name}' "
                    f"(seeds {seed}-{seed + len(made) - 1})")
        return {"FINISHED"}

    def _spots(self, scene, tmpl, tank, us, body_length):
        """Non-overlapping (world position, yaw) inside the tank (and the volume), in
        Blender units. A few hundred by Count: drawn one by one as before (the same
        seed places them where it always did); more, a density, a volume, or a tank
        too full for that: ``core.crowd.fill_spots`` on the tank's own axes."""

        size = max(body_length / us, max(tmpl.dimensions) if tmpl.type != "ARMATURE"
                   else _hierarchy_size(tmpl))
        spacing = 1.2 * size
        m = tank.matrix.copy()
        m[:3, 3] /= us  # tank space (metres about its centre) -> world, Blender units
        taken = np.array([np.array(o.matrix_world.translation) for o in scene.objects
                          if o.lifefish.enabled and o != tmpl]).reshape(-1, 3)
        if self.density <= 0 and not self.volume and self.count <= SCATTER_MAX:
            half = tank.size / (2 * us) - spacing / 2
            if np.any(half <= 0):
                raise BakeError(f"The tank is too small for '{tmpl.name}' "
                                     f"({size:.3g} units long): make the tank bigger or "
                                     "the fish smaller")
            out = _scatter(np.random.default_rng(scene.lifefish.seed), m, half, spacing,
                           list(taken), self.count, round_radius=half[0] if tank.round
                           else None)
            if out is not None:
                return out
        rng = np.random.default_rng(scene.lifefish.seed)
        inv = np.linalg.inv(m)
        taken_local = (taken - m[:3, 3]) @ inv[:3, :3].T if len(taken) else None
        inside = None
        if self.volume:
            vol = bpy.data.objects.get(self.volume)
            if vol is None or vol.type != "MESH":
                raise BakeError(f"Volume '{self.volume}' is not a mesh object: "
                                     "choose a closed mesh (or clear Volume)")
            inside = _inside_mesh(vol, m)
        if tank.round:
            inside = _within_disc(tank.size[0] / (2 * us) - spacing / 2, inside)
        try:
            local = fill_spots(tank.size / (2 * us), spacing, rng, count=self.count,
                               density_cell=(self.density ** (-1 / 3) / us
                                             if self.density > 0 else 0.0),
                               inside=inside, taken=taken_local)
        except ValueError as e:
            raise BakeError(f"Add School ('{tmpl.name}', {size:.3g} units long): "
                                 f"{e}") from None
        world = local @ m[:3, :3].T + m[:3, 3]
        return list(zip(world, rng.uniform(-math.pi, math.pi, len(world)).tolist()))


SCATTER_MAX = 500  # Add School draws up to this many one by one (the placement of old)


def _scatter(rng, m, half, spacing, taken, count, round_radius=None):
    """``count`` spots drawn one by one (500 tries each), or None when the tank is too
    full for that; a round tank's spots within ``round_radius`` of its axis."""
    out = []
    for _ in range(count):
        for _try in range(500):
            local = rng.uniform(-half, half)
            if round_radius is not None and np.hypot(*local[:2]) > round_radius:
                continue  # outside the round tank
            p = m[:3, 3] + m[:3, :3] @ local
            if all(np.linalg.norm(p - q) >= spacing for q in taken):
                break
        else:
            return None
        taken.append(p)
        out.append((p, float(rng.uniform(-math.pi, math.pi))))
    return out


def _within_disc(radius: float, inside=None):
    """points (tank space) -> within ``radius`` of a round tank's axis (and ``inside``)."""
    def disc(points):
        ok = np.hypot(points[:, 0], points[:, 1]) <= radius
        return ok if inside is None else ok & inside(points)
    return disc


def _inside_mesh(vol, tank_matrix):
    """points (tank space) -> inside the closed mesh ``vol``: the nearest surface
    point's normal faces away from the point."""
    from mathutils import Vector
    from mathutils.bvhtree import BVHTree

    dg = bpy.context.evaluated_depsgraph_get()
    bvh = BVHTree.FromObject(vol, dg, deform=True)
    to_obj = np.linalg.inv(np.array(vol.matrix_world)) @ tank_matrix

    def inside(points):
        pts = points @ to_obj[:3, :3].T + to_obj[:3, 3]
        out = np.zeros(len(pts), bool)
        for k, p in enumerate(pts):
            loc, normal, _i, _d = bvh.find_nearest(Vector(p))
            out[k] = loc is not None and (loc - Vector(p)).dot(normal) > 0
        return out

    return inside


def _rest_world(tmpl) -> np.ndarray:
    """The template's world matrix at its own scale: without the size a bake keyed
    (copies are sized by the bake, each by its own Variety factor)."""
    m = np.array(tmpl.matrix_world)
    m[:3, :3] = m[:3, :3] * size_undone(tmpl)
    return m


def _hierarchy_size(obj) -> float:
    """Largest world-space extent of an object and its mesh children."""
    pts = []
    for o in (obj, *obj.children_recursive):
        if o.type == "MESH":
            pts += [o.matrix_world @ v.co for v in o.data.vertices]
    if not pts:
        return max(obj.dimensions)
    a = np.array(pts)
    return float(np.max(a.max(axis=0) - a.min(axis=0)))


def _duplicate(tmpl):
    """A linked duplicate of a fish (and its children, re-pointed at the copy)."""
    new = tmpl.copy()
    new.animation_data_clear()
    lf = new.lifefish
    lf.baked, lf.baked_fin_bone, lf.baked_fin_index, lf.created_action = False, "", -1, False
    lf.baked_bones, lf.baked_scale = "", False
    for coll in tmpl.users_collection:
        coll.objects.link(new)
    for child in tmpl.children:
        c = child.copy()
        c.animation_data_clear()
        c.parent = new
        c.matrix_parent_inverse = child.matrix_parent_inverse.copy()
        for m in c.modifiers:
            if m.type == "ARMATURE" and m.object == tmpl:
                m.object = new
        for coll in child.users_collection:
            coll.objects.link(c)
    return new


class _NeedsFish:
    """Available with an active object (the fish to load into or save from)."""

    @classmethod
    def poll(cls, context):
        if context.active_object is None:
            cls.poll_message_set("Select a fish first")
            return False
        return True


class LIFEFISH_OT_preset_load(_NeedsFish, Operator):
    """Load a preset's parameters into the active and the selected fish"""

    bl_idname = "lifefish.preset_load"
    bl_label = "Load Fish Preset"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(name="Preset", description="Preset name")

    def execute(self, context):
        targets = _fish_targets(context)
        if not targets:
            self.report({"ERROR"}, "No fish to load the preset into: select an armature, "
                        "mesh or empty")
            return {"CANCELLED"}
        try:
            params = presets.load(self.name)
        except ParamError as e:
            self.report({"ERROR"}, f"Preset not loaded: {e}")
            return {"CANCELLED"}
        for o in targets:
            set_params(o.lifefish.params, params)
            o.lifefish.preset = self.name
        self.report({"INFO"}, f"Loaded preset '{self.name}' into {len(targets)} fish")
        return {"FINISHED"}


class LIFEFISH_OT_preset_add(_NeedsFish, Operator):
    """Save the active fish's parameters as a user preset"""

    bl_idname = "lifefish.preset_add"
    bl_label = "Save Fish Preset"
    bl_options = {"REGISTER"}

    name: StringProperty(name="Name", description="Name of the new preset",
                         default="My Fish")

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        obj = context.active_object
        try:
            params = fish_params(obj)
            path = presets.save_user(self.name, params)
        except (BakeError, ParamError, OSError) as e:
            self.report({"ERROR"}, f"Preset not saved: {e}")
            return {"CANCELLED"}
        obj.lifefish.preset = path.stem
        self.report({"INFO"}, f"Saved preset '{path.stem}' to {path}")
        return {"FINISHED"}


class LIFEFISH_OT_preset_remove(Operator):
    """Delete a user preset (shipped presets stay)"""

    bl_idname = "lifefish.preset_remove"
    bl_label = "Remove Fish Preset"
    bl_options = {"REGISTER"}

    name: StringProperty(name="Name", description="The user preset to delete")

    def invoke(self, context, event):
        if not self.name and context.active_object is not None:
            self.name = context.active_object.lifefish.preset
        return context.window_manager.invoke_confirm(self, event)

    def execute(self, context):
        try:
            path = presets.remove_user(self.name)
        except (ParamError, OSError) as e:
            self.report({"ERROR"}, f"Preset not removed: {e}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"Removed preset '{self.name}' ({path})")
        return {"FINISHED"}


class FitJob(Worker):
    """A fit in a worker thread (pure numpy, no bpy data); ``cancel`` stops it unsaved."""

    name = "LifeFish fit"

    def __init__(self, rec, base, seed: int, rounds: int, name: str, candidates: int):
        super().__init__()
        self.args = (rec, base, seed, rounds, name, candidates)
        self.fraction, self.note = 0.0, ""
        self.result = self.error = None

    def _progress(self, fraction: float, note: str) -> bool:
        self.fraction, self.note = fraction, note
        return not self.cancelled

    def run(self) -> None:
        rec, base, seed, rounds, name, candidates = self.args
        try:
            result = fit(rec, base, seed=seed, rounds=rounds, name=name,
                         progress=self._progress, candidates=candidates)
            self.result = None if self.cancelled else result
        except Exception as e:  # handed to the main thread
            self.error = e


class LIFEFISH_OT_fit_preset(_NeedsFish, _TimerModal, Operator):
    """Fit a preset to tracked fish (idtracker.ai .npy or track,frame,x,y CSV), save it as a
    user preset and load it into the selected fish (Esc cancels)"""

    bl_idname = "lifefish.fit_preset"
    bl_label = "Fit Preset from Tracks..."
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(name="Tracks", subtype="FILE_PATH",
                             description="idtracker.ai .npy or a track,frame,x,y[,z] CSV")
    filter_glob: StringProperty(default="*.npy;*.csv", options={"HIDDEN"})
    preset_name: StringProperty(name="Preset Name", default="",
                                description="User preset to save (empty: the file's name)")
    fps: FloatProperty(name="Frame Rate", default=0.0, min=0.0,
                       description="Frames per second of the recording (0: the file's)")
    body_length: FloatProperty(name="Body Length (file)", default=0.0, min=0.0,
                               description="Body length in the file's units (0: the file's;"
                               " a CSV without one is in metres)")
    body_length_m: FloatProperty(name="Body Length (m)", default=0.0, min=0.0, unit="LENGTH",
                                 description="Real body length (0: the species preset's)")
    use_arena: BoolProperty(name="Arena Box", default=False,
                            description="Use the box below instead of the file's border or "
                            "the tracks' bounding box")
    arena: FloatVectorProperty(name="Arena X0, Y0, X1, Y1", size=4,
                               default=(0.0, 0.0, 1.0, 1.0),
                               description="Arena box in the file's units")
    seed: IntProperty(name="Seed", default=0, description="Seed of the refinement")
    rounds: IntProperty(name="Rounds", default=30, min=0, max=200,
                        description="Most refinement simulations")
    candidates: IntProperty(name="Candidates", default=CANDIDATES, min=1,
                            max=MAX_CANDIDATES,
                            description="Fits from as many seeds; the one whose 4 s "
                            "windows look likest to the tracks' is kept (1: one fit)")
    species: StringProperty(name="Species Preset", default="zebrafish",
                            description="Preset the fit starts from (mass, drag, fins, ...)")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def _job(self):

        base = presets.load(self.species)
        blm = self.body_length_m or base.fin.body_length
        rec = load_tracks(bpy.path.abspath(self.filepath), body_length_m=blm,
                          fps=self.fps or None, body_length=self.body_length or None,
                          arena=tuple(self.arena) if self.use_arena else None)
        name = presets.check_name(self.preset_name or Path(self.filepath).stem)
        return FitJob(rec, base, self.seed, self.rounds, name, self.candidates)

    def _apply(self, context, job) -> set:
        if job.error is not None:
            self.report({"ERROR"}, f"Fit failed, nothing changed: {job.error}")
            return {"CANCELLED"}
        if job.result is None:
            self.report({"WARNING"}, "Fit cancelled: nothing was changed")
            return {"CANCELLED"}
        params = job.result.params
        try:
            path = presets.save_user(params.name, params)
        except (ParamError, OSError) as e:
            self.report({"ERROR"}, f"Preset not saved: {e}")
            return {"CANCELLED"}
        targets = _fish_targets(context)
        for o in targets:
            set_params(o.lifefish.params, params)
            o.lifefish.preset = path.stem
        self.report({"INFO"}, f"Fitted preset '{path.stem}' saved to {path} and loaded into "
                    f"{len(targets)} fish")
        return {"FINISHED"}

    def execute(self, context):

        try:
            job = self._job()
        except (TrackError, ParamError, OSError) as e:
            self.report({"ERROR"}, f"Fit not started: {e}")
            return {"CANCELLED"}
        if bpy.app.background or context.window is None:
            job.start(threaded=False)
            return self._apply(context, job)
        self._fit = job
        job.start(threaded=True)
        return self._run_modal(context, "Fitting preset")

    def modal(self, context, event):
        job = self._fit
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel()
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}  # the fit reads no scene data: the UI stays usable
        if job.running:
            self._progress(job.fraction, f" {job.note} (Esc to cancel)")
            return {"RUNNING_MODAL"}
        self._finish(context)
        return self._apply(context, job)

    def cancel(self, context):
        """Blender tears the operator down (file closed, window gone): stop, save nothing."""
        self._fit.cancel()
        self._finish(context)


classes = (LIFEFISH_OT_bake, LIFEFISH_OT_clear_bake, LIFEFISH_OT_add_school,
           LIFEFISH_OT_preset_load, LIFEFISH_OT_preset_add, LIFEFISH_OT_preset_remove,
           LIFEFISH_OT_fit_preset)
