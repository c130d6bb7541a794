"""compat.py: actions, slots/channel bags, bulk keyframes on this Blender version."""

import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
from topoformer_blender import compat


def test_bulk_keys_and_interpolation():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = bpy.data.objects.new("E", None)
    bpy.context.scene.collection.objects.link(obj)
    target = compat.new_action("A", "OBJECT", "E")
    fc = target.new_fcurve("location", 2, "grp")
    frames = np.arange(1, 1001, dtype=np.float32)
    values = np.sin(frames / 10.0).astype(np.float32)
    compat.set_keyframes(fc, frames, values, "LINEAR")
    compat.assign_action(obj, target)
    got_f, got_v = compat.fcurve_values(fc)
    np.testing.assert_array_equal(got_f, frames)
    np.testing.assert_allclose(got_v, values, atol=1e-7)
    linear = compat.interpolation_value("LINEAR")
    assert (compat.keyframe_interpolations(fc) == linear).all()
    for f in (1, 500, 1000):
        bpy.context.scene.frame_set(f)
        assert abs(obj.location.z - values[f - 1]) < 1e-6
    # Halfway between keys, LINEAR interpolates.
    bpy.context.scene.frame_set(10, subframe=0.5)
    assert abs(obj.location.z - 0.5 * (values[9] + values[10])) < 1e-5
    assert compat.assigned_action(obj).action == target.action
    assert target.find_fcurve("location", 2) == fc
    # Replacing keys clears the old ones.
    compat.set_keyframes(fc, frames[:3], values[:3], "CONSTANT")
    assert len(fc.keyframe_points) == 3
    assert (
        compat.keyframe_interpolations(fc) == compat.interpolation_value("CONSTANT")
    ).all()


def test_unknown_interpolation_is_an_error():
    import pytest

    with pytest.raises(ValueError, match="unknown keyframe interpolation"):
        compat.interpolation_value("WIGGLY")


def test_software_gl_renderer_names_only_a_cpu_rasteriser(monkeypatch):
    import gpu

    for name, want in [
        ("llvmpipe (LLVM 15.0.6, 256 bits)", "llvmpipe (LLVM 15.0.6, 256 bits)"),
        ("NVIDIA GeForce RTX 4070/PCIe/SSE2", None),
        ("AMD Radeon Pro", None),
    ]:
        monkeypatch.setattr(gpu.platform, "renderer_get", lambda name=name: name)
        assert compat.software_gl_renderer() == want

    def not_up_yet():
        raise SystemError(
            "GPU functions for drawing are not available in background mode"
        )

    monkeypatch.setattr(gpu.platform, "renderer_get", not_up_yet)
    assert compat.software_gl_renderer() is None


class _ReadRecordingAction:
    """An action whose attribute reads are recorded (writes pass through)."""

    def __init__(self, action):
        object.__setattr__(self, "_action", action)
        object.__setattr__(self, "read", [])

    def __getattr__(self, name):
        self.read.append(name)
        return getattr(self._action, name)

    def __setattr__(self, name, value):
        setattr(self._action, name, value)


def test_an_unslotted_action_gets_its_id_root_without_reading_it(monkeypatch):
    """On 4.2 (no slots) `hasattr(action, "id_root")` read the unset enum, and Blender
    printed a WARN (bpy.rna) line for every action the add-on created."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    made = []
    new = bpy.data.actions.new

    class Actions:
        @staticmethod
        def new(name):
            made.append(_ReadRecordingAction(new(name)))
            return made[-1]

    class Data:
        actions = Actions()

    monkeypatch.setattr(compat, "HAS_SLOTS", False)
    monkeypatch.setattr(compat.bpy, "data", Data())
    try:
        compat.new_action("A", "OBJECT", "E")
    except AttributeError:
        # 5.0 has no id_root at all: a write is then an error, but it is never read.
        pass
    assert made and "id_root" not in made[0].read


def test_creating_an_action_prints_no_warning():
    """Run on 4.2 (tests/blender/run_versions.py): the WARN line itself."""
    code = (
        "import sys; sys.path.insert(0, 'addon'); import bpy\n"
        "from topoformer_blender import compat\n"
        "target = compat.new_action('A', 'OBJECT', 'E')\n"
        "if 'id_root' in target.action.bl_rna.properties:\n"
        "    assert target.action.id_root == 'OBJECT', target.action.id_root\n"
        "print('made', target.action.name)\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
        cwd=str(Path(__file__).resolve().parents[2]),
    )
    assert res.returncode == 0, res.stderr
    assert "made A" in res.stdout
    assert "WARN" not in res.stdout + res.stderr, res.stdout + res.stderr
