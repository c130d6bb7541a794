"""Headless Blender tests (``bpy`` module) of the TopoFormer add-on.

Run: ``.venv/bin/python -m pytest tests/blender``.  Tests that need the ``topoformer`` module
or the trained checkpoint skip with a message saying what is missing; CI builds and installs
both first, so there nothing may skip.
"""

from __future__ import annotations

import glob
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT / "addon"))
sys.path.insert(0, str(HERE))

bpy = pytest.importorskip("bpy", reason="headless Blender tests need the bpy module")


def topoformer_or_none():
    try:
        import topoformer
    except ImportError:
        return None
    return topoformer


@pytest.fixture(scope="session")
def tf():
    mod = topoformer_or_none()
    if mod is None:
        pytest.skip(
            "the topoformer module is not installed (maturin develop -m rust/py/Cargo.toml); "
            "CI installs it, so this must not skip there"
        )
    return mod


@pytest.fixture(scope="session")
def addon(tf):
    import topoformer_blender

    topoformer_blender.register()
    yield topoformer_blender
    topoformer_blender.unregister()


@pytest.fixture
def scene(addon):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def find_checkpoint(tf) -> str | None:
    env = os.environ.get("TOPOFORMER_CHECKPOINT")
    if env and os.path.isfile(env):
        return env
    found = sorted(glob.glob(str(ROOT / "models" / "*.safetensors")))
    if found:
        return found[0]
    try:
        return tf.default_checkpoint()
    except OSError:
        return None


@pytest.fixture(scope="session")
def checkpoint(tf):
    if not getattr(tf, "has_model", lambda: False)():
        pytest.skip(
            "this topoformer build has no model (built with --no-default-features)"
        )
    path = find_checkpoint(tf)
    if path is None:
        pytest.skip(
            "no trained checkpoint yet (models/*.safetensors); CI must not skip this"
        )
    return path


@pytest.fixture(scope="session")
def fixture_dir(tmp_path_factory):
    import blender_fixtures as fixtures

    d = tmp_path_factory.mktemp("fixtures")
    files = {
        "expi": fixtures.write_expi(d / "acro1" / "a-frame1" / "mocap_cleaned.tsv"),
        "chi3d": fixtures.write_chi3d(d / "s02" / "joints3d_25" / "Hug 3.json"),
        "sbu": fixtures.write_sbu(d / "s01s02" / "05" / "001" / "skeleton_pos.txt"),
        "interchange": fixtures.write_interchange(d / "take.json"),
        "overlap": fixtures.write_interchange(d / "overlap.json", overlap=True),
        "bvh_leader": fixtures.write_bvh(d / "bvh" / "leader.bvh", 0),
        "bvh_follower": fixtures.write_bvh(d / "bvh" / "follower.bvh", 1),
    }
    return files


def world_heads(obj, names, frames) -> np.ndarray:  # noqa: F821
    """World positions of the named pose bones' heads at each frame (frame_set + matrices)."""
    import numpy as np

    sc = bpy.context.scene
    out = np.empty((len(frames), len(names), 3))
    for t, f in enumerate(frames):
        sc.frame_set(int(f))
        m = obj.matrix_world
        for j, n in enumerate(names):
            out[t, j] = m @ obj.pose.bones[n].head
    return out


def run_python(code: str, env: dict | None = None, timeout: int = 600):
    """Run Python code in a fresh interpreter (a separate Blender instance)."""
    full_env = dict(os.environ)
    full_env.update(env or {})
    return subprocess.run(
        [sys.executable, "-c", code],
        check=False,
        capture_output=True,
        text=True,
        env=full_env,
        timeout=timeout,
        cwd=str(ROOT),
    )


def run_script(script: str, *args: str, timeout: int = 900):
    return subprocess.run(
        [sys.executable, str(ROOT / "scripts" / script), *args],
        check=False,
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=str(ROOT),
    )
