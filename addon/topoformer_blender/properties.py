"""Properties: per scene (the panel's settings) and per armature (role, layout, mapping)."""

from __future__ import annotations

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from . import bridge, compat, scene

# Blender needs the strings of dynamic enum items kept alive by Python.
_ACTION_ITEMS: list[tuple[str, str, str, int]] = []


def _action_items(self, context):
    """The checkpoint's labels, numbered in order; a chosen class the checkpoint does not
    know stays listed (marked) so the chooser never shows another class in its place."""
    _ACTION_ITEMS.clear()
    loaded = bridge.cached_labels(self.checkpoint)
    labels = loaded or []
    _ACTION_ITEMS.extend(
        (label, label, f"Interaction class '{label}'", k)
        for k, label in enumerate(labels)
    )
    chosen = self.action_name
    if chosen and chosen not in labels:
        why = "not in the checkpoint" if loaded else "the checkpoint did not load"
        _ACTION_ITEMS.append(
            (
                chosen,
                f"{chosen} ({why})",
                "The chosen class is not one of this checkpoint's: choose another"
                if loaded
                else "The checkpoint could not be loaded",
                len(labels),
            )
        )
    if not _ACTION_ITEMS:
        _ACTION_ITEMS.append(
            ("NONE", "(no checkpoint)", "The checkpoint could not be loaded", 0)
        )
    return _ACTION_ITEMS


# The class is kept by name in ``action_name``: a dynamic enum stores an item's number,
# and the same number is another class after a switch to a checkpoint with other labels.
def _get_action(self) -> int:
    items = _action_items(self, None)
    chosen = self.action_name
    return next((number for ident, *_, number in items if ident == chosen), 0)


def _set_action(self, value: int) -> None:
    items = _action_items(self, None)
    chosen = next((ident for ident, *_, number in items if number == value), "")
    self.action_name = "" if chosen == "NONE" else chosen


def _layout_search(self, context, edit_text):
    try:
        return [name for name in bridge.module().layouts() if edit_text.lower() in name]
    except bridge.TopoformerUnavailable:
        return []


def _is_armature(self, obj):
    return obj.type == "ARMATURE"


_resetting_toggle = False


def _show_update(self, context):
    # The toggle calls the same code as the operators (never raises into the UI).
    from . import operators

    if _resetting_toggle:
        return
    try:
        if self.show_interpenetrations:
            operators.show_interpenetrations(context)
        else:
            operators.clear_interpenetrations(context)
    except Exception as exc:  # noqa: BLE001 - shown in the panel's status line
        self.status = f"Error: {exc}"
        if self.show_interpenetrations:
            # Nothing is shown, and the toggle says so rather than staying ticked.
            set_show_interpenetrations_quietly(self, False)


def set_show_interpenetrations_quietly(props, shown: bool) -> None:
    """Set 'Show interpenetrations' without running its update, to say what is shown:
    the operators and Predict colour or clear the pair themselves, and the toggle must
    then agree with them rather than keep an older state."""
    global _resetting_toggle
    _resetting_toggle = True
    try:
        props.show_interpenetrations = shown
    finally:
        _resetting_toggle = False


def _leader_update(self, context):
    # The toggle is the scene's, the colours are a pair's: a newly chosen leader's toggle
    # says whether its own pair is coloured (never raises into the UI).
    leader = self.leader
    try:
        shown = leader is not None and scene.pair_shows_flag_colors(leader)
    except Exception:  # noqa: BLE001 - a half-built object: nothing shown
        shown = False
    if shown != self.show_interpenetrations:
        set_show_interpenetrations_quietly(self, shown)
    # The class is the scene's, the take a pair's: the chooser follows the newly chosen
    # leader's take to its own class, as an import does, when the checkpoint knows it.
    label = leader.topoformer.action_label if leader is not None else ""
    known = bridge.cached_labels(self.checkpoint) or [] if label else []
    if label != self.action_name and label in known:
        self.action_name = label


class TOPOFORMER_PG_bone_map(bpy.types.PropertyGroup):
    joint: StringProperty(name="Joint", description="Joint of the TopoFormer layout")
    bone: StringProperty(
        name="Bone", description="Bone of this armature that gives the joint"
    )
    use_tail: BoolProperty(
        name="Tail",
        description="Use the bone's tail instead of its head (e.g. a BVH end site)",
        default=False,
    )


class TOPOFORMER_PG_object(bpy.types.PropertyGroup):
    layout: StringProperty(
        name="Layout",
        description="TopoFormer skeleton layout of this armature (expi, chi3d, kinect15)",
        search=_layout_search,
    )
    role: EnumProperty(
        name="Role",
        items=[
            ("NONE", "None", "Not part of an interaction"),
            ("LEADER", "Leader", "The person whose motion drives the prediction"),
            ("FOLLOWER", "Follower", "The reacting person"),
        ],
        description="Whether this armature leads or follows in its interaction",
        default="NONE",
    )
    source: StringProperty(
        name="Source",
        description="File this person was imported from",
        subtype="FILE_PATH",
        options=compat.BLEND_RELATIVE_PATH,
    )
    source_follower: StringProperty(
        name="Follower source",
        description="Second file of a BVH pair (the follower's)",
        subtype="FILE_PATH",
        options=compat.BLEND_RELATIVE_PATH,
    )
    source_format: StringProperty(
        name="Source format",
        description="Reader format of the source ('' = detected; 'synthetic' = built-in sample)",
    )
    source_bvh_unit: FloatProperty(
        name="BVH unit",
        description="Metres per unit the BVH source was read with",
        default=0.01,
        min=0.0,
    )
    source_bvh_up: StringProperty(
        name="BVH up axis",
        description="Up axis the BVH source was read with",
        default="y",
    )
    source_bvh_check_height: BoolProperty(
        name="BVH height check",
        description="Whether the BVH source was read with the height check",
        default=True,
    )
    source_layout: StringProperty(
        name="Imported as layout",
        description="Layout the source was retargeted to at import ('' = its own)",
    )
    source_fps: FloatProperty(
        name="Imported at fps",
        description="Frame rate the source was resampled to at import (0 = its own)",
        default=0.0,
        min=0.0,
    )
    action_label: StringProperty(
        name="Interaction class", description="Label from the source"
    )
    frame_start: IntProperty(
        name="First frame",
        description="Scene frame the imported take's first pose was keyed at",
        default=1,
    )
    partner: PointerProperty(
        name="Partner",
        type=bpy.types.Object,
        poll=_is_armature,
        description="The other person",
    )
    predicted: BoolProperty(
        name="Predicted",
        description="This armature's motion is a TopoFormer prediction",
        default=False,
    )
    mapping: CollectionProperty(
        type=TOPOFORMER_PG_bone_map,
        name="Bone mapping",
        description="The bone giving each layout joint (empty = bones named after them)",
    )
    mapping_index: IntProperty(
        name="Active joint",
        description="The bone mapping row selected in the list",
        default=0,
    )


class TOPOFORMER_PG_scene(bpy.types.PropertyGroup):
    leader: PointerProperty(
        name="Leader",
        type=bpy.types.Object,
        poll=_is_armature,
        description="Armature of the leader (built-in layout, or mapped by bone names)",
        update=_leader_update,
    )
    checkpoint: StringProperty(
        name="Checkpoint",
        description="TopoFormer checkpoint (.safetensors); empty = the shipped default",
        subtype="FILE_PATH",
        options=compat.BLEND_RELATIVE_PATH,
    )
    action: EnumProperty(
        name="Interaction",
        description="Interaction class to predict",
        items=_action_items,
        get=_get_action,
        set=_set_action,
    )
    action_name: StringProperty(
        name="Interaction class",
        description="The chosen interaction class by name (empty = the checkpoint's first)",
    )
    decoding: EnumProperty(
        name="Decoding",
        description="How the model's decoder produces the follower",
        items=(
            (
                "CHECKPOINT",
                "Checkpoint default",
                "The mode the checkpoint was evaluated best with",
            ),
            (
                "AUTOREGRESSIVE",
                "Autoregressive",
                "One frame at a time, each predicted pose feeding the next",
            ),
            ("PARALLEL", "Parallel", "All frames in one pass (fastest)"),
        ),
        default="CHECKPOINT",
    )
    keep_follower_body: BoolProperty(
        name="Keep follower's body",
        description=(
            "Put the prediction on the existing follower's proportions (each bone's median "
            "length over the frame range) instead of the average body the model learnt"
        ),
        default=False,
    )
    keep_model_height: BoolProperty(
        name="Keep model's height",
        description=(
            "Leave the follower at the height the network predicts instead of standing it "
            "on the leader's floor (e.g. a follower lifted off the ground for most of the "
            "shot)"
        ),
        default=False,
    )
    use_scene_range: BoolProperty(
        name="Scene range",
        description="Predict, colour and export over the scene's frame range (off: Start–End below)",
        default=True,
    )
    frame_start: IntProperty(
        name="Start",
        description="First frame to predict, colour and export (with Scene range off)",
        default=1,
        min=0,
    )
    frame_end: IntProperty(
        name="End",
        description="Last frame to predict, colour and export (with Scene range off)",
        default=250,
        min=0,
    )
    show_interpenetrations: BoolProperty(
        name="Show interpenetrations",
        description="Colour limbs red on the frames where the core flags their chain pair",
        default=False,
        update=_show_update,
    )
    status: StringProperty(
        name="Status",
        description="Outcome of the last TopoFormer operation, or why it failed",
        default="",
    )


classes = (TOPOFORMER_PG_bone_map, TOPOFORMER_PG_object, TOPOFORMER_PG_scene)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.topoformer = PointerProperty(
        type=TOPOFORMER_PG_scene,
        name="TopoFormer",
        description="The TopoFormer panel's settings",
    )
    bpy.types.Object.topoformer = PointerProperty(
        type=TOPOFORMER_PG_object,
        name="TopoFormer",
        description="This armature's TopoFormer role, layout, source and bone mapping",
    )


def unregister():
    del bpy.types.Object.topoformer
    del bpy.types.Scene.topoformer
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
