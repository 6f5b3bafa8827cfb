"""LifeFish: life-like fish animation for Blender, after Satoi, Nakadai and Hoshino.

The simulator core (``core``) is plain Python + numpy; the Blender layer (``blender``)
is imported only when Blender registers the extension, so ``python -m lifefish_addon``
runs without bpy.
"""


def register() -> None:
    """Register the Blender classes and properties."""
    from . import blender

    blender.register()


def unregister() -> None:
    """Unregister everything ``register`` added."""
    from . import blender

    blender.unregister()
