"""Show interpenetrations: keyed red frames equal the core's flags; the toggle clears them."""

import bpy
import numpy as np
from topoformer_blender import compat
from topoformer_blender import scene as tscene


def _setup(fixture_dir):
    assert bpy.ops.import_scene.topoformer_interaction(
        filepath=str(fixture_dir["overlap"])
    ) == {"FINISHED"}
    return bpy.data.objects["Leader"], bpy.data.objects["Follower"]


def test_colored_frames_equal_core_flags(scene, tf, fixture_dir):
    leader, follower = _setup(fixture_dir)
    assert bpy.ops.topoformer.show_interpenetrations() == {"FINISHED"}
    # Imported ground truth, no prediction: the ground-truth-free variant.
    data = tf.read(str(fixture_dir["overlap"]))
    pair = tf.interpenetration_flags("kinect15", data["leader"], data["follower"])[
        "flags"
    ]
    want = tf.limb_flags("kinect15", pair)
    assert want["leader"].any() and want["follower"].any(), (
        "fixture must interpenetrate"
    )
    start = bpy.context.scene.frame_start
    for obj, key in ((leader, "leader"), (follower, "follower")):
        mats = tscene.person_materials(obj)
        assert len(mats) == 6
        for k, mat in enumerate(mats):
            expected = start + np.flatnonzero(want[key][:, k])
            np.testing.assert_array_equal(
                tscene.flagged_frames(mat), expected, err_msg=mat.name
            )
            target = compat.assigned_action(mat)
            constant = compat.interpolation_value("CONSTANT")
            # Keys only where the colour changes, plus the first and last frame.
            column = want[key][:, k]
            keyed = {0, len(column) - 1} | set(
                1 + np.flatnonzero(column[1:] != column[:-1])
            )
            for fc in target.fcurves():
                assert (compat.keyframe_interpolations(fc) == constant).all()
                assert len(fc.keyframe_points) == len(keyed)
            # The node tree (Cycles/EEVEE colour) is keyed the same way.
            assert compat.assigned_action(mat.node_tree) is not None


def test_evaluated_colour_is_red_on_flagged_frames(scene, tf, fixture_dir):
    leader, _ = _setup(fixture_dir)
    bpy.context.scene.topoformer.show_interpenetrations = True
    mats = tscene.person_materials(leader)
    flagged = [(m, tscene.flagged_frames(m)) for m in mats]
    mat, frames = next((m, f) for m, f in flagged if len(f))
    own = tuple(mat["topoformer_color"])
    sc = bpy.context.scene
    sc.frame_set(int(frames[0]))
    socket = compat.principled_base_color_input(mat)
    np.testing.assert_allclose(tuple(mat.diffuse_color), tscene.flag_color(), atol=1e-6)
    np.testing.assert_allclose(
        tuple(socket.default_value), tscene.flag_color(), atol=1e-6
    )
    clean = next(
        f for f in range(sc.frame_start, sc.frame_end + 1) if f not in set(frames)
    )
    sc.frame_set(clean)
    np.testing.assert_allclose(tuple(mat.diffuse_color), own, atol=1e-6)


def test_toggle_clears(scene, tf, fixture_dir):
    leader, follower = _setup(fixture_dir)
    props = bpy.context.scene.topoformer
    props.show_interpenetrations = True
    assert not props.status.startswith("Error"), props.status
    props.show_interpenetrations = False
    for obj in (leader, follower):
        for mat in tscene.person_materials(obj):
            assert tscene.flagged_frames(mat) is None
            assert compat.assigned_action(mat) is None
            assert compat.assigned_action(mat.node_tree) is None
            np.testing.assert_allclose(
                tuple(mat.diffuse_color), tuple(mat["topoformer_color"])
            )
    assert not [
        a for a in bpy.data.actions if a.name.startswith(tscene.FLAGS_ACTION_PREFIX)
    ]


def test_no_follower_is_a_report(scene, tf, fixture_dir):
    leader, _ = _setup(fixture_dir)
    leader.topoformer.partner = None
    import pytest

    with pytest.raises(RuntimeError, match="has no follower"):
        bpy.ops.topoformer.show_interpenetrations()


def test_ground_truth_is_reread_for_every_source(scene, tf, fixture_dir):
    """AIF needs the ground truth: it is re-read from what the leader was imported from."""
    from topoformer_blender import io_import, operators

    cases = [
        ([fixture_dir["sbu"]], "AUTO", lambda: tf.read(str(fixture_dir["sbu"]))),
        ([fixture_dir["expi"]], "expi", lambda: tf.read(str(fixture_dir["expi"]))),
        (
            [fixture_dir["bvh_leader"], fixture_dir["bvh_follower"]],
            "AUTO",
            lambda: tf.read_bvh_pair(
                str(fixture_dir["bvh_leader"]), str(fixture_dir["bvh_follower"])
            ),
        ),
        ([], "synthetic", tf.synthetic_sample),
    ]
    for paths, fmt, read in cases:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        data = read()
        leader, _ = io_import.add_interaction(
            bpy.context, data, [str(p) for p in paths], fmt
        )
        total = np.asarray(data["leader"]).shape[0]
        frames = np.arange(2, total + 1)
        gt, note = operators.ground_truth(leader, frames)
        assert gt is not None, note
        np.testing.assert_array_equal(gt[0], np.asarray(data["leader"])[1:])
        np.testing.assert_array_equal(gt[1], np.asarray(data["follower"])[1:])
        gt, note = operators.ground_truth(leader, np.arange(1, total + 2))
        assert gt is None and "outside" in note


def test_predicts_colours_equal_a_fresh_show(scene, tf, fixture_dir, checkpoint):
    """With the colours shown, Predict colours the new follower from the leader it sampled
    and the motion it keyed (no second pass over the frames): what Show, sampling the
    scene, finds."""
    leader, _ = _setup(fixture_dir)
    bpy.context.scene.topoformer.show_interpenetrations = True
    label = str(tf.Model(checkpoint).labels[0])
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, action=label) == {
        "FINISHED"
    }
    follower = tscene.partner_of(leader)

    def flagged():
        return {
            m.name: list(tscene.flagged_frames(m))
            for obj in (leader, follower)
            for m in tscene.person_materials(obj)
        }

    after_predict = flagged()
    assert len(after_predict) == 12
    assert bpy.ops.topoformer.show_interpenetrations() == {"FINISHED"}
    assert flagged() == after_predict
