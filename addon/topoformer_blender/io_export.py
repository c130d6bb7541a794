"""File ▸ Export ▸ TopoFormer interaction (.glb), with the interpenetration flags."""

from __future__ import annotations

import time

import bpy
from bpy.props import BoolProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from . import bridge, operators


def export_glb(context, path: str, with_flags: bool = True) -> dict:
    """Evaluate Leader and Follower over the frame range and write a GLB with the core."""
    tf = bridge.module()
    leader = operators.leader_object(context)
    follower = leader.topoformer.partner
    if follower is None:
        raise ValueError(
            f"'{leader.name}' has no follower: import or predict one first"
        )
    res = operators.interaction_flags(context, leader, follower)
    a, b = res["motion"]
    sc = context.scene
    fps = sc.render.fps / sc.render.fps_base
    interaction = {
        "layout": res["layout"],
        "fps": float(fps),
        "action": follower.topoformer.action_label or leader.topoformer.action_label,
        "source": bpy.data.filepath or leader.topoformer.source,
        "leader": a,
        "follower": b,
    }
    # The core writes the file atomically (temporary file, then rename).
    if with_flags:
        aif = res["mean"] if res["kind"] == "aif" else None
        tf.export_gltf(path, interaction, flags=res["pair_flags"], aif=aif)
    else:
        tf.export_gltf(path, interaction)
    return res


class TOPOFORMER_OT_export_gltf(bpy.types.Operator, ExportHelper):
    """Export Leader and Follower (motion, limbs, interpenetration flags) as a GLB"""

    bl_idname = "export_scene.topoformer_gltf"
    bl_label = "Export TopoFormer glTF"
    bl_options = {"REGISTER"}  # noqa: RUF012

    filename_ext = ".glb"
    filter_glob: StringProperty(default="*.glb", options={"HIDDEN"})
    with_flags: BoolProperty(
        name="Interpenetration flags",
        description="Animate limb colours and store per-frame flags and AIF in extras",
        default=True,
    )

    def execute(self, context):
        started = time.perf_counter()
        try:
            res = export_glb(context, self.filepath, self.with_flags)
        except Exception as exc:  # noqa: BLE001 - every error becomes a report
            self.report({"ERROR"}, f"TopoFormer glTF export failed: {exc}")
            return {"CANCELLED"}
        flags = f"{res['kind']} flags" if self.with_flags else "no flags"
        self.report(
            {"INFO"},
            f"Wrote {self.filepath} ({len(res['frames'])} frames, {flags}) in "
            f"{time.perf_counter() - started:.2f} s",
        )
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
