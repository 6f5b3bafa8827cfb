#!/usr/bin/env bash
# Set up and run the whole test suite: ruff and the core without bpy, then the bpy suite
# on 5.0.1, 4.5 LTS and 4.2 LTS, and a light check (install the built zip, open the
# sample, bake, re-bake, clear) on every minor line the manifest claims, 4.2 to 5.0.
# Usage: bash tools/run_tests.sh [pytest args]
#   LIFEFISH_BPY="5.0.1 4.5.17 4.2.23"  lines that run the whole bpy suite
#   LIFEFISH_LIGHT="4.4.0 4.3.0"        lines that run the light check only (empty: none)
#   LIFEFISH_VENVS=DIR                   where the .venv-* folders are (default: repo root)
# Each venv is made on first use (.venv-core, .venv-bpyXYZ: about 1.1 GB and 2 minutes
# per bpy line).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
BPY_VERSIONS=${LIFEFISH_BPY-"5.0.1 4.5.17 4.2.23"}
LIGHT_VERSIONS=${LIFEFISH_LIGHT-"4.4.0 4.3.0"}
VENVS=${LIFEFISH_VENVS:-.}
T0=$SECONDS

has() {  # has DIR DIST-INFO-GLOB...: every package is installed in the venv
  local dir=$1; shift
  for p in "$@"; do
    compgen -G "$dir/lib/python3*/site-packages/$p.dist-info" >/dev/null || return 1
  done
}

venv() {  # venv DIR "DIST-INFO-GLOBS" PIP-ARGS...
  local dir=$1 globs=$2; shift 2
  [ -x "$dir/bin/python" ] || "$PY" -m venv "$dir"
  # shellcheck disable=SC2086
  has "$dir" $globs || "$dir/bin/python" -m pip install -q --disable-pip-version-check "$@"
}

# numpy is pinned: tests/test_reference.py holds bit-for-bit outputs per numpy version
# (transcendental functions differ between releases). The core runs numpy 2, every bpy
# line numpy 1 (4.2-4.4 are built against it though their wheels do not pin it).
NUMPY_CORE=2.4.6
NUMPY_BPY=1.26.4

echo "== core (numpy, no bpy)"
venv "$VENVS/.venv-core" "numpy-$NUMPY_CORE pytest-* hypothesis-* matplotlib-* ruff-* scikit_learn-*" \
  "numpy==$NUMPY_CORE" pytest hypothesis matplotlib ruff scikit-learn
"$VENVS/.venv-core/bin/ruff" check .
"$VENVS/.venv-core/bin/python" -m pytest -q "$@"

for v in $BPY_VERSIONS; do
  echo "== bpy $v: the suite and the light check ($((SECONDS - T0)) s so far)"
  d="$VENVS/.venv-bpy${v//./}"
  venv "$d" "bpy-$v numpy-$NUMPY_BPY pytest-* hypothesis-* matplotlib-*" "bpy==$v" \
    "numpy==$NUMPY_BPY" pytest hypothesis matplotlib
  "$d/bin/python" -m pytest -q "$@"
  "$d/bin/python" tools/light_check.py
done

for v in $LIGHT_VERSIONS; do
  echo "== bpy $v: the light check ($((SECONDS - T0)) s so far)"
  d="$VENVS/.venv-bpy${v//./}"
  venv "$d" "bpy-$v numpy-$NUMPY_BPY" "bpy==$v" "numpy==$NUMPY_BPY"
  "$d/bin/python" tools/light_check.py
done
echo "== all passed in $((SECONDS - T0)) s"
