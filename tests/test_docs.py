"""The README's generated parts are current, and its commands exist."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

import param_docs  # noqa: E402
import pytest  # noqa: E402

from lifefish_addon.core.params import GROUPS, param_table  # noqa: E402


def test_readme_parameter_table_is_current():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split(param_docs.BEGIN, 1)[1].split(param_docs.END, 1)[0]
    assert section.strip() == param_docs.table().strip(), "run python tools/param_docs.py"
    for group, name, _, _ in param_table():
        assert f"`{group}.{name}`" in section


def test_readme_commands_exist():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for script in ("tools/demo.sh", "tools/run_tests.sh", "tools/build_extension.py",
                   "benchmarks/bench.py"):
        assert script in text and (ROOT / script).is_file(), script
    assert "tools/run_tests.sh" in (ROOT / ".ci" / "run").read_text()


def test_panel_figure_lists_every_group_and_field_of_the_real_definitions(tmp_path):
    """tools/panel_figure.py runs without bpy and draws every parameter group and field
    of the parameter table, and the scene panel's rows in ui.py's order."""
    import json
    import subprocess

    pytest.importorskip("matplotlib")
    probe = ("import json, sys; sys.path.insert(0, sys.argv[1]); import panel_figure as f; "
             "panels = f.layout(); f.main(['--out', sys.argv[2]]); "
             "print(json.dumps({'bpy': 'bpy' in sys.modules, 'panels': [[p.title, p.group, "
             "[lab for r in p.rows for _k, lab, _v in r.items]] for p in panels]}))")
    png = tmp_path / "img" / "panel.png"
    run = subprocess.run([sys.executable, "-c", probe, str(ROOT / "tools"), str(png)],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    got = json.loads(run.stdout.strip().splitlines()[-1])
    assert not got["bpy"], "the figure must not need bpy"
    panels = {group: labels for _title, group, labels in got["panels"] if group}
    assert set(GROUPS) <= set(panels), "a parameter group missing from the figure"
    for group, name, _, meta in param_table():
        label = f"{meta['label']} ({meta['unit']})" if meta.get("unit") else meta["label"]
        assert label in panels[group], f"{group}.{name} missing from the figure"
    titles = [title for title, group, _ in got["panels"] if not group]
    assert titles[:3] == ["LifeFish", "School", "Fish"]
    scene = got["panels"][0][2]
    assert scene.index("Tank") < scene.index("Food") < scene.index("Seed") \
        < scene.index("Bake School")
    assert png.stat().st_size > 20_000  # a drawn figure, not an empty canvas
    assert (ROOT / "docs" / "img" / "panel.png").is_file()
