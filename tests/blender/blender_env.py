"""Where the Blender tests run: an isolated user profile, and the installed add-on.

Imported by conftest.py before anything imports bpy, so Blender never touches a real
profile.
"""

import os
import tempfile
from pathlib import Path

PROFILE = tempfile.mkdtemp(prefix="lifefish-profile-")
os.environ["BLENDER_USER_RESOURCES"] = PROFILE
ROOT = Path(__file__).resolve().parents[2]
ADDON = "bl_ext.user_default.lifefish"


def enable_addon():
    """Enable the installed extension (after a factory reset disabled it)."""
    import addon_utils
    import bpy

    if ADDON not in bpy.context.preferences.addons:
        addon_utils.enable(ADDON, default_set=True, handle_error=_raise)


def _raise(ex):
    raise ex
