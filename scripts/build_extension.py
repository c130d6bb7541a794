"""Build the TopoFormer Blender extension zip (and a legacy add-on zip).

    python scripts/build_extension.py                      # wheel from target/wheels
    python scripts/build_extension.py --wheel path/to/topoformer-…-cp311-abi3-….whl

Steps: stage ``addon/topoformer_blender`` into ``--build-dir``, copy in the abi3 wheel of
the ``topoformer`` module (built with ``maturin build --release -m rust/py/Cargo.toml``)
and the default checkpoint (``models/*.safetensors``), point the manifest's ``wheels`` at
it, then build and validate the zip with Blender's own extension tool
(``addons_core/bl_pkg/cli/blender_ext.py`` from the ``bpy`` wheel, or ``--blender`` to use
``blender --command extension``).  The legacy zip ships the wheel unpacked in ``_vendor/``
(legacy add-ons do not install wheels) and no manifest.

Prints the paths of both zips.  Exits non-zero with a clear message on any failure.
"""

from __future__ import annotations

import argparse
import glob
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "addon" / "topoformer_blender"
EXTENSION_ID = "topoformer"


def fail(msg: str) -> None:
    print(f"build_extension: error: {msg}", file=sys.stderr)
    raise SystemExit(1)


def find_wheel(explicit: str | None) -> Path:
    if explicit:
        path = Path(explicit)
        if not path.is_file():
            fail(f"wheel not found: {path}")
        return path
    found = sorted(
        (ROOT / "target" / "wheels").glob("topoformer-*-abi3-*.whl"),
        key=os.path.getmtime,
    )
    if not found:
        fail(
            "no topoformer wheel in target/wheels: build it with "
            "`maturin build --release -m rust/py/Cargo.toml` or pass --wheel"
        )
    return found[-1]


def find_checkpoint(explicit: str | None, require: bool) -> Path | None:
    if explicit:
        path = Path(explicit)
        if not path.is_file():
            fail(f"checkpoint not found: {path}")
        return path
    found = sorted(glob.glob(str(ROOT / "models" / "*.safetensors")))
    preferred = [p for p in found if Path(p).stem.startswith("default")]
    if preferred or found:
        return Path((preferred or found)[0])
    msg = "no default checkpoint (models/*.safetensors)"
    if require:
        fail(f"{msg}; train one or pass --checkpoint")
    print(
        f"build_extension: warning: {msg}: the extension is built WITHOUT a shipped "
        "checkpoint (Predict Reaction then needs a checkpoint path)",
        file=sys.stderr,
    )
    return None


def wheel_platform(wheel: Path) -> str:
    """Blender platform name of a wheel's platform tag."""
    tag = wheel.stem.split("-")[-1]
    if "x86_64" in tag and ("linux" in tag):
        return "linux-x64"
    if "aarch64" in tag and "linux" in tag:
        return "linux-arm64"
    if tag.startswith("win_amd64"):
        return "windows-x64"
    if tag.startswith("win_arm64"):
        return "windows-arm64"
    if tag.startswith("macosx") and "arm64" in tag:
        return "macos-arm64"
    if tag.startswith("macosx") and "x86_64" in tag:
        return "macos-x64"
    fail(f"unknown platform tag '{tag}' in wheel {wheel.name}")
    return ""


def blender_ext_script(explicit: str | None) -> Path:
    if explicit:
        return Path(explicit)
    import importlib.util

    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        fail("the bpy module is not installed (needed for Blender's extension tool)")
    base = Path(next(iter(spec.submodule_search_locations)))
    found = sorted(base.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        fail(f"blender_ext.py not found under {base}")
    return found[-1]


def run(cmd: list[str]) -> None:
    print("+", " ".join(cmd))
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True)
    sys.stdout.write(proc.stdout)
    sys.stderr.write(proc.stderr)
    if proc.returncode != 0:
        fail(f"command failed ({proc.returncode}): {' '.join(cmd)}")


def stage(build: Path, wheel: Path, checkpoint: Path | None) -> Path:
    dest = build / "stage" / EXTENSION_ID
    if dest.exists():
        shutil.rmtree(dest)
    shutil.copytree(
        SOURCE,
        dest,
        ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "wheels", "_vendor"),
    )
    (dest / "wheels").mkdir()
    shutil.copy2(wheel, dest / "wheels" / wheel.name)
    ck_dir = dest / "checkpoints"
    if ck_dir.exists():
        shutil.rmtree(ck_dir)
    if checkpoint is not None:
        ck_dir.mkdir()
        shutil.copy2(checkpoint, ck_dir / checkpoint.name)
        # A checkpoint may come with a sidecar (labels, config): ship it too.
        for side in checkpoint.parent.glob(checkpoint.stem + ".*"):
            if side != checkpoint and side.suffix in {".json", ".toml"}:
                shutil.copy2(side, ck_dir / side.name)
    manifest = dest / "blender_manifest.toml"
    text = manifest.read_text(encoding="utf-8")
    text, n = re.subn(
        r"^wheels = \[.*\]$",
        f'wheels = ["./wheels/{wheel.name}"]',
        text,
        flags=re.MULTILINE,
    )
    if n != 1:
        fail("blender_manifest.toml has no single `wheels = [...]` line")
    text, n = re.subn(
        r"^platforms = \[.*\]$",
        f'platforms = ["{wheel_platform(wheel)}"]',
        text,
        flags=re.MULTILINE,
    )
    if n != 1:
        fail("blender_manifest.toml has no single `platforms = [...]` line")
    manifest.write_text(text, encoding="utf-8")
    return dest


def legacy_zip(staged: Path, wheel: Path, out: Path) -> Path:
    """A legacy add-on zip: folder topoformer_blender/ with the wheel unpacked in _vendor/."""
    tmp = out.with_suffix(".tmp")
    with (
        zipfile.ZipFile(wheel) as whl,
        zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z,
    ):
        for path in sorted(staged.rglob("*")):
            rel = path.relative_to(staged)
            if (
                path.is_dir()
                or rel.parts[0] == "wheels"
                or rel.name == "blender_manifest.toml"
            ):
                continue
            z.write(path, f"topoformer_blender/{rel.as_posix()}")
        for info in whl.infolist():
            if info.is_dir() or ".dist-info/" in info.filename:
                continue
            z.writestr(f"topoformer_blender/_vendor/{info.filename}", whl.read(info))
    os.replace(tmp, out)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    p.add_argument(
        "--wheel", help="topoformer abi3 wheel (default: newest in target/wheels)"
    )
    p.add_argument(
        "--checkpoint", help="checkpoint to ship (default: models/*.safetensors)"
    )
    p.add_argument(
        "--require-checkpoint",
        action="store_true",
        help="fail if there is no checkpoint",
    )
    p.add_argument(
        "--build-dir",
        default=str(ROOT / "target" / "blender-extension"),
        help="scratch folder the extension is staged in (default: "
        "target/blender-extension)",
    )
    p.add_argument(
        "--blender", help="a Blender binary: use `blender --command extension`"
    )
    p.add_argument(
        "--blender-ext", help="path of blender_ext.py (default: from the bpy wheel)"
    )
    args = p.parse_args(argv)

    wheel = find_wheel(args.wheel)
    checkpoint = find_checkpoint(args.checkpoint, args.require_checkpoint)
    build = Path(args.build_dir).resolve()
    build.mkdir(parents=True, exist_ok=True)
    staged = stage(build, wheel, checkpoint)
    version = re.search(
        r'^version = "([^"]+)"',
        (staged / "blender_manifest.toml").read_text(),
        re.MULTILINE,
    ).group(1)
    ext_zip = build / f"{EXTENSION_ID}-{version}.zip"
    if ext_zip.exists():
        ext_zip.unlink()
    if args.blender:
        base = [args.blender, "--factory-startup", "--command", "extension"]
    else:
        base = [sys.executable, str(blender_ext_script(args.blender_ext))]
    run(
        [*base, "build", "--source-dir", str(staged), "--output-filepath", str(ext_zip)]
    )
    run([*base, "validate", str(ext_zip)])
    legacy = legacy_zip(
        staged, wheel, build / f"{EXTENSION_ID}-{version}-legacy-addon.zip"
    )
    print(f"extension: {ext_zip}")
    print(f"legacy add-on: {legacy}")
    print(f"checkpoint: {checkpoint.name if checkpoint else 'NONE (not shipped)'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
