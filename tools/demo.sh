#!/usr/bin/env bash
# The demo on a fresh clone: a venv with bpy and matplotlib (.venv-bpy501, about 1.1 GB),
# then bake the sample aquarium's school and render into out/render/: a Cycles still of
# the whole tank, a 5 s Cycles MP4 clip (120 frames, 640x360, from the sample's close
# camera; its PNG frames in out/render/clip/), a contact sheet of six of its frames and
# the clip's check (one summary line; out/render/check/check.json); plus
# the paper-style analysis figures of a simulated school in out/analysis/.
# Usage: bash tools/demo.sh [--docs]   --docs: also copy the README's pictures to docs/img/
#   BPY_VERSION=4.5.17 picks the bpy line, EEVEE=1 adds an EEVEE still (about a minute
#   more without a GPU), LIFEFISH_VENV=DIR uses an existing venv.
set -euo pipefail
cd "$(dirname "$0")/.."
V=${BPY_VERSION:-5.0.1}
export LIFEFISH_VENV=${LIFEFISH_VENV:-$PWD/.venv-bpy${V//./}}
T0=$SECONDS
step() { echo "== $1 ($((SECONDS - T0)) s so far)"; }

step "venv $LIFEFISH_VENV: bpy $V, matplotlib"
[ -x "$LIFEFISH_VENV/bin/python" ] || "${PYTHON:-python3}" -m venv "$LIFEFISH_VENV"
if ! compgen -G "$LIFEFISH_VENV/lib/python3*/site-packages/bpy-$V.dist-info" >/dev/null ||
   ! compgen -G "$LIFEFISH_VENV/lib/python3*/site-packages/matplotlib" >/dev/null; then
  "$LIFEFISH_VENV/bin/python" -m pip install -q --disable-pip-version-check \
    "bpy==$V" matplotlib
fi
LF=tools/lifefish
mkdir -p out
step "bake"
$LF bake sample_blend/aquarium.blend --out out/aquarium_baked.blend
step "render (a progress line every 24 frames)"
$LF render out/aquarium_baked.blend --out out/render --resolution 100 --frame 120 \
  --engines "CYCLES${EEVEE:+,EEVEE}" --samples 16 --clip-frames 120 --clip-samples 1 --sheet 6 \
  --clip-camera CloseCamera --check
step "simulate and analyze"
$LF simulate --preset sapphire_devil --fish 12 --seconds 60 --fps 24 --seed 1 \
  --out out/school.npz
$LF analyze out/school.npz --out out/analysis
if [ "${1:-}" = "--docs" ]; then
  cp out/render/still_cycles.png docs/img/aquarium.png
  cp out/render/contact_sheet.png docs/img/contact_sheet.png
  PYTHONPATH=. "$LIFEFISH_VENV/bin/python" tools/closeup.py out/render docs/img/fish_closeup.png
  cp out/analysis/trajectory.png out/analysis/spectrum.png out/analysis/acceleration.png \
    docs/img/
  echo "copied the README's pictures to docs/img/"
fi
step "done"
ls -l out/render out/analysis
