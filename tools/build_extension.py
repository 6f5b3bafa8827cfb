"""Build the LifeFish extension zip with Blender's own builder, then validate it.

Stages ``blender_manifest.toml`` (repo root), the contents of ``lifefish_addon/`` and the
repo's ``presets/`` (as the package's ``presets/``) in a temporary folder, runs
``blender_ext.py build`` and ``validate`` with this Python (which must have ``bpy``),
and writes ``dist/lifefish-<version>.zip``. Prints the zip's path.

Usage: python tools/build_extension.py [--output-dir DIR]
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", ".*")


def blender_ext_script() -> Path:
    """Blender's extension command line tool, found inside the installed bpy wheel."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("bpy is not installed in this Python: pip install bpy")
    base = Path(next(iter(spec.submodule_search_locations)))
    found = sorted(base.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise SystemExit(f"blender_ext.py not found under {base}")
    return found[-1]


def stage(dest: Path) -> None:
    """Copy the manifest, the package contents and the presets into ``dest``."""
    shutil.copytree(ROOT / "lifefish_addon", dest, ignore=IGNORE)
    shutil.copy2(ROOT / "blender_manifest.toml", dest / "blender_manifest.toml")
    if (ROOT / "presets").is_dir():
        shutil.copytree(ROOT / "presets", dest / "presets", ignore=IGNORE,
                        dirs_exist_ok=True)


def build(output_dir: Path = ROOT / "dist") -> Path:
    """Build and validate the zip; return its path."""
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text("utf-8"))
    output_dir.mkdir(parents=True, exist_ok=True)
    out = output_dir / f"{manifest['id']}-{manifest['version']}.zip"
    tool = blender_ext_script()
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / manifest["id"]
        stage(src)
        out.unlink(missing_ok=True)
        subprocess.run([sys.executable, str(tool), "build", "--source-dir", str(src),
                        "--output-filepath", str(out)], check=True,
                       stdout=subprocess.DEVNULL)
    subprocess.run([sys.executable, str(tool), "validate", str(out)], check=True,
                   stdout=subprocess.DEVNULL)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output-dir", type=Path, default=ROOT / "dist")
    args = ap.parse_args(argv)
    print(build(args.output_dir))
    return 0


if __name__ == "__main__":
    sys.exit(main())
