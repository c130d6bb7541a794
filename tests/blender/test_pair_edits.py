"""What animators do to a pair between predictions: move it, delete the follower, predict
again with the colours on, switch pairs."""

import math

import bpy
import numpy as np
from conftest import world_heads
from mathutils import Matrix
from topoformer_blender import io_import
from topoformer_blender import scene as tscene


def _sample_pair(tf):
    data = tf.synthetic_sample()
    io_import.add_interaction(bpy.context, data, fmt="synthetic")
    return data, bpy.data.objects["Leader"]


def _follower_joints(tf, leader):
    follower = tscene.partner_of(leader)
    names = list(tf.layout(follower.topoformer.layout)["joints"])
    sc = bpy.context.scene
    return world_heads(follower, names, range(sc.frame_start, sc.frame_end + 1))


def test_moving_the_pair_moves_the_prediction_with_it(scene, tf, checkpoint):
    _, leader = _sample_pair(tf)
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    before = _follower_joints(tf, leader)
    # The pair placed in a set: both moved 2 m and turned a quarter about Z, together.
    placement = Matrix.Translation((2.0, -1.0, 0.0)) @ Matrix.Rotation(
        math.pi / 2, 4, "Z"
    )
    for obj in (leader, tscene.partner_of(leader)):
        obj.matrix_world = placement @ obj.matrix_world
    bpy.context.view_layer.update()
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    after = _follower_joints(tf, leader)
    m = np.array(placement)
    expected = before @ m[:3, :3].T + m[:3, 3]
    # The prediction depends on the leader only through its own frame: it moves with it.
    err = np.linalg.norm(after - expected, axis=-1).max()
    assert err < 2e-3, f"the follower is {err:.3f} m from where the moved pair puts it"


def test_a_deleted_follower_is_replaced(scene, tf, checkpoint):
    _, leader = _sample_pair(tf)
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    old = tscene.partner_of(leader)
    old_name = old.name
    bpy.ops.object.select_all(action="DESELECT")
    old.select_set(True)
    bpy.context.view_layer.objects.active = old
    bpy.ops.object.delete()
    assert tscene.partner_of(leader) is None
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    new = tscene.partner_of(leader)
    assert new is not None and new.users_scene
    assert "was replaced by a new one" in bpy.context.scene.topoformer.status
    # Neither the deleted armature nor the limbs Delete left behind are kept.
    assert old_name not in bpy.data.objects or bpy.data.objects[old_name] is new
    orphans = [
        o
        for o in bpy.data.objects
        if "topoformer_chain" in o and (o.parent is None or not o.parent.users_scene)
    ]
    assert not orphans, [o.name for o in orphans]
    # The export sees the new follower.
    sc = bpy.context.scene.topoformer
    assert sc.leader == leader


def test_colours_survive_the_first_prediction_after_import(scene, tf, checkpoint):
    _, leader = _sample_pair(tf)
    props = bpy.context.scene.topoformer
    props.show_interpenetrations = True
    # The first prediction rebuilds the follower's bones and limbs (a new body).
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    assert "colours cleared" not in props.status, props.status
    assert props.show_interpenetrations
    for obj in (leader, tscene.partner_of(leader)):
        for mat in tscene.person_materials(obj):
            assert tscene.flagged_frames(mat) is not None, mat.name


def test_failed_colouring_unticks_the_toggle(scene, tf, checkpoint, monkeypatch):
    from topoformer_blender import operators

    _sample_pair(tf)
    props = bpy.context.scene.topoformer
    props.show_interpenetrations = True

    def broken(context):
        raise RuntimeError("colouring broke")

    monkeypatch.setattr(operators, "show_interpenetrations", broken)
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    assert "colours cleared (colouring broke)" in props.status
    assert not props.show_interpenetrations


def test_predicting_again_reuses_the_names(scene, tf, checkpoint):
    _, leader = _sample_pair(tf)
    for _ in range(3):
        assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {
            "FINISHED"
        }
    follower = tscene.partner_of(leader)
    action = follower.animation_data.action
    assert "." not in action.name.rsplit(" ", 1)[-1], action.name
    # The imported follower's armature data is kept (fake user); no predicted one piles up.
    datas = [a.name for a in bpy.data.armatures if a.name.startswith("Follower")]
    assert sorted(datas) == ["Follower", "Follower.001"], datas
    predicted = [a for a in bpy.data.actions if a.name.startswith("Follower predicted")]
    assert len(predicted) == 1, [a.name for a in predicted]


def test_report_names_the_pair_and_frames_left_out(scene, tf, checkpoint):
    _, leader = _sample_pair(tf)
    sc = bpy.context.scene
    first, last = sc.frame_start, sc.frame_end
    sc.frame_end = first + 20  # as another, shorter take's import would leave it
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    status = sc.topoformer.status
    follower = tscene.partner_of(leader)
    assert f"Predicted '{follower.name}' for 'Leader'" in status, status
    assert f"keyed on frames {first}–{last}; only {first}–{first + 20}" in status
