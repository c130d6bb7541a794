"""File ▸ Import ▸ Two-person interaction: every format, keys reproduce the joints to 1 mm."""

import bpy
import numpy as np
import pytest
from conftest import world_heads

TOL = 1e-3  # metres


def _import(path, **kwargs):
    return bpy.ops.import_scene.topoformer_interaction(filepath=str(path), **kwargs)


def _check_people(tf, data, leader, follower, sample=5):
    layout = tf.layout(str(data["layout"]))
    names = list(layout["joints"])
    frames_total = np.asarray(data["leader"]).shape[0]
    pick = np.unique(np.linspace(0, frames_total - 1, sample).round().astype(int))
    start = bpy.context.scene.frame_start
    for obj, key in ((leader, "leader"), (follower, "follower")):
        got = world_heads(obj, names, start + pick)
        want = np.asarray(data[key], dtype=np.float64)[pick]
        err = np.linalg.norm(got - want, axis=-1).max()
        assert err < TOL, f"{obj.name}: max joint error {err * 1000:.3f} mm"


@pytest.mark.parametrize("fmt", ["expi", "chi3d", "sbu", "interchange"])
def test_import_format(scene, tf, fixture_dir, fmt):
    path = fixture_dir[fmt]
    assert _import(path) == {"FINISHED"}
    data = tf.read(str(path))
    leader, follower = bpy.data.objects["Leader"], bpy.data.objects["Follower"]
    assert leader.type == follower.type == "ARMATURE"
    frames = np.asarray(data["leader"]).shape[0]
    sc = bpy.context.scene
    assert (sc.frame_start, sc.frame_end) == (1, frames)
    assert abs(sc.render.fps / sc.render.fps_base - float(data["fps"])) < 1e-4
    layout = tf.layout(str(data["layout"]))
    assert len(leader.data.bones) == len(layout["joints"])
    # One limb object per bone segment, one material per chain and person.
    for obj in (leader, follower):
        limbs = [c for c in obj.children if c.type == "MESH"]
        assert len(limbs) == len(layout["bones"])
        mats = {s.material.name for c in limbs for s in c.material_slots}
        assert len(mats) == 6
        # Each limb in the material of the chain the core names for its bone.
        chain_of = {
            f"{layout['joints'][p]}-{layout['joints'][c]}": k
            for (p, c), k in zip(layout["bones"], layout["limb_chains"], strict=True)
        }
        for limb in limbs:
            want = chain_of[limb.name.split(".", 1)[1]]
            assert limb["topoformer_chain"] == want, limb.name
            assert limb.material_slots[0].material["topoformer_chain"] == want, (
                limb.name
            )
    _check_people(tf, data, leader, follower)


def test_import_explicit_format(scene, tf, fixture_dir):
    assert _import(fixture_dir["expi"], format="expi") == {"FINISHED"}
    with pytest.raises(RuntimeError, match="TopoFormer import failed"):
        _import(fixture_dir["expi"], format="chi3d")


def test_import_bvh_pair(scene, tf, fixture_dir):
    a, b = fixture_dir["bvh_leader"], fixture_dir["bvh_follower"]
    assert _import(a, follower_filepath=str(b)) == {"FINISHED"}
    data = tf.read_bvh_pair(str(a), str(b))
    _check_people(tf, data, bpy.data.objects["Leader"], bpy.data.objects["Follower"])


def test_import_bvh_pair_by_selecting_two_files(scene, tf, fixture_dir, tmp_path):
    a, b = fixture_dir["bvh_leader"], fixture_dir["bvh_follower"]
    # Files named for their roles (as `topoformer export-bvh` names them) take them,
    # though follower.bvh comes first in name order and in the selection.
    files = [{"name": b.name}, {"name": a.name}]
    res = bpy.ops.import_scene.topoformer_interaction(
        filepath=str(b), directory=str(a.parent), files=files
    )
    assert res == {"FINISHED"}
    data = tf.read_bvh_pair(str(a), str(b))
    _check_people(tf, data, bpy.data.objects["Leader"], bpy.data.objects["Follower"])
    status = bpy.context.scene.topoformer.status
    assert "leader.bvh as the leader and follower.bvh as the follower" in status
    # Other names: name order, the first the leader.
    first, second = tmp_path / "take_1.bvh", tmp_path / "take_2.bvh"
    first.write_bytes(b.read_bytes())
    second.write_bytes(a.read_bytes())
    files = [{"name": second.name}, {"name": first.name}]
    res = bpy.ops.import_scene.topoformer_interaction(
        filepath=str(second), directory=str(tmp_path), files=files
    )
    assert res == {"FINISHED"}
    leader = bpy.context.scene.topoformer.leader
    data = tf.read_bvh_pair(str(first), str(second))
    _check_people(tf, data, leader, leader.topoformer.partner)
    assert "take_1.bvh as the leader" in bpy.context.scene.topoformer.status
    # Three files are no pair, whatever their names: refused, none dropped.
    third = tmp_path / "follower_3.bvh"
    third.write_bytes(b.read_bytes())
    files = [{"name": n} for n in (first.name, second.name, third.name)]
    with pytest.raises(RuntimeError, match=r"two BVH files \(got 3\)"):
        bpy.ops.import_scene.topoformer_interaction(
            filepath=str(first), directory=str(tmp_path), files=files
        )


def test_import_sets_roles_and_partner(scene, fixture_dir):
    _import(fixture_dir["sbu"])
    leader, follower = bpy.data.objects["Leader"], bpy.data.objects["Follower"]
    assert leader.topoformer.role == "LEADER" and follower.topoformer.role == "FOLLOWER"
    assert (
        leader.topoformer.partner == follower and follower.topoformer.partner == leader
    )
    assert leader.topoformer.layout == "kinect15"
    assert leader.topoformer.action_label == "05-shaking-hands"
    assert bpy.context.scene.topoformer.leader == leader


def test_keys_are_linear_and_bulk(scene, fixture_dir):
    from topoformer_blender import compat

    _import(fixture_dir["interchange"])
    leader = bpy.data.objects["Leader"]
    target = compat.assigned_action(leader)
    curves = list(target.fcurves())
    assert len(curves) == 7 * len(leader.data.bones)
    linear = compat.interpolation_value("LINEAR")
    for fc in curves:
        assert (compat.keyframe_interpolations(fc) == linear).all()


@pytest.mark.parametrize("bad", ["garbage.tsv", "missing.json", "empty.txt"])
def test_bad_file_gives_a_report_not_a_traceback(scene, tmp_path, bad):
    path = tmp_path / bad
    if bad == "garbage.tsv":
        path.write_text("header\n1,2,3\n", encoding="utf-8")
    elif bad == "empty.txt":
        path.write_text("", encoding="utf-8")
    before = set(bpy.data.objects.keys())
    with pytest.raises(RuntimeError) as err:
        _import(path)
    msg = str(err.value)
    assert "TopoFormer import failed" in msg
    assert "Traceback" not in msg
    assert bad in msg  # the message names the file
    assert set(bpy.data.objects.keys()) == before


def test_leader_imported_with_blenders_bvh_importer_is_mapped(scene, tf, fixture_dir):
    """Blender's own BVH importer + the editable mapping table give the core's joints."""
    import blender_fixtures as fixtures
    from topoformer_blender import scene as tscene

    a, b = fixture_dir["bvh_leader"], fixture_dir["bvh_follower"]
    bpy.ops.import_anim.bvh(filepath=str(a), global_scale=0.01, update_scene_fps=True)
    arm = bpy.context.view_layer.objects.active
    assert arm.type == "ARMATURE"
    arm.topoformer.layout = "kinect15"
    with pytest.raises(ValueError, match="bone mapping|no bones named"):
        tscene.joint_sources(arm)
    bpy.context.scene.topoformer.leader = arm
    bpy.ops.topoformer.mapping_autofill()
    rows = {item.joint: item for item in arm.topoformer.mapping}
    assert set(rows) == set(tf.layout("kinect15")["joints"])
    for joint, bone in fixtures.BVH_MAPPING.items():  # the user edits the table
        rows[joint].bone = bone
    want = np.asarray(tf.read_bvh_pair(str(a), str(b))["leader"])
    frames = np.arange(want.shape[0])
    # Blender's importer keys BVH frame i at scene frame i + 1.
    (got,) = tscene.sample_joints(bpy.context, [arm], frames + 1)
    err = np.linalg.norm(got - want, axis=-1).max()
    assert err < TOL, f"max joint error {err * 1000:.3f} mm"


def test_autofill_maps_a_mixamo_rig_as_the_core_reads_its_bvh(scene, tf, fixture_dir):
    """Auto-fill uses the core's BVH name table: a `mixamorig:` namespace is dropped and
    every joint is mapped to the bone the core's reader would take."""
    import blender_fixtures as fixtures
    from topoformer_blender import scene as tscene

    a, b = fixture_dir["bvh_leader"], fixture_dir["bvh_follower"]
    bpy.ops.import_anim.bvh(filepath=str(a), global_scale=0.01, update_scene_fps=True)
    arm = bpy.context.view_layer.objects.active
    for bone in arm.data.bones:
        bone.name = f"mixamorig:{bone.name}"
    arm.topoformer.layout = "kinect15"
    bpy.context.scene.topoformer.leader = arm
    assert bpy.ops.topoformer.mapping_autofill() == {"FINISHED"}
    rows = {item.joint: item.bone for item in arm.topoformer.mapping}
    assert rows == {j: f"mixamorig:{b}" for j, b in fixtures.BVH_MAPPING.items()}
    want = np.asarray(tf.read_bvh_pair(str(a), str(b))["leader"])
    (got,) = tscene.sample_joints(bpy.context, [arm], np.arange(want.shape[0]) + 1)
    assert np.linalg.norm(got - want, axis=-1).max() < TOL


def _blender_exported_bvh(src, out):
    """``src`` through Blender's own BVH importer and exporter: a Z-up file in metres."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=str(src), global_scale=0.01, update_scene_fps=True)
    arm = bpy.context.view_layer.objects.active
    first, last = (round(f) for f in arm.animation_data.action.frame_range)
    bpy.ops.export_anim.bvh(filepath=str(out), frame_start=first, frame_end=last)
    return out


def test_a_bvh_pair_from_blenders_exporter_reads_with_its_unit_and_axis(
    scene, tf, checkpoint, fixture_dir, tmp_path
):
    a = _blender_exported_bvh(fixture_dir["bvh_leader"], tmp_path / "a.bvh")
    b = _blender_exported_bvh(fixture_dir["bvh_follower"], tmp_path / "b.bvh")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    # Read as most BVH files are (Y up, centimetres) the people are millimetres tall: a
    # report saying which reading fits and where to set it.
    with pytest.raises(RuntimeError, match="Z up in metres") as err:
        bpy.ops.import_scene.topoformer_interaction(
            filepath=str(a), follower_filepath=str(b)
        )
    # The dialog's settings, not the CLI's flags or the module's keywords.
    report = str(err.value)
    assert (
        "in this dialog: set BVH up axis to Z up and BVH unit to Metres, or untick "
        "Check height" in report
    ), report
    assert "--bvh" not in report and "unit_to_metres" not in report, report
    assert not bpy.data.objects
    assert bpy.ops.import_scene.topoformer_interaction(
        filepath=str(a), follower_filepath=str(b), bvh_unit="1.0", bvh_up="z"
    ) == {"FINISHED"}
    want = np.asarray(
        tf.read_bvh_pair(
            str(fixture_dir["bvh_leader"]), str(fixture_dir["bvh_follower"])
        )["leader"]
    )
    names = list(tf.layout("kinect15")["joints"])
    got = world_heads(bpy.data.objects["Leader"], names, [1, want.shape[0]])
    err = np.linalg.norm(got - want[[0, -1]], axis=-1).max()
    assert err < 1e-3, f"{err * 1000:.2f} mm"
    # The ground truth is re-read the same way: AIF, not the ground-truth-free figure.
    label = str(tf.Model(checkpoint).labels[0])
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, action=label) == {
        "FINISHED"
    }
    assert "; AIF " in bpy.context.scene.topoformer.status


def _two_skeleton_bvh(a, b, out):
    """One BVH holding both people of the one-person files ``a`` and ``b`` (two ROOTs)."""
    (ha, ma), (hb, mb) = (p.read_text().split("MOTION\n") for p in (a, b))
    la, lb = ma.strip().splitlines(), mb.strip().splitlines()
    assert la[:2] == lb[:2], "the two files must be one capture"
    rows = [f"{x} {y}" for x, y in zip(la[2:], lb[2:], strict=True)]
    body = hb.split("HIERARCHY\n", 1)[1]
    out.write_text(ha + body + "MOTION\n" + "\n".join(la[:2] + rows) + "\n")
    return out


def test_a_bvh_without_the_extension_is_read_with_the_dialogs_settings(
    scene, tf, fixture_dir, tmp_path
):
    """The core detects BVH by its contents, whatever the name: the dialog's unit and
    axis apply to it (they did not, when the add-on went by the extension)."""
    a = _blender_exported_bvh(fixture_dir["bvh_leader"], tmp_path / "a.bvh")
    b = _blender_exported_bvh(fixture_dir["bvh_follower"], tmp_path / "b.bvh")
    take = _two_skeleton_bvh(a, b, tmp_path / "take.mocap")
    want = tf.read(str(take), up="z", unit_to_metres=1.0)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert bpy.ops.import_scene.topoformer_interaction(
        filepath=str(take), bvh_unit="1.0", bvh_up="z"
    ) == {"FINISHED"}
    names = list(tf.layout("kinect15")["joints"])
    got = world_heads(bpy.data.objects["Leader"], names, [1])
    assert np.linalg.norm(got[0] - want["leader"][0], axis=-1).max() < 1e-3


def test_import_warns_when_an_sbu_leader_is_guessed(scene, tmp_path, capfd):
    """An SBU take copied out of its dataset folder gets a guessed leader: the import
    report is a warning that says so (the core's reading note)."""
    from blender_fixtures import write_sbu

    take = write_sbu(tmp_path / "s01s02" / "05" / "001" / "skeleton_pos.txt")
    assert _import(take) == {"FINISHED"}
    out = capfd.readouterr().out
    assert "Warning: Imported skeleton_pos.txt" in out, out
    assert "no annotations.csv at" in out and "travels farther" in out, out
