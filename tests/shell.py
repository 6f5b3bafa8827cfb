"""The command line as a user runs it: ``python -m lifefish_addon`` in a subprocess, and
the shell lines of a page of the docs, to run as written."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


CLI_TIMEOUT_S = 900  # a guard against a hang, not a timing: the 15 fish's three-candidate
# fit takes 83 s on the development machine and over 300 s on one 2.6 times slower


def run_cli(*args, cwd=ROOT, pythonpath=()):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([*map(str, pythonpath), str(ROOT)]))
    return subprocess.run([sys.executable, "-m", "lifefish_addon", *map(str, args)],
                          cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=CLI_TIMEOUT_S)


def readme_lines(section: str = "", page: str = "README.md") -> list[str]:
    """The shell lines of a page of the docs (of its ``## section`` only, if given), with
    backslash continuations joined and comments dropped."""
    out, held = [], ""
    text = (ROOT / page).read_text(encoding="utf-8")
    if section:
        text = text.split(f"\n## {section}", 1)[1].split("\n## ", 1)[0]
    for line in text.splitlines():
        line = held + line.split("  #")[0].strip()
        held = line[:-1] + " " if line.endswith("\\") else ""
        if not held:
            out.append(line)
    return out


def readme_examples(command: str = "", section: str = "", page: str = "README.md"
                    ) -> list[list[str]]:
    """A page's ``tools/lifefish COMMAND ...`` lines, as argument lists, in order."""
    import shlex

    return [shlex.split(line)[1:] for line in readme_lines(section, page)
            if line.startswith(f"tools/lifefish {command}")]
