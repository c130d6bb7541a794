"""Access to the ``topoformer`` Python module (Rust core), the default checkpoint and models.

The add-on never computes geometry itself: layouts, readers, bone rotations, GLI flags,
metrics, the model and glTF all come from ``topoformer``.  This file only imports it with a
clear error and caches loaded models.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
#: Where the extension build ships the default checkpoint.
CHECKPOINT_DIR = PACKAGE_DIR / "checkpoints"
#: Where the legacy (non-extension) add-on zip ships the unpacked wheel.
VENDOR_DIR = PACKAGE_DIR / "_vendor"


class TopoformerUnavailable(RuntimeError):
    pass


def module():
    """The ``topoformer`` module, or a ``TopoformerUnavailable`` error that says what to do."""
    try:
        import topoformer
    except ImportError as first:
        if VENDOR_DIR.is_dir() and str(VENDOR_DIR) not in sys.path:
            sys.path.insert(0, str(VENDOR_DIR))
            try:
                import topoformer
            except ImportError as second:
                raise TopoformerUnavailable(
                    f"the 'topoformer' Python module could not be imported ({second}); "
                    "reinstall the TopoFormer extension"
                ) from second
        else:
            raise TopoformerUnavailable(
                f"the 'topoformer' Python module is not installed ({first}); install the "
                "TopoFormer extension zip (it ships the wheel), or `pip install` the wheel "
                "built with `maturin build --release -m rust/py/Cargo.toml`"
            ) from first
    return topoformer


def shipped_checkpoint() -> Path | None:
    """The checkpoint shipped inside the extension, if any (first ``*.safetensors``)."""
    if CHECKPOINT_DIR.is_dir():
        found = sorted(CHECKPOINT_DIR.glob("*.safetensors"))
        if found:
            return found[0]
    return None


def default_checkpoint() -> str:
    """The shipped checkpoint, else the module's ``default_checkpoint()``."""
    shipped = shipped_checkpoint()
    if shipped is not None:
        return str(shipped)
    tf = module()
    return str(tf.default_checkpoint())


def resolve_checkpoint(path: str) -> str:
    """A user-facing checkpoint path ('' = default) made absolute, with a clear error."""
    import bpy

    if not path:
        path = default_checkpoint()
    elif path.startswith("//") and not bpy.data.filepath:
        raise FileNotFoundError(
            f"checkpoint {path} is relative to the .blend file, which is not saved yet: "
            "save the file, or choose the checkpoint with an absolute path"
        )
    else:
        path = bpy.path.abspath(path)
    if os.path.isdir(path):
        raise IsADirectoryError(
            f"checkpoint {path} is a folder: choose a .safetensors file"
        )
    if not os.path.isfile(path):
        raise FileNotFoundError(f"checkpoint not found: {path}")
    return path


_MODELS: dict[str, tuple[float, object]] = {}


def load_model(path: str):
    """Load (and cache by path and modification time) a ``topoformer.Model``."""
    path = resolve_checkpoint(path)
    mtime = os.path.getmtime(path)
    cached = _MODELS.get(path)
    if cached is not None and cached[0] == mtime:
        return cached[1]
    tf = module()
    if not tf.has_model():
        raise TopoformerUnavailable(
            "this build of the topoformer module has no model (built without its 'model' "
            "feature); install the extension zip, whose wheel includes it"
        )
    model = tf.Model(path)
    _MODELS[path] = (mtime, model)
    return model


def cached_labels(path: str) -> list[str] | None:
    """Labels of a checkpoint if it loads, else None (for UI enums; never raises)."""
    try:
        return list(load_model(path).labels)
    except Exception:  # noqa: BLE001 - the UI shows "(no checkpoint)" and the operator reports why
        return None


def clear_cache() -> None:
    _MODELS.clear()
