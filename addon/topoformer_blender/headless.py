"""Shared code of the headless scripts (``scripts/predict.py``, ``render.py``, ``export.py``).

Each script runs as ``blender -b -P scripts/X.py -- ARGS`` or ``python scripts/X.py ARGS``
(``bpy`` module); :func:`script_argv` returns the ARGS in both cases.  The scripts drive the
same operators as the UI.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import os
import re
import sys
from pathlib import Path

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


def _bvh_units_listed() -> str:
    """The core's BVH units as ``--help`` lists them, the default first."""
    from . import bridge

    try:
        units = bridge.module().BVH_UNITS
    except bridge.TopoformerUnavailable:
        return "default 0.01, centimetres"
    default, *others = (f"{metres:g} {name}" for metres, name, _ in units)
    return f"default {default}; " + ", ".join(others)


def add_input_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_argument_group("input (one of)")
    src.add_argument(
        "--input", help="interaction file (ExPI .tsv, CHI3D .json, SBU .txt, …)"
    )
    src.add_argument(
        "--follower-input",
        help="with --input: the follower's one-person BVH (a BVH pair)",
    )
    src.add_argument(
        "--format",
        default="AUTO",
        help="reader format: expi, chi3d, sbu, bvh or interchange (default: detect)",
    )
    src.add_argument(
        "--bvh-unit",
        type=float,
        default=None,
        help=f"with a BVH --input: metres per file unit ({_bvh_units_listed()})",
    )
    src.add_argument(
        "--bvh-up",
        choices=("x", "y", "z"),
        default=None,
        help="with a BVH --input: its up axis (default y; z for Blender's exporter)",
    )
    src.add_argument(
        "--bvh-any-height",
        action="store_true",
        help="with a BVH --input: read people of any height (no unit/axis check)",
    )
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
        "--frames",
        default="",
        help="scene frames START:END to predict, render or export (default: all); the "
        "take's first pose is frame 1 (a negative START: --frames=-5:10)",
    )
    grp.add_argument(
        "--decoding",
        default="",
        # No "" among the choices: argparse does not check the default against them, and
        # `--decoding ""` should be refused rather than mean the checkpoint's.
        choices=("autoregressive", "parallel"),
        help="decoder mode (default: the checkpoint's)",
    )
    grp.add_argument(
        "--follower-body",
        action="store_true",
        help="put the prediction on the input follower's bone lengths "
        "(default: the model's body)",
    )
    grp.add_argument(
        "--keep-model-height",
        action="store_true",
        help="leave the follower at the network's height (default: on the leader's "
        "floor)",
    )


def check_predict_options(args) -> None:
    """Prediction options mean nothing without ``--predict``: refuse them rather than write
    the input's own follower as if they had been used."""
    if getattr(args, "predict", True):
        return
    given = [
        flag
        for flag, value in (
            ("--action", args.action),
            ("--checkpoint", args.checkpoint),
            ("--decoding", args.decoding),
            ("--follower-body", args.follower_body),
            ("--keep-model-height", args.keep_model_height),
        )
        if value
    ]
    if given:
        raise SystemExit(
            f"{', '.join(given)} only {'applies' if len(given) == 1 else 'apply'} to a "
            "prediction: add --predict (or leave "
            f"{'it' if len(given) == 1 else 'them'} out to use the input's own follower)"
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


def check_output_folder(path: str) -> Path:
    """``path`` as a folder that exists or can be created — checked before any work, so a
    bad ``--output`` costs nothing, and created only when there is something to write."""
    out = Path(path).resolve()
    existing = next(p for p in (out, *out.parents) if p.exists())
    if not existing.is_dir():
        raise SystemExit(f"cannot create the output folder {out}: {existing} is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        if existing == out:
            raise SystemExit(
                f"cannot write in the output folder {out}: it is read-only"
            )
        raise SystemExit(
            f"cannot create the output folder {out}: {existing} is read-only"
        )
    return out


def output_path(args, text: str, option: str = "--output") -> str:
    """An output path as given: ``//`` is Blender's "next to the .blend file", which a
    script has only with ``--blend`` (resolved next to it before the file is opened, so a
    bad path still costs nothing)."""
    if not text.startswith("//"):
        return text
    if not getattr(args, "blend", None):
        raise SystemExit(
            f"{option} {text} is relative to the .blend file (//), which only --blend "
            "gives: use a path relative to the working folder, or an absolute one"
        )
    return os.path.join(os.path.dirname(os.path.abspath(args.blend)), text[2:])


def make_output_folder(out: Path) -> Path:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SystemExit(
            f"cannot create the output folder {out}: {exc.strerror or exc}"
        ) from None
    return out


def check_output_file(path: Path) -> Path:
    """``path`` as a file that can be written (not a folder), checked before any work."""
    if path.is_dir():
        raise SystemExit(f"cannot write {path}: it is a folder; give a file name")
    check_output_folder(str(path.parent))
    return path


def load_scene(args) -> dict:
    """Fresh scene + the input as Leader/Follower. Returns the interaction dict (or {})."""
    from . import bridge, io_import

    sources = [bool(args.input), bool(args.sample), bool(args.blend)]
    if sum(sources) != 1:
        raise SystemExit("give exactly one of --input FILE, --sample, --blend FILE")
    if not args.input:
        used = [
            name
            for name, given in (
                ("--follower-input", args.follower_input),
                ("--for-checkpoint", getattr(args, "for_checkpoint", False)),
                ("--format", args.format != "AUTO"),
                ("--bvh-unit", getattr(args, "bvh_unit", None) is not None),
                ("--bvh-up", getattr(args, "bvh_up", None) is not None),
                ("--bvh-any-height", getattr(args, "bvh_any_height", False)),
            )
            if given
        ]
        if used:
            raise SystemExit(f"{', '.join(used)}: only with --input FILE")
    if args.blend:
        if not os.path.isfile(args.blend):
            raise SystemExit(f"no such .blend file: {args.blend}")
        try:
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(args.blend))
        except RuntimeError as exc:
            raise SystemExit(
                f"cannot open {args.blend} as a .blend file: {report_text(exc)}"
            ) from None
        ensure_registered()
        leader = bpy.context.scene.topoformer.leader
        if leader is None or not leader.users_scene:
            raise SystemExit(
                f"{args.blend} has no TopoFormer pair: its TopoFormer panel names no "
                "leader (save it from predict.py, or choose the leader in Blender)"
            )
        return {}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ensure_registered()
    if args.sample:
        data = bridge.module().synthetic_sample()
        io_import.add_interaction(bpy.context, data, fmt="synthetic")
    else:
        if args.input.lower().endswith(".blend"):
            raise SystemExit(f"{args.input} is a .blend file: pass it with --blend")
        paths = [os.path.abspath(args.input)]
        if args.follower_input:
            paths.append(os.path.abspath(args.follower_input))
        target = ("", 0.0)
        if getattr(args, "for_checkpoint", False):
            checkpoint = getattr(args, "checkpoint", "")
            try:
                target = io_import.checkpoint_target(
                    os.path.abspath(checkpoint) if checkpoint else ""
                )
            except Exception as exc:  # noqa: BLE001 - a clear message, no traceback
                raise SystemExit(f"--for-checkpoint: {exc}") from None
        flags = bvh_options(args)
        bvh = dict(flags.values())
        if bvh and not io_import.is_bvh(paths, args.format):
            raise SystemExit(
                f"{', '.join(flags)}: only with a BVH --input, and {args.input} is not one"
            )
        try:
            data = io_import.read_interaction(paths, args.format, "", *target, bvh=bvh)
        except Exception as exc:  # noqa: BLE001 - a clear message, no traceback
            what = " + ".join(paths)
            if len(paths) == 2:
                what = f"the BVH pair {what}"
            raise SystemExit(
                f"cannot read {what}: "
                f"{follower_hint(in_script_terms(exc), paths, args.format)}"
            ) from None
        io_import.add_interaction(
            bpy.context, data, paths, args.format, converted=target, bvh=bvh
        )
        # What the import operator reports as a warning (how the people were cast where
        # the file does not say, a retargeting): said here as the CLI says it.
        for note in data.get("notes", []):
            print(f"note: {note}", file=sys.stderr)
    return data


def in_script_terms(exc: Exception) -> str:
    """A read error as a script's user reads it: a BVH height refusal names this script's
    flags (the module's message names its keywords)."""
    from . import bridge

    if not isinstance(exc, bridge.module().BvhHeightError):
        return str(exc)
    unit = (
        "<metres per file unit>"
        if exc.unit_to_metres is None
        else f"{exc.unit_to_metres:g}"
    )
    return (
        f"{exc.reason} (here: --bvh-up {exc.up} --bvh-unit {unit} reads it so; "
        "--bvh-any-height turns the check off)"
    )


#: The stable part of the core's message for a BVH file of the wrong number of people
#: read alone (its routes name the CLI's and Python's ways to give the follower's file).
_ONE_PERSON = re.compile(r"\bone[- ]person\b|\b1 skeleton\b", re.IGNORECASE)
#: ... and of a two-person file given as one of a pair.
_PAIR_OF_ONE_PERSON = re.compile(r"one person per file", re.IGNORECASE)


def follower_hint(message: str, paths: list[str], fmt: str) -> str:
    """The core's error for one BVH file read alone, with this script's option for the
    follower's file added (the core names the CLI's, ``--second``, which the scripts do
    not have), and for a two-person file given as one of a pair, how to give it here.
    Appended, not substituted, so it stays right whatever wording the core uses."""
    from . import io_import

    if len(paths) == 1 and _ONE_PERSON.search(message):
        with contextlib.suppress(Exception):  # no hint rather than a second error
            if io_import.is_bvh(paths, fmt):
                return (
                    f"{message} (to give the follower's file in this script: "
                    "--follower-input FILE)"
                )
    if len(paths) == 2 and _PAIR_OF_ONE_PERSON.search(message):
        return (
            f"{message} (in this script: a two-person BVH file is --input alone, "
            "without --follower-input)"
        )
    return message


def check_checkpoint(args) -> None:
    """Load the checkpoint the prediction will use before the scene is loaded (seconds on a
    long take): a missing or corrupt one is then found before any work. The bridge caches
    the model by path, so the operator's own load of the same path costs nothing."""
    from . import bridge

    if not args.checkpoint and args.blend:
        # The operator then uses the checkpoint saved in the .blend's panel, known only
        # once the file is open; it reports a bad one itself.
        return
    checkpoint = os.path.abspath(args.checkpoint) if args.checkpoint else ""
    try:
        bridge.load_model(checkpoint)
    except Exception as exc:  # noqa: BLE001 - a clear message, no traceback
        what = "--checkpoint" if args.checkpoint else "the shipped checkpoint"
        raise SystemExit(f"{what}: {exc}") from None


def remove_outputs(*paths: Path) -> None:
    """Remove an earlier run's outputs that this run rewrites, before its first write: a kill
    or failure in between then leaves fewer files, never one run's beside another's."""
    for path in paths:
        try:
            path.unlink(missing_ok=True)
        except OSError as exc:
            raise SystemExit(
                f"cannot remove {path} of an earlier run: {exc.strerror or exc}"
            ) from None


@contextlib.contextmanager
def replacing(path: Path):
    """A temporary name beside ``path`` to write to, renamed to ``path`` when the block
    succeeds and removed when it fails: ``path`` is never half-written. Same folder (a
    rename within one file system is atomic) and same extension (writers choose the format
    by it: the core's interchange writer, Blender's movie writer)."""
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


def save_blend(path: Path) -> None:
    """Save the open file as ``path`` without Blender's ``.blend1`` backup of the file it
    replaces (a re-run would otherwise leave the previous take beside the new one, tens of
    MB on a long take). ``save_as_mainfile`` has no option for it in 4.2–5.0, so the
    preference is set for the save and restored. Blender writes ``path@`` and renames it,
    so the save itself is atomic."""
    filepaths = bpy.context.preferences.filepaths
    versions = filepaths.save_version
    filepaths.save_version = 0
    try:
        bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    except RuntimeError as exc:
        raise SystemExit(f"cannot save {path}: {report_text(exc)}") from None
    finally:
        filepaths.save_version = versions


def bvh_options(args) -> dict:
    """The BVH reading options given on the command line (the core's keywords), keyed by
    the flag that gave them."""
    given = {
        "--bvh-unit": ("unit_to_metres", args.bvh_unit),
        "--bvh-up": ("up", args.bvh_up),
        "--bvh-any-height": ("check_height", False if args.bvh_any_height else None),
    }
    return {flag: kv for flag, kv in given.items() if kv[1] is not None}


def report_text(exc: RuntimeError) -> str:
    """An operator's error report without Blender's ``Error: `` prefix and newline."""
    text = str(exc).strip()
    return text.removeprefix("Error: ")


def apply_frames(args, one_frame: bool = False, predicting: bool = True) -> None:
    """Restrict the scene's range to ``--frames``: what the scripts predict, write, render
    and export is then exactly that range. The range must lie within the leader's keyed
    frames (the take as imported, or as saved in a .blend). One frame (``one_frame``) is
    a range only for an export without prediction: a still pose, without flags. Without
    ``predicting`` (an export or render of the file as it is), frames beyond a predicted
    follower's keys are a note."""
    from . import compat, operators, scene

    frames = parse_frames(args.frames)
    if frames is None:
        return
    start, end = frames
    sc = bpy.context.scene
    leader = sc.topoformer.leader
    target = compat.assigned_action(leader) if leader is not None else None
    if target is None:
        raise SystemExit("--frames: the scene has no animated leader")
    first, last = (round(f) for f in target.action.frame_range)
    if start < first or end > last:
        raise SystemExit(
            f"--frames {start}:{end} is outside the take's frames {first}–{last}"
        )
    try:
        operators.check_range(start, end, one_frame)
    except ValueError as exc:
        raise SystemExit(f"--frames {start}:{end}: {exc}") from None
    sc.topoformer.use_scene_range = True
    sc.frame_start, sc.frame_end = start, end
    follower = scene.partner_of(leader)
    held = compat.assigned_action(follower) if follower is not None else None
    if not predicting and held is not None and follower.topoformer.predicted:
        # Exported or rendered as it is: a predicted follower beyond its keys holds its
        # first or last pose beside a moving leader.
        first, last = (round(f) for f in held.action.frame_range)
        if start < first or end > last:
            print(
                f"note: --frames {start}:{end} reaches beyond the predicted follower's "
                f"frames {first}–{last}: there it holds its first or last pose (add "
                "--predict to predict these frames)",
                file=sys.stderr,
            )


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
    """Predict over the scene's range (``apply_frames`` has set it from ``--frames``)."""
    from . import bridge, operators

    checkpoint = os.path.abspath(args.checkpoint) if args.checkpoint else ""
    kwargs = {
        "action": args.action,
        "checkpoint": checkpoint,
        "decoding": args.decoding,
        "body": "FOLLOWER" if args.follower_body else "MODEL",
        "floor": "MODEL" if args.keep_model_height else "LEADER",
    }
    props = bpy.context.scene.topoformer
    leader = props.leader
    if not kwargs["action"]:
        # A class chosen in the file (Blender's panel, or --action of the predict.py run
        # that saved it), else the take's own.
        kwargs["action"] = props.action_name or (
            leader.topoformer.action_label if leader is not None else ""
        )
    if not args.action:
        # The panel's class (the checkpoint's first) is a UI default, not the data's; a
        # class of the file's dataset the checkpoint lacks (ExPI's `a-frame`) needs the
        # option too.
        try:
            # The checkpoint the operator will use: the panel's (a --blend's) unless given.
            panel = bpy.context.scene.topoformer.checkpoint
            labels = list(bridge.load_model(checkpoint or panel).labels)
        except Exception as exc:  # noqa: BLE001
            raise SystemExit(f"Predict Reaction: {exc}") from None
        if not kwargs["action"]:
            raise SystemExit(
                "the input has no interaction class: pass --action (one of: "
                f"{', '.join(labels)})"
            )
        if kwargs["action"] not in labels:
            raise SystemExit(
                f"the input's class '{kwargs['action']}' is not one of the checkpoint's: "
                f"pass --action (one of: {', '.join(labels)})"
            )
    try:
        result = bpy.ops.topoformer.predict_reaction(**kwargs)
    except RuntimeError as exc:
        raise SystemExit(report_text(exc)) from None
    # Blender prints every report of an operator called from Python on stdout, so the
    # status is not printed again; an error is also raised as the SystemExit above (on
    # stderr, for callers that read only that stream).
    check_reports(result, "Predict Reaction")
    # The panel shows the class predicted, and a .blend saved now remembers it.
    props.action_name = kwargs["action"]
    return {"frames": operators.frame_range(bpy.context)}


def scene_interaction(context, leader, follower) -> dict:
    """Leader and follower as evaluated in the scene over the frame range (interaction dict)."""
    from . import bridge, operators, scene

    start, end = operators.frame_range(context)
    layout, _, _ = scene.joint_sources(leader)
    a, b = scene.sample_joints(context, [leader, follower], range(start, end + 1))
    sc = context.scene
    source = leader.topoformer.source or leader.topoformer.source_format or "blender"
    if follower.topoformer.predicted:
        # Marked as the CLI's predictions are: copied into a takes folder, `train` and
        # `eval` say it holds a model's follower, not a capture. The checkpoint is the one
        # Predict Reaction used (recorded on its action; the panel's may be another, or
        # empty when a script or Adjust Last Operation overrode it), by file name only.
        anim = follower.animation_data
        used = (
            anim.action.get("topoformer_checkpoint") if anim and anim.action else None
        )
        checkpoint = os.path.basename(used) if used else "an unrecorded checkpoint"
        source = f"{bridge.module().PREDICTED_SOURCE}: {checkpoint} from {source}"
    return {
        "layout": layout,
        "fps": float(sc.render.fps / sc.render.fps_base),
        "action": follower.topoformer.action_label or leader.topoformer.action_label,
        "source": source,
        "leader": a,
        "follower": b,
    }


def write_scene_interaction(context, leader, follower, path) -> str:
    """Write the scene's interaction with the core's interchange writer."""
    from . import bridge

    data = scene_interaction(context, leader, follower)
    # The core's writer is atomic itself (a temporary file, then a rename).
    bridge.module().write_interaction(str(path), data)
    return str(path)
