"""Shared code of the headless scripts (``scripts/predict.py``, ``render.py``, ``export.py``).

Each script runs as ``blender -b -P scripts/X.py -- ARGS`` or ``python scripts/X.py ARGS``
(``bpy`` module); :func:`script_argv` returns the ARGS in both cases.  The scripts drive the
same operators as the UI.
"""

from __future__ import annotations

import argparse
import atexit
import os
import sys

import bpy


def script_argv(argv: list[str] | None = None) -> list[str]:
    """The script's own arguments: those after ``--`` when present, else after argv[0]."""
    argv = list(sys.argv if argv is None else argv)
    if "--" in argv:
        return argv[argv.index("--") + 1 :]
    if argv and os.path.basename(argv[0]).lower().startswith("blender"):
        # `blender -b -P script.py` without `--`: everything belongs to Blender.
        return []
    return argv[1:]


def add_input_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_argument_group("input (one of)")
    src.add_argument(
        "--input", help="interaction file (ExPI .tsv, CHI3D .json, SBU .txt, …)"
    )
    src.add_argument(
        "--follower-input",
        help="with --input: the follower's one-person BVH (a BVH pair)",
    )
    src.add_argument("--format", default="AUTO", help="reader format (default: detect)")
    src.add_argument(
        "--for-checkpoint",
        action="store_true",
        help="with --input: retarget and resample it to the checkpoint's layout and frame "
        "rate (e.g. an ExPI or CHI3D take for the shipped Kinect-15 model)",
    )
    src.add_argument(
        "--sample", action="store_true", help="the embedded synthetic sample"
    )
    src.add_argument(
        "--blend", help="a .blend saved by predict.py (Leader/Follower inside)"
    )


def add_predict_arguments(parser: argparse.ArgumentParser) -> None:
    grp = parser.add_argument_group("prediction")
    grp.add_argument(
        "--action", default="", help="interaction class (default: the data's)"
    )
    grp.add_argument(
        "--checkpoint", default="", help="checkpoint (default: the shipped one)"
    )
    grp.add_argument(
        "--frames", default="", help="frame range START:END (default: all)"
    )
    grp.add_argument(
        "--decoding",
        default="",
        choices=("", "autoregressive", "parallel"),
        help="decoder mode (default: the checkpoint's)",
    )
    grp.add_argument(
        "--follower-body",
        action="store_true",
        help="put the prediction on the input follower's bone lengths "
        "(default: the model's body)",
    )


def parse_frames(text: str) -> tuple[int, int] | None:
    if not text:
        return None
    try:
        a, b = text.split(":")
        return int(a), int(b)
    except ValueError:
        raise SystemExit(f"--frames must be START:END, got '{text}'") from None


def check_reports(result: set, what: str) -> None:
    if "FINISHED" not in result:
        raise SystemExit(f"{what} did not finish: {result}")


def load_scene(args) -> dict:
    """Fresh scene + the input as Leader/Follower. Returns the interaction dict (or {})."""
    from . import bridge, io_import

    sources = [bool(args.input), bool(args.sample), bool(args.blend)]
    if sum(sources) != 1:
        raise SystemExit("give exactly one of --input FILE, --sample, --blend FILE")
    if args.blend:
        if not os.path.isfile(args.blend):
            raise SystemExit(f"no such .blend file: {args.blend}")
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(args.blend))
        ensure_registered()
        return {}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ensure_registered()
    if args.sample:
        data = bridge.module().synthetic_sample()
        io_import.add_interaction(bpy.context, data, fmt="synthetic")
    else:
        paths = [os.path.abspath(args.input)]
        if args.follower_input:
            paths.append(os.path.abspath(args.follower_input))
        try:
            target = ("", 0.0)
            if getattr(args, "for_checkpoint", False):
                checkpoint = getattr(args, "checkpoint", "")
                target = io_import.checkpoint_target(
                    os.path.abspath(checkpoint) if checkpoint else ""
                )
            data = io_import.read_interaction(paths, args.format, "", *target)
        except Exception as exc:  # noqa: BLE001 - a clear message, no traceback
            raise SystemExit(f"cannot read {paths[0]}: {exc}") from None
        io_import.add_interaction(
            bpy.context, data, paths, args.format, converted=target
        )
    return data


def ensure_registered() -> None:
    """Register the add-on unless it already is (e.g. an enabled, installed extension).

    Registration survives ``read_factory_settings`` and ``open_mainfile``.  The add-on is
    unregistered again at interpreter exit: the ``bpy`` 4.2 module crashes on exit while
    Python-defined property groups are still registered.
    """
    from . import register, unregister

    if not hasattr(bpy.types.Scene, "topoformer"):
        register()
        atexit.register(unregister)


def run_predict(args) -> dict:
    from . import operators

    frames = parse_frames(args.frames)
    checkpoint = os.path.abspath(args.checkpoint) if args.checkpoint else ""
    kwargs = {
        "action": args.action,
        "checkpoint": checkpoint,
        "decoding": args.decoding,
        "body": "FOLLOWER" if args.follower_body else "MODEL",
    }
    if frames:
        kwargs["frame_start"], kwargs["frame_end"] = frames
    leader = bpy.context.scene.topoformer.leader
    if not kwargs["action"]:
        kwargs["action"] = leader.topoformer.action_label if leader is not None else ""
    try:
        result = bpy.ops.topoformer.predict_reaction(**kwargs)
    except RuntimeError as exc:
        raise SystemExit(str(exc)) from None
    check_reports(result, "Predict Reaction")
    print(bpy.context.scene.topoformer.status)
    return {"frames": operators.frame_range(bpy.context)}


def scene_interaction(context, leader, follower) -> dict:
    """Leader and follower as evaluated in the scene over the frame range (interaction dict)."""
    from . import operators, scene

    start, end = operators.frame_range(context)
    layout, _, _ = scene.joint_sources(leader)
    a, b = scene.sample_joints(context, [leader, follower], range(start, end + 1))
    sc = context.scene
    return {
        "layout": layout,
        "fps": float(sc.render.fps / sc.render.fps_base),
        "action": follower.topoformer.action_label or leader.topoformer.action_label,
        "source": leader.topoformer.source
        or leader.topoformer.source_format
        or "blender",
        "leader": a,
        "follower": b,
    }


def write_scene_interaction(context, leader, follower, path) -> str:
    """Write the scene's interaction with the core's interchange writer."""
    from . import bridge

    data = scene_interaction(context, leader, follower)
    bridge.module().write_interaction(str(path), data)
    return str(path)
