"""The command line as a user runs it: ``python -m lifefish_addon`` in a subprocess."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.shell import ROOT, readme_examples, run_cli

BLOCK_MATPLOTLIB = '''
import sys
class _NoMatplotlib:
    def find_spec(self, name, path=None, target=None):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError("No module named 'matplotlib' (blocked by the test)")
sys.meta_path.insert(0, _NoMatplotlib())
'''


def one_error_line(run):
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lifefish: error:"), run.stderr
    assert "Traceback" not in run.stdout + run.stderr
    return lines[0]


def simulate(out, *extra):
    return run_cli("simulate", "--fish", 2, "--seconds", 2, "--seed", 1, "--out", out, *extra)


def test_simulate_creates_a_missing_output_folder(tmp_path):
    out = tmp_path / "new" / "deeper" / "school.npz"
    run = simulate(out)
    assert run.returncode == 0, run.stderr
    assert out.is_file() and f"wrote {out}" in run.stdout


def test_simulate_into_a_folder_or_an_unwritable_path_is_one_line(tmp_path):
    assert "is a folder" in one_error_line(simulate(tmp_path))
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    line = one_error_line(simulate(blocker / "school.npz"))
    assert "cannot write" in line and str(blocker) in line


def test_analyze_without_matplotlib_writes_the_metrics_and_says_how_to_get_figures(tmp_path):
    npz = tmp_path / "school.npz"
    assert simulate(npz).returncode == 0
    blocker = tmp_path / "site"
    blocker.mkdir()
    (blocker / "sitecustomize.py").write_text(BLOCK_MATPLOTLIB)
    out = tmp_path / "figures"
    run = run_cli("analyze", npz, "--out", out, pythonpath=[blocker])
    assert run.returncode == 0, run.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert "acceleration" in metrics
    assert not list(out.glob("*.png"))
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "figures skipped" in lines[0], run.stderr
    assert "pip install matplotlib" in lines[0]
    assert "metrics.json" in run.stdout and "and figures" not in run.stdout


def test_analyze_of_a_missing_or_bad_file_is_one_line(tmp_path):
    assert "cannot analyse" in one_error_line(run_cli("analyze", tmp_path / "no.npz",
                                                      "--out", tmp_path / "o"))
    bad = tmp_path / "bad.npz"
    bad.write_text("not an npz")
    one_error_line(run_cli("analyze", bad, "--out", tmp_path / "o"))


def test_bake_without_bpy_says_how_to_get_it(tmp_path):
    import importlib.util

    if importlib.util.find_spec("bpy") is not None:
        pytest.skip("this Python has bpy (tests/blender cover bake there)")
    line = one_error_line(run_cli("bake", ROOT / "sample_blend" / "aquarium.blend",
                                  "--out", tmp_path / "b.blend"))
    assert "pip install bpy" in line


def test_readme_simulate_and_analyze_examples_run_as_written(tmp_path):
    """From a fresh folder, the README's lines write under out/ (the launcher's venv
    stands in as this Python)."""
    examples = (readme_examples("simulate ", "Command line")
                + readme_examples("analyze ", "Command line"))
    assert len(examples) == 2
    for args in examples:
        run = run_cli(*args, cwd=tmp_path)
        assert run.returncode == 0, run.stderr
    assert (tmp_path / "out" / "p4.npz").is_file()
    assert (tmp_path / "out" / "p4_figures" / "metrics.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_launcher_bake_without_its_venv_says_how_to_make_it(tmp_path):
    env = dict(os.environ, LIFEFISH_VENV=str(tmp_path / "none"))
    for command in ("bake", "render"):
        run = subprocess.run(["bash", str(ROOT / "tools" / "lifefish"), command, "--help"],
                             env=env, capture_output=True, text=True, timeout=60)
        assert run.returncode == 2
        lines = run.stderr.strip().splitlines()
        assert len(lines) == 1 and "bash tools/demo.sh" in lines[0] and "none" in lines[0]
        assert f"{command} needs bpy" in lines[0]


def _python3_on_path(tmp_path: Path) -> Path:
    """A folder whose ``python3`` is this Python (which has numpy), for the PATH."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "python3").write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')
    (bin_dir / "python3").chmod(0o755)
    return bin_dir


def test_launcher_simulates_with_any_python_that_has_numpy(tmp_path):
    """Without the bpy venv, ``tools/lifefish simulate`` runs in LIFEFISH_PYTHON, or in
    python3 from the PATH, from any folder, and writes where it was asked."""
    base = {k: v for k, v in os.environ.items() if k != "LIFEFISH_PYTHON"}
    base["LIFEFISH_VENV"] = str(tmp_path / "none")
    envs = {"LIFEFISH_PYTHON": dict(base, LIFEFISH_PYTHON=sys.executable),
            "PATH": dict(base, PATH=f"{_python3_on_path(tmp_path)}{os.pathsep}"
                                    f"{os.environ['PATH']}")}
    for how, env in envs.items():
        out = tmp_path / how / "out" / "school.npz"
        run = subprocess.run(["bash", str(ROOT / "tools" / "lifefish"), "simulate", "--fish",
                              "2", "--seconds", "1", "--out", str(out)], env=env,
                             cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, (how, run.stderr)
        assert out.is_file()


def test_launcher_without_numpy_says_so_in_one_line(tmp_path):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = bin_dir / "python3"
    fake.write_text("#!/bin/sh\nexit 1\n")  # a Python that cannot import numpy
    fake.chmod(0o755)
    env = dict(os.environ, LIFEFISH_VENV=str(tmp_path / "none"), LIFEFISH_PYTHON=str(fake))
    run = subprocess.run(["bash", str(ROOT / "tools" / "lifefish"), "simulate", "--help"],
                         env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "needs a Python with numpy" in lines[0], run.stderr
