"""File ▸ Export ▸ TopoFormer interaction (.glb), with the interpenetration flags."""

from __future__ import annotations

import os
import time

import bpy
from bpy.props import BoolProperty, EnumProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from . import bridge, compat, operators, scene

RANGES = (
    (
        "PANEL",
        "TopoFormer range",
        (
            "The range Predict Reaction and the colours use (the scene's, unless the "
            "panel's 'Scene range' is off)"
        ),
    ),
    ("SCENE", "Scene range", "The timeline's start to end frame"),
)


def glb_path(path: str, existing_folder: bool = False) -> str:
    """The file the export writes: ``//`` resolved next to the .blend, and ``.glb`` added
    when the name has no extension (as Blender's own exporters do). ``existing_folder``
    (the export operator) refuses a file in a folder that does not exist, as Blender's
    exporters do: the core would create it, and a mistyped path in the file browser would
    scatter folders. The headless scripts create their output folders, as the CLI does."""
    if not path:
        raise ValueError("no output file given")
    if path.startswith("//") and not bpy.data.filepath:
        # Blender would resolve it against the process's working folder.
        raise ValueError(
            f"{path} is relative to the .blend file, which is not saved yet: save it "
            "first, or give an absolute path"
        )
    path = bpy.path.abspath(path)
    # A name ending in a separator is a folder itself (refused by name below, if it exists).
    folder = os.path.abspath(path)
    folder = folder if path.endswith(("/", os.sep)) else os.path.dirname(folder)
    if existing_folder and not os.path.isdir(folder):
        raise ValueError(
            f"{path}: the folder {folder} does not exist (the export does not create "
            "folders): choose an existing folder, or create it first"
        )
    if os.path.isdir(path) or path.endswith(("/", os.sep)):
        return path  # a folder stays as given, for the core to refuse by name
    extension = os.path.splitext(path)[1]
    if not extension:
        path += ".glb"
    elif extension.lower() != ".glb":
        # A GLB named x.obj or x.gltf would be opened as something it is not.
        raise ValueError(
            f"{path}: the export writes binary glTF, so the file name must end in .glb "
            f"(not {extension})"
        )
    return os.path.abspath(path)


def take_source(leader) -> str:
    """Where the take came from, for the GLB's extras, without a path of this machine: its
    dataset id where its file sits in its dataset's folders (every SBU file is called
    skeleton_pos.txt), else its file's name; the built-in sample; or (a take made in
    Blender) the .blend's name."""
    props = leader.topoformer
    if props.source_format == "synthetic":
        return "synthetic sample"
    if props.source:
        return bridge.module().dataset_take_id(props.source) or os.path.basename(
            props.source
        )
    return os.path.basename(bpy.data.filepath)


def person_names(leader, follower) -> tuple[str, str]:
    """The two objects' names for the GLB: two objects of one file are never named alike,
    but two linked from different libraries may be, and are then told apart by their
    libraries' names ("Leader [pair.blend]")."""
    if leader.name != follower.name:
        return leader.name, follower.name
    return leader.name_full, follower.name_full


def export_glb(
    context,
    path: str,
    with_flags: bool = True,
    leader_name: str = "",
    which_range: str = "PANEL",
) -> dict:
    """Evaluate Leader and Follower over the range and write a GLB with the core."""
    tf = bridge.module()
    leader = operators.leader_object(context, leader_name)
    if not leader.topoformer.layout:
        raise ValueError(
            f"'{leader.name}' has no TopoFormer layout: import an interaction, or map its "
            "bones in the TopoFormer panel"
        )
    follower = scene.partner_of(leader)
    if follower is None:
        raise ValueError(
            f"'{leader.name}' has no follower: import or predict one first"
        )
    # One frame is a valid export (a still pose, as the CLI and the module write it).
    start, end = operators.frame_range(context, which_range, one_frame=True)
    res = operators.interaction_flags(context, leader, follower, (start, end))
    a, b = res["motion"]
    sc = context.scene
    fps = sc.render.fps / sc.render.fps_base
    interaction = {
        "layout": res["layout"],
        "fps": float(fps),
        "action": follower.topoformer.action_label or leader.topoformer.action_label,
        # The take's origin (not a path of this machine: the file gets shared).
        "source": take_source(leader),
        "leader": a,
        "follower": b,
    }
    # The core writes the file atomically (temporary file, then rename).
    flags = res["pair_flags"] if with_flags and res["pair_flags"] is not None else None
    aif = res["mean"] if with_flags and res["kind"] == "aif" else None
    tf.export_gltf(
        path,
        interaction,
        flags=flags,
        aif=aif,
        limb_radius=scene.limb_radius(),
        frame_start=int(start),
        # The GLB's people, their skins, materials and meshes are named after the
        # objects, so a re-import gives back "Alice" and "Bob", not "leader"/"follower".
        names=person_names(leader, follower),
    )
    res["leader_name"], res["follower_name"] = leader.name, follower.name
    return res


class TOPOFORMER_OT_export_gltf(bpy.types.Operator, ExportHelper):
    """Export Leader and Follower (motion, limbs, interpenetration flags) as a GLB"""

    bl_idname = "export_scene.topoformer_gltf"
    bl_label = "Export TopoFormer glTF"
    bl_options = {"REGISTER"}  # noqa: RUF012

    filename_ext = ".glb"
    filter_glob: StringProperty(default="*.glb", options={"HIDDEN"})
    filepath: StringProperty(
        name="File Path",
        description="GLB file to write (a // path is next to the .blend file)",
        subtype="FILE_PATH",
        options=compat.BLEND_RELATIVE_PATH,
    )
    with_flags: BoolProperty(
        name="Interpenetration flags",
        description="Animate limb colours and store per-frame flags and AIF in extras",
        default=True,
    )
    frame_range: EnumProperty(
        name="Frames", description="Which frames to export", items=RANGES
    )
    leader: StringProperty(
        name="Leader",
        description="Leader armature to export with its follower (empty = the panel's)",
        # An override for one call: remembered, it would beat the panel's leader later.
        options={"SKIP_SAVE"},
    )

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "with_flags")
        layout.prop(self, "frame_range")

    def execute(self, context):
        started = time.perf_counter()
        try:
            path = glb_path(self.filepath, existing_folder=True)
            res = export_glb(
                context, path, self.with_flags, self.leader, self.frame_range
            )
        except Exception as exc:  # noqa: BLE001 - every error becomes a report
            context.scene.topoformer.status = f"glTF export failed: {exc}"
            self.report({"ERROR"}, f"TopoFormer glTF export failed: {exc}")
            return {"CANCELLED"}
        flags = f"{res['kind']} flags" if self.with_flags else "no flags"
        if self.with_flags and res["note"]:
            flags += f": {res['note']}"
        frames = res["frames"]
        msg = (
            f"Wrote {path}: '{res['leader_name']}' and '{res['follower_name']}', frames "
            f"{frames[0]}–{frames[-1]} ({len(frames)}), {flags}, in "
            f"{time.perf_counter() - started:.2f} s"
        )
        context.scene.topoformer.status = msg
        self.report({"INFO"}, msg)
        return {"FINISHED"}


def menu_export(self, context):
    self.layout.operator(
        TOPOFORMER_OT_export_gltf.bl_idname, text="TopoFormer interaction (.glb)"
    )


classes = (TOPOFORMER_OT_export_gltf,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_export.append(menu_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
