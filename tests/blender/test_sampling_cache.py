"""Show Interpenetrations and the export reuse the joints sampled last time for an unchanged
pair (``scene.sample_joints_cached``), and sample again after any change that moves a
joint: keys, handles, frame range, rest bones, unkeyed transforms. A pair whose poses can
change without any of that (constraints, drivers, NLA, F-curve modifiers) is sampled
every time."""

import bpy
import numpy as np
import pytest
from topoformer_blender import compat, io_export, operators
from topoformer_blender import scene as tscene

#: The real sampling, for the reference flags (not counted).
_SAMPLE_JOINTS = tscene.sample_joints


@pytest.fixture
def samplings(monkeypatch):
    """The frames of every real sampling (``scene.sample_joints``) made."""
    tscene.clear_sampling_cache()
    calls = []
    real = tscene.sample_joints

    def counting(context, objects, frames, progress=None):
        calls.append(list(frames))
        return real(context, objects, frames, progress)

    monkeypatch.setattr(tscene, "sample_joints", counting)
    yield calls
    tscene.clear_sampling_cache()


def _pair(fixture_dir):
    assert bpy.ops.import_scene.topoformer_interaction(
        filepath=str(fixture_dir["overlap"])
    ) == {"FINISHED"}
    return bpy.data.objects["Leader"], bpy.data.objects["Follower"]


def _fresh(leader, follower):
    """The flags of a sampling made now, without the cache."""
    a, b = _SAMPLE_JOINTS(
        bpy.context,
        [leader, follower],
        np.arange(*_range_plus_one()),
    )
    return operators.interaction_flags(
        bpy.context, leader, follower, sampled=(np.arange(*_range_plus_one()), a, b)
    )


def _range_plus_one():
    start, end = operators.frame_range(bpy.context)
    return start, end + 1


def _same_flags(res, want):
    for key in ("leader", "follower", "pair_flags"):
        np.testing.assert_array_equal(res[key], want[key], err_msg=key)


def _root(tf, obj) -> str:
    layout = tf.layout(obj.topoformer.layout)
    return layout["joints"][layout["root"]]


def _root_curves(tf, obj):
    root = _root(tf, obj)
    target = compat.assigned_action(obj)
    path = f'pose.bones["{root}"].location'
    return [target.find_fcurve(path, k) for k in range(3)]


def _show():
    return operators.show_interpenetrations(bpy.context)


def test_an_unchanged_pair_is_sampled_once(scene, tf, fixture_dir, tmp_path, samplings):
    leader, follower = _pair(fixture_dir)
    first = _show()
    assert len(samplings) == 1 and not first["cached"]
    assert first["leader"].any(), "the overlap fixture interpenetrates"
    again = _show()
    assert len(samplings) == 1 and again["cached"]
    _same_flags(again, first)
    # Export of the same range reuses them too, and writes what a fresh sampling gives.
    res = io_export.export_glb(bpy.context, str(tmp_path / "x.glb"))
    assert len(samplings) == 1 and res["cached"]
    _same_flags(res, _fresh(leader, follower))
    # The arrays handed out are the caller's own: changing them changes no later result.
    res["motion"][0][:] = 0.0
    _same_flags(_show(), first)
    assert len(samplings) == 1


def test_an_edited_key_gives_new_flags(scene, tf, fixture_dir, samplings):
    """A stale cache must never be used: every edit below moves a joint."""
    leader, follower = _pair(fixture_dir)
    first = _show()
    assert first["follower"].any()
    # Move every root key of the follower 3 m away: nothing interpenetrates any more.
    for fc in _root_curves(tf, follower):
        for point in fc.keyframe_points:
            point.co[1] += 3.0
        fc.update()
    moved = _show()
    assert len(samplings) == 2 and not moved["cached"]
    assert not moved["follower"].any() and not moved["leader"].any()
    _same_flags(moved, _fresh(leader, follower))
    # Back, one key at a time: a single key's value is an edit too.
    curves = _root_curves(tf, follower)
    for fc in curves:
        for point in fc.keyframe_points:
            point.co[1] -= 3.0
        fc.update()
    back = _show()
    assert len(samplings) == 3
    _same_flags(back, first)
    curves[0].keyframe_points[5].co[1] += 2.0
    curves[0].update()
    one = _show()
    assert len(samplings) == 4 and not one["cached"]
    _same_flags(one, _fresh(leader, follower))


def test_handles_range_rest_and_placement_are_changes(
    scene, tf, fixture_dir, samplings
):
    leader, follower = _pair(fixture_dir)
    _show()
    count = len(samplings)

    def changed():
        nonlocal count
        res = _show()
        assert len(samplings) == count + 1 and not res["cached"]
        count += 1
        _same_flags(res, _fresh(leader, follower))
        assert _show()["cached"]
        assert len(samplings) == count

    # A Bezier key before a gap of five frames, then only its handle moved (frames,
    # values, interpolation kept): both change the frames in the gap.
    fc = _root_curves(tf, follower)[0]
    for _ in range(5):
        fc.keyframe_points.remove(fc.keyframe_points[4])
    changed()
    point = fc.keyframe_points[3]
    point.interpolation = "BEZIER"
    changed()
    point.handle_right_type = "FREE"
    point.handle_right = (point.handle_right[0], point.handle_right[1] + 2.0)
    changed()
    # Extrapolation past the last key (the range reaches beyond the keys below).
    sc = bpy.context.scene
    sc.frame_end += 3
    changed()
    fc.extrapolation = "LINEAR"
    changed()
    # The rest bones: a bone made longer in Edit Mode.
    bpy.context.view_layer.objects.active = follower
    bpy.ops.object.mode_set(mode="EDIT")
    bone = follower.data.edit_bones[0]
    bone.tail = bone.tail + (bone.tail - bone.head) * 0.5
    bpy.ops.object.mode_set(mode="OBJECT")
    changed()
    # The object moved without a key, and an unkeyed pose value.
    follower.location.x += 0.3
    changed()
    follower.pose.bones[_root(tf, follower)].scale = (1.5, 1.5, 1.5)
    changed()
    # A parent moved (the pair placed in a set).
    holder = bpy.data.objects.new("Set", None)
    sc.collection.objects.link(holder)
    follower.parent = holder
    changed()
    holder.location.z += 1.0
    changed()


def _constraint(follower):
    target = bpy.data.objects.new("Target", None)
    bpy.context.scene.collection.objects.link(target)
    con = follower.constraints.new("COPY_LOCATION")
    con.target = target
    con.use_offset = True
    return lambda: setattr(target, "location", (3.0, 3.0, 3.0))


def _bone_constraint(follower):
    target = bpy.data.objects.new("Target", None)
    bpy.context.scene.collection.objects.link(target)
    root = follower.pose.bones[0]
    con = root.constraints.new("COPY_LOCATION")
    con.target = target
    con.use_offset = True
    return lambda: setattr(target, "location", (3.0, 3.0, 3.0))


def _driver(follower):
    fc = follower.driver_add("location", 0)
    fc.driver.type = "SCRIPTED"
    fc.driver.expression = "0.0"

    def change():
        fc.driver.expression = "3.0"

    return change


def _modifier(follower):
    target = compat.assigned_action(follower)
    fc = next(iter(target.fcurves()))
    mod = fc.modifiers.new("GENERATOR")
    mod.coefficients = (0.0, 1.0)
    return lambda: setattr(mod, "coefficients", (3.0, 1.0))


@pytest.mark.parametrize(
    ("setup", "why"),
    [
        (_constraint, "has object constraints"),
        (_bone_constraint, "has constraints"),
        (_driver, "has drivers"),
        (_modifier, "has modifiers"),
    ],
)
def test_poses_that_can_change_without_their_curves_are_sampled_every_time(
    scene, tf, fixture_dir, samplings, setup, why
):
    leader, follower = _pair(fixture_dir)
    change = setup(follower)
    state, reason = tscene.sampling_state(
        bpy.context, [leader, follower], np.arange(*_range_plus_one())
    )
    assert state == "" and why in reason, reason
    first = _show()
    assert not first["cached"]
    # A change the curves do not show (the constraint's target, the driver's
    # expression, the modifier's coefficients).
    change()
    again = _show()
    assert len(samplings) == 2 and not again["cached"]
    _same_flags(again, _fresh(leader, follower))
    assert not np.array_equal(again["motion"][1], first["motion"][1])


def test_nla_strips_are_sampled_every_time(scene, tf, fixture_dir, samplings):
    leader, follower = _pair(fixture_dir)
    ad = follower.animation_data
    track = ad.nla_tracks.new()
    track.strips.new("pushed", 1, ad.action)
    _, reason = tscene.sampling_state(
        bpy.context, [leader, follower], np.arange(*_range_plus_one())
    )
    assert "plays NLA strips" in reason
    _show()
    _show()
    assert len(samplings) == 2


def test_an_excluded_collection_is_refused_as_before(scene, tf, fixture_dir, samplings):
    """The cache does not let a pair through that sampling refuses: an armature in an
    excluded collection is not evaluated by Blender."""
    _, follower = _pair(fixture_dir)
    _show()
    layer = bpy.context.view_layer.layer_collection.children[
        follower.users_collection[0].name
    ]
    layer.exclude = True
    bpy.context.view_layer.update()
    with pytest.raises(ValueError, match="not in the view layer"):
        _show()
