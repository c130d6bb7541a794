"""An animator's work around Predict Reaction: a polished prediction survives the next
Predict, each pair keeps its own colours, the class follows the chosen leader, edited
leader keys are not compared with the file's ground truth."""

import bpy
import pytest
from topoformer_blender import scene as tscene


def _import(path, checkpoint):
    bpy.context.scene.topoformer.checkpoint = checkpoint
    assert bpy.ops.import_scene.topoformer_interaction(filepath=str(path)) == {
        "FINISHED"
    }


def _predict(checkpoint, **kw):
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, **kw) == {
        "FINISHED"
    }
    return bpy.context.scene.topoformer.status


def _edit_a_key(follower):
    bpy.context.scene.frame_set(10)
    bone = follower.pose.bones["RIGHT_HAND"]
    bone.location.x += 0.2
    bone.keyframe_insert("location", frame=10)


@pytest.mark.parametrize("change", ["edited", "renamed", "untouched"])
def test_predicting_again_keeps_an_edited_or_renamed_prediction(
    scene, tf, checkpoint, fixture_dir, tmp_path, change
):
    """Predict removed any earlier prediction nobody used, even one polished by hand and
    renamed, and the reopened file had no undo to bring it back."""
    _import(fixture_dir["sbu"], checkpoint)
    _predict(checkpoint)
    follower = bpy.data.objects["Follower"]
    first = follower.animation_data.action
    auto_name = first.name
    if change == "edited":
        _edit_a_key(follower)
    elif change == "renamed":
        first.name = "Follower predicted - polished by me"
    name = first.name
    path = str(tmp_path / "polish.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    status = _predict(checkpoint)
    new = bpy.data.objects["Follower"].animation_data.action
    if change == "untouched":
        assert name not in bpy.data.actions or bpy.data.actions[name] == new
        assert new.name == auto_name
        assert "kept" not in status, status
        return
    old = bpy.data.actions.get(name)
    assert old is not None and old != new, [a.name for a in bpy.data.actions]
    assert old.use_fake_user
    assert f"kept your {change} '{name}'" in status, status
    # Kept across another save: the fake user holds it.
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    assert name in bpy.data.actions


def test_the_fingerprint_sees_an_inserted_key(scene, tf, fixture_dir):
    bpy.ops.import_scene.topoformer_interaction(filepath=str(fixture_dir["sbu"]))
    action = bpy.data.objects["Follower"].animation_data.action
    tscene.mark_prediction(action)
    assert tscene.prediction_changes(action) == ""
    # Blender numbers a Shift+D copy's action: not the animator's rename.
    action.name += ".001"
    assert tscene.prediction_changes(action) == ""
    action.name = "polished"
    assert tscene.prediction_changes(action) == "renamed"
    _edit_a_key(bpy.data.objects["Follower"])
    assert tscene.prediction_changes(action) == "renamed and edited"


def _duplicate_pair(leader, follower):
    """Shift+D of both people and their limbs (Blender's defaults: meshes copied,
    materials shared)."""
    bpy.ops.object.select_all(action="DESELECT")
    for obj in bpy.data.objects:
        if obj in (leader, follower) or obj.parent in (leader, follower):
            obj.select_set(True)
    bpy.context.view_layer.objects.active = leader
    bpy.ops.object.duplicate_move(TRANSFORM_OT_translate={"value": (3, 0, 0)})
    return bpy.data.objects["Leader.001"], bpy.data.objects["Follower.001"]


def _shown(obj):
    return [tscene.flagged_frames(m) is not None for m in tscene.person_materials(obj)]


def test_a_duplicated_pair_has_its_own_colours(scene, tf):
    """Shift+D shares the chain materials: showing the copy's interpenetrations keyed the
    original's materials, and clearing one pair cleared the other."""
    from topoformer_blender import io_import

    io_import.add_interaction(bpy.context, tf.synthetic_sample(), fmt="synthetic")
    leader, follower = bpy.data.objects["Leader"], bpy.data.objects["Follower"]
    leader2, follower2 = _duplicate_pair(leader, follower)
    assert set(tscene.person_materials(follower)) == set(
        tscene.person_materials(follower2)
    )
    props = bpy.context.scene.topoformer
    props.leader = leader2
    assert bpy.ops.topoformer.show_interpenetrations() == {"FINISHED"}
    for one, two in ((leader, leader2), (follower, follower2)):
        assert not set(tscene.person_materials(one)) & set(tscene.person_materials(two))
        assert len(tscene.person_materials(two)) == tf.CHAINS
        assert not any(_shown(one)) and all(_shown(two))
    props.leader = leader
    assert not props.show_interpenetrations
    assert bpy.ops.topoformer.show_interpenetrations() == {"FINISHED"}
    props.leader = leader2
    assert bpy.ops.topoformer.clear_interpenetrations() == {"FINISHED"}
    assert all(_shown(leader)) and all(_shown(follower))
    assert not any(_shown(leader2)) and not any(_shown(follower2))


def test_clearing_a_pair_that_shares_colours_with_its_copy_keeps_the_copys(scene, tf):
    """Shift+D of a pair whose colours are shown: clearing the copy cleared both."""
    from topoformer_blender import io_import

    io_import.add_interaction(bpy.context, tf.synthetic_sample(), fmt="synthetic")
    leader, follower = bpy.data.objects["Leader"], bpy.data.objects["Follower"]
    props = bpy.context.scene.topoformer
    props.leader = leader
    assert bpy.ops.topoformer.show_interpenetrations() == {"FINISHED"}
    leader2, follower2 = _duplicate_pair(leader, follower)
    props.leader = leader2
    assert bpy.ops.topoformer.clear_interpenetrations() == {"FINISHED"}
    assert all(_shown(leader)) and all(_shown(follower))
    assert not any(_shown(leader2)) and not any(_shown(follower2))


def test_choosing_a_leader_chooses_its_takes_class(
    scene, tf, checkpoint, fixture_dir, tmp_path
):
    """The class stayed the last import's: choosing the first pair's leader and clicking
    Predict predicted the other take's class, with no warning."""
    import blender_fixtures

    punching = blender_fixtures.write_sbu(
        tmp_path / "s01s02" / "08" / "001" / "skeleton_pos.txt"
    )
    _import(fixture_dir["sbu"], checkpoint)
    first = bpy.data.objects["Leader"]
    _import(punching, checkpoint)
    second = bpy.data.objects["Leader.001"]
    labels = list(tf.Model(checkpoint).labels)
    one, two = first.topoformer.action_label, second.topoformer.action_label
    assert one in labels and two in labels and one != two
    props = bpy.context.scene.topoformer
    assert props.action_name == two
    props.leader = first
    assert props.action_name == one
    status = _predict(checkpoint)
    assert f"of '{one}'" in status and "is not the class" not in status, status
    # Chosen by hand (or given to the operator): predicted, with a note.
    props.action_name = two
    status = _predict(checkpoint)
    assert f"'{two}' is not the class of 'Leader''s take ('{one}')" in status, status
    props.leader = second
    assert props.action_name == two


def test_an_edited_leader_is_not_compared_with_the_files_ground_truth(
    scene, tf, checkpoint, fixture_dir
):
    """After the leader's keys were edited, Predict and Show still reported "AIF" against
    the file's pair, which no longer is the scene leader's ground truth."""
    from topoformer_blender import compat

    _import(fixture_dir["sbu"], checkpoint)
    leader = bpy.data.objects["Leader"]
    status = _predict(checkpoint)
    assert "AIF" in status and "no ground truth" not in status, status
    # Moving the whole pair is no edit: the ground truth still holds.
    for obj in (leader, bpy.data.objects["Follower"]):
        obj.location.x += 2.0
    status = _predict(checkpoint)
    assert "AIF" in status and "was edited" not in status, status
    for fcurve in compat.assigned_action(leader).fcurves():
        if fcurve.data_path.endswith("location") and "HAND" in fcurve.data_path:
            for key in fcurve.keyframe_points:
                key.co[1] += 0.5
            fcurve.update()
    status = _predict(checkpoint)
    assert "ground-truth-free" in status and "AIF" not in status, status
    assert "'Leader' was edited: its motion differs from its source file" in status
    assert bpy.ops.topoformer.show_interpenetrations() == {"FINISHED"}
    status = bpy.context.scene.topoformer.status
    assert status.startswith("ground-truth-free flags"), status
    assert "'Leader' was edited" in status, status


def _delete_limbs(obj):
    for limb in tscene.limb_objects(obj):
        bpy.data.objects.remove(limb)


def test_show_colours_whoever_has_limbs_and_names_who_has_none(
    scene, tf, checkpoint, fixture_dir
):
    """A follower without limb meshes (or a custom-rig leader) made Show fail for both,
    blaming "only armatures built by TopoFormer can be coloured"."""
    _import(fixture_dir["sbu"], checkpoint)
    leader, follower = bpy.data.objects["Leader"], bpy.data.objects["Follower"]
    _predict(checkpoint)
    # The animator wants the bare rig.
    _delete_limbs(follower)
    assert bpy.ops.topoformer.show_interpenetrations() == {"FINISHED"}
    status = bpy.context.scene.topoformer.status
    assert "'Follower' has no limb meshes (they were deleted): delete it and " in status
    assert "only armatures built by TopoFormer" not in status
    assert all(_shown(leader))
    assert bpy.context.scene.topoformer.show_interpenetrations


def test_show_with_no_limbs_at_all_says_what_is_missing(scene, tf, fixture_dir):
    bpy.ops.import_scene.topoformer_interaction(filepath=str(fixture_dir["sbu"]))
    leader, follower = bpy.data.objects["Leader"], bpy.data.objects["Follower"]
    # The leader as a custom rig: a bone mapping (its bones happen to be the joints).
    bpy.context.scene.topoformer.leader = leader
    assert bpy.ops.topoformer.mapping_autofill() == {"FINISHED"}
    for obj in (leader, follower):
        _delete_limbs(obj)
    with pytest.raises(RuntimeError) as err:
        bpy.ops.topoformer.show_interpenetrations()
    message = str(err.value)
    assert "nothing to colour" in message, message
    assert "'Leader' is not an armature built by TopoFormer (your own rig" in message
    assert (
        "'Follower' has no limb meshes (they were deleted): import the take" in message
    )
    assert not bpy.context.scene.topoformer.show_interpenetrations
