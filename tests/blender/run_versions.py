"""Run the headless Blender tests on several Blender versions with one command.

    python tests/blender/run_versions.py --wheel target/wheels/topoformer-…-abi3-….whl
    python tests/blender/run_versions.py --versions 4.2 4.5 5.0 -- -x -q

For each version it creates (once) a venv under ``--cache`` with ``bpy`` of that LTS line
(PyPI), numpy and pytest, installs the given ``topoformer`` wheel into it, and runs
``pytest tests/blender`` there.  Exits non-zero if any version fails.  Needs the Python 3.11
interpreter that Blender 4.2–5.0 embed (``--python``, default: this interpreter).
"""

from __future__ import annotations

import argparse
import glob
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# PyPI version specifiers of each supported Blender line.
VERSIONS = {"4.2": "bpy>=4.2,<4.3", "4.5": "bpy>=4.5,<4.6", "5.0": "bpy==5.0.1"}


def sh(cmd: list[str], **kw) -> int:
    print("+", " ".join(cmd), flush=True)
    return subprocess.run(cmd, check=False, **kw).returncode


def base_python(python: str) -> str:
    """The interpreter behind a venv (``venv`` cannot be nested reliably)."""
    out = subprocess.run(
        [
            python,
            "-c",
            "import sys; print(getattr(sys, '_base_executable', sys.executable))",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    return out.stdout.strip()


def main() -> int:
    argv = sys.argv[1:]
    extra = []
    if "--" in argv:
        extra = argv[argv.index("--") + 1 :]
        argv = argv[: argv.index("--")]
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    p.add_argument(
        "--versions", nargs="+", default=list(VERSIONS), choices=list(VERSIONS)
    )
    p.add_argument(
        "--wheel", help="topoformer wheel (default: newest in target/wheels)"
    )
    p.add_argument("--cache", default=str(ROOT / "target" / "bpy-venvs"))
    p.add_argument(
        "--python", default=sys.executable, help="a CPython 3.11 interpreter"
    )
    args = p.parse_args(argv)
    wheel = args.wheel
    if wheel is None:
        found = sorted(
            glob.glob(str(ROOT / "target" / "wheels" / "topoformer-*-abi3-*.whl"))
        )
        if not found:
            print(
                "no wheel: build it with `maturin build --release -m rust/py/Cargo.toml`"
            )
            return 2
        wheel = max(found, key=os.path.getmtime)
    python = base_python(args.python)
    failed = []
    for version in args.versions:
        venv = Path(args.cache) / f"bpy-{version}"
        py = venv / "bin" / "python"
        if not py.exists() and sh([python, "-m", "venv", str(venv)]) != 0:
            failed.append(version)
            continue
        pip = [str(py), "-m", "pip", "install", "-q"]
        if sh([*pip, VERSIONS[version], "numpy", "pytest"]) != 0:
            failed.append(version)
            continue
        if sh([*pip, "--force-reinstall", "--no-deps", wheel]) != 0:
            failed.append(version)
            continue
        env = dict(os.environ, TOPOFORMER_WHEEL=str(Path(wheel).resolve()))
        env.pop("PYTHONPATH", None)
        code = sh(
            [
                str(py),
                "-m",
                "pytest",
                "-p",
                "no:cacheprovider",
                "tests/blender",
                *extra,
            ],
            cwd=str(ROOT),
            env=env,
        )
        print(
            f"== Blender {version}: {'ok' if code == 0 else f'FAILED ({code})'}",
            flush=True,
        )
        if code != 0:
            failed.append(version)
    if failed:
        print(f"failed on Blender {', '.join(failed)}")
        return 1
    print(f"all passed on Blender {', '.join(args.versions)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
