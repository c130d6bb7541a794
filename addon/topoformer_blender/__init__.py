"""TopoFormer for Blender: predict a follower's reaction to a leader's motion, colour
interpenetrating limbs, import two-person datasets and export glTF.

All numbers come from the ``topoformer`` Python module (the Rust core); this add-on only
moves arrays between it and Blender.
"""

# Used only when installed as a legacy add-on; extensions read blender_manifest.toml.
bl_info = {
    "name": "TopoFormer",
    "author": "TopoFormer for Blender contributors",
    "version": (0, 1, 0),
    "blender": (4, 2, 0),
    "location": "View3D ▸ Sidebar ▸ TopoFormer; File ▸ Import/Export",
    "description": "Reactive motion prediction and interpenetration flags for two people",
    "category": "Animation",
}

from . import io_export, io_import, operators, panels, properties

_modules = (properties, operators, io_import, io_export, panels)


def register():
    for mod in _modules:
        mod.register()


def unregister():
    for mod in reversed(_modules):
        mod.unregister()
