"""What animators do to a scene around the add-on: disable the leader in viewports, rename
a pair and import another, slide a take on the NLA, set a value in Adjust Last Operation,
predict beyond the leader's keys, delete a whole pair — and the panel's long messages."""

import bpy
import numpy as np
import pytest
from topoformer_blender import io_import
from topoformer_blender import scene as tscene


def _sample_pair(tf):
    io_import.add_interaction(bpy.context, tf.synthetic_sample(), fmt="synthetic")
    return bpy.data.objects["Leader"], bpy.data.objects["Follower"]


def _scene_frames():
    sc = bpy.context.scene
    return range(sc.frame_start, sc.frame_end + 1)


@pytest.mark.parametrize("where", ["object", "collection", "parent collection"])
def test_a_viewport_disabled_leader_is_sampled_moving(scene, tf, where):
    """A monitor-icon-disabled object is not evaluated by frame_set: sampling read one
    frozen pose and Predict, Show and Export all reported success on it."""
    leader, _ = _sample_pair(tf)
    frames = _scene_frames()
    want = tscene.sample_joints(bpy.context, [leader], frames)[0]
    collection = leader.users_collection[0]
    if where == "object":
        hidden = leader
    elif where == "collection":
        hidden = collection
    else:
        # The pair's collection moved into a disabled one.
        hidden = bpy.data.collections.new("Shot")
        bpy.context.scene.collection.children.link(hidden)
        bpy.context.scene.collection.children.unlink(collection)
        hidden.children.link(collection)
    hidden.hide_viewport = True
    got = tscene.sample_joints(bpy.context, [leader], frames)[0]
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert hidden.hide_viewport
    assert not collection.hide_viewport or hidden == collection
    assert not any(limb.hide_viewport for limb in tscene.limb_objects(leader))


def _limb_meshes(obj):
    return {limb.data for limb in tscene.limb_objects(obj)}


def test_a_renamed_pair_keeps_its_materials_and_meshes_at_the_next_import(scene, tf):
    """Materials and limb meshes were found by name: a second take's "Leader" took over
    the renamed first leader's, with their flag keys."""
    alice, bob = _sample_pair(tf)
    alice.name, bob.name = "Alice", "Bob"
    bpy.context.scene.topoformer.show_interpenetrations = True
    before = {m.name: tscene.flagged_frames(m) is not None for m in bpy.data.materials}
    assert any(before.values())
    leader, follower = _sample_pair(tf)
    for old, new in ((alice, leader), (bob, follower)):
        assert not set(tscene.person_materials(old)) & set(tscene.person_materials(new))
        assert not _limb_meshes(old) & _limb_meshes(new)
    # The new pair has not been coloured; the first keeps its colours.
    assert all(
        tscene.flagged_frames(m) is None for m in tscene.person_materials(leader)
    )
    assert all(
        tscene.flagged_frames(m) is not None for m in tscene.person_materials(alice)
    )


def test_a_deleted_pairs_flag_keys_do_not_reach_the_next_import(scene, tf):
    leader, _ = _sample_pair(tf)
    props = bpy.context.scene.topoformer
    props.show_interpenetrations = True
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    props.show_interpenetrations = False
    leader, follower = _sample_pair(tf)
    for obj in (leader, follower):
        mats = tscene.person_materials(obj)
        assert len(mats) == 6
        assert all(tscene.flagged_frames(m) is None for m in mats), [
            m.name for m in mats
        ]


def test_re_predicting_reuses_the_followers_limb_meshes(scene, tf, checkpoint):
    leader, _ = _sample_pair(tf)
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    follower = tscene.partner_of(leader)
    meshes = _limb_meshes(follower)
    count = len(bpy.data.meshes)
    # The model's body, then the imported follower's: the bones are rebuilt each time.
    for body in ("MODEL", "FOLLOWER", "MODEL"):
        assert bpy.ops.topoformer.predict_reaction(
            checkpoint=checkpoint, body=body
        ) == {"FINISHED"}
    assert _limb_meshes(follower) == meshes
    assert len(bpy.data.meshes) == count


def _push_down(obj, shift):
    """The take pushed down to an NLA strip and slid ``shift`` frames later."""
    ad = obj.animation_data
    action = ad.action
    strip = ad.nla_tracks.new().strips.new(
        action.name, int(action.frame_range[0]), action
    )
    ad.action = None
    strip.frame_start_ui += shift
    return strip


def test_ground_truth_follows_a_take_slid_on_the_nla(scene, tf):
    """Only the active action was looked at: a slid strip got the ground truth of other
    frames (a silently wrong AIF)."""
    from topoformer_blender import operators

    leader, follower = _sample_pair(tf)
    sc = bpy.context.scene
    first = sc.frame_start
    for obj in (leader, follower):
        _push_down(obj, 10)
    frames = np.arange(first + 12, sc.frame_end + 1)
    sampled = tscene.sample_joints(bpy.context, [leader], frames)[0]
    gt, why = operators.ground_truth(leader, frames)
    assert gt is not None, why
    np.testing.assert_allclose(gt[0], sampled, atol=1e-4)
    data = tf.synthetic_sample()
    np.testing.assert_allclose(gt[1], np.asarray(data["follower"])[frames - first - 10])


def test_ground_truth_refuses_a_scaled_or_split_nla_take(scene, tf):
    from topoformer_blender import operators

    leader, _ = _sample_pair(tf)
    strip = _push_down(leader, 0)
    frames = np.arange(bpy.context.scene.frame_start, bpy.context.scene.frame_end + 1)
    strip.scale = 2.0
    gt, why = operators.ground_truth(leader, frames)
    assert gt is None and "scaled or repeated" in why
    strip.scale = 1.0
    leader.animation_data.nla_tracks.new().strips.new("again", 200, strip.action)
    gt, why = operators.ground_truth(leader, frames)
    assert gt is None and "2 NLA strips" in why


OVERRIDES = {
    "topoformer.predict_reaction": [
        "leader",
        "checkpoint",
        "action",
        "frame_start",
        "frame_end",
        "decoding",
        "body",
        "floor",
    ],
    "import_scene.topoformer_interaction": ["follower_filepath"],
    "export_scene.topoformer_gltf": ["leader"],
}


@pytest.mark.parametrize("idname", sorted(OVERRIDES))
def test_operator_overrides_are_not_remembered(scene, idname):
    """Values set in Adjust Last Operation were remembered and overrode the panel at
    every later click."""
    group, name = idname.split(".")
    rna = getattr(getattr(bpy.ops, group), name).get_rna_type()
    for prop in OVERRIDES[idname]:
        assert rna.properties[prop].is_skip_save, f"{idname}.{prop}"


def test_a_range_beyond_the_leaders_keys_is_a_warning(scene, tf, checkpoint):
    from topoformer_blender import operators

    _sample_pair(tf)
    sc = bpy.context.scene
    first, last = sc.frame_start, sc.frame_end
    res = operators.predict(
        bpy.context, checkpoint=checkpoint, start=first, end=last + 20
    )
    assert res["warn"]
    assert (
        f"frames {last + 1}–{last + 20} lie outside 'Leader''s keys ({first}–{last})"
        in res["note"]
    )
    assert "only" not in res["note"]
    # Within the keys: nothing to say.
    res = operators.predict(bpy.context, checkpoint=checkpoint, start=first, end=last)
    assert not res["warn"] and "keys" not in res["note"]


def test_keys_beyond_the_range_are_noted_the_right_way_round(scene, tf, checkpoint):
    from topoformer_blender import operators

    _sample_pair(tf)
    sc = bpy.context.scene
    first, last = sc.frame_start, sc.frame_end
    res = operators.predict(
        bpy.context, checkpoint=checkpoint, start=first + 5, end=last - 5
    )
    assert not res["warn"]
    assert (
        f"'Leader' is keyed on frames {first}–{last}; only {first + 5}–{last - 5} were "
        "predicted (the range given to Predict Reaction)"
    ) in res["note"]
    assert "outside" not in res["note"]
    # The range's origin is the one it came from: the panel's (here the scene's) when
    # none is given, and for the end not given.
    sc.frame_end = last - 5
    res = operators.predict(bpy.context, checkpoint=checkpoint)
    assert "were predicted (the scene's frame range)" in res["note"], res["note"]
    res = operators.predict(bpy.context, checkpoint=checkpoint, start=first + 5)
    assert list(res["frames"]) == list(range(first + 5, last - 4))
    assert (
        "(the start given to Predict Reaction, the other end from the scene's frame "
        "range)"
    ) in res["note"], res["note"]


def _delete_everything():
    bpy.ops.object.select_all(action="SELECT")
    assert bpy.ops.object.delete() == {"FINISHED"}


def test_a_deleted_pair_is_freed_at_the_next_import(scene, tf):
    """Each of a deleted pair kept the other alive by its partner pointer: both stayed in
    the file and every later import became "Leader.001"."""
    _sample_pair(tf)
    _delete_everything()
    leader, follower = _sample_pair(tf)
    assert (leader.name, follower.name) == ("Leader", "Follower")
    assert all(o.users_scene for o in bpy.data.objects), [
        o.name for o in bpy.data.objects if not o.users_scene
    ]
    assert leader.topoformer.partner == follower
    assert not [m.name for m in tscene.person_materials(leader) if "." in m.name[7:]]


def test_a_deleted_pair_is_not_saved(scene, tf, tmp_path):
    _sample_pair(tf)
    _delete_everything()
    path = str(tmp_path / "deleted.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    assert not [o.name for o in bpy.data.objects]
    bpy.ops.wm.open_mainfile(filepath=path)
    assert not [o.name for o in bpy.data.objects]


def test_a_deleted_person_still_used_elsewhere_is_kept(scene, tf):
    _, follower = _sample_pair(tf)
    # A deleted follower with a fake user, and a leader still in the scene.
    follower.use_fake_user = True
    for collection in list(follower.users_collection):
        collection.objects.unlink(follower)
    assert tscene.purge_deleted_people() == []
    assert bpy.data.objects.get("Follower") is follower


def test_undo_brings_back_a_pair_the_next_import_freed(scene, tf, fixture_dir):
    """The purge runs inside the Import operator (an undo step), never in undo handlers:
    stepping back restores the deleted pair and then the pair in the scene."""

    def import_take():
        assert bpy.ops.import_scene.topoformer_interaction(
            filepath=str(fixture_dir["sbu"])
        ) == {"FINISHED"}

    bpy.ops.ed.undo_push(message="Empty scene")
    import_take()
    bpy.ops.ed.undo_push(message="Import")
    _delete_everything()
    bpy.ops.ed.undo_push(message="Delete")
    import_take()
    bpy.ops.ed.undo_push(message="Import again")
    assert sorted(o.name for o in bpy.data.objects if o.type == "ARMATURE") == [
        "Follower",
        "Leader",
    ]
    assert bpy.ops.ed.undo_history(item=1) == {"FINISHED"}
    leader = bpy.data.objects["Leader"]
    assert leader.users_scene and tscene.partner_of(leader) is not None
    assert len(tscene.limb_objects(leader)) > 0
    assert bpy.ops.ed.undo_history(item=3) == {"FINISHED"}
    assert bpy.data.objects["Leader"].users_scene


def test_decoding_is_taken_in_any_case(scene, tf, checkpoint):
    _sample_pair(tf)
    assert bpy.ops.topoformer.predict_reaction(
        checkpoint=checkpoint, decoding=" PARALLEL "
    ) == {"FINISHED"}
    assert ", parallel," in bpy.context.scene.topoformer.status
    with pytest.raises(RuntimeError, match="autoregressive, parallel, checkpoint"):
        bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, decoding="fast")
    assert "unknown decoding 'fast'" in bpy.context.scene.topoformer.status


def _addon_rna():
    from topoformer_blender import properties

    for cls in properties.classes:
        yield cls.__name__, cls.bl_rna
    for owner in (bpy.types.Scene, bpy.types.Object):
        prop = owner.bl_rna.properties["topoformer"]
        yield owner.__name__, type("Pointer", (), {"properties": [prop]})
    for idname in (
        "topoformer.predict_reaction",
        "topoformer.show_interpenetrations",
        "topoformer.clear_interpenetrations",
        "topoformer.mapping_autofill",
        "topoformer.mapping_clear",
        "import_scene.topoformer_interaction",
        "export_scene.topoformer_gltf",
    ):
        group, name = idname.split(".")
        yield idname, getattr(getattr(bpy.ops, group), name).get_rna_type()


def test_every_property_has_a_tooltip(scene):
    missing = [
        f"{owner}.{prop.identifier}"
        for owner, rna in _addon_rna()
        for prop in rna.properties
        if prop.identifier != "rna_type"
        and not prop.is_hidden
        and not prop.description.strip()
    ]
    assert not missing, missing


def test_a_one_frame_take_imports_with_a_warning(scene, tmp_path, capsys):
    import blender_fixtures as fixtures

    path = fixtures.write_interchange(tmp_path / "one.json", frames=1)
    assert bpy.ops.import_scene.topoformer_interaction(filepath=str(path)) == {
        "FINISHED"
    }
    out = capsys.readouterr().out
    assert "Warning" in out and "Predict Reaction needs at least two" in out, out


def test_a_long_status_is_drawn_whole_over_several_lines(scene, tf):
    """One label cut a 200-character reason off after its first words."""
    from test_panels import _draw

    status = "Predict Reaction failed: " + " ".join(f"reason{k}" for k in range(30))
    bpy.context.scene.topoformer.status = status
    log = _draw(bpy.types.TOPOFORMER_PT_main)
    labels = [kw.get("text", "") for name, _, kw in log if name == "label"]
    start = next(k for k, text in enumerate(labels) if text.startswith("Predict"))
    lines = labels[start:]
    assert len(lines) > 1
    assert all(len(line) <= 60 for line in lines)
    assert " ".join(lines) == status


def test_status_lines_follow_the_region_width(scene):
    from topoformer_blender import panels

    class Region:
        width = 700

    class Context:
        region = Region()
        preferences = bpy.context.preferences

    text = "word " * 80
    wide = panels.status_lines(Context(), text)
    Region.width = 140
    narrow = panels.status_lines(Context(), text)
    assert len(narrow) > len(wide) > 1
