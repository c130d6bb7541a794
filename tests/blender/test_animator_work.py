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
    _edit_a_key(bpy.data.objects["Follower"])
    assert tscene.prediction_changes(action) == "edited"
