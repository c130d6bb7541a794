"""What an animator's scene throws at the add-on: Edit Mode, hidden or hand-made rigs,
one-frame ranges, a source file gone bad, shot settings, undo. Every failure is a report
that leaves the scene as it was; every success does what it says."""

import warnings

import bpy
import numpy as np
import pytest
from conftest import world_heads
from topoformer_blender import compat
from topoformer_blender import scene as tscene


def _label(tf, checkpoint):
    return next(iter(tf.Model(checkpoint).labels))


def _import(fixture_dir, key="sbu", **kwargs):
    assert bpy.ops.import_scene.topoformer_interaction(
        filepath=str(fixture_dir[key]), **kwargs
    ) == {"FINISHED"}
    return bpy.data.objects["Leader"], bpy.data.objects["Follower"]


def _follower_state(obj):
    return (
        obj.animation_data.action.name,
        obj.data.name,
        len(obj.data.bones),
        obj.topoformer.predicted,
        sorted(a.name for a in bpy.data.actions),
        sorted(a.name for a in bpy.data.armatures),
    )


def _predict(checkpoint, tf, **kwargs):
    return bpy.ops.topoformer.predict_reaction(
        checkpoint=checkpoint, action=_label(tf, checkpoint), **kwargs
    )


def _set_active(obj):
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)


def test_leader_in_edit_mode_is_predicted_from_its_animation(
    scene, tf, checkpoint, fixture_dir
):
    """In Edit Mode an armature's evaluated pose is its rest pose: sampling it there gave
    a prediction from the wrong motion that still reported success."""
    leader, _ = _import(fixture_dir)
    data = tf.read(str(fixture_dir["sbu"]))
    _set_active(leader)
    bpy.ops.object.mode_set(mode="EDIT")
    assert _predict(checkpoint, tf) == {"FINISHED"}
    assert leader.mode == "OBJECT"
    want = np.asarray(
        tf.Model(checkpoint).predict(
            np.asarray(data["leader"], np.float32), _label(tf, checkpoint)
        )
    )
    follower = leader.topoformer.partner
    names = list(tf.layout("kinect15")["joints"])
    pick = np.array([0, want.shape[0] // 2, want.shape[0] - 1])
    got = world_heads(follower, names, bpy.context.scene.frame_start + pick)
    assert np.linalg.norm(got - want[pick], axis=-1).max() < 1e-3


def test_follower_in_edit_mode_keeps_its_original_armature_data(
    scene, tf, checkpoint, fixture_dir
):
    _, follower = _import(fixture_dir)
    original = follower.data
    heads = [tuple(b.head_local) for b in original.bones]
    _set_active(follower)
    bpy.ops.object.mode_set(mode="EDIT")
    assert _predict(checkpoint, tf) == {"FINISHED"}
    assert follower.data != original and original.use_fake_user
    assert [tuple(b.head_local) for b in original.bones] == heads


def test_an_animators_own_follower_rig_is_left_unchanged(
    scene, tf, checkpoint, fixture_dir
):
    """A partner that is not an add-on armature (here: the imported follower given a bone
    mapping, as a character rig would have) is not rebuilt: the prediction gets a new
    armature, and the report says so."""
    leader, rig = _import(fixture_dir)
    for role in ("NONE", "FOLLOWER"):
        rig.topoformer.role = role
        rig.topoformer.mapping.clear()
        for joint in tf.layout("kinect15")["joints"]:
            item = rig.topoformer.mapping.add()
            item.joint, item.bone = joint, joint
        leader.topoformer.partner = rig
        before = _follower_state(rig)
        res = _predict(checkpoint, tf, body="FOLLOWER")
        assert res == {"FINISHED"}
        status = bpy.context.scene.topoformer.status
        assert f"'{rig.name}' is not an armature built by TopoFormer" in status
        assert _follower_state(rig)[:4] == before[:4], role
        new = leader.topoformer.partner
        assert new != rig and tscene.is_built_person(new) and new.topoformer.predicted
        # The rig's body was kept: the new follower has its bone lengths.
        frames = range(bpy.context.scene.frame_start, bpy.context.scene.frame_end + 1)
        rig_motion, new_motion = tscene.sample_joints(bpy.context, [rig, new], frames)
        np.testing.assert_allclose(
            tf.bone_lengths("kinect15", new_motion),
            tf.bone_lengths("kinect15", rig_motion),
            atol=2e-3,
        )
        for child in list(new.children):
            bpy.data.objects.remove(child)
        bpy.data.objects.remove(new)


def test_a_one_frame_range_is_refused_before_anything_changes(
    scene, tf, checkpoint, fixture_dir
):
    _, follower = _import(fixture_dir)
    before = _follower_state(follower)
    with pytest.raises(RuntimeError, match="has one frame: choose at least two"):
        _predict(checkpoint, tf, frame_start=5, frame_end=5)
    assert _follower_state(follower) == before


def test_a_hidden_follower_is_rebuilt_and_stays_hidden(
    scene, tf, checkpoint, fixture_dir
):
    """Blender edits the bones only of a visible object: a follower hidden with H, in
    viewports or under a hidden collection is shown for the rebuild and hidden again, as
    the animator left it."""
    _, follower = _import(fixture_dir)
    layer = bpy.context.view_layer.layer_collection.children[
        follower.users_collection[0].name
    ]
    hides = {
        "H": (lambda: follower.hide_set(True), lambda: follower.hide_get()),
        "viewport": (
            lambda: setattr(follower, "hide_viewport", True),
            lambda: follower.hide_viewport,
        ),
        "collection (eye)": (
            lambda: setattr(layer, "hide_viewport", True),
            lambda: layer.hide_viewport,
        ),
        "collection (viewports)": (
            lambda: setattr(follower.users_collection[0], "hide_viewport", True),
            lambda: follower.users_collection[0].hide_viewport,
        ),
    }
    for k, (what, (hide, hidden)) in enumerate(hides.items()):
        hide()
        data = follower.data
        # A new class each time: a new motion, so new bones.
        label = list(tf.Model(checkpoint).labels)[k]
        res = bpy.ops.topoformer.predict_reaction(
            checkpoint=checkpoint, action=label, body="MODEL"
        )
        assert res == {"FINISHED"}, what
        assert follower.data is not data, what
        assert follower.animation_data.action.name.endswith(label), what
        assert hidden(), f"{what}: shown again"
        follower.hide_set(False)
        follower.hide_viewport = False
        layer.hide_viewport = False
        follower.users_collection[0].hide_viewport = False


def test_a_follower_in_an_excluded_collection_is_refused_before_anything_changes(
    scene, tf, checkpoint, fixture_dir
):
    _, follower = _import(fixture_dir)
    before = _follower_state(follower)
    layer = bpy.context.view_layer.layer_collection.children[
        follower.users_collection[0].name
    ]
    layer.exclude = True
    with pytest.raises(RuntimeError, match="is not in the view layer"):
        _predict(checkpoint, tf, body="MODEL")
    assert _follower_state(follower) == before


def test_a_source_file_gone_bad_costs_the_aif_figure_not_the_prediction(
    scene, tf, checkpoint, fixture_dir, tmp_path
):
    """The ground truth is re-read for AIF after the prediction is keyed: a source file
    edited since the import is a warning in the report, not a failed (half-done) predict."""
    source = tmp_path / "s01s02" / "05" / "001" / "skeleton_pos.txt"
    source.parent.mkdir(parents=True)
    source.write_bytes(fixture_dir["sbu"].read_bytes())
    assert bpy.ops.import_scene.topoformer_interaction(filepath=str(source)) == {
        "FINISHED"
    }
    follower = bpy.data.objects["Follower"]
    source.write_text("this is no longer a skeleton file\n")
    assert _predict(checkpoint, tf) == {"FINISHED"}
    status = bpy.context.scene.topoformer.status
    assert "ground-truth-free interpenetration" in status, status
    assert "could not be read again" in status and str(source) in status, status
    assert follower.topoformer.predicted


def test_colours_shown_before_a_prediction_are_recomputed_for_it(
    scene, tf, checkpoint, fixture_dir
):
    leader, follower = _import(fixture_dir, "overlap")
    bpy.context.scene.topoformer.show_interpenetrations = True
    assert _predict(checkpoint, tf) == {"FINISHED"}
    # Compare the keyed colours with the flags of the scene as it now is.
    from topoformer_blender import operators

    res = operators.interaction_flags(bpy.context, leader, follower)
    start = res["frames"][0]
    for obj, key in ((leader, "leader"), (follower, "follower")):
        for k, mat in enumerate(tscene.person_materials(obj)):
            np.testing.assert_array_equal(
                tscene.flagged_frames(mat),
                start + np.flatnonzero(res[key][:, k]),
                err_msg=mat.name,
            )


def test_show_interpenetrations_colours_the_one_with_limbs_and_names_the_other(
    scene, tf, fixture_dir
):
    leader, follower = _import(fixture_dir, "overlap")
    for limb in tscene.limb_objects(follower):
        bpy.data.objects.remove(limb)
    assert bpy.ops.topoformer.show_interpenetrations() == {"FINISHED"}
    props = bpy.context.scene.topoformer
    assert "'Follower' has no limb meshes" in props.status, props.status
    assert all(
        tscene.flagged_frames(m) is not None for m in tscene.person_materials(leader)
    )
    assert props.show_interpenetrations
    # Nobody to colour: nothing is keyed, and the panel's toggle does not stay ticked
    # over colours it could not show.
    bpy.ops.topoformer.clear_interpenetrations()
    for limb in tscene.limb_objects(leader):
        bpy.data.objects.remove(limb)
    actions = sorted(a.name for a in bpy.data.actions)
    with pytest.raises(RuntimeError, match="nothing to colour: 'Leader' has no limb"):
        bpy.ops.topoformer.show_interpenetrations()
    assert sorted(a.name for a in bpy.data.actions) == actions
    props.show_interpenetrations = True
    assert not props.show_interpenetrations
    assert props.status.startswith("Error:") and "nothing to colour" in props.status


def test_repeated_predictions_keep_only_the_original_action(
    scene, tf, checkpoint, fixture_dir
):
    _, follower = _import(fixture_dir)
    original = follower.animation_data.action
    for _ in range(3):
        assert _predict(checkpoint, tf) == {"FINISHED"}
    kept = [a for a in bpy.data.actions if a.use_fake_user]
    assert kept == [original]
    current = follower.animation_data.action
    assert current[tscene.PREDICTED_KEY] and current != original


def test_undo_and_redo_of_import_and_prediction(scene, tf, checkpoint, fixture_dir):
    """Headless Blender has no `ed.undo` (its poll fails), but its undo stack works
    through `ed.undo_push` (the step the UI pushes after each UNDO operator) and
    `ed.undo_history`: item 0 is the empty scene, 1 the import, 2 the prediction."""
    bpy.ops.ed.undo_push(message="Empty scene")
    _, follower = _import(fixture_dir)
    bpy.ops.ed.undo_push(message="Import")
    imported = _follower_state(follower)
    objects = len(bpy.data.objects)
    assert _predict(checkpoint, tf) == {"FINISHED"}
    bpy.ops.ed.undo_push(message="Predict Reaction")
    predicted = _follower_state(bpy.data.objects["Follower"])
    assert predicted[0] != imported[0] and predicted[3]
    assert bpy.ops.ed.undo_history(item=1) == {"FINISHED"}
    assert _follower_state(bpy.data.objects["Follower"]) == imported
    assert bpy.ops.ed.undo_history(item=0) == {"FINISHED"}
    assert "Follower" not in bpy.data.objects
    assert bpy.ops.ed.undo_history(item=2) == {"FINISHED"}
    assert _follower_state(bpy.data.objects["Follower"]) == predicted
    assert len(bpy.data.objects) == objects
    # From the restored import the prediction runs again.
    assert bpy.ops.ed.undo_history(item=1) == {"FINISHED"}
    assert _predict(checkpoint, tf) == {"FINISHED"}


def test_import_at_a_start_frame(scene, tf, fixture_dir):
    """A take can be imported into a shot that starts elsewhere than frame 1."""
    sc = bpy.context.scene
    sc.frame_start, sc.frame_end = 100, 250
    data = tf.read(str(fixture_dir["sbu"]))
    frames = np.asarray(data["leader"]).shape[0]
    leader, follower = _import(fixture_dir, start_frame=100)
    assert (sc.frame_start, sc.frame_end) == (100, 100 + frames - 1)
    for obj in (leader, follower):
        assert obj.topoformer.frame_start == 100
        target = compat.assigned_action(obj)
        assert tuple(target.action.frame_range) == (100.0, float(100 + frames - 1))
    names = list(tf.layout("kinect15")["joints"])
    got = world_heads(leader, names, [100, 100 + frames - 1])
    want = np.asarray(data["leader"])[[0, frames - 1]]
    assert np.linalg.norm(got - want, axis=-1).max() < 1e-3


def test_blend_relative_checkpoint_paths(scene, tf, tmp_path):
    props = bpy.context.scene.topoformer
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        props.checkpoint = "//models/m.safetensors"
    assert not [w for w in caught if "blend relative" in str(w.message)]
    from topoformer_blender import bridge

    with pytest.raises(FileNotFoundError, match="which is not saved yet"):
        bridge.resolve_checkpoint("//models/m.safetensors")
    with pytest.raises(IsADirectoryError, match="is a folder"):
        bridge.resolve_checkpoint(str(tmp_path))


def test_a_take_moved_in_time_keeps_its_ground_truth(
    scene, tf, checkpoint, fixture_dir
):
    """The animator slides the imported take to frame 100: the AIF ground truth follows."""
    leader, follower = _import(fixture_dir)
    frames = len(tf.read(str(fixture_dir["sbu"]))["leader"])
    for obj in (leader, follower):
        for fcurve in compat.assigned_action(obj).fcurves():
            for key in fcurve.keyframe_points:
                for point in (key.co, key.handle_left, key.handle_right):
                    point.x += 99
    sc = bpy.context.scene
    sc.frame_start, sc.frame_end = 100, 99 + frames
    assert _predict(checkpoint, tf) == {"FINISHED"}
    status = sc.topoformer.status
    assert "AIF" in status and "no ground truth" not in status, status
    # A range beyond the moved take: the note says where the take now is.
    sc.frame_start, sc.frame_end = 100 + frames, 110 + frames
    assert _predict(checkpoint, tf) == {"FINISHED"}
    assert "which are at frames 100–" in sc.topoformer.status, sc.topoformer.status
