"""Fish presets: the shipped JSON files and the user's own, parsed as data only."""

from __future__ import annotations

import re
from pathlib import Path

import bpy

from ..core.params import FishParams, ParamError, list_presets, load_preset, save_preset

ADDON_PACKAGE = __package__.rpartition(".")[0]
_NAME = re.compile(r"^[\w][\w .-]{0,63}$")


def user_dir(create: bool = False) -> Path:
    """Where user presets live: the extension's user folder (writable)."""
    try:
        return Path(bpy.utils.extension_path_user(ADDON_PACKAGE, path="presets",
                                                  create=create))
    except (ValueError, TypeError, AttributeError):  # not running as an extension
        base = bpy.utils.user_resource("CONFIG", path="lifefish_presets", create=create)
        return Path(base)


def user_presets() -> dict[str, Path]:
    d = user_dir()
    return {f.stem: f for f in sorted(d.glob("*.json"))} if d.is_dir() else {}


def all_presets() -> list[tuple[str, Path, bool]]:
    """(name, file, is_user) of shipped then user presets."""
    shipped = [(n, p, False) for n, p in sorted(list_presets().items())]
    return shipped + [(n, p, True) for n, p in user_presets().items()]


def load(name: str) -> FishParams:
    """A preset by name: a user preset of that name first, then a shipped one."""
    user = user_presets()
    return load_preset(user[name] if name in user else name)


def check_name(name: str) -> str:
    name = name.strip()
    if not _NAME.match(name):
        raise ParamError(f"preset name {name!r}: use 1-64 letters, digits, spaces, '.', "
                         "'-' or '_', starting with a letter or digit")
    if name in list_presets():
        raise ParamError(f"preset name {name!r} is a shipped preset: choose another name")
    return name


def save_user(name: str, params: FishParams) -> Path:
    name = check_name(name)
    d = {**params.to_dict(), "name": name}
    return save_preset(FishParams.from_dict(d), user_dir(create=True) / f"{name}.json")


def remove_user(name: str) -> Path:
    user = user_presets()
    if name not in user:
        shipped = " (shipped presets cannot be removed)" if name in list_presets() else ""
        raise ParamError(f"no user preset named {name!r}{shipped}")
    user[name].unlink()
    return user[name]
