"""What animators do to a pair between predictions: move it, delete the follower, predict
again with the colours on, switch pairs."""

import math

import bpy
import numpy as np
import pytest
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

    def broken(context, **_):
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


def _delete(obj):
    bpy.ops.object.select_all(action="DESELECT")
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.delete() == {"FINISHED"}


def test_a_deleted_follower_leaves_no_data_to_push_the_names(scene, tf, checkpoint):
    _, leader = _sample_pair(tf)
    sc = bpy.context.scene.topoformer
    for _ in range(3):
        assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {
            "FINISHED"
        }
        # With colours on, the deleted follower's flag keys must go with it too.
        sc.show_interpenetrations = True
        _delete(tscene.partner_of(leader))
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    follower = tscene.partner_of(leader)
    assert follower.name == "Follower", follower.name
    names = sorted(m.name for m in tscene.person_materials(follower))
    assert all("." not in n.split(".", 1)[1] for n in names), names
    unused = [
        block.name
        for store in (bpy.data.materials, bpy.data.meshes, bpy.data.armatures)
        for block in store
        if block.users == 0 and not block.use_fake_user
    ]
    unused += [a.name for a in bpy.data.actions if a.users == 0 and not a.use_fake_user]
    assert not unused, unused


def test_the_toggle_says_what_the_operators_show(scene, tf, checkpoint, fixture_dir):
    """The operators (F3, scripts) and the toggle colour the same pair: the toggle follows
    them, and a prediction recomputes colours the operator showed instead of leaving the
    previous follower's red keys on the rebuilt one."""
    assert bpy.ops.import_scene.topoformer_interaction(
        filepath=str(fixture_dir["overlap"])
    ) == {"FINISHED"}
    props = bpy.context.scene.topoformer
    leader = props.leader
    assert bpy.ops.topoformer.show_interpenetrations() == {"FINISHED"}
    assert props.show_interpenetrations
    follower = tscene.partner_of(leader)
    assert any(
        len(tscene.flagged_frames(m)) for m in tscene.person_materials(follower)
    ), "the overlap fixture's ground truth has flagged frames"
    label = next(iter(tf.Model(checkpoint).labels))
    res = bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, action=label)
    assert res == {"FINISHED"}
    from topoformer_blender import operators

    now = operators.interaction_flags(bpy.context, leader, follower)
    for obj, flags in ((leader, now["leader"]), (follower, now["follower"])):
        for k, mat in enumerate(tscene.person_materials(obj)):
            expected = now["frames"][flags[:, k]]
            np.testing.assert_array_equal(tscene.flagged_frames(mat), expected)
    assert bpy.ops.topoformer.clear_interpenetrations() == {"FINISHED"}
    assert not props.show_interpenetrations


def test_the_toggle_follows_the_chosen_pair(scene, tf):
    _, first = _sample_pair(tf)
    props = bpy.context.scene.topoformer
    props.show_interpenetrations = True
    io_import.add_interaction(bpy.context, tf.synthetic_sample(), fmt="synthetic")
    second = props.leader
    assert second != first
    # The new pair is not coloured, and the toggle says so.
    assert not props.show_interpenetrations
    props.leader = first
    assert props.show_interpenetrations
    props.show_interpenetrations = False
    assert not tscene.pair_shows_flag_colors(first)


def test_the_takes_follower_as_leader_is_scored_against_its_own_ground_truth(
    scene, tf, checkpoint, fixture_dir
):
    """AIF is not symmetric in the two people: with the roles reversed in the panel, the
    take's follower is the ground truth of the person driving the prediction."""
    from topoformer_blender import operators

    assert bpy.ops.import_scene.topoformer_interaction(
        filepath=str(fixture_dir["overlap"])
    ) == {"FINISHED"}
    leader, follower = bpy.data.objects["Leader"], bpy.data.objects["Follower"]
    data = tf.read(str(fixture_dir["overlap"]))
    frames = np.arange(bpy.context.scene.frame_start, bpy.context.scene.frame_end + 1)
    gt, _ = operators.ground_truth(follower, frames)
    np.testing.assert_array_equal(gt[0], np.asarray(data["follower"]))
    np.testing.assert_array_equal(gt[1], np.asarray(data["leader"]))
    bpy.context.scene.topoformer.leader = follower
    label = next(iter(tf.Model(checkpoint).labels))
    res = operators.predict(bpy.context, checkpoint=checkpoint, action=label)
    assert res["follower"] == leader
    assert "'Follower' is the take's follower" in res["note"], res["note"]
    expected = tf.aif(
        "kinect15", res["leader_motion"], res["prediction"], gt[0], gt[1]
    )["mean"]
    assert res["kind"] == "AIF" and res["mean"] == pytest.approx(expected)


def test_one_end_of_the_range_takes_the_other_from_the_panel(scene, tf, checkpoint):
    _sample_pair(tf)
    sc = bpy.context.scene
    props = sc.topoformer
    props.use_scene_range = False
    props.frame_start, props.frame_end = 3, 30
    res = bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, frame_end=12)
    assert res == {"FINISHED"}
    follower = tscene.partner_of(props.leader)
    first, last = follower.animation_data.action.frame_range
    assert (round(first), round(last)) == (3, 12)


def test_predict_gives_back_pose_mode(scene, tf, checkpoint):
    _, leader = _sample_pair(tf)
    bpy.context.view_layer.objects.active = leader
    bpy.ops.object.mode_set(mode="POSE")
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    assert bpy.context.view_layer.objects.active == leader
    assert leader.mode == "POSE"
    bpy.ops.object.mode_set(mode="OBJECT")


def test_a_layout_typed_in_another_spelling_is_the_cores(scene, tf, checkpoint):
    _, leader = _sample_pair(tf)
    leader.topoformer.layout = "Kinect15"
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    assert bpy.ops.topoformer.show_interpenetrations() == {"FINISHED"}


def test_a_deleted_leader_is_reported_as_deleted(scene, tf, checkpoint):
    _, leader = _sample_pair(tf)
    _delete(leader)
    assert bpy.context.scene.topoformer.leader is not None  # kept by the pointer
    with pytest.raises(RuntimeError, match="'Leader' was deleted: choose another"):
        bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint)


def test_import_says_when_the_takes_class_will_not_be_predicted(scene, tf, tmp_path):
    data = tf.synthetic_sample()
    props = bpy.context.scene.topoformer
    labels = list(tf.Model(bridge_checkpoint()).labels)
    props.action_name = labels[2]
    for action, expected in (
        ("juggling", "the take's class 'juggling' is not one of the checkpoint's"),
        ("", "the take has no class"),
    ):
        path = tmp_path / f"take-{action or 'none'}.json"
        tf.write_interaction(str(path), {**data, "action": action})
        res = bpy.ops.import_scene.topoformer_interaction(filepath=str(path))
        assert res == {"FINISHED"}
        assert expected in props.status, props.status
        assert f"Predict Reaction will predict '{labels[2]}'" in props.status
    path = tmp_path / "take-known.json"
    tf.write_interaction(str(path), {**data, "action": labels[4]})
    assert bpy.ops.import_scene.topoformer_interaction(filepath=str(path)) == {
        "FINISHED"
    }
    assert props.action_name == labels[4]
    assert "will predict" not in props.status


def bridge_checkpoint():
    from topoformer_blender import bridge

    return bridge.default_checkpoint()


def _limbs_wear_their_own_chains(tf, person):
    """Every limb of ``person`` wears its own chain's material (by the material's chain
    number and its colour), and every bone has its limb again."""
    chain_names = list(tf.CHAIN_NAMES)
    layout = tf.layout(person.topoformer.layout)
    limbs = tscene.limb_objects(person)
    assert len(limbs) == len(layout["bones"]), [o.name for o in limbs]
    role = person.topoformer.role
    for limb in limbs:
        chain = int(limb["topoformer_chain"])
        mat = limb.material_slots[0].material
        assert int(mat["topoformer_chain"]) == chain, (
            f"{limb.name} ({chain_names[chain]}) wears {mat.name}"
        )
        np.testing.assert_allclose(
            mat["topoformer_color"], tscene.chain_color(role, chain), err_msg=limb.name
        )
        assert mat.name.endswith(chain_names[chain]), (limb.name, mat.name)


def _delete_limbs(person, chains: set[int], also_one_of: int):
    """X ▸ Delete every limb of ``chains`` and one limb of chain ``also_one_of``."""
    limbs = tscene.limb_objects(person)
    doomed = [o for o in limbs if int(o["topoformer_chain"]) in chains]
    doomed.append(next(o for o in limbs if int(o["topoformer_chain"]) == also_one_of))
    bpy.ops.object.select_all(action="DESELECT")
    for limb in doomed:
        limb.select_set(True)
    bpy.context.view_layer.objects.active = doomed[0]
    assert bpy.ops.object.delete() == {"FINISHED"}
    left = {int(m["topoformer_chain"]) for m in tscene.person_materials(person)}
    assert left == set(range(6)) - chains, left


def test_a_rebuilt_person_with_deleted_limbs_gives_each_limb_its_own_chain(scene, tf):
    """Rebuilding a person whose limbs of some chains were all deleted (the first chains
    found are then fewer than six) keeps every limb on its own chain's material."""
    data, _ = _sample_pair(tf)
    follower = bpy.data.objects["Follower"]
    # Left arm (2) gone entirely and one torso limb: chains 3–5 would have shifted down.
    _delete_limbs(follower, {2}, also_one_of=0)
    # Another body (10 % taller): new rest bones, so the limbs are rebuilt.
    motion = np.ascontiguousarray(np.asarray(data["follower"]) * 1.1, dtype=np.float32)
    sc = bpy.context.scene
    tscene.update_person(
        bpy.context,
        follower,
        follower.topoformer.layout,
        motion,
        float(data["fps"]),
        sc.frame_start,
        "rebuilt",
    )
    _limbs_wear_their_own_chains(tf, follower)


def test_predict_after_deleting_limbs_keeps_each_limb_on_its_chain(
    scene, tf, checkpoint
):
    """The animator deleted some of the follower's limbs; Predict rebuilds them (the
    model's body), each with its own chain's colour, and the shown flags colour them."""
    _, leader = _sample_pair(tf)
    follower = tscene.partner_of(leader)
    _delete_limbs(follower, {1, 3}, also_one_of=4)
    props = bpy.context.scene.topoformer
    props.show_interpenetrations = True
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    assert tscene.partner_of(leader) == follower
    _limbs_wear_their_own_chains(tf, follower)
    from topoformer_blender import operators

    now = operators.interaction_flags(bpy.context, leader, follower)
    mats = {int(m["topoformer_chain"]): m for m in tscene.person_materials(follower)}
    assert sorted(mats) == list(range(6))
    for k, mat in mats.items():
        expected = now["frames"][now["follower"][:, k]]
        np.testing.assert_array_equal(tscene.flagged_frames(mat), expected, mat.name)
