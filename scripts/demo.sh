#!/usr/bin/env bash
# The main job, from a fresh clone: set up (venv with bpy, the wheel, the Blender
# extension), then predict the follower's reaction headlessly on the embedded synthetic
# sample with the shipped checkpoint, export the GLB and render a contact sheet.
#   ./scripts/demo.sh [OUTPUT_DIR]        (default: out/demo in the checkout; a relative
#                                          OUTPUT_DIR is taken from where you run it)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="${1:-$ROOT/out/demo}"
case "$OUT" in /*) ;; *) OUT="$PWD/$OUT" ;; esac
cd "$ROOT"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
PY="$ROOT/.venv/bin/python"

bash scripts/setup.sh
printf '\n==> building the Blender extension\n' >&2
"$PY" scripts/build_extension.py --require-checkpoint --wheel "$(ls -t "$CARGO_TARGET_DIR"/wheels/topoformer-*.whl | head -n 1)" \
  --build-dir "$CARGO_TARGET_DIR/blender-extension"

printf '\n==> predicting the reaction (synthetic approach-and-handshake sample)\n' >&2
"$PY" scripts/predict.py --sample --output "$OUT"
printf '\n==> exporting glTF\n' >&2
"$PY" scripts/export.py --blend "$OUT/prediction.blend" --output "$OUT/interaction.glb"
printf '\n==> rendering (Cycles, CPU)\n' >&2
"$PY" scripts/render.py --blend "$OUT/prediction.blend" --output "$OUT/render"

cat <<DONE

Done. Results:
  prediction (interchange JSON): $OUT/prediction.json
  Blender scene:                 $OUT/prediction.blend
  glTF binary:                   $OUT/interaction.glb
  contact sheet:                 $OUT/render/contact_sheet.png
  frames and video:              $OUT/render/
  Blender extension (install via Edit > Preferences > Get Extensions > Install from Disk):
    $(ls "$CARGO_TARGET_DIR"/blender-extension/topoformer-*.zip | grep -v legacy | head -n 1)
DONE
