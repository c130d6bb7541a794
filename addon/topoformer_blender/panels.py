"""The sidebar panel: View3D ▸ N ▸ TopoFormer."""

from __future__ import annotations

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
            layout.label(text=str(exc)[:80])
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
        layout.operator("topoformer.predict_reaction", icon="ARMATURE_DATA")
        layout.prop(props, "show_interpenetrations")
        if props.status:
            layout.label(text=props.status)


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
