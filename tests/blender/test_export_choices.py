"""What File ▸ Export ▸ TopoFormer writes: where (``//`` paths, the extension), which
frames and which interaction, and that it looks as the scene does."""

import json
import struct

import bpy
import numpy as np
import pytest


def _doc(path) -> dict:
    data = path.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20 : 20 + length])


def _import(path):
    assert bpy.ops.import_scene.topoformer_interaction(filepath=str(path)) == {
        "FINISHED"
    }


def test_a_blend_relative_path_is_written_next_to_the_blend(
    scene, tf, fixture_dir, tmp_path
):
    _import(fixture_dir["interchange"])
    blend_dir = tmp_path / "shot"
    blend_dir.mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(blend_dir / "shot.blend"))
    (blend_dir / "exports").mkdir()
    assert bpy.ops.export_scene.topoformer_gltf(filepath="//exports/take") == {
        "FINISHED"
    }
    # Next to the .blend, with the extension added as Blender's exporters do.
    assert (blend_dir / "exports" / "take.glb").is_file()


@pytest.mark.parametrize("name", ["missing/x.glb", "missing/deeper/x", "missing/"])
def test_a_folder_that_does_not_exist_is_refused_not_created(
    scene, tf, fixture_dir, tmp_path, name
):
    """The export created the folders of a mistyped path (/nonexistent_dir/x.glb) and
    reported success; Blender's own exporters refuse it."""
    _import(fixture_dir["interchange"])
    path = str(tmp_path / "shot") + "/" + name
    (tmp_path / "shot").mkdir()
    with pytest.raises(RuntimeError, match=r"the folder .*missing.* does not exist"):
        bpy.ops.export_scene.topoformer_gltf(filepath=path)
    assert not (tmp_path / "shot" / "missing").exists()
    assert "does not exist" in bpy.context.scene.topoformer.status
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot" / "shot.blend"))
    with pytest.raises(RuntimeError, match="does not exist"):
        bpy.ops.export_scene.topoformer_gltf(filepath="//" + name)
    assert not (tmp_path / "shot" / "missing").exists()


def test_a_blend_relative_path_needs_a_saved_blend(
    scene, tf, fixture_dir, tmp_path, monkeypatch
):
    _import(fixture_dir["interchange"])
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RuntimeError, match="not saved yet"):
        bpy.ops.export_scene.topoformer_gltf(filepath="//take.glb")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("name", ["x.gltf", "x.obj", "x.GLTF"])
def test_a_name_other_than_glb_is_refused(scene, tf, fixture_dir, tmp_path, name):
    _import(fixture_dir["interchange"])
    with pytest.raises(RuntimeError, match=r"the file name must end in \.glb"):
        bpy.ops.export_scene.topoformer_gltf(filepath=str(tmp_path / name))
    assert not (tmp_path / name).exists()
    # The extension in any case: X.GLB is a GLB.
    assert bpy.ops.export_scene.topoformer_gltf(filepath=str(tmp_path / "X.GLB")) == {
        "FINISHED"
    }


def test_an_excluded_collection_is_refused_not_frozen(scene, tf, fixture_dir, tmp_path):
    _import(fixture_dir["interchange"])
    follower = bpy.data.objects["Follower"]
    layer = bpy.context.view_layer.layer_collection.children[
        follower.users_collection[0].name
    ]
    layer.exclude = True
    with pytest.raises(RuntimeError, match="not in the view layer"):
        bpy.ops.export_scene.topoformer_gltf(filepath=str(tmp_path / "x.glb"))
    assert not (tmp_path / "x.glb").exists()


def test_frames_and_interaction_are_the_users_choice(scene, tf, fixture_dir, tmp_path):
    _import(fixture_dir["interchange"])  # Leader / Follower, 30 frames
    _import(fixture_dir["overlap"])  # Leader.001 / Follower.001, the panel's now
    sc = bpy.context.scene
    props = sc.topoformer
    props.use_scene_range = False
    props.frame_start, props.frame_end = 5, 14
    sc.frame_start, sc.frame_end = 1, 30
    panel = tmp_path / "panel.glb"
    assert bpy.ops.export_scene.topoformer_gltf(filepath=str(panel)) == {"FINISHED"}
    extras = _doc(panel)["extras"]["topoformer"]
    assert (extras["frames"], extras["frame_start"]) == (10, 5)
    whole = tmp_path / "scene.glb"
    bpy.ops.export_scene.topoformer_gltf(
        filepath=str(whole), frame_range="SCENE", leader="Leader"
    )
    extras = _doc(whole)["extras"]["topoformer"]
    assert (extras["frames"], extras["frame_start"]) == (30, 1)
    # The first interaction, not the panel's (its people overlap: flags; the other's not).
    first = tf.read(str(fixture_dir["interchange"]))
    assert extras.get("flags") is not None
    assert not any(extras["flags"]) and first["action"] == extras["action"]


@pytest.mark.parametrize("with_flags", [True, False])
@pytest.mark.parametrize("which", ["SCENE", "PANEL"])
def test_one_frame_exports_a_still_pose(
    scene, tf, fixture_dir, tmp_path, with_flags, which
):
    """One frame is a still pose, as the CLI and the module export it: no flags (there is
    no frame transition), whether flags were asked for or not."""
    _import(fixture_dir["interchange"])
    sc = bpy.context.scene
    if which == "SCENE":
        sc.frame_start = sc.frame_end = 7
    else:
        sc.topoformer.use_scene_range = False
        sc.topoformer.frame_start = sc.topoformer.frame_end = 7
    out = tmp_path / "still.glb"
    assert bpy.ops.export_scene.topoformer_gltf(
        filepath=str(out), with_flags=with_flags, frame_range=which
    ) == {"FINISHED"}
    doc = _doc(out)
    extras = doc["extras"]["topoformer"]
    assert (extras["frames"], extras["frame_start"]) == (1, 7)
    assert "flags" not in extras and "extensionsUsed" not in doc
    # The pose is the scene's frame 7 (take frame 6): the root joint node's translation
    # key, back in Z up.
    data = tf.read(str(fixture_dir["interchange"]))
    lay = tf.layout(data["layout"])
    root = lay["joints"][lay["root"]]
    node = next(i for i, n in enumerate(doc["nodes"]) if n.get("name") == root)
    assert doc["skins"][0]["joints"][lay["root"]] == node
    anim = doc["animations"][0]
    channel = next(
        c
        for c in anim["channels"]
        if c["target"].get("node") == node and c["target"]["path"] == "translation"
    )
    acc = doc["accessors"][anim["samplers"][channel["sampler"]]["output"]]
    assert acc["count"] == 1
    x, y, z = _floats(out, doc, acc, 3)
    np.testing.assert_allclose((x, -z, y), data["leader"][6, lay["root"]], atol=1e-5)


def _floats(path, doc, acc, width):
    data = path.read_bytes()
    (jlen,) = struct.unpack_from("<I", data, 12)
    binary = data[20 + jlen + 8 :]
    view = doc["bufferViews"][acc["bufferView"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    return struct.unpack_from(f"<{acc['count'] * width}f", binary, start)


def test_the_glb_looks_as_the_scene_does(scene, tf, fixture_dir, tmp_path):
    from topoformer_blender import scene as tscene

    _import(fixture_dir["interchange"])
    out = tmp_path / "x.glb"
    bpy.ops.export_scene.topoformer_gltf(filepath=str(out))
    doc = _doc(out)
    colors = {
        m["name"]: m["pbrMetallicRoughness"]["baseColorFactor"]
        for m in doc["materials"]
    }
    # The GLB's people are named after the objects (their materials `<name>_<chain>`).
    for obj, person in (
        (bpy.data.objects["Leader"], "Leader"),
        (bpy.data.objects["Follower"], "Follower"),
    ):
        for chain, mat in zip(
            tf.CHAIN_NAMES, tscene.person_materials(obj), strict=True
        ):
            np.testing.assert_allclose(
                colors[f"{person}_{chain}"], tuple(mat["topoformer_color"]), atol=1e-6
            )

    # The GLB's limbs have the scene's radius: the operator's file equals the core's
    # at LIMB_RADIUS and differs from one at another radius.
    def limb_extent(path):
        d = _doc(path)
        # The leader's (the first person's) torso limb, whatever the person's name.
        mesh = next(m for m in d["meshes"] if m["name"].endswith("_torso_limb"))
        acc = d["accessors"][mesh["primitives"][0]["attributes"]["POSITION"]]
        return np.subtract(acc["max"], acc["min"])

    data = tf.read(str(fixture_dir["interchange"]))
    same, thin = tmp_path / "same.glb", tmp_path / "thin.glb"
    tf.export_gltf(str(same), data, limb_radius=tf.LIMB_RADIUS)
    tf.export_gltf(str(thin), data, limb_radius=0.02)
    np.testing.assert_allclose(limb_extent(out), limb_extent(same), atol=1e-4)
    assert np.abs(limb_extent(out) - limb_extent(thin)).max() > 0.01
    limb = next(
        o for o in bpy.data.objects["Leader"].children if "topoformer_chain" in o
    )
    # The scene's own cylinders (axis +Y, the bone's) have that radius too.
    radius = max(np.hypot(v.co.x, v.co.z) for v in limb.data.vertices)
    assert radius == pytest.approx(tf.LIMB_RADIUS, rel=1e-3)
