"""GLB exported from the scene validates (Khronos validator) and re-imports into Blender."""

import shutil
import subprocess

import bpy
import numpy as np
import pytest
from conftest import ROOT


def _validator():
    script = ROOT / "scripts" / "validate_gltf.mjs"
    node = shutil.which("node")
    if node is None or not script.is_file():
        pytest.skip("node or scripts/validate_gltf.mjs missing (CI installs them)")
    if not (ROOT / "scripts" / "node_modules" / "gltf-validator").is_dir():
        pytest.skip("gltf-validator not installed: npm install --prefix scripts")
    return [node, str(script)]


def test_export_validates_and_reimports(scene, tf, fixture_dir, tmp_path):
    cmd = _validator()
    assert bpy.ops.import_scene.topoformer_interaction(
        filepath=str(fixture_dir["overlap"])
    ) == {"FINISHED"}
    out = tmp_path / "scene.glb"
    assert bpy.ops.export_scene.topoformer_gltf(filepath=str(out)) == {"FINISHED"}
    assert out.stat().st_size > 1000
    proc = subprocess.run([*cmd, str(out)], check=False, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 errors, 0 warnings" in proc.stdout
    # Re-import with Blender's own glTF importer into an empty scene.
    joints = len(tf.layout("kinect15")["joints"])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=str(out))
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    assert len(arms) == 2, [o.name for o in bpy.data.objects]
    for arm in arms:
        assert len(arm.data.bones) == joints
        # Blender 4.4+ puts one glTF animation in one action with a slot per object.
        assert arm.animation_data is not None and arm.animation_data.action is not None


def test_export_positions_match_scene(scene, tf, fixture_dir, tmp_path):
    """The glTF importer's armatures reproduce the imported joints to 1 mm."""
    path = fixture_dir["interchange"]
    bpy.ops.import_scene.topoformer_interaction(filepath=str(path))
    out = tmp_path / "scene.glb"
    assert bpy.ops.export_scene.topoformer_gltf(
        filepath=str(out), with_flags=False
    ) == {"FINISHED"}
    data = tf.read(str(path))
    names = list(tf.layout("kinect15")["joints"])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    # The glTF importer converts seconds to frames at the scene's rate: use the data's.
    sc.render.fps, sc.render.fps_base = int(data["fps"]), 1.0
    bpy.ops.import_scene.gltf(filepath=str(out))
    arms = {o.name.lower(): o for o in bpy.data.objects if o.type == "ARMATURE"}
    assert set(arms) >= {"leader", "follower"}, list(arms)
    frames_total = np.asarray(data["leader"]).shape[0]
    for key in ("leader", "follower"):
        arm = arms[key]
        first = round(arm.animation_data.action.frame_range[0])
        want = np.asarray(data[key])
        for t in (0, frames_total // 2, frames_total - 1):
            sc.frame_set(first + t)
            got = np.array([arm.matrix_world @ arm.pose.bones[n].head for n in names])
            err = np.linalg.norm(got - want[t], axis=-1).max()
            assert err < 1e-3, f"{key} frame {t}: {err * 1000:.2f} mm"


def test_export_without_follower_is_a_report(scene, tf, fixture_dir, tmp_path):
    bpy.ops.import_scene.topoformer_interaction(filepath=str(fixture_dir["sbu"]))
    bpy.data.objects["Leader"].topoformer.partner = None
    with pytest.raises(RuntimeError, match="has no follower"):
        bpy.ops.export_scene.topoformer_gltf(filepath=str(tmp_path / "x.glb"))
    assert not (tmp_path / "x.glb").exists()


def _glb_extras(path):
    import json
    import struct

    data = path.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20 : 20 + length])["extras"]["topoformer"]


def test_the_glb_names_its_take_without_a_path_of_this_machine(
    scene, tf, fixture_dir, tmp_path
):
    """A dataset file by its dataset id (every SBU file is skeleton_pos.txt), any other by
    its file name; never the folders above it."""
    for fixture, want in [
        ("sbu", "sbu/s01s02/05/001"),
        ("overlap", fixture_dir["overlap"].name),
    ]:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        assert bpy.ops.import_scene.topoformer_interaction(
            filepath=str(fixture_dir[fixture])
        ) == {"FINISHED"}
        out = tmp_path / f"{fixture}.glb"
        assert bpy.ops.export_scene.topoformer_gltf(filepath=str(out)) == {"FINISHED"}
        source = _glb_extras(out)["source"]
        assert source == want
        assert (
            str(tmp_path) not in source
            and str(fixture_dir[fixture].parent) not in source
        )


def _glb_json(path):
    import json
    import struct

    data = path.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20 : 20 + length])


def test_the_glb_names_the_people_after_their_objects(scene, tf, fixture_dir, tmp_path):
    """The export names each person's root node, skin, materials and meshes after its
    Blender object, and the file still validates."""
    cmd = _validator()
    assert bpy.ops.import_scene.topoformer_interaction(
        filepath=str(fixture_dir["overlap"])
    ) == {"FINISHED"}
    bpy.data.objects["Leader"].name = "Alice"
    bpy.data.objects["Follower"].name = "Bob's rig.001"
    out = tmp_path / "named.glb"
    assert bpy.ops.export_scene.topoformer_gltf(filepath=str(out)) == {"FINISHED"}
    proc = subprocess.run([*cmd, str(out)], check=False, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 errors, 0 warnings" in proc.stdout
    doc = _glb_json(out)
    people = ["Alice", "Bob's rig.001"]
    roots = [doc["nodes"][i]["name"] for i in doc["scenes"][0]["nodes"]]
    assert roots == people
    assert [s["name"] for s in doc["skins"]] == [f"{p}_skin" for p in people]
    meshes = {m["name"] for m in doc["meshes"]}
    assert {f"{p}_{c}_limb" for p in people for c in tf.CHAIN_NAMES} <= meshes
    assert doc["extras"]["topoformer"]["names"] == people
    # Blender's glTF importer gives the armatures back under those names.
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=str(out))
    arms = sorted(o.name for o in bpy.data.objects if o.type == "ARMATURE")
    assert arms == sorted(people), arms
