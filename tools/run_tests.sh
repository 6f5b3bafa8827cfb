#!/usr/bin/env bash
# Set up and run the test suite, in two tiers.
#   bash tools/run_tests.sh            the full tier (what .ci/run runs): ruff; the core
#                                      without bpy, slow validations included, then again
#                                      with numpy's AVX-512 kernels off; the bpy suite
#                                      on 5.0.1, 4.5 LTS and 4.2 LTS; a light check (install
#                                      the built zip, open the sample, bake, re-bake, clear)
#                                      on every minor line the manifest claims, 4.2 to 5.0
#   bash tools/run_tests.sh --quick    for working in: ruff, then the core and the bpy 5.0.1
#                                      suite side by side, without the tests marked slow
#                                      (-m "not slow": validations, renders, fits, reefs)
# Extra arguments go to pytest. Environment:
#   LIFEFISH_BPY="5.0.1 4.5.17 4.2.23"  lines that run the whole bpy suite
#   LIFEFISH_LIGHT="4.4.0 4.3.0"        lines that run the light check only (empty: none)
#   LIFEFISH_VENVS=DIR                   where the .venv-* folders are (default: repo root)
# Each venv is made on first use (.venv-core, .venv-bpyXYZ: about 1.1 GB and 2 minutes
# per bpy line). The optional extras each venv installs (matplotlib, the recordings, and
# scikit-learn in the core) are required: a test that would skip without one fails
# (tests/optional.py). scikit-learn is the command line's, so the bpy venvs skip its tests.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
QUICK=()
if [ "${1-}" = "--quick" ]; then
  shift
  QUICK=(-m "not slow")
  MARK_BPY="bpy and not slow"
  BPY_VERSIONS=${LIFEFISH_BPY-"5.0.1"}
  LIGHT_VERSIONS=${LIFEFISH_LIGHT-""}
else
  MARK_BPY="not slow or bpy"
  BPY_VERSIONS=${LIFEFISH_BPY-"5.0.1 4.5.17 4.2.23"}
  LIGHT_VERSIONS=${LIFEFISH_LIGHT-"4.4.0 4.3.0"}
fi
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

# The core runs numpy 2, every bpy line numpy 1 (4.2-4.4 are built against it though their
# wheels do not pin it); both are pinned so a new numpy release cannot change a run.
# scikit-learn too: the blind test's grouped folds are drawn by its version (the 15
# fish's halves read 0.619 with 1.8-1.9, 0.664 with 1.7.2, against a bound of 0.65).
NUMPY_CORE=2.4.6
NUMPY_BPY=1.26.4
SKLEARN=1.9.1

echo "== core (numpy, no bpy)"
venv "$VENVS/.venv-core" "numpy-$NUMPY_CORE pytest-* hypothesis-* matplotlib-* ruff-* scikit_learn-$SKLEARN" \
  "numpy==$NUMPY_CORE" pytest hypothesis matplotlib ruff "scikit-learn==$SKLEARN"
"$VENVS/.venv-core/bin/ruff" check .
core() {
  LIFEFISH_REQUIRE_EXTRAS="matplotlib scikit-learn recordings" \
    "$VENVS/.venv-core/bin/python" -m pytest -q --ignore=tests/blender "${QUICK[@]}" "$@"
}
if [ ${#QUICK[@]} -gt 0 ]; then
  # Quick: the core runs beside the bpy line (one process per core); its report follows.
  CORE_LOG=$(mktemp)
  core "$@" >"$CORE_LOG" 2>&1 &
  CORE_PID=$!
  trap 'kill "$CORE_PID" 2>/dev/null || true; rm -f "$CORE_LOG"' EXIT  # a bpy failure ends both
else
  core "$@"
fi
if [ ${#QUICK[@]} -eq 0 ]; then
  # numpy picks its SIMD kernels at run time: with the AVX-512 ones off, an AVX-512
  # machine computes as an AVX2-only one does (other last bits). The suite must pass on
  # both with the same references (on an AVX2-only machine this pass repeats the first).
  # The slow validations (the fits, 20 minutes) are left to the first pass here.
  echo "== core again, numpy's AVX-512 kernels off ($((SECONDS - T0)) s so far)"
  NPY_DISABLE_CPU_FEATURES="$(cat tests/data/avx512_kernels.txt)" \
  LIFEFISH_REQUIRE_EXTRAS="matplotlib scikit-learn recordings" \
    "$VENVS/.venv-core/bin/python" -m pytest -q -p no:cacheprovider --ignore=tests/blender \
    -m "not slow" "$@"
fi

for v in $BPY_VERSIONS; do
  echo "== bpy $v: the suite and the light check ($((SECONDS - T0)) s so far)"
  d="$VENVS/.venv-bpy${v//./}"
  venv "$d" "bpy-$v numpy-$NUMPY_BPY pytest-* hypothesis-* matplotlib-*" "bpy==$v" \
    "numpy==$NUMPY_BPY" pytest hypothesis matplotlib
  # The validations (slow) judge the numpy core: the core run makes them once. Each bpy
  # line runs the Blender suite whole and the core's other tests on its numpy 1.
  LIFEFISH_REQUIRE_EXTRAS="matplotlib recordings" "$d/bin/python" -m pytest -q -m "${MARK_BPY}" "$@"
  [ ${#QUICK[@]} -gt 0 ] || "$d/bin/python" tools/light_check.py
done

if [ ${#QUICK[@]} -gt 0 ]; then
  echo "== core (run beside the bpy line)"
  CORE_RC=0
  wait "$CORE_PID" || CORE_RC=$?
  cat "$CORE_LOG"
  rm -f "$CORE_LOG"
  [ "$CORE_RC" -eq 0 ] || { echo "== the core failed"; exit "$CORE_RC"; }
fi

for v in $LIGHT_VERSIONS; do
  echo "== bpy $v: the light check ($((SECONDS - T0)) s so far)"
  d="$VENVS/.venv-bpy${v//./}"
  venv "$d" "bpy-$v numpy-$NUMPY_BPY" "bpy==$v" "numpy==$NUMPY_BPY"
  "$d/bin/python" tools/light_check.py
done
echo "== all passed in $((SECONDS - T0)) s"
