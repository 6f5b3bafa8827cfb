"""Fixtures of the Blender tests: the installed extension and a fresh file per test.

The extension is built with Blender's builder, installed from the zip into a temporary
user profile (never a real one, see blender_env.py) and every test uses that copy.
"""

import importlib
from pathlib import Path

import pytest
from blender_env import ADDON, enable_addon

from tools import build_extension


def pytest_collection_modifyitems(config, items):
    """Every test of this folder carries the ``bpy`` marker (so the full tier can run the
    Blender suite whole on each line: ``-m "not slow or bpy"``)."""
    here = Path(__file__).resolve().parent
    for item in items:
        if here in Path(str(item.path)).resolve().parents:
            item.add_marker(pytest.mark.bpy)


@pytest.fixture(scope="session")
def addon_zip(tmp_path_factory):
    return build_extension.build(tmp_path_factory.mktemp("dist"))


@pytest.fixture(scope="session")
def installed(addon_zip):
    """The extension installed from its zip and enabled; returns its package module."""
    bpy = pytest.importorskip("bpy")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.extensions.package_install_files(filepath=str(addon_zip), repo="user_default",
                                             enable_on_install=True)
    return importlib.import_module(ADDON)


class Addon:
    """The installed extension's modules, by short name."""

    def __init__(self, pkg):
        self.pkg = pkg
        for name in ("bake", "errors", "fish", "keys", "props", "presets", "cli_bpy", "ops",
                     "world", "write"):
            setattr(self, name, importlib.import_module(f"{ADDON}.blender.{name}"))
        self.mapping = importlib.import_module(f"{ADDON}.core.mapping")
        self.simulate = importlib.import_module(f"{ADDON}.core.simulate")
        self.params = importlib.import_module(f"{ADDON}.core.params")


@pytest.fixture
def lf(installed):
    """A factory-fresh empty file with the installed extension enabled."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    enable_addon()
    yield Addon(installed)
