"""The Blender layer of LifeFish: properties, operators, sidebar panels, bake."""

import bpy

from . import ops, props, ui

classes = (*props.classes, *ops.classes, *ui.classes)


def register() -> None:
    for cls in classes:
        bpy.utils.register_class(cls)
    props.register_properties()
    if ui.MENU is not None:
        ui.MENU.append(ui.menu_func)


def unregister() -> None:
    if ui.MENU is not None:
        ui.MENU.remove(ui.menu_func)
    props.unregister_properties()
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
