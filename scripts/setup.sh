#!/usr/bin/env bash
# Installs everything the project needs on a fresh machine, idempotently:
#   - a Python 3.11 virtual environment in .venv with bpy, numpy, pytest, maturin, topoly, ruff
#   - node packages for the Khronos glTF validator (scripts/node_modules)
#   - the `topoformer` Python wheel (release build, with the model), installed into the venv
# Rust crates come from crates.io through cargo. The CLI is built by `cargo build --release
# -p topoformer-cli` (or by the tests, scripts/test.sh) into the same target dir.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
VENV="$ROOT/.venv"

log() { printf '\n==> %s\n' "$*" >&2; }

pick_python() {
  for candidate in "${PYTHON:-}" python3.11 python3; do
    [ -n "$candidate" ] || continue
    if command -v "$candidate" >/dev/null 2>&1 &&
      "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
      echo "$candidate"
      return 0
    fi
  done
  echo "error: Python 3.11 is required (Blender's bpy module is built for CPython 3.11); set PYTHON=/path/to/python3.11" >&2
  return 1
}

if [ ! -x "$VENV/bin/python" ]; then
  log "creating the Python venv in .venv"
  "$(pick_python)" -m venv "$VENV"
fi
log "installing Python packages (scripts/requirements-test.txt)"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check -r scripts/requirements-test.txt

if [ -f scripts/package.json ]; then
  log "installing node packages for the glTF validator"
  (cd scripts && if [ -f package-lock.json ]; then npm ci --silent --no-audit --no-fund; else npm install --silent --no-audit --no-fund; fi)
fi

if [ -f rust/py/pyproject.toml ]; then
  log "building and installing the topoformer Python wheel"
  rm -rf "$CARGO_TARGET_DIR/wheels"
  "$VENV/bin/maturin" build --release --quiet -m rust/py/Cargo.toml -o "$CARGO_TARGET_DIR/wheels" >&2
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps "$CARGO_TARGET_DIR"/wheels/topoformer-*.whl
fi
