"""The one place for differences between Blender versions (4.2 LTS, 4.5 LTS, 5.0).

Animation data is the main difference:

* Blender 4.2/4.3: an ``Action`` owns its F-curves directly (``action.fcurves``).
* Blender 4.4/4.5: "layered" actions with *slots*; the F-curves of one slot live in a
  *channel bag* of the action's first keyframe strip.  ``action.fcurves`` still exists as
  a legacy proxy, but we use the slotted API where it exists.
* Blender 5.0: ``Action.fcurves`` is gone; channel bags are the only way.

Everything else in the add-on goes through the functions below and never touches
``action.fcurves``, ``action.slots`` or ``channelbag`` itself.
"""

from __future__ import annotations

import bpy
import numpy as np

VERSION = bpy.app.version

#: Options of a file-path property that may hold a blend-relative ``//`` path. Blender
#: 4.5 added the flag and warns about ``//`` paths in properties without it; 4.2 refuses
#: to register a property with it.
BLEND_RELATIVE_PATH: set[str] = (
    {"PATH_SUPPORTS_BLEND_RELATIVE"} if VERSION >= (4, 5, 0) else set()
)

#: True where actions have slots and channel bags (Blender 4.4 and later).
HAS_SLOTS = hasattr(bpy.types, "ActionSlot") and hasattr(bpy.types, "ActionChannelbag")

_INTERPOLATION = {
    item.identifier: item.value
    for item in bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items
}


def interpolation_value(name: str) -> int:
    """The integer value of a keyframe interpolation mode, for ``foreach_set``."""
    try:
        return _INTERPOLATION[name]
    except KeyError:
        raise ValueError(
            f"unknown keyframe interpolation '{name}' (expected one of {sorted(_INTERPOLATION)})"
        ) from None


class ActionTarget:
    """An action plus (on 4.4+) the slot its curves are keyed for."""

    def __init__(self, action: bpy.types.Action, slot=None):
        self.action = action
        self.slot = slot
        self._channelbag = None

    @property
    def channelbag(self):
        if not HAS_SLOTS:
            return None
        if self._channelbag is None:
            action = self.action
            if len(action.layers) == 0:
                layer = action.layers.new("Layer")
            else:
                layer = action.layers[0]
            if len(layer.strips) == 0:
                strip = layer.strips.new(type="KEYFRAME")
            else:
                strip = layer.strips[0]
            self._channelbag = strip.channelbag(self.slot, ensure=True)
        return self._channelbag

    def fcurves(self):
        """The F-curves of this action (this slot's on 4.4+)."""
        if HAS_SLOTS:
            return self.channelbag.fcurves
        return self.action.fcurves

    def new_fcurve(self, data_path: str, index: int, group: str | None = None):
        if HAS_SLOTS:
            bag = self.channelbag
            fcurve = bag.fcurves.new(data_path, index=index)
            if group:
                grp = bag.groups.get(group) or bag.groups.new(group)
                fcurve.group = grp
            return fcurve
        if group:
            return self.action.fcurves.new(data_path, index=index, action_group=group)
        return self.action.fcurves.new(data_path, index=index)

    def find_fcurve(self, data_path: str, index: int):
        return self.fcurves().find(data_path, index=index)

    def remove_fcurve(self, fcurve) -> None:
        self.fcurves().remove(fcurve)


def new_action(name: str, id_type: str, slot_name: str) -> ActionTarget:
    """A new action with one slot for an ID of ``id_type`` ('OBJECT', 'MATERIAL', 'NODETREE')."""
    action = bpy.data.actions.new(name)
    slot = None
    if HAS_SLOTS:
        slot = action.slots.new(id_type=id_type, name=slot_name)
    elif "id_root" in action.bl_rna.properties:
        # Not hasattr: reading the unset enum prints a WARN (bpy.rna) line on 4.2.
        action.id_root = id_type
    return ActionTarget(action, slot)


def assign_action(id_block, target: ActionTarget) -> None:
    """Assign an action (and its slot) to an ID's animation data."""
    ad = id_block.animation_data or id_block.animation_data_create()
    ad.action = target.action
    if HAS_SLOTS and target.slot is not None:
        ad.action_slot = target.slot


def assigned_action(id_block) -> ActionTarget | None:
    """The action currently assigned to an ID, or None."""
    ad = id_block.animation_data
    if ad is None or ad.action is None:
        return None
    slot = getattr(ad, "action_slot", None) if HAS_SLOTS else None
    return ActionTarget(ad.action, slot)


def set_keyframes(
    fcurve, frames: np.ndarray, values: np.ndarray, interpolation: str
) -> None:
    """Replace an F-curve's keys by ``(frames[i], values[i])`` in bulk.

    Uses ``keyframe_points.add`` and ``foreach_set``; no per-key Python loop.
    """
    frames = np.asarray(frames, dtype=np.float32)
    values = np.asarray(values, dtype=np.float32)
    if frames.shape != values.shape or frames.ndim != 1:
        raise ValueError(
            f"frames {frames.shape} and values {values.shape} must be equal 1-D shapes"
        )
    points = fcurve.keyframe_points
    if len(points):
        points.clear()
    n = frames.shape[0]
    points.add(n)
    co = np.empty((n, 2), dtype=np.float32)
    co[:, 0] = frames
    co[:, 1] = values
    points.foreach_set("co", co.ravel())
    # Handles on the key itself: harmless for LINEAR/CONSTANT and avoids stale zero handles.
    points.foreach_set("handle_left", co.ravel())
    points.foreach_set("handle_right", co.ravel())
    points.foreach_set(
        "interpolation", np.full(n, interpolation_value(interpolation), np.int32)
    )
    fcurve.update()


def action_fcurves(action: bpy.types.Action) -> list:
    """Every F-curve of an action, whatever slot or layer it is in (4.4+: all channel
    bags of all keyframe strips; 4.2: ``action.fcurves``)."""
    if not HAS_SLOTS:
        return list(action.fcurves)
    return [
        fcurve
        for layer in action.layers
        for strip in layer.strips
        for bag in getattr(strip, "channelbags", ())
        for fcurve in bag.fcurves
    ]


def fcurve_values(fcurve) -> tuple[np.ndarray, np.ndarray]:
    """Frames and values of an F-curve's keys (bulk ``foreach_get``)."""
    n = len(fcurve.keyframe_points)
    co = np.empty(n * 2, dtype=np.float32)
    fcurve.keyframe_points.foreach_get("co", co)
    co = co.reshape(n, 2)
    return co[:, 0].copy(), co[:, 1].copy()


def keyframe_interpolations(fcurve) -> np.ndarray:
    n = len(fcurve.keyframe_points)
    out = np.empty(n, dtype=np.int32)
    fcurve.keyframe_points.foreach_get("interpolation", out)
    return out


def principled_base_color_input(material: bpy.types.Material):
    """The 'Base Color' socket of a material's Principled BSDF (None if it has none)."""
    if material.node_tree is None:
        return None
    for node in material.node_tree.nodes:
        if node.type == "BSDF_PRINCIPLED":
            return node.inputs.get("Base Color") or node.inputs[0]
    return None


def use_material_nodes(material: bpy.types.Material) -> None:
    """Make sure a material has a node tree (5.0 always has one; ``use_nodes`` is deprecated)."""
    if material.node_tree is None or VERSION < (5, 0, 0):
        material.use_nodes = True


def cycles_cpu(scene: bpy.types.Scene, samples: int) -> None:
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    if hasattr(scene.cycles, "use_denoising"):
        scene.cycles.use_denoising = False


#: OpenGL renderers that draw on the CPU (Mesa's), as ``gpu.platform.renderer_get``
#: names them.
SOFTWARE_GL = ("llvmpipe", "softpipe", "swrast", "software rasterizer")


def software_gl_renderer() -> str | None:
    """The OpenGL renderer's name when it is a software one (no GPU), else None — also
    when the GPU module is not up yet (background mode before the first draw)."""
    try:
        import gpu

        name = gpu.platform.renderer_get()
    except (ImportError, SystemError, AttributeError):
        return None
    return name if any(s in name.lower() for s in SOFTWARE_GL) else None


def ffmpeg_mp4(scene: bpy.types.Scene) -> bool:
    """Configure MP4/H.264 output. Returns False if this build has no FFmpeg writer."""
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):
        # Blender 5.0 moved movie output behind ``media_type``.
        settings.media_type = "VIDEO"
    try:
        settings.file_format = "FFMPEG"
    except TypeError:
        return False
    scene.render.ffmpeg.format = "MPEG4"
    scene.render.ffmpeg.codec = "H264"
    return True


def png_output(scene: bpy.types.Scene) -> None:
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = "IMAGE"
    settings.file_format = "PNG"
    settings.color_mode = "RGBA"


def sequencer_strips(editor):
    """The top-level strips of a sequence editor (``strips`` in 4.4+, ``sequences`` before)."""
    if hasattr(editor, "strips"):
        return editor.strips
    return editor.sequences
