"""The README's generated parts are current, and its commands exist."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

import param_docs  # noqa: E402

from lifefish_addon.core.params import param_table  # noqa: E402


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
