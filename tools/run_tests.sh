#!/usr/bin/env bash
# Set up and run the whole test suite: the core without bpy, then bpy 5.0.1 and 4.2 LTS.
# Usage: bash tools/run_tests.sh [pytest args]   (LIFEFISH_BPY="5.0.1 4.2.23" to choose)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
BPY_VERSIONS=${LIFEFISH_BPY:-"5.0.1 4.2.23"}

venv() {  # venv DIR PACKAGES...
  local dir=$1; shift
  [ -x "$dir/bin/python" ] || "$PY" -m venv "$dir"
  "$dir/bin/python" -m pip install -q --disable-pip-version-check "$@"
}

echo "== core (numpy, no bpy)"
venv .venv-core numpy pytest hypothesis matplotlib ruff
.venv-core/bin/ruff check .
.venv-core/bin/python -m pytest -q "$@"

for v in $BPY_VERSIONS; do
  echo "== bpy $v"
  venv ".venv-bpy${v//./}" "bpy==$v" pytest hypothesis matplotlib
  ".venv-bpy${v//./}/bin/python" -m pytest -q "$@"
done
