"""File ▸ Import ▸ Two-person interaction (ExPI, CHI3D, SBU, BVH pair, interchange JSON)."""

from __future__ import annotations

import os
import time

import bpy
import numpy as np
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    IntProperty,
    StringProperty,
)
from bpy_extras.io_utils import ImportHelper

from . import bridge, compat, scene

FORMATS = [
    ("AUTO", "Detect", "Detect the format from the file name and contents"),
    ("expi", "ExPI (.tsv)", "ExPI mocap_cleaned.tsv"),
    ("chi3d", "CHI3D (.json)", "CHI3D joints3d_25/<Action N>.json"),
    ("sbu", "SBU Kinect (skeleton_pos.txt)", "SBU Kinect Interaction skeleton_pos.txt"),
    (
        "bvh",
        "BVH",
        "One BVH with two skeletons, or two one-person BVH files (leader, follower)",
    ),
    ("interchange", "Interchange (.json)", "The project's JSON interchange format"),
]


_bvh_unit_items: list[tuple[str, str, str]] = []


def bvh_unit_items(_self=None, _context=None) -> list[tuple[str, str, str]]:
    """The import dialog's BVH units: the core's ``BVH_UNITS`` (metres per file unit as
    the identifier, so ``float(identifier)`` is what the readers take)."""
    if not _bvh_unit_items:
        try:
            units = bridge.module().BVH_UNITS
        except bridge.TopoformerUnavailable as exc:
            # Nothing can be imported then; the dialog still opens and the import
            # reports the missing module.
            return [("0.01", "Centimetres", str(exc))]
        # Blender keeps only pointers to these strings: the list must outlive the call.
        _bvh_unit_items.extend(
            (repr(float(metres)), name.capitalize(), f"{name.capitalize()}: {used_by}")
            for metres, name, used_by in units
        )
    return _bvh_unit_items


def in_dialog_terms(exc: Exception) -> str:
    """An import error as this dialog's user reads it: a BVH height refusal names the
    dialog's settings (the module's message names its keywords)."""
    if isinstance(exc, bridge.TopoformerUnavailable) or not isinstance(
        exc, bridge.module().BvhHeightError
    ):
        return str(exc)
    setting = f"BVH up axis to {exc.up.upper()} up"
    unit = next(
        (
            name
            for value, name, _ in bvh_unit_items()
            if float(value) == exc.unit_to_metres
        ),
        None,
    )
    if unit is not None:
        setting += f" and BVH unit to {unit}"
    return f"{exc.reason} — in this dialog: set {setting}, or untick Check height"


BVH_UPS = [
    ("y", "Y up", "Most BVH files"),
    ("z", "Z up", "Blender's own BVH exporter"),
    ("x", "X up", "Rare"),
]
#: How a BVH file is read unless told otherwise (the core's defaults).
DEFAULT_BVH = {"unit_to_metres": 0.01, "up": "y", "check_height": True}


def is_bvh(paths: list[str], fmt: str) -> bool:
    """Whether the input is read as BVH: a pair always is; one file as chosen, or as the
    core detects it (by its contents, whatever the extension)."""
    if len(paths) == 2 or fmt == "bvh":
        return True
    if fmt != "AUTO" or not os.path.isfile(paths[0]):
        return False
    try:
        return bridge.module().detect_format(paths[0]) == "bvh"
    except Exception:  # noqa: BLE001 - the read that follows reports what is wrong
        return False


def read_interaction(
    paths: list[str],
    fmt: str = "AUTO",
    layout: str = "",
    to_layout: str = "",
    to_fps: float = 0.0,
    bvh: dict | None = None,
) -> dict:
    """Read one file (or a BVH pair: leader, follower) with the core's readers; then, if
    asked, retarget it to ``to_layout`` and resample it to ``to_fps`` (the core's
    ``convert``). ``bvh``: ``unit_to_metres``, ``up``, ``check_height`` for BVH input (the
    core's defaults where absent)."""
    tf = bridge.module()
    bvh_options = {**DEFAULT_BVH, **(bvh or {})}
    for p in paths:
        if not p or p.endswith(os.sep):
            raise FileNotFoundError("no file selected: choose a file to import")
        if os.path.isdir(p):
            raise IsADirectoryError(f"{p} is a folder: choose a file in it")
        if not os.path.isfile(p):
            raise FileNotFoundError(f"no such file: {p}")
    if len(paths) == 2:
        if fmt not in ("AUTO", "bvh"):
            raise ValueError(
                f"two files are read as a BVH pair (leader, follower), but Format is "
                f"'{fmt}': set Format to Auto or BVH, or import one file"
            )
        kwargs = {"layout": layout} if layout else {}
        data = tf.read_bvh_pair(paths[0], paths[1], **kwargs, **bvh_options)
    elif len(paths) == 1:
        kwargs = bvh_options if is_bvh(paths, fmt) else {}
        data = tf.read(paths[0], format=None if fmt == "AUTO" else fmt, **kwargs)
    else:
        raise ValueError(f"select one file, or two BVH files (got {len(paths)})")
    if to_layout or to_fps:
        notes = list(data.get("notes", []))
        before = (str(data["layout"]), float(data["fps"]), len(data["leader"]))
        data = tf.convert(data, to_layout or None, to_fps or None)
        after = (str(data["layout"]), float(data["fps"]), len(data["leader"]))
        if after != before:
            # Said as the CLI says it: the frames the scene then counts are the
            # converted take's.
            notes.append(
                f"converted for the checkpoint from {before[0]} at {before[1]:g} fps "
                f"({before[2]} frames) to {after[0]} at {after[1]:g} fps ({after[2]} "
                "frames)"
            )
        data["notes"] = notes
    return data


def _scene_fps(sc) -> float:
    return round(sc.render.fps / sc.render.fps_base, 3)


def checkpoint_target(checkpoint: str) -> tuple[str, float]:
    """The layout and frame rate of a checkpoint ('' = the shipped one)."""
    model = bridge.load_model(checkpoint)
    return str(model.layout), float(model.fps)


def add_interaction(
    context,
    data: dict,
    paths: list[str] | None = None,
    fmt: str = "AUTO",
    name: str = "",
    frame_start: int = 1,
    converted: tuple[str, float] = ("", 0.0),
    bvh: dict | None = None,
):
    """Create the Leader and Follower armatures of an interaction dict in the scene.

    ``paths``/``fmt``/``bvh`` are what the data was read from and how (kept so the ground
    truth can be re-read for AIF; ``fmt='synthetic'`` for the built-in sample);
    ``converted`` the layout and frame rate it was converted to after reading (``""``/0:
    none). Sets the scene's frame rate and range from the data. Returns (leader, follower).
    """
    bvh = {**DEFAULT_BVH, **(bvh or {})}
    leader_motion = np.ascontiguousarray(data["leader"], dtype=np.float32)
    follower_motion = np.ascontiguousarray(data["follower"], dtype=np.float32)
    layout_name = str(data["layout"])
    frames = leader_motion.shape[0]
    label = str(data.get("action", "") or "")
    paths = [os.path.abspath(p) for p in (paths or [])]
    fps = float(data.get("fps", 30.0))
    # A deleted pair kept alive by its partner pointers would take the names.
    scene.purge_deleted_people()
    base = name or (label if label else "Interaction")
    collection = bpy.data.collections.new(f"TopoFormer {base}")
    context.scene.collection.children.link(collection)
    leader = scene.build_person(
        context,
        "Leader",
        "LEADER",
        layout_name,
        leader_motion,
        fps,
        frame_start,
        collection,
        f"Leader {base}",
    )
    follower = scene.build_person(
        context,
        "Follower",
        "FOLLOWER",
        layout_name,
        follower_motion,
        fps,
        frame_start,
        collection,
        f"Follower {base}",
    )
    for obj in (leader, follower):
        obj.topoformer.source_layout = converted[0]
        obj.topoformer.source_fps = converted[1]
        obj.topoformer.source = paths[0] if paths else ""
        obj.topoformer.source_follower = paths[1] if len(paths) > 1 else ""
        obj.topoformer.source_format = "" if fmt == "AUTO" else fmt
        obj.topoformer.action_label = label
        obj.topoformer.source_bvh_unit = float(bvh["unit_to_metres"])
        obj.topoformer.source_bvh_up = str(bvh["up"])
        obj.topoformer.source_bvh_check_height = bool(bvh["check_height"])
    leader.topoformer.partner = follower
    follower.topoformer.partner = leader
    sc = context.scene
    sc.render.fps = max(1, round(fps))
    sc.render.fps_base = sc.render.fps / fps if fps > 0 else 1.0
    sc.frame_start = frame_start
    sc.frame_end = frame_start + frames - 1
    sc.frame_set(frame_start)
    props = sc.topoformer
    props.leader = leader
    props.frame_start = sc.frame_start
    props.frame_end = sc.frame_end
    if label and label in (bridge.cached_labels(props.checkpoint) or []):
        # The chooser follows the take just imported, as predict.py does.
        props.action_name = label
    return leader, follower


def class_note(context, label: str) -> str:
    """Why Predict Reaction will not predict the take's own class, or "": the chooser
    follows an imported take only to a class the checkpoint knows."""
    props = context.scene.topoformer
    labels = bridge.cached_labels(props.checkpoint)
    if not labels or label in labels:
        # A checkpoint that does not load is reported by Predict itself.
        return ""
    chosen = props.action_name if props.action_name in labels else labels[0]
    what = (
        f"the take's class '{label}' is not one of the checkpoint's"
        if label
        else "the take has no class"
    )
    return (
        f"{what}: Predict Reaction will predict '{chosen}' unless another class is "
        "chosen in the panel"
    )


def pair_by_role_names(names: list[str]) -> list[str]:
    """Two selected one-person BVH files as (leader, follower): a file named for its role
    ("...leader...", "...follower...", as ``topoformer export-bvh`` names them) takes it;
    otherwise name order, the first the leader."""
    ordered = sorted(names)
    if len(ordered) != 2:
        return ordered  # not a pair: the reader refuses it, naming the count

    def says(name: str, role: str) -> bool:
        return role in name.lower()

    first, second = ordered
    if says(first, "follower") and not says(second, "follower"):
        return [second, first]
    if says(second, "leader") and not says(first, "leader"):
        return [second, first]
    return ordered


class TOPOFORMER_OT_import_interaction(bpy.types.Operator, ImportHelper):
    """Import a two-person interaction as Leader and Follower armatures"""

    bl_idname = "import_scene.topoformer_interaction"
    bl_label = "Import Two-person Interaction"
    bl_options = {"REGISTER", "UNDO", "PRESET"}  # noqa: RUF012

    filter_glob: StringProperty(
        default="*.tsv;*.json;*.txt;*.bvh", options={"HIDDEN"}, maxlen=255
    )
    files: CollectionProperty(
        type=bpy.types.OperatorFileListElement, options={"HIDDEN"}
    )
    directory: StringProperty(subtype="DIR_PATH", options={"HIDDEN"})
    format: EnumProperty(
        name="Format",
        description="Dataset format of the file (Detect: from its name and contents)",
        items=FORMATS,
        default="AUTO",
    )
    follower_filepath: StringProperty(
        name="Follower BVH",
        description="Second one-person BVH file (the follower); or select two BVH files",
        subtype="FILE_PATH",
        # The follower of one take: remembered, it would be paired with the next file.
        options=compat.BLEND_RELATIVE_PATH | {"SKIP_SAVE"},
    )
    bvh_layout: StringProperty(
        name="BVH layout",
        description="Target layout for one-person BVH files (empty = the reader's default)",
    )
    bvh_unit: EnumProperty(
        name="BVH unit",
        description="Length unit of the BVH file(s)",
        items=bvh_unit_items,
        default=0,  # the core's default (centimetres) comes first
    )
    bvh_up: EnumProperty(
        name="BVH up axis",
        description="Up axis of the BVH file(s)",
        items=BVH_UPS,
        default="y",
    )
    bvh_check_height: BoolProperty(
        name="Check height",
        description=(
            "Refuse a person whose standing height is outside 0.8–2.6 m, which is a unit "
            "or up-axis mistake (off: a child, or someone lying down throughout)"
        ),
        default=True,
    )

    def bvh_options(self) -> dict:
        return {
            "unit_to_metres": float(self.bvh_unit),
            "up": self.bvh_up,
            "check_height": self.bvh_check_height,
        }

    match_checkpoint: BoolProperty(
        name="For the checkpoint",
        description=(
            "Retarget to the checkpoint's layout and resample to its frame rate (e.g. an "
            "ExPI or CHI3D take for the shipped Kinect-15 model), so Predict Reaction runs "
            "on it"
        ),
        default=False,
    )
    start_frame: IntProperty(
        name="Start frame",
        description="Scene frame of the take's first pose (the scene's range and frame "
        "rate are set to the take's)",
        default=1,
        min=0,
    )

    def _paths(self) -> list[str]:
        names = [f.name for f in self.files if f.name]
        if len(names) > 1:
            if self.follower_filepath:
                raise ValueError(
                    "two files are selected and Follower BVH is set too: select the "
                    "two files, or one file and Follower BVH"
                )
            return [os.path.join(self.directory, n) for n in pair_by_role_names(names)]
        paths = [bpy.path.abspath(self.filepath)]
        if self.follower_filepath:
            paths.append(bpy.path.abspath(self.follower_filepath))
        return paths

    def execute(self, context):
        started = time.perf_counter()
        sc = context.scene
        before = (_scene_fps(sc), sc.frame_start, sc.frame_end)
        try:
            paths = self._paths()
            target = ("", 0.0)
            if self.match_checkpoint:
                target = checkpoint_target(context.scene.topoformer.checkpoint)
            bvh = self.bvh_options()
            data = read_interaction(
                paths, self.format, self.bvh_layout, *target, bvh=bvh
            )
            add_interaction(
                context,
                data,
                paths,
                self.format,
                frame_start=self.start_frame,
                converted=target,
                bvh=bvh,
            )
        except Exception as exc:  # noqa: BLE001 - every error becomes a report
            msg = in_dialog_terms(exc)
            sc.topoformer.status = f"Import failed: {msg}"
            self.report({"ERROR"}, f"TopoFormer import failed: {msg}")
            return {"CANCELLED"}
        frames = np.asarray(data["leader"]).shape[0]
        what = os.path.basename(paths[0])
        if len(paths) == 2:
            # Which file became which person, where the selection does not show it.
            what = (
                f"{what} as the leader and {os.path.basename(paths[1])} as the follower"
            )
        msg = (
            f"Imported {what}: {data['layout']}, {frames} frames at "
            f"{float(data['fps']):g} fps in {time.perf_counter() - started:.2f} s"
        )
        after = (_scene_fps(sc), sc.frame_start, sc.frame_end)
        if before != after:
            # The animator's own shot settings changed: say how, so they can be restored.
            msg += (
                f"; the scene is now {after[0]:g} fps, frames {after[1]}–{after[2]} (was "
                f"{before[0]:g} fps, frames {before[1]}–{before[2]})"
            )
        notes = list(data.get("notes", []))
        unpredicted = class_note(context, str(data.get("action", "") or ""))
        if unpredicted:
            notes.append(unpredicted)
        if frames < 2:
            # Imported fine, but the first Predict would refuse it: say so now.
            notes.append(
                "the take has one frame, and Predict Reaction needs at least two (the "
                "interpenetration flags compare consecutive frames)"
            )
        if notes:
            # How the people were cast where the file does not say: worth a warning.
            msg += "; note: " + "; ".join(notes)
        sc.topoformer.status = msg
        self.report({"WARNING"} if notes else {"INFO"}, msg)
        return {"FINISHED"}

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "format")
        layout.prop(self, "match_checkpoint")
        layout.prop(self, "start_frame")
        if self.format in {"AUTO", "bvh"}:
            layout.prop(self, "follower_filepath")
            layout.prop(self, "bvh_layout")
            layout.prop(self, "bvh_unit")
            layout.prop(self, "bvh_up")
            layout.prop(self, "bvh_check_height")


def menu_import(self, context):
    self.layout.operator(
        TOPOFORMER_OT_import_interaction.bl_idname, text="Two-person interaction"
    )


classes = (TOPOFORMER_OT_import_interaction,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_import.append(menu_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
