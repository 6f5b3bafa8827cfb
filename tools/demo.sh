#!/usr/bin/env bash
# The demo on a fresh machine: a venv with bpy, then bake the sample aquarium's school
# and render a Cycles MP4 clip, a Cycles still and an EEVEE still into out/, plus the
# paper-style analysis figures of a simulated school.
# Usage: bash tools/demo.sh   (BPY_VERSION=4.2.23 to use the LTS line)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
V=${BPY_VERSION:-5.0.1}
VENV=".venv-bpy${V//./}"
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check "bpy==$V" matplotlib
mkdir -p out
"$VENV/bin/python" -m lifefish_addon bake sample_blend/aquarium.blend --out out/aquarium_baked.blend
"$VENV/bin/python" -m lifefish_addon render out/aquarium_baked.blend --out out
"$VENV/bin/python" -m lifefish_addon simulate --preset sapphire_devil --fish 12 --seconds 60 \
  --fps 24 --seed 1 --out out/school.npz
"$VENV/bin/python" -m lifefish_addon analyze out/school.npz --out out/analysis
ls -l out out/analysis
