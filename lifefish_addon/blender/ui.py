"""The "LifeFish" tab of the 3D viewport sidebar."""

from __future__ import annotations

import bpy
import numpy as np
from bpy.types import Menu, Panel

from ..core import rig
from ..core.params import GROUPS, MODULES, param_table
from . import bake, fish, presets
from .errors import BakeError
from .props import GROUP_LABELS
from .world import unit_scale

CRUISE_TEXT = ("Cruise holds the speed: no translational drag, while turning still "
               "decays by rotational drag (3.3.3). It has no parameters of its own; its "
               "share of the time is set by the transition matrices.")
PAPER_ORDER = ("selection", "accelerate", "glide", "cruise", "brake", "senses", "posture",
               "actuator", "fin", "individual")
# The paper's groups first, then any further group of the parameter table.
PANEL_ORDER = PAPER_ORDER + tuple(g for g in GROUPS if g not in PAPER_ORDER)


class _Sidebar:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "LifeFish"


class LIFEFISH_PT_scene(_Sidebar, Panel):
    bl_label = "LifeFish"
    bl_idname = "LIFEFISH_PT_scene"

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        st = scene.lifefish
        col = layout.column(align=False)
        col.use_property_split = True
        col.use_property_decorate = False
        col.prop(st, "tank")
        col.prop(st, "tank_shape")
        col.prop(st, "food")
        col.prop(st, "obstacles")
        if st.obstacles is None and not st.obstacles_chosen and \
                bpy.data.collections.get("Obstacles") is not None:
            col.label(text="Using collection 'Obstacles'", icon="INFO")
        col.prop(st, "predator")
        col.prop(st, "goal")
        col.prop(st, "use_frame_range")
        sub = col.column(align=True)
        if st.use_frame_range:
            sub.prop(st, "frame_start")
            sub.prop(st, "frame_end")
        else:
            sub.label(text=f"Frames {scene.frame_start}-{scene.frame_end} (scene)")
        fps = scene.render.fps / scene.render.fps_base
        col.label(text=f"Frame rate {fps:.4g} fps (scene)")
        col.prop(st, "seed")
        col.prop(st, "sim_rate")
        col.label(text=f"Step 1/{st.sim_rate} s = {1000 / st.sim_rate:.3g} ms")
        col.prop(st, "sense_interval", text="Sensing Interval (ms)")
        col.prop(st, "key_interpolation")
        col.prop(st, "instance_poses")
        col.prop(st, "instance_step")
        row = layout.row(align=True)
        row.scale_y = 1.4
        row.operator("lifefish.bake", text="Bake School", icon="REC")
        op = row.operator("lifefish.bake", text="Selected")
        op.selected_only = True
        layout.operator("lifefish.clear_bake", icon="X")


class LIFEFISH_PT_school(_Sidebar, Panel):
    bl_label = "School"
    bl_parent_id = "LIFEFISH_PT_scene"

    def draw(self, context):
        layout = self.layout
        row = layout.row(align=True)
        row.prop(context.scene.lifefish, "school_count")
        row.operator("lifefish.add_school", icon="DUPLICATE")
        obj = context.active_object
        layout.label(text=f"Template: {obj.name}" if obj else "Template: select a fish",
                     icon="OBJECT_DATA")


class LIFEFISH_MT_presets(Menu):
    bl_label = "Fish Presets"
    bl_idname = "LIFEFISH_MT_presets"

    def draw(self, context):
        layout = self.layout
        last_user = None
        for name, _path, is_user in presets.all_presets():
            if is_user and last_user is None:
                layout.separator()
                layout.label(text="User presets")
            last_user = is_user
            layout.operator("lifefish.preset_load", text=name).name = name
        layout.separator()
        layout.operator("lifefish.fit_preset", icon="IMPORT")


class LIFEFISH_PT_fish(_Sidebar, Panel):
    bl_label = "Fish"
    bl_idname = "LIFEFISH_PT_fish"

    @classmethod
    def poll(cls, context):
        return context.active_object is not None

    def draw_header(self, context):
        self.layout.prop(context.active_object.lifefish, "enabled", text="")

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        lf = obj.lifefish
        layout.active = lf.enabled
        row = layout.row(align=True)
        row.menu("LIFEFISH_MT_presets", text=lf.preset or "Preset")
        row.operator("lifefish.preset_add", text="", icon="ADD")
        row.operator("lifefish.preset_remove", text="", icon="REMOVE").name = lf.preset
        col = layout.column()
        col.use_property_split = True
        col.use_property_decorate = False
        col.prop(lf, "seed")
        col.prop(lf, "bake_as")
        col.prop(lf, "forward_axis")
        col.prop(lf, "up_axis")
        read = _model_lines(obj, context)
        for line in read[:1]:
            col.label(text=line, icon="MESH_DATA")
        if read:
            col.prop(lf, "size_from_mesh")
        if obj.type == "ARMATURE":
            col.prop(lf, "fin_bone", icon="BONE_DATA")
            col.prop(lf, "fin_axis")
            for line in read[1:]:
                col.label(text=line, icon="BONE_DATA")
        else:
            col.label(text="Not an armature: location and rotation only", icon="INFO")
        if lf.baked:
            col.label(text=f"Baked frames {lf.baked_range[0]}-{lf.baked_range[1]}",
                      icon="KEYINGSET")


def _model_lines(obj, context) -> list[str]:
    """What the fish's mesh says (read at the current pose), for the Fish panel:
    'Mesh: Forward +Y, Up +Z, 80.0 x 8.0 x 17.6 mm' (length, width, height) and, for a
    rig, the fin's swing axis and tilt. Empty when there is nothing to read."""
    lines: list[str] = []
    try:
        points = fish.model_points(obj, context.view_layer.depsgraph)
        model = fish.read_model(obj, points, bake.rest_matrix(obj),
                                unit_scale(context.scene))
        if model is None:
            return []
        lines.append(f"Mesh: {model.summary()}")
        forward, up, _ = fish.resolve_axes(obj, model)
        if obj.type != "ARMATURE":
            return lines
        name = fish.find_fin_bone(obj)
    except BakeError as e:
        return lines + [str(e)[:90]]
    m = np.array(obj.data.bones[name].matrix_local)
    index, _sign, tilt = rig.swing(m, forward, up)
    if obj.lifefish.fin_axis != "AUTO":
        index = "XYZ".index(obj.lifefish.fin_axis[-1])
        tilt = rig.tilt(m, index, forward, up)
    return lines + [f"Fin '{name}' swings about its {'XYZ'[index]}, tilted {tilt:.0f} deg"]


def _draw_matrix(layout, pg, name: str, label: str) -> None:
    box = layout.box()
    box.label(text=label)
    grid = box.grid_flow(row_major=True, columns=5, even_columns=True, align=True)
    grid.label(text="from \\ to")
    for m in MODULES:
        grid.label(text=m[:5].title())
    for i, m in enumerate(MODULES):
        grid.label(text=m.title())
        for j in range(4):
            grid.prop(pg, name, index=4 * i + j, text="")
    rows = [sum(getattr(pg, name)[4 * i:4 * i + 4]) for i in range(4)]
    bad = [MODULES[i] for i, s in enumerate(rows) if abs(s - 1.0) > 1e-6]
    if bad:
        box.label(text=f"Rows must sum to 1: {', '.join(bad)}", icon="ERROR")


def _group_panel(group: str):
    label = "Cruise" if group == "cruise" else GROUP_LABELS.get(
        group, group.replace("_", " ").title())
    rows = [(name, meta) for g, name, _d, meta in param_table() if g == group]

    def draw(self, context):
        layout = self.layout
        if group == "cruise":
            col = layout.column()
            for line in _wrap(CRUISE_TEXT, 44):
                col.label(text=line)
            return
        pg = getattr(context.active_object.lifefish.params, group)
        col = layout.column()
        col.use_property_split = True
        col.use_property_decorate = False
        for name, meta in rows:
            if meta.get("matrix"):
                _draw_matrix(layout, pg, name, meta["label"])
            else:
                col.prop(pg, name)

    return type(f"LIFEFISH_PT_params_{group}", (_Sidebar, Panel), {
        "bl_label": label, "bl_parent_id": "LIFEFISH_PT_fish",
        "bl_options": {"DEFAULT_CLOSED"}, "draw": draw,
        "poll": classmethod(lambda cls, context: context.active_object is not None)})


def _wrap(text: str, width: int) -> list[str]:
    lines, cur = [], ""
    for word in text.split():
        if len(cur) + len(word) + 1 > width:
            lines.append(cur)
            cur = word
        else:
            cur = f"{cur} {word}".strip()
    return lines + [cur]


classes = (LIFEFISH_PT_scene, LIFEFISH_PT_school, LIFEFISH_MT_presets, LIFEFISH_PT_fish,
           *(_group_panel(g) for g in PANEL_ORDER))


def menu_func(self, context):
    """Object > Animation menu entries, which also make them found by F3 search."""
    layout = self.layout
    layout.separator()
    layout.operator("lifefish.add_school")
    layout.operator("lifefish.bake")
    layout.operator("lifefish.bake", text="Bake LifeFish (Selected)").selected_only = True
    layout.operator("lifefish.clear_bake")


MENU = getattr(bpy.types, "VIEW3D_MT_object_animation", None)
