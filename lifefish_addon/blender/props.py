"""Scene and object settings: ``Scene.lifefish`` and ``Object.lifefish``.

The fish parameters are generated from ``core.params.param_table()``, so ranges, units
and tooltips have one source of truth.
"""

import math
from functools import lru_cache

import bpy
import numpy as np
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    IntVectorProperty,
    PointerProperty,
    StringProperty,
)
from bpy.types import PropertyGroup

from ..core.params import GROUPS, MODULES, FishParams, _param_rows, param_table
from ..core.simulate import SimConfig

AXIS_ITEMS = [
    ("POS_X", "+X", "The model's +X axis"), ("NEG_X", "-X", "The model's -X axis"),
    ("POS_Y", "+Y", "The model's +Y axis"), ("NEG_Y", "-Y", "The model's -Y axis"),
    ("POS_Z", "+Z", "The model's +Z axis"), ("NEG_Z", "-Z", "The model's -Z axis"),
]
# Explicit numbers: files saved before Auto existed keep their axis.
MODEL_AXIS_ITEMS = [("AUTO", "Auto", "Read from the model: forward along its longest axis, "
                     "the head at the end away from the caudal fin bone's tip; up the axis "
                     "held vertical at rest, else the taller side", "", 6)]
MODEL_AXIS_ITEMS += [(k, n, d, "", i) for i, (k, n, d) in enumerate(AXIS_ITEMS)]
FIN_AXIS_ITEMS = [("AUTO", "Auto", "The bone axis best aligned with the model's up axis "
                   "(the bone's roll read from its rest pose), signed so that a positive "
                   "fin angle swings the fin to the fish's left")]
FIN_AXIS_ITEMS += [(k, n, f"Rotate about the bone's {n} axis (a positive fin angle is a "
                    "positive rotation about it)") for k, n, _ in AXIS_ITEMS]
ROTATION_MODES = ("QUATERNION", "XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX", "AXIS_ANGLE")
GROUP_LABELS = {
    "selection": "Selection (Markov Chain)", "accelerate": "Accelerate", "glide": "Glide",
    "brake": "Brake", "senses": "Senses and Memory", "posture": "Posture",
    "actuator": "Actuator", "fin": "Caudal Fin", "individual": "Individual",
    "schooling": "Schooling", "obstacle": "Obstacles", "startle": "Startle",
    "goal": "Goal", "body": "Body and Pectoral Fins", "collision": "Body Collision",
    "habitat": "Habitat (Using the Tank)",
}


def _tooltip(meta: dict) -> str:
    unit = meta.get("unit") or ""
    text = meta["doc"].rstrip(".")
    if meta.get("matrix"):
        return f"{text}. Rows: current module, columns: next ({', '.join(MODULES)}); " \
               "each row must sum to 1"
    rng = f"{meta['lo']:g} to {meta['hi']:g}"
    return f"{text}. Unit: {unit}, range {rng}" if unit else f"{text}. Range {rng}"


def _precision(default: float) -> int:
    if default == 0 or abs(default) >= 1:
        return 3
    return min(6, max(3, 2 - int(math.floor(math.log10(abs(default))))))


def _param_property(default, meta: dict):
    label = meta["label"]
    unit = meta.get("unit")
    name = f"{label} ({unit})" if unit else label
    desc = _tooltip(meta)
    if meta.get("matrix"):
        flat = [float(x) for row in default for x in row]
        return FloatVectorProperty(name=name, description=desc, size=16, default=flat,
                                   min=0.0, max=1.0, precision=3, step=1)
    if meta.get("flag"):
        return BoolProperty(name=name, description=desc, default=bool(default))
    if meta.get("integer"):
        return IntProperty(name=name, description=desc, default=int(default),
                           min=int(meta["lo"]), max=int(meta["hi"]))
    prec = _precision(float(default))
    return FloatProperty(name=name, description=desc, default=float(default),
                         min=float(meta["lo"]), max=float(meta["hi"]), precision=prec,
                         step=1 if prec > 3 else 10)


def _make_group_classes() -> dict:
    by_group: dict[str, dict] = {g: {} for g in GROUPS}
    for group, name, default, meta in param_table():
        by_group[group][name] = _param_property(default, meta)
    out = {}
    for group, annotations in by_group.items():
        cls = type(f"LIFEFISH_PG_{group}", (PropertyGroup,), {
            "__annotations__": annotations,
            "__doc__": (GROUPS[group].__doc__ or group).splitlines()[0]})
        out[group] = cls
    return out


GROUP_CLASSES = _make_group_classes()
LIFEFISH_PG_params = type("LIFEFISH_PG_params", (PropertyGroup,), {
    "__annotations__": {g: PointerProperty(type=c) for g, c in GROUP_CLASSES.items()},
    "__doc__": "All parameters of one virtual fish"})


@lru_cache(maxsize=4096)
def _exact(value: float) -> float:
    """The decimal a single-precision property holds (0.004, not 0.004000000189989805)."""
    return float(str(np.float32(value)))


def params_to_dict(pg) -> dict:
    """The generated properties as a nested dict that ``FishParams.from_dict`` reads.

    Blender stores floats in single precision; each value is read back as the shortest
    decimal that rounds to it, so a preset loaded into the panel bakes exactly as the
    preset file says.
    """
    out: dict = {}
    groups = {g: getattr(pg, g) for g in GROUPS}
    for group, name, _default, meta in _param_rows():
        value = getattr(groups[group], name)
        if meta.get("matrix"):
            flat = [_exact(x) for x in value]
            value = [flat[i * 4:i * 4 + 4] for i in range(4)]
        elif meta.get("flag"):
            value = bool(value)
        elif meta.get("integer"):
            value = int(value)
        else:
            value = _exact(value)
        out.setdefault(group, {})[name] = value
    return out


def set_params(pg, params: FishParams) -> None:
    """Copy a validated ``FishParams`` into the generated properties."""
    d = params.to_dict()
    for group, name, _default, meta in param_table():
        value = d[group][name]
        if meta.get("matrix"):
            value = [float(x) for row in value for x in row]
        elif meta.get("integer"):
            value = int(value)
        setattr(getattr(pg, group), name, value)


def fin_bone_search(self, context, edit_text):
    """Bone names of the fish's armature, for the fin bone search field."""
    obj = self.id_data
    if getattr(obj, "type", None) != "ARMATURE":
        return []
    return [b.name for b in obj.data.bones if edit_text.lower() in b.name.lower()]


def _poll_tank(self, obj):
    return obj.type == "MESH"


class LIFEFISH_PG_fish(PropertyGroup):
    """Per-object LifeFish settings (``Object.lifefish``)."""

    enabled: BoolProperty(name="Fish", default=False,
                          description="Bake this object as a LifeFish fish")
    preset: StringProperty(name="Preset", default="",
                           description="The preset the parameters were last loaded from")
    seed: IntProperty(name="Fish Seed", default=0, min=0,
                      description="This fish's own random seed (with the scene seed)")
    params: PointerProperty(type=LIFEFISH_PG_params)
    fin_bone: StringProperty(
        name="Fin Bone", default="", search=fin_bone_search,
        description="The caudal-fin pose bone to swing; empty: found by name "
                    "(caudal, tail, fin)")
    forward_axis: EnumProperty(name="Forward", items=MODEL_AXIS_ITEMS, default="AUTO",
                               description="The model's local axis that points forward "
                                           "(Auto: read from its mesh)")
    up_axis: EnumProperty(name="Up", items=MODEL_AXIS_ITEMS, default="AUTO",
                          description="The model's local axis that points up (dorsal; "
                                      "Auto: read from its mesh and rest pose)")
    size_from_mesh: BoolProperty(
        name="Size from Mesh", default=True,
        description="Simulate the fish at its model's length and thickness, read from "
                    "its mesh in the world (its own and its parents' scale), times its "
                    "Variety size factor; the bake keys the fish's scale once, at the "
                    "first frame (its own scale times that factor), so it renders as "
                    "long as it swims. A fish with scale keys of its own is not rescaled "
                    "and swims at its mesh length. Off: Caudal Fin > Body Length with "
                    "Variety, and Body Collision > Body Thickness")
    fin_axis: EnumProperty(name="Fin Axis", items=FIN_AXIS_ITEMS, default="AUTO",
                           description="The fin bone's rotation axis for the side-to-side "
                                       "swing")
    bake_as: EnumProperty(
        name="Bake As", default="KEYS",
        items=(("KEYS", "Keyed Object", "Key this fish's own transform and bones (a hero "
                "fish: editable, one object per fish)"),
               ("INSTANCE", "Instance", "Draw this fish as an instance of its model in "
                "one school object per model (a crowd: thousands play back live and "
                "render without the add-on)")),
        description="What the bake writes for this fish; keyed and instanced fish of "
                    "one bake come out of one simulation")
    # Bookkeeping of the last bake, so that clear removes exactly what bake wrote.
    baked: BoolProperty(name="Baked", default=False, options={"HIDDEN"})
    baked_range: IntVectorProperty(name="Baked Frames", size=2, default=(0, 0),
                                   options={"HIDDEN"})
    baked_fin_bone: StringProperty(default="", options={"HIDDEN"})
    created_action: BoolProperty(default=False, options={"HIDDEN"})
    baked_fin_index: IntProperty(default=-1, options={"HIDDEN"})
    prev_rotation_mode: StringProperty(default="", options={"HIDDEN"})
    prev_bone_rotation_mode: StringProperty(default="", options={"HIDDEN"})
    rest_location: FloatVectorProperty(size=3, options={"HIDDEN"})
    rest_quaternion: FloatVectorProperty(size=4, default=(1, 0, 0, 0), options={"HIDDEN"})
    rest_euler: FloatVectorProperty(size=3, options={"HIDDEN"})
    rest_axis_angle: FloatVectorProperty(size=4, default=(0, 0, 1, 0),
                                         options={"HIDDEN"})
    rest_bone_euler: FloatVectorProperty(size=3, options={"HIDDEN"})
    # Size from Mesh: the bake keyed the object's scale (one key at the baked range's
    # first frame) to rest_scale times the fish's size factor.
    baked_scale: BoolProperty(default=False, options={"HIDDEN"})
    rest_scale: FloatVectorProperty(size=3, default=(1, 1, 1), options={"HIDDEN"})
    # Body bones (spine, head, pectoral) of the last bake: a JSON list of
    # {bone, index, mode, euler, quaternion, axis_angle}; empty in older files.
    baked_bones: StringProperty(default="", options={"HIDDEN"})


def _obstacles_chosen(self, context):
    self.obstacles_chosen = True


class LIFEFISH_PG_scene(PropertyGroup):
    """Scene-level LifeFish settings (``Scene.lifefish``)."""

    tank: PointerProperty(name="Tank", type=bpy.types.Object, poll=_poll_tank,
                          description="A box- or cylinder-shaped mesh: its bounds (with "
                                      "rotation, scale and mirroring) are the water "
                                      "volume (see Tank Shape)")
    tank_shape: EnumProperty(
        name="Tank Shape", default="AUTO",
        items=(("AUTO", "Auto", "A cylinder when the mesh is one (its vertices on a circle "
                "filling its bounds, 8 or more of them), else a box"),
               ("BOX", "Box", "The mesh's bounds are a box of water"),
               ("CYLINDER", "Cylinder", "An upright cylinder (round arena) filling the "
                "mesh's bounds; x and y sizes must be equal")),
        description="The water's shape: its walls are seen, followed and held as this")
    food: PointerProperty(name="Food", type=bpy.types.Collection,
                          description="Objects in this collection are food; animated "
                                      "food is followed frame by frame")
    obstacles: PointerProperty(
        name="Obstacles", type=bpy.types.Collection, update=_obstacles_chosen,
        description="Meshes in this collection (rocks, plants, decorations) are seen and "
                    "avoided; fish never pass through them. Unset: the collection named "
                    "'Obstacles', if any, until you choose (or clear) one here")
    obstacles_chosen: BoolProperty(default=False, options={"HIDDEN"},
                                   description="The obstacle collection was chosen by hand")
    predator: PointerProperty(
        name="Predator", type=bpy.types.Object,
        description="Any object, animated or not: fish that come within its Startle "
                    "Distance flee with a fast-start burst, then calm down")
    goal: PointerProperty(
        name="Goal", type=bpy.types.Object,
        description="Any object the school drifts toward (followed frame by frame when "
                    "animated); a curve: the goal travels along it over the baked range")
    use_frame_range: BoolProperty(name="Custom Range", default=False,
                                  description="Bake a custom frame range instead of the "
                                              "scene's")
    frame_start: IntProperty(name="Start", default=1, description="First baked frame")
    frame_end: IntProperty(name="End", default=250, description="Last baked frame")
    seed: IntProperty(name="Seed", default=0, min=0,
                      description="Scene random seed: the same seed gives the same motion")
    sim_rate: IntProperty(name="Steps per Second", default=round(1 / SimConfig.dt), min=10,
                          max=10000,
                          description="The simulator's fixed integration rate: the step "
                                      "is 1/rate seconds, independent of the frame rate "
                                      "(kept as a whole rate so the step is exact)")
    sense_interval: FloatProperty(
        name="Sensing Interval", default=SimConfig.sense_interval * 1000.0, min=0.0,
        max=1000.0, precision=0,
        description="Milliseconds between two looks of each fish's senses (walls, "
                    "obstacles, food, predator, neighbours, goal); steering and the "
                    "physics still run every step. 0: every step")
    key_interpolation: EnumProperty(
        name="Keys", default="BEZIER",
        items=(("BEZIER", "Bezier", "Smooth curves through the baked frames (Blender's "
                "default for new keys; smooth motion blur)"),
               ("LINEAR", "Linear", "Straight lines between the baked frames (slightly "
                "slower to bake)")),
        description="Interpolation of the baked keys between frames")
    instance_poses: IntProperty(
        name="Tail Poses", default=12, min=2, max=64,
        description="Instanced schools: how many copies of the model, bent at evenly "
                    "spaced tail phases, each instance picks from (more: a smoother beat)")
    instance_step: IntProperty(
        name="Cache Step", default=1, min=1, max=8,
        description="Instanced schools: cache every n-th frame's poses and blend "
                    "between them (2 halves a reef's file and memory, the motion stays "
                    "smooth; 1: every frame exact)")
    school_count: IntProperty(name="Count", default=12, min=1, soft_max=5000,
                              description="How many fish Add School creates")


classes = (*GROUP_CLASSES.values(), LIFEFISH_PG_params, LIFEFISH_PG_fish,
           LIFEFISH_PG_scene)


def register_properties() -> None:
    bpy.types.Scene.lifefish = PointerProperty(type=LIFEFISH_PG_scene)
    bpy.types.Object.lifefish = PointerProperty(type=LIFEFISH_PG_fish)


def unregister_properties() -> None:
    del bpy.types.Object.lifefish
    del bpy.types.Scene.lifefish
