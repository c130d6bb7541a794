"""The sidebar panel: View3D ▸ N ▸ TopoFormer."""

from __future__ import annotations

import textwrap

import bpy

from . import bridge, scene


class TOPOFORMER_UL_bone_map(bpy.types.UIList):
    def draw_item(
        self, context, layout, data, item, icon, active_data, active_propname
    ):
        row = layout.row(align=True)
        row.label(text=item.joint)
        arm = data.id_data
        if arm is not None and arm.type == "ARMATURE":
            row.prop_search(item, "bone", arm.data, "bones", text="")
        else:
            row.prop(item, "bone", text="")
        row.prop(item, "use_tail", text="", icon="BONE_DATA")


#: Characters per status line where the region's width is not known (a script's draw).
_FALLBACK_CHARS = 40


def status_lines(context, text: str) -> list[str]:
    """``text`` wrapped to the sidebar's width: one label shows a single line and cuts
    the rest off, and errors with their reason run past 200 characters."""
    chars = _FALLBACK_CHARS
    region = getattr(context, "region", None)
    try:
        scale = context.preferences.view.ui_scale
        if region is not None and region.width > 0 and scale > 0:
            # About 7 pixels per character of Blender's UI font at scale 1.
            chars = max(12, int(region.width / (7 * scale)))
    except (AttributeError, TypeError):
        pass
    return textwrap.wrap(text, chars, break_long_words=True) or [text]


def draw_wrapped(layout, context, text: str, icon: str = "NONE") -> None:
    col = layout.column(align=True)
    for k, line in enumerate(status_lines(context, text)):
        col.label(text=line, icon=icon if k == 0 else "NONE")


class TOPOFORMER_PT_main(bpy.types.Panel):
    bl_label = "TopoFormer"
    bl_idname = "TOPOFORMER_PT_main"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "TopoFormer"

    def draw(self, context):
        layout = self.layout
        props = context.scene.topoformer
        try:
            bridge.module()
        except bridge.TopoformerUnavailable as exc:
            layout.label(text="topoformer module missing", icon="ERROR")
            draw_wrapped(layout, context, str(exc))
            return
        layout.prop(props, "leader")
        leader = props.leader
        if leader is not None:
            layout.prop(leader.topoformer, "layout")
        layout.prop(props, "checkpoint")
        if not props.checkpoint:
            shipped = bridge.shipped_checkpoint()
            layout.label(
                text=f"Default: {shipped.name if shipped else 'module default'}"
            )
        layout.prop(props, "action")
        layout.prop(props, "decoding")
        body_row = layout.row()
        # Only a follower that exists has a body to keep.
        body_row.enabled = leader is not None and scene.partner_of(leader) is not None
        body_row.prop(props, "keep_follower_body")
        layout.prop(props, "keep_model_height")
        row = layout.row(align=True)
        row.prop(props, "use_scene_range")
        sub = row.row(align=True)
        sub.enabled = not props.use_scene_range
        sub.prop(props, "frame_start")
        sub.prop(props, "frame_end")
        # Greyed out where they cannot act, as Blender's own panels do; the operators
        # keep no poll(), so a script calling them with no leader gets a report naming
        # what is missing rather than Blender's "poll() failed".
        has_leader = leader is not None and bool(leader.users_scene)
        predict_row = layout.row()
        predict_row.enabled = has_leader
        predict_row.operator("topoformer.predict_reaction", icon="ARMATURE_DATA")
        colours_row = layout.row()
        colours_row.enabled = has_leader and scene.partner_of(leader) is not None
        colours_row.prop(props, "show_interpenetrations")
        if not has_leader:
            layout.label(text="Choose the leader armature above", icon="INFO")
        if props.status:
            draw_wrapped(layout, context, props.status)


class TOPOFORMER_PT_mapping(bpy.types.Panel):
    bl_label = "Bone mapping"
    bl_idname = "TOPOFORMER_PT_mapping"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "TopoFormer"
    bl_parent_id = "TOPOFORMER_PT_main"
    bl_options = {"DEFAULT_CLOSED"}  # noqa: RUF012

    @classmethod
    def poll(cls, context):
        return context.scene.topoformer.leader is not None

    def draw(self, context):
        layout = self.layout
        leader = context.scene.topoformer.leader
        layout.label(text="Empty = bones named after the layout's joints")
        row = layout.row(align=True)
        row.operator("topoformer.mapping_autofill")
        row.operator("topoformer.mapping_clear")
        layout.template_list(
            "TOPOFORMER_UL_bone_map",
            "",
            leader.topoformer,
            "mapping",
            leader.topoformer,
            "mapping_index",
        )


classes = (TOPOFORMER_UL_bone_map, TOPOFORMER_PT_main, TOPOFORMER_PT_mapping)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
