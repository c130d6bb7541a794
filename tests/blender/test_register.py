"""The add-on registers and unregisters cleanly (in a fresh Blender each time)."""

from conftest import run_python

CODE = r"""
import sys
sys.path.insert(0, "addon")
import bpy
import topoformer_blender as tb

def state():
    return (
        hasattr(bpy.types.Scene, "topoformer"),
        hasattr(bpy.types.Object, "topoformer"),
        hasattr(bpy.types, "TOPOFORMER_PT_main"),
        hasattr(bpy.types, "TOPOFORMER_OT_predict_reaction"),
        hasattr(bpy.types, "IMPORT_SCENE_OT_topoformer_interaction"),
        hasattr(bpy.types, "EXPORT_SCENE_OT_topoformer_gltf"),
    )

before_import = [f.__name__ for f in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()]
assert state() == (False,) * 6, state()
for _ in range(2):
    tb.register()
    assert state() == (True,) * 6, state()
    assert "menu_import" in [f.__name__ for f in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()]
    assert "menu_export" in [f.__name__ for f in bpy.types.TOPBAR_MT_file_export._dyn_ui_initialize()]
    bpy.context.scene.topoformer.use_scene_range = False
    tb.unregister()
    assert state() == (False,) * 6, state()
    assert [f.__name__ for f in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()] == before_import
print("REGISTER-OK")
"""


def test_register_unregister_twice():
    proc = run_python(CODE)
    assert proc.returncode == 0, proc.stderr
    assert "REGISTER-OK" in proc.stdout
    assert "Traceback" not in proc.stderr, proc.stderr
