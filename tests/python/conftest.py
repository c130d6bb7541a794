"""Shared fixtures of the ``topoformer`` Python-module tests.

The module must be installed in the venv (``maturin develop -m rust/py/Cargo.toml``); the CLI
binary is ``$TOPOFORMER_CLI`` or ``target/{release,debug}/topoformer``. Tests that need the
real SBU data read ``$TOPOFORMER_SBU_DIR`` or ``<repo>/../shared/data/sbu-kinect`` and skip
with a message when it is absent.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]

try:
    import topoformer
except ImportError as exc:  # a clear message instead of a collection traceback
    raise ImportError(
        "the 'topoformer' module is not installed in this Python; build it with "
        "`maturin develop --release -m rust/py/Cargo.toml` (add --no-default-features to "
        "leave the Burn model out)"
    ) from exc


@pytest.fixture(scope="session")
def tf():
    return topoformer


def _cli_path() -> Path | None:
    env = os.environ.get("TOPOFORMER_CLI")
    if env:
        return Path(env)
    for profile in ("release", "debug"):
        p = REPO / "target" / profile / "topoformer"
        if p.is_file():
            return p
    return None


@pytest.fixture(scope="session")
def cli() -> Path:
    path = _cli_path()
    if path is None or not path.is_file():
        pytest.fail(
            "no topoformer CLI binary: set TOPOFORMER_CLI or `cargo build -p topoformer-cli`"
        )
    return path


def run_cli(cli: Path, *args: str | os.PathLike) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(cli), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


def read_interchange_json(path: Path) -> dict:
    """Reads the interchange JSON with plain Python (independent of the module)."""
    doc = json.loads(Path(path).read_text())
    doc["leader"] = np.asarray(doc["leader"], dtype=np.float32)
    doc["follower"] = np.asarray(doc["follower"], dtype=np.float32)
    return doc


@pytest.fixture(scope="session")
def sbu_dir() -> Path:
    env = os.environ.get("TOPOFORMER_SBU_DIR")
    path = Path(env) if env else REPO.parent / "shared" / "data" / "sbu-kinect"
    if not path.is_dir():
        pytest.skip(
            f"real SBU Kinect data not found at {path} (set TOPOFORMER_SBU_DIR)"
        )
    return path


@pytest.fixture(scope="session")
def validator() -> list[str]:
    """The command that runs the Khronos glTF-Validator script (installs it if needed)."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: cannot run the Khronos glTF-Validator")
    scripts = REPO / "scripts"
    if not (scripts / "node_modules" / "gltf-validator").is_dir():
        npm = shutil.which("npm")
        if npm is None:
            pytest.fail(
                "npm is missing: cannot install gltf-validator (scripts/package.json)"
            )
        res = subprocess.run(
            [npm, "install", "--prefix", str(scripts), "--no-audit", "--no-fund"],
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
        if res.returncode != 0:
            pytest.fail(f"npm install of gltf-validator failed:\n{res.stderr}")
    return [node, str(scripts / "validate_gltf.mjs")]


def model_checkpoint(tf) -> str:
    """The checkpoint the model tests use, or a skip saying why there is none."""
    if not tf.has_model():
        pytest.skip("module built without the `model` feature (--no-default-features)")
    try:
        return tf.default_checkpoint()
    except OSError as exc:
        pytest.skip(f"no checkpoint to test with: {exc}")
