#!/usr/bin/env bash
# The project's test command. From a fresh clone it installs what it needs (scripts/setup.sh)
# and runs every check: formatting, lints, the Rust tests and the Python / Blender tests.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"

bash scripts/setup.sh

printf '\n==> formatting\n'
cargo fmt --all --check
.venv/bin/ruff format --check addon scripts tests
.venv/bin/ruff check addon scripts tests

# Release mode: Burn is very slow unoptimised, and this build also produces the CLI binary
# (target/release/topoformer) that the Python and Blender tests compare against.
printf '\n==> Rust tests\n'
cargo test --workspace --release

printf '\n==> lints\n'
cargo clippy --workspace --all-targets --release -- -D warnings
# The library docs (`cargo doc`) a pipeline engineer reads: no broken or private links.
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --release --quiet

printf '\n==> Python and Blender tests\n'
export TOPOFORMER_CLI="$CARGO_TARGET_DIR/release/topoformer"
TOPOFORMER_WHEEL="$(ls -t "$CARGO_TARGET_DIR"/wheels/topoformer-*.whl | head -n 1)"
export TOPOFORMER_WHEEL
.venv/bin/python -m pytest tests -ra

# The add-on supports Blender 4.2 LTS, 4.5 LTS and 5.0 (bpy 5.0.1 above): the Blender tests
# again on the two LTS lines, each in its own venv under target/bpy-venvs.
# TOPOFORMER_LTS_VERSIONS="" skips this step.
LTS_VERSIONS="${TOPOFORMER_LTS_VERSIONS-4.2 4.5}"
if [ -n "$LTS_VERSIONS" ]; then
  printf '\n==> Blender tests on bpy %s\n' "$LTS_VERSIONS"
  # shellcheck disable=SC2086
  .venv/bin/python tests/blender/run_versions.py --versions $LTS_VERSIONS \
    --wheel "$TOPOFORMER_WHEEL" -- -q -ra
fi
