"""The built extension zip installs and enables in a scratch Blender user folder; so does the
legacy add-on zip.  Each runs in a fresh interpreter (BLENDER_USER_RESOURCES must be set
before bpy is imported)."""

import glob
import os
import subprocess
import sys

import pytest
from conftest import ROOT, run_python


def _wheel():
    env = os.environ.get("TOPOFORMER_WHEEL")
    if env:
        return env
    found = sorted(
        glob.glob(str(ROOT / "target" / "wheels" / "topoformer-*-abi3-*.whl"))
    )
    if not found:
        pytest.skip(
            "no topoformer wheel (maturin build --release -m rust/py/Cargo.toml, or set "
            "TOPOFORMER_WHEEL); CI builds it, so this must not skip there"
        )
    return max(found, key=os.path.getmtime)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    wheel = _wheel()
    build = tmp_path_factory.mktemp("ext")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "build_extension.py"), "--wheel", wheel,
         "--build-dir", str(build)],
        check=False,
        capture_output=True,
        text=True,
        timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Success parsing TOML" in proc.stdout  # Blender's own `validate`
    zips = {
        "extension": next(build.glob("topoformer-*[0-9].zip")),
        "legacy": next(build.glob("topoformer-*-legacy-addon.zip")),
    }
    return zips


INSTALL = r"""
import os, sys, glob
import bpy, addon_utils
zip_path, fixture = sys.argv[1], sys.argv[2]
res = bpy.ops.extensions.package_install_files(
    filepath=zip_path, repo="user_default", enable_on_install=True
)
assert res == {"FINISHED"}, res
mods = {m.__name__ for m in addon_utils.modules()}
assert "bl_ext.user_default.topoformer" in mods, sorted(mods)[:20]
loaded, enabled = addon_utils.check("bl_ext.user_default.topoformer")
assert enabled, (loaded, enabled)
assert hasattr(bpy.types.Scene, "topoformer")
root = os.environ["BLENDER_USER_RESOURCES"]
py = "python%d.%d" % sys.version_info[:2]
site = os.path.join(root, "extensions", ".local", "lib", py, "site-packages")
whl = glob.glob(os.path.join(site, "topoformer", "*.so"))
assert whl, "the wheel was not installed into the scratch user folder"
assert bpy.ops.import_scene.topoformer_interaction(filepath=fixture) == {"FINISHED"}
assert bpy.data.objects["Leader"].type == "ARMATURE"
ext_dir = os.path.join(root, "extensions", "user_default", "topoformer")
shipped = glob.glob(os.path.join(ext_dir, "checkpoints", "*.safetensors"))
assert bool(shipped) == (sys.argv[3] == "1"), shipped
if shipped:
    from bl_ext.user_default.topoformer import bridge
    assert bridge.default_checkpoint() == shipped[0]
addon_utils.disable("bl_ext.user_default.topoformer")
assert not hasattr(bpy.types.Scene, "topoformer")
print("INSTALL-OK")
"""

LEGACY = r"""
import sys
import bpy, addon_utils
zip_path, fixture = sys.argv[1], sys.argv[2]
assert bpy.ops.preferences.addon_install(filepath=zip_path) == {"FINISHED"}
addon_utils.enable("topoformer_blender", default_set=True, handle_error=None)
assert hasattr(bpy.types.Scene, "topoformer")
assert bpy.ops.import_scene.topoformer_interaction(filepath=fixture) == {"FINISHED"}
addon_utils.disable("topoformer_blender")
assert not hasattr(bpy.types.Scene, "topoformer")
print("LEGACY-OK")
"""


def _run(code, args, tmp_path):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    # A copy of the add-on's wheel must come from the zip, not from this venv's packages.
    env.pop("PYTHONPATH", None)
    proc = subprocess.run(
        [sys.executable, "-c", code, *args],
        check=False,
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        cwd=str(tmp_path),
    )
    return proc


def test_extension_zip_installs_and_enables(built, fixture_dir, tmp_path):
    has_ckpt = "1" if glob.glob(str(ROOT / "models" / "*.safetensors")) else "0"
    proc = _run(
        INSTALL, [str(built["extension"]), str(fixture_dir["sbu"]), has_ckpt], tmp_path
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "INSTALL-OK" in proc.stdout


def test_legacy_zip_installs_and_enables(built, fixture_dir, tmp_path):
    proc = _run(LEGACY, [str(built["legacy"]), str(fixture_dir["sbu"])], tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "LEGACY-OK" in proc.stdout


def test_run_python_helper_works():
    assert run_python("print(1 + 1)").stdout.strip() == "2"
