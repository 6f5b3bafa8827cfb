"""The docs: generated parts current, commands and links that exist, no machine paths,
every equation code in the package documented, and the panel figure."""

import os
import re
import sys
from pathlib import Path

import pytest

from lifefish_addon.core.params import GROUPS, param_table
from tools import param_docs

ROOT = Path(__file__).resolve().parent.parent


def test_parameter_reference_is_current():
    text = param_docs.PAGE.read_text(encoding="utf-8")
    assert param_docs.PAGE == ROOT / "docs" / "PARAMETERS.md"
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


def test_readme_stays_short():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").count("\n")
    assert lines <= 260, f"README.md has {lines} lines: move detail into docs/ (at most ~250)"


def _pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_links_of_the_readme_and_docs_exist():
    """Every relative link and image of README.md and docs/*.md names a file that is
    there, and every #anchor a heading of its page."""
    missing = []
    for page in _pages():
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text(encoding="utf-8")):
            if target.startswith(("http://", "https://", "mailto:")):
                continue
            path, _, anchor = target.partition("#")
            dest = (page.parent / path).resolve() if path else page
            if not dest.exists():
                missing.append(f"{page.name}: {target}")
            elif anchor and anchor not in _anchors(dest):
                missing.append(f"{page.name}: {target} (no such heading)")
    assert not missing, missing


def _anchors(page: Path) -> set[str]:
    """GitHub's anchors of a page's headings: lower case, spaces to '-', punctuation
    other than '-' and '_' dropped."""
    out = set()
    for line in page.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            title = line.lstrip("#").strip().lower()
            out.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return out


def test_no_machine_paths_in_the_repository():
    """No file of the repository names a path of the machine it was made on."""
    bad = ("/wo" + "rk/", "/t" + "mp/")  # split, so that this file does not match itself
    skip = {".git", "out", "dist", "build", "__pycache__", ".pytest_cache", ".ruff_cache",
            ".hypothesis"}
    found = []
    for path in ROOT.rglob("*"):
        rel = path.relative_to(ROOT)
        if any(part in skip or part.startswith(".venv") for part in rel.parts) \
                or not path.is_file() or path.suffix in (".png", ".blend", ".npz", ".npy",
                                                         ".mp4", ".zip"):
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue
        found += [f"{rel}: {b}" for b in bad if b in text]
    assert not found, found


CODE = re.compile(r"\b([RHCUJ])([0-9])\b(?:-[RHCUJ]?([0-9])\b)?")


def test_every_equation_code_in_the_package_is_in_the_model_table():
    """docs/MODEL.md's code table has a row for each code (R1-R3, C1-C6, H1-H4, U1, J1) the
    package uses, and every function it names exists in the module named."""
    import ast

    used = set()
    for path in (ROOT / "lifefish_addon").rglob("*.py"):
        for letter, a, b in CODE.findall(path.read_text(encoding="utf-8")):
            used |= {f"{letter}{k}" for k in range(int(a), int(b or a) + 1)}
    assert used >= {"R1", "R3", "C6", "H4"}, "the code reader found too little"
    table = (ROOT / "docs" / "MODEL.md").read_text(encoding="utf-8").split(
        "## Equation codes", 1)[1]
    rows = {line.split("|")[1].strip(): line.split("|")[3] for line in table.splitlines()
            if line.startswith("| ") and not line.startswith("| code")}
    assert used <= set(rows), f"codes without a row: {sorted(used - set(rows))}"
    for code, where in rows.items():
        for module, names in re.findall(r"`([\w/]+\.py): ([^`]+)`", where):
            tree = ast.parse((ROOT / "lifefish_addon" / module).read_text(encoding="utf-8"))
            defined = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef,
                                                                      ast.ClassDef))}
            defined |= {f"{c.name}.{f.name}" for c in tree.body if isinstance(c, ast.ClassDef)
                        for f in c.body if isinstance(f, ast.FunctionDef)}
            for name in names.split(", "):
                assert name in defined, f"{code}: {module} has no {name}"


def test_panel_figure_lists_every_group_and_field_of_the_real_definitions(tmp_path):
    """tools/panel_figure.py runs without bpy and draws every parameter group and field
    of the parameter table, and the scene panel's rows in ui.py's order."""
    import json
    import subprocess

    pytest.importorskip("matplotlib")
    probe = ("import json, sys; from tools import panel_figure as f; "
             "panels = f.layout(); f.main(['--out', sys.argv[1]]); "
             "print(json.dumps({'bpy': 'bpy' in sys.modules, 'panels': [[p.title, p.group, "
             "[lab for r in p.rows for _k, lab, _v in r.items]] for p in panels]}))")
    png = tmp_path / "img" / "panel.png"
    run = subprocess.run([sys.executable, "-c", probe, str(png)], capture_output=True,
                         text=True, timeout=300, cwd=tmp_path,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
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
