"""Operators: Predict Reaction, Show/Clear interpenetrations, bone-mapping helpers."""

from __future__ import annotations

import contextlib
import os
import re
import threading
import time

import bpy
import numpy as np
from bpy.props import EnumProperty, IntProperty, StringProperty

from . import bridge, compat, properties, scene


# --------------------------------------------------------------------------- helpers
def frame_range(
    context, which: str = "PANEL", one_frame: bool = False
) -> tuple[int, int]:
    """The scene's frames (``which="SCENE"``) or the panel's range, checked."""
    start, end = _unchecked_range(context, which)
    check_range(start, end, one_frame)
    return start, end


def _unchecked_range(context, which: str = "PANEL") -> tuple[int, int]:
    sc = context.scene
    if which == "SCENE" or sc.topoformer.use_scene_range:
        return sc.frame_start, sc.frame_end
    return sc.topoformer.frame_start, sc.topoformer.frame_end


def range_origin(context, start, end) -> str:
    """Where a Predict's frame range comes from, for its report."""
    if start is not None and end is not None:
        return "the range given to Predict Reaction"
    panel = (
        "the scene's frame range"
        if context.scene.topoformer.use_scene_range
        else "the panel's frame range"
    )
    if start is None and end is None:
        return panel
    given = "start" if start is not None else "end"
    return f"the {given} given to Predict Reaction, the other end from {panel}"


def check_range(start: int, end: int, one_frame: bool = False) -> None:
    """A prediction or flags need two frames: the flags compare consecutive frames. One
    frame (``one_frame``) is still a pose to export."""
    if end < start:
        raise ValueError(f"frame range {start}–{end} is empty")
    if end == start and not one_frame:
        raise ValueError(
            f"frame range {start}–{end} has one frame: choose at least two (the "
            "interpenetration flags compare consecutive frames)"
        )


def leader_object(context, name: str = "") -> bpy.types.Object:
    obj = bpy.data.objects.get(name) if name else context.scene.topoformer.leader
    if obj is None:
        what = f"'{name}'" if name else "(none chosen)"
        raise ValueError(
            f"leader armature {what} not found: choose it in the TopoFormer panel"
        )
    if obj.type != "ARMATURE":
        raise ValueError(f"'{obj.name}' is a {obj.type.lower()}, not an armature")
    if not obj.users_scene:
        # X ▸ Delete unlinks it from every scene; the panel's pointer keeps it alive.
        raise ValueError(
            f"leader armature '{obj.name}' was deleted: choose another leader in the "
            "TopoFormer panel"
        )
    return obj


def person_flags(tf, layout: str, pair_flags) -> tuple[np.ndarray, np.ndarray]:
    """Per-person per-chain flags ``[T, 6]`` from the core's ``limb_flags`` (frame t+1 of a
    chain is flagged when the transition t → t+1 flags a pair with that chain)."""
    res = tf.limb_flags(layout, pair_flags)
    return np.asarray(res["leader"], dtype=bool), np.asarray(
        res["follower"], dtype=bool
    )


def ground_truth(leader: bpy.types.Object, frames: np.ndarray):
    """Ground truth (leader, follower) for ``frames``, re-read from the leader's source with
    the core's readers, or (None, reason) where there is none. ``leader`` is the armature
    that drives the prediction: when that is the take's follower (the roles reversed in the
    panel), the take's follower is the ground truth of the leader and the other way round,
    since AIF is not symmetric in the two people."""
    from . import io_import

    props = leader.topoformer
    tf = bridge.module()
    if props.source_format == "synthetic":
        data = tf.synthetic_sample()
    elif props.source:
        paths = [bpy.path.abspath(props.source)]
        if props.source_follower:
            paths.append(bpy.path.abspath(props.source_follower))
        missing = [p for p in paths if not os.path.isfile(p)]
        if missing:
            return None, f"its source file {missing[0]} is missing"
        data = io_import.read_interaction(
            paths,
            props.source_format or "AUTO",
            to_layout=props.source_layout,
            to_fps=props.source_fps,
            bvh={
                # Stored in single precision: back to the value that was given.
                "unit_to_metres": float(f"{props.source_bvh_unit:.7g}"),
                "up": props.source_bvh_up,
                "check_height": props.source_bvh_check_height,
            },
        )
    else:
        return None, "the leader was not imported from a dataset file"
    total = np.asarray(data["leader"]).shape[0]
    first, why = source_first_frame(leader, total)
    if first is None:
        return None, why
    offset = frames - first
    if offset.min() < 0 or offset.max() >= total:
        why = (
            f"frames {frames[0]}–{frames[-1]} lie outside the source's {total} frames, "
            f"which are at frames {first}–{first + total - 1}"
        )
        return None, why
    people = (np.asarray(data["leader"])[offset], np.asarray(data["follower"])[offset])
    if props.role == "FOLLOWER":
        people = people[::-1]
    return people, ""


#: Largest coordinate difference (metres) between the sampled leader and its source's
#: poses before it counts as edited. The unedited round trip (read, key, evaluate) is off by
#: about 1e-6 m (measured on SBU takes); an animator's edit is centimetres or more.
LEADER_EDIT_TOLERANCE = 0.01


def edited_leader_note(leader: bpy.types.Object, motion, source_motion) -> str:
    """Why the file's pair is not the ground truth of the sampled ``motion`` (world space)
    when the leader no longer plays its source's poses (its keys edited), else "". Compared
    in the leader's own space: moving, turning or parenting the pair is not an edit."""
    local = np.asarray(scene.world_to_object(leader, motion), dtype=np.float64)
    off = float(np.abs(local - np.asarray(source_motion, dtype=np.float64)).max())
    if off <= LEADER_EDIT_TOLERANCE:
        return ""
    return (
        f"'{leader.name}' was edited: its motion differs from its source file by up to "
        f"{off:.3f} m (largest coordinate difference), so the file's pair is not its "
        "ground truth"
    )


def keys_outside(
    leader: bpy.types.Object, start: int, end: int, origin: str
) -> tuple[str, bool]:
    """A note when the frames predicted and the leader's keys differ, and whether it is
    a warning: beyond its keys the leader holds its first or last pose, which the model
    takes for a person standing still; keys beyond the range (another pair's scene range,
    a frame range set for a shot) are only said."""
    target = compat.assigned_action(leader)
    if target is None:
        return "", False
    first, last = (round(f) for f in target.action.frame_range)
    notes = []
    outside = []
    if start < first:
        outside.append(f"{start}–{min(end, first - 1)}")
    if end > last:
        outside.append(f"{max(start, last + 1)}–{end}")
    if outside:
        notes.append(
            f"frames {' and '.join(outside)} lie outside '{leader.name}''s keys "
            f"({first}–{last}): there the leader holds its first or last pose"
        )
    if first < start or last > end:
        notes.append(
            f"'{leader.name}' is keyed on frames {first}–{last}; only {start}–{end} were "
            f"predicted ({origin})"
        )
    return "; ".join(notes), bool(outside)


def source_first_frame(leader: bpy.types.Object, total: int) -> tuple[int | None, str]:
    """The scene frame of the source's first pose: where the leader's imported keys now
    begin when the animator has moved them as a whole (still one key per source frame),
    else the frame it was imported at; shifted by the NLA strip the take was pushed down
    to. None and the reason where the NLA plays it other than one shifted copy."""
    target = compat.assigned_action(leader)
    if target is not None:
        return _first_key(target.action, total, leader), ""
    strips = _playing_strips(leader)
    if not strips:
        return leader.topoformer.frame_start, ""
    if len(strips) > 1:
        return None, (
            f"'{leader.name}' plays {len(strips)} NLA strips, so which source frame is at "
            "which scene frame is not known"
        )
    strip = strips[0]
    if abs(strip.scale - 1.0) > 1e-6 or abs(strip.repeat - 1.0) > 1e-6:
        return None, (
            f"'{leader.name}''s NLA strip '{strip.name}' is scaled or repeated (scale "
            f"{strip.scale:g}, repeat {strip.repeat:g}), so its frames are not the source's"
        )
    first = _first_key(strip.action, total, leader) if strip.action else None
    if first is None:
        first = leader.topoformer.frame_start
    return round(strip.frame_start + first - strip.action_frame_start), ""


def _first_key(action, total: int, leader: bpy.types.Object) -> int:
    if "topoformer" in action:
        first, last = action.frame_range
        if round(last - first) + 1 == total:
            return round(first)
    return leader.topoformer.frame_start


def _playing_strips(obj: bpy.types.Object) -> list:
    """The NLA strips Blender evaluates for ``obj`` (none when its NLA is off)."""
    ad = obj.animation_data
    if ad is None or not ad.use_nla:
        return []
    tracks = [t for t in ad.nla_tracks if not t.mute]
    # A soloed track is the only one played.
    tracks = [t for t in tracks if t.is_solo] or tracks
    return [strip for track in tracks for strip in track.strips if not strip.mute]


def interaction_flags(
    context,
    leader: bpy.types.Object,
    follower: bpy.types.Object,
    frames_range: tuple[int, int] | None = None,
    sampled: tuple | None = None,
):
    """Evaluate both people over ``frames_range`` (default: the panel's range) and ask the
    core for flags. ``sampled`` is ``(frames, leader, follower)`` the caller has just
    evaluated (Predict: the leader it sampled and the follower it keyed), used where its
    frames are these: sampling a long take costs seconds.

    AIF definition (prediction vs ground truth) where the follower holds a prediction and
    the leader's source file gives ground truth; the ground-truth-free variant otherwise.
    Returns a dict: frames, leader/follower ``[T, 6]`` per-chain flags aligned to frames,
    pair flags, mean, kind ("aif" or "ground-truth-free"), note, the sampled motions and
    whether they came from the sampling cache (``scene.sample_joints_cached``).
    A one-frame ``frames_range`` (an export of a still pose) has no frame transition and
    so no flags: kind "no", ``pair_flags`` None.
    """
    tf = bridge.module()
    if frames_range is None:
        start, end = frame_range(context)
    else:
        start, end = frames_range
        check_range(start, end, one_frame=True)
    frames = np.arange(start, end + 1)
    layout, _, _ = scene.joint_sources(leader)
    flayout, _, _ = scene.joint_sources(follower)
    if layout != flayout:
        raise ValueError(f"leader layout {layout} and follower layout {flayout} differ")
    cached = False
    if sampled is not None and np.array_equal(sampled[0], frames):
        a, b = sampled[1], sampled[2]
    else:
        # An unchanged pair (Show again, then Export) is not evaluated frame by frame
        # again: the joints sampled last time, while nothing they depend on has changed.
        (a, b), cached = scene.sample_joints_cached(context, [leader, follower], frames)
    if len(frames) == 1:
        none = np.zeros((1, tf.CHAINS), dtype=bool)
        return {
            "frames": frames,
            "leader": none,
            "follower": none.copy(),
            "pair_flags": None,
            "mean": 0.0,
            "kind": "no",
            "note": "one frame has no frame transitions to flag",
            "motion": (a, b),
            "layout": layout,
            "cached": cached,
        }
    note = ""
    gt = None
    if follower.topoformer.predicted:
        gt, note = ground_truth(leader, frames)
    if gt is not None:
        note = edited_leader_note(leader, a, gt[0])
        gt = None if note else gt
    if gt is not None:
        res = tf.aif(layout, a, b, gt[0], gt[1])
        kind = "aif"
    else:
        res = tf.interpenetration_flags(layout, a, b)
        kind = "ground-truth-free"
    la, fa = person_flags(tf, layout, res["flags"])
    # Flags of frame transitions (T-1 rows) mark the later frame of each transition.
    pad = len(frames) - la.shape[0]
    if pad < 0:
        raise ValueError(
            f"core returned {la.shape[0]} flag rows for {len(frames)} frames"
        )
    la = np.concatenate([np.zeros((pad, la.shape[1]), bool), la])
    fa = np.concatenate([np.zeros((pad, fa.shape[1]), bool), fa])
    return {
        "frames": frames,
        "leader": la,
        "follower": fa,
        "pair_flags": np.asarray(res["flags"], dtype=bool),
        "mean": float(res["mean"]),
        "kind": kind,
        "note": note,
        "motion": (a, b),
        "layout": layout,
        "cached": cached,
    }


def _chain_materials(obj: bpy.types.Object, chains: int) -> tuple[dict, str]:
    """``obj``'s chain materials by chain number, and why some or all of its limbs cannot
    be coloured ("" when every chain can)."""
    mats = {int(m["topoformer_chain"]): m for m in scene.person_materials(obj)}
    mats = {k: m for k, m in mats.items() if 0 <= k < chains}
    if len(mats) == chains:
        return mats, ""
    if mats:
        return mats, (
            f"'{obj.name}' has limbs for {len(mats)} of its {chains} chains (the others "
            "were deleted), so only those are coloured"
        )
    if not scene.is_built_person(obj):
        return mats, (
            f"'{obj.name}' is not an armature built by TopoFormer (your own rig, with a "
            "bone mapping), so it has no limb meshes to colour"
        )
    if obj.topoformer.role == "FOLLOWER" and obj.topoformer.predicted:
        how = "delete it and Predict Reaction builds a new follower with limbs"
    else:
        how = "import the take again to get them back"
    return mats, f"'{obj.name}' has no limb meshes (they were deleted): {how}"


def show_interpenetrations(context, sampled: tuple | None = None) -> dict:
    """Key the limbs' flag colours of the panel's pair (``sampled``: as in
    :func:`interaction_flags`)."""
    props = context.scene.topoformer
    leader = leader_object(context)
    follower = scene.partner_of(leader)
    if follower is None:
        raise ValueError(
            f"'{leader.name}' has no follower yet: import or predict one first"
        )
    res = interaction_flags(context, leader, follower, sampled=sampled)
    people = ((leader, res["leader"]), (follower, res["follower"]))
    # Both people are checked before either is coloured: whoever has limbs is coloured,
    # the other is named with the reason (a custom rig, deleted limbs).
    found = [_chain_materials(obj, flags.shape[1]) for obj, flags in people]
    skipped = [why for _, why in found if why]
    if not any(mats for mats, _ in found):
        raise ValueError(f"nothing to colour: {'; '.join(skipped)}")
    for obj, _ in people:
        # A pair duplicated with Shift+D shares the chain materials with its original.
        scene.own_materials(obj)
    for obj, flags in people:
        mats, _ = _chain_materials(obj, flags.shape[1])
        for k, mat in mats.items():
            scene.key_flag_colors(mat, res["frames"], flags[:, k])
    properties.set_show_interpenetrations_quietly(props, True)
    n = int(res["leader"].any(axis=1).sum() + res["follower"].any(axis=1).sum())
    props.status = (
        f"{res['kind']} flags: mean {res['mean']:.4f}, {n} flagged person-frames"
    )
    if res["note"]:
        props.status += f" (no ground truth: {res['note']})"
    if skipped:
        props.status += f"; not all coloured: {'; '.join(skipped)}"
    res["skipped"] = skipped
    return res


def clear_interpenetrations(context) -> None:
    leader = leader_object(context)
    for obj in (leader, scene.partner_of(leader)):
        if obj is not None:
            # Clearing a material another pair shares would clear that pair too.
            scene.own_materials(obj)
            for mat in scene.person_materials(obj):
                scene.clear_flag_colors(mat)
    properties.set_show_interpenetrations_quietly(context.scene.topoformer, False)
    context.scene.topoformer.status = "Interpenetration colours cleared"


def _key_follower(context, leader, layout, pred, start, action, kept=None):
    """Create the follower, or give the existing one a NEW action, for ``pred``.

    Only a follower the add-on built is re-keyed; any other partner (an animator's own rig)
    is left as it is and the prediction gets a new armature. Returns (follower, note);
    ``kept`` gets the earlier predictions kept because the animator changed them.
    """
    name = f"Follower predicted {action}"
    note = ""
    # The prediction is keyed one frame per scene frame.
    fps = context.scene.render.fps / context.scene.render.fps_base
    deleted = scene.remove_deleted_partner(leader)
    if deleted:
        note = f"the deleted follower '{deleted}' was replaced by a new one"
    follower = leader.topoformer.partner
    if follower is not None and not scene.is_built_person(follower):
        note = (
            f"'{follower.name}' is not an armature built by TopoFormer and was left as it "
            "is; the prediction is on a new armature"
        )
        follower = None
    if follower is None:
        collection = leader.users_collection[0] if leader.users_collection else None
        collection = collection or context.scene.collection
        follower = scene.build_person(
            context, "Follower", "FOLLOWER", layout, pred, fps, start, collection, name
        )
        follower.data[scene.PREDICTED_KEY] = True
        follower.topoformer.partner = leader
        leader.topoformer.partner = follower
    else:
        # `pred` is in world space; the follower's keys are in its own, which the
        # animator may have moved, rotated or parented with the leader.
        local = scene.world_to_object(follower, pred)
        scene.update_person(
            context, follower, layout, local, fps, start, name, kept=kept
        )
    follower.topoformer.predicted = True
    follower.topoformer.action_label = action
    return follower, note


def body_source(context, leader, layout: str, keep_body: bool | None):
    """The follower armature whose body the prediction should keep, or None for the
    model's own body. ``keep_body`` None means the panel's choice."""
    if keep_body is None:
        keep_body = context.scene.topoformer.keep_follower_body
    if not keep_body:
        return None
    follower = scene.partner_of(leader)
    if follower is None:
        raise ValueError(
            f"'Keep follower's body' is on but '{leader.name}' has no follower yet: import "
            "one or predict once without it"
        )
    if follower.type != "ARMATURE" or scene.joint_sources(follower)[0] != layout:
        raise ValueError(
            f"'Keep follower's body': follower '{follower.name}' is not a {layout} armature"
        )
    return follower


#: What Predict's ``decoding`` accepts, in any case ("checkpoint": the checkpoint's own).
DECODINGS = ("autoregressive", "parallel", "checkpoint")


class PredictionCancelled(Exception):
    """Esc pressed while the model predicted: nothing was keyed."""


class ModelStep:
    """The model's part of a prediction, the one that takes seconds to minutes on a long
    take: ``run(progress)`` returns the prediction, calling ``progress(done, total)``
    after each predicted window (an exception it raises stops the model and is raised by
    ``run``); ``show(fraction)`` moves Blender's progress bar (main thread only)."""

    def __init__(self, run, show):
        self.run = run
        self.show = show


def predict(context, *args, **kwargs) -> dict:
    """Predict the follower for the leader armature (``_predict``'s arguments), all at
    once: headless scripts, tests and the operator's ``execute``. The modal operator
    drives :func:`predict_steps` itself, the model in a thread so that Esc can stop it."""
    steps = predict_steps(context, *args, **kwargs)
    step = next(steps)
    pred, error = None, None
    try:
        pred = step.run(lambda done, total: step.show(done / total))
    except BaseException as exc:  # noqa: BLE001 - raised again by predict_steps
        error = exc
    return finish_steps(steps, pred, None, error)


def finish_steps(steps, pred, context, error=None) -> dict:
    """Resume :func:`predict_steps` after its model step: key ``pred`` (``context``: the
    resuming call's, None for the first one's), or raise the model's ``error`` there, so
    that it cleans up (progress bar, Pose Mode) in a valid context."""
    try:
        steps.send((pred, context, error))
    except StopIteration as done:
        return done.value
    raise RuntimeError("predict_steps went on after keying the prediction")


def predict_steps(context, *args, **kwargs):
    """Predict the follower in steps (a generator): it yields the :class:`ModelStep` once
    the leader is sampled, and takes back ``(prediction, context, error)`` — the context
    of the call that resumes it (None: the first one's still holds) and the model's
    exception, raised there, if it failed — then keys the follower and returns
    :func:`_predict`'s dict (:func:`finish_steps`). Gives back Pose Mode
    where it was started in: the add-on works in Object Mode (it reads evaluated poses and
    rebuilds bones), but only Edit Mode has to be left for that. Edit Mode is not
    re-entered (its edits were written back on leaving)."""
    contexts = [context]
    active = context.view_layer.objects.active
    pose_mode = active is not None and active.mode == "POSE"
    try:
        return (yield from _predict(contexts, *args, **kwargs))
    finally:
        if pose_mode and active.mode != "POSE":
            with contextlib.suppress(RuntimeError, ReferenceError):
                contexts[0].view_layer.objects.active = active
                bpy.ops.object.mode_set(mode="POSE")


def _predict(
    contexts,
    leader_name="",
    checkpoint="",
    action="",
    start=None,
    end=None,
    decoding="",
    keep_body=None,
    on_floor=None,
) -> dict:
    """Predict the follower for the leader armature; create/update the follower armature
    with a NEW action. `decoding` is "autoregressive", "parallel", "checkpoint" (its
    default), in any case, or "" (the panel's choice); `keep_body` True puts the
    prediction on the existing follower's bone lengths, `on_floor` True stands it on the leader's floor (the core's floor step), False keeps
    the network's height; None takes the panel's choice for either. Returns timing and
    metric figures. A generator (:func:`predict_steps`); ``contexts[0]`` is the context,
    replaced by the one of the call that resumes it after the model."""
    context = contexts[0]
    t0 = time.perf_counter()
    props = context.scene.topoformer
    # The panel's identifiers are upper-case and scripts pass lower-case ones: both go.
    decoding = (decoding or "").strip().lower()
    if decoding and decoding not in DECODINGS:
        raise ValueError(
            f"unknown decoding '{decoding}': use {', '.join(DECODINGS)} (or leave it empty "
            "for the panel's choice)"
        )
    if not decoding and props.decoding != "CHECKPOINT":
        decoding = props.decoding.lower()
    if decoding == "checkpoint":
        decoding = ""
    tf = bridge.module()
    leader = leader_object(context, leader_name)
    layout, _, _ = scene.joint_sources(leader)
    model = bridge.load_model(checkpoint or props.checkpoint)
    if str(model.layout) != layout:
        raise ValueError(
            f"checkpoint is for the {model.layout} layout but leader '{leader.name}' is "
            f"{layout}: choose a matching checkpoint, or import the take again with 'For "
            "the checkpoint' (--for-checkpoint in the headless scripts; ExPI and CHI3D "
            "takes are retargeted to kinect15)"
        )
    sc = context.scene
    scene_fps = sc.render.fps / sc.render.fps_base
    model_fps = float(model.fps)
    # The core decides whether the scene's rate is the model's (its rule: a rounded rate
    # is, NTSC's 29.97 against 30 is not); if not, it resamples the leader to the model's
    # rate and the prediction back to the scene's.
    resampled = model.resamples(scene_fps)
    labels = list(model.labels)
    # By name, against the model actually loaded (the panel's enum is resolved against the
    # panel's checkpoint, which the operator's `checkpoint` may override); no choice made
    # means the first class, as the chooser shows it.
    action = action or props.action_name or labels[0]
    if action not in labels:
        raise ValueError(
            f"interaction class '{action}' is not in the checkpoint (labels: {', '.join(labels)})"
        )
    origin = range_origin(context, start, end)
    if start is None or end is None:
        # One end given (a script, or Adjust Last Operation): the other is the panel's.
        panel_start, panel_end = _unchecked_range(context)
        start = panel_start if start is None else start
        end = panel_end if end is None else end
    check_range(start, end)
    frames = np.arange(start, end + 1)
    body_of = body_source(context, leader, layout, keep_body)
    # Shown by the toggle or by the operators: the colours then belong to the pair as it
    # was, and the follower's materials (reused by the rebuild) would keep them.
    colours_shown = props.show_interpenetrations or scene.pair_shows_flag_colors(leader)
    scene.ensure_object_mode(context)
    wm = context.window_manager
    wm.progress_begin(0, 100)
    try:
        people = [leader] if body_of is None else [leader, body_of]
        motion, *body_motion = scene.sample_joints(
            context, people, frames, progress=lambda x: wm.progress_update(50 * x)
        )
        t1 = time.perf_counter()
        wm.progress_update(50)
        if on_floor is None:
            on_floor = not props.keep_model_height
        step = ModelStep(
            lambda progress: model.predict(
                motion,
                action,
                decoding or None,
                fps=scene_fps,
                floor_contact=on_floor,
                progress=progress,
            ),
            # A long take or autoregressive decoding takes seconds to a minute: the
            # window by window count moves the bar through that.
            lambda fraction: wm.progress_update(50 + 30 * fraction),
        )
        pred, resumed, error = yield step
        if resumed is not None:
            # A modal operator's later call: its context is the one valid now.
            contexts[0] = context = resumed
            wm = context.window_manager
        if error is not None:
            raise error
        pred = np.ascontiguousarray(pred, dtype=np.float32)
        if body_motion:
            lengths = tf.bone_lengths(layout, body_motion[0])
            pred = tf.with_bone_lengths(layout, pred, lengths)
            if on_floor:
                # The body step keeps the root, so new leg lengths move the feet: back
                # onto the leader's floor, as the model's own step put them.
                pred = tf.on_floor_of(pred, motion)
            pred = np.ascontiguousarray(pred, dtype=np.float32)
        t2 = time.perf_counter()
        wm.progress_update(80)
        kept = []
        follower, note = _key_follower(
            context, leader, layout, pred, int(start), action, kept
        )
        if (
            leader.topoformer.role == "FOLLOWER"
            and follower.topoformer.role == "LEADER"
        ):
            # The panel's leader is the take's follower: the prediction goes on its
            # partner, the take's leader, whose imported action is kept.
            swapped = (
                f"'{leader.name}' is the take's follower, so the take's leader "
                f"'{follower.name}' now plays the predicted reaction (its imported action "
                "is kept)"
            )
            note = f"{note}; {swapped}" if note else swapped
        action_block = follower.animation_data.action
        action_block["topoformer_checkpoint"] = bridge.resolve_checkpoint(
            checkpoint or props.checkpoint
        )
        action_block["topoformer_action"] = action
        # Last: its name and keys as keyed, to tell an animator's edits from them later.
        scene.mark_prediction(action_block)
        wm.progress_update(100)
    finally:
        wm.progress_end()
    t3 = time.perf_counter()
    notes = [note] if note else []
    warn = bool(note)
    take_label = leader.topoformer.action_label
    if take_label and action != take_label:
        # The class is the scene's: it may still be another pair's take's.
        notes.append(
            f"'{action}' is not the class of '{leader.name}''s take ('{take_label}')"
        )
        warn = True
    # Not a warning: keeping the animator's work is what was wanted.
    notes.extend(
        f"kept the earlier prediction '{name}' (fake user): it was keyed before the "
        "add-on tracked edits, so whether you edited it is not known"
        if how == "untracked"
        else f"kept your {how} '{name}' (fake user)"
        for name, how in kept
    )
    uncovered, beyond_keys = keys_outside(leader, int(start), int(end), origin)
    if uncovered:
        notes.append(uncovered)
        warn = warn or beyond_keys
    # The metric is a report on a prediction already keyed: a source file that can no
    # longer be read costs the AIF figure (said in the report), not the prediction.
    try:
        gt, why = ground_truth(leader, frames)
    except Exception as exc:  # noqa: BLE001 - any reader error becomes the note
        gt, why = None, f"its source file could not be read again ({exc})"
        warn = True
    if gt is not None:
        why = edited_leader_note(leader, motion, gt[0])
        gt = None if why else gt
    if gt is not None:
        metric = tf.aif(layout, motion, pred, gt[0], gt[1])
        kind = "AIF"
    else:
        metric = tf.interpenetration_flags(layout, motion, pred)
        kind = "ground-truth-free interpenetration"
        notes.append(f"no ground truth: {why}")
    if colours_shown:
        # The colours shown belonged to the previous follower: recompute them.
        try:
            # The follower was keyed from `pred` a moment ago: no second sampling.
            shown = show_interpenetrations(context, sampled=(frames, motion, pred))
            notes.extend(f"not coloured: {why}" for why in shown["skipped"])
        except Exception as exc:  # noqa: BLE001
            # Unticks the toggle too: nothing is shown.
            clear_interpenetrations(context)
            notes.append(f"interpenetration colours cleared ({exc})")
            warn = True
    return {
        "follower": follower,
        "leader_name": leader.name,
        "prediction": pred,
        "leader_motion": motion,
        "frames": frames,
        "kind": kind,
        "mean": float(metric["mean"]),
        "note": "; ".join(notes),
        "warn": warn,
        "seconds": time.perf_counter() - t0,
        "seconds_sample": t1 - t0,
        "seconds_model": t2 - t1,
        "seconds_keys": t3 - t2,
        "action": follower.animation_data.action.name,
        "decoding": decoding or model.decoding,
        "label": action,
        "resampled": (
            f"{scene_fps:g} → {model_fps:g} → {scene_fps:g} fps" if resampled else ""
        ),
        "body": "the follower's" if body_motion else "the model's",
        "height": "the leader's floor" if on_floor else "the model's height",
    }


# --------------------------------------------------------------------------- operators
#: Options of an operator's override of a panel setting: a value given once (a script, or
#: Adjust Last Operation) must not be remembered and override the panel at later clicks.
_SKIP_SAVE = {"SKIP_SAVE"}


def _action_search(self, context, edit_text):
    """The labels of the checkpoint the operator would use (its own, else the panel's), as
    suggestions in Adjust Last Operation; any text is still accepted (and checked)."""
    checkpoint = self.checkpoint or context.scene.topoformer.checkpoint
    labels = bridge.cached_labels(checkpoint) or []
    return [label for label in labels if edit_text.lower() in label.lower()]


def _decoding_search(self, context, edit_text):
    return [d for d in DECODINGS if edit_text.lower() in d]


class ModelJob:
    """A :class:`ModelStep` run in a thread: ``cancel()`` makes its progress callback
    raise :class:`PredictionCancelled` at the next predicted window, which stops the
    model (the core stops when the callback raises); ``done()``, then ``result`` or
    ``error``. The thread touches no Blender data: ``fraction`` is for the main thread to
    show."""

    def __init__(self, step: ModelStep):
        self.fraction = 0.0
        self.result = None
        self.error = None
        self._cancelled = threading.Event()
        self._thread = threading.Thread(
            target=self._work, args=(step,), name="TopoFormer predict", daemon=True
        )
        self._thread.start()

    def _progress(self, done: int, total: int) -> None:
        if self._cancelled.is_set():
            raise PredictionCancelled(f"cancelled after {done} of {total} windows")
        self.fraction = done / total

    def _work(self, step: ModelStep) -> None:
        try:
            self.result = step.run(self._progress)
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            self.error = exc

    def cancel(self) -> None:
        self._cancelled.set()

    def done(self) -> bool:
        return not self._thread.is_alive()

    def wait(self, timeout: float | None = None) -> bool:
        self._thread.join(timeout)
        return self.done()


def _say(context, text: str | None) -> None:
    """The status bar's text while the model runs (None: Blender's own again)."""
    workspace = getattr(context, "workspace", None)
    if workspace is not None:
        workspace.status_text_set(text)


class TOPOFORMER_OT_predict_reaction(bpy.types.Operator):
    """Predict the follower's reaction to the leader armature with the TopoFormer model"""

    bl_idname = "topoformer.predict_reaction"
    bl_label = "Predict Reaction"
    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012

    leader: StringProperty(
        name="Leader",
        description="Leader armature (empty = panel's)",
        options=_SKIP_SAVE,
    )
    checkpoint: StringProperty(
        name="Checkpoint",
        description="Checkpoint (empty = panel's / shipped)",
        subtype="FILE_PATH",
        options=compat.BLEND_RELATIVE_PATH | _SKIP_SAVE,
    )
    action: StringProperty(
        name="Interaction",
        description="Class label (empty = panel's)",
        options=_SKIP_SAVE,
        search=_action_search,
        search_options={"SUGGESTION"},
    )
    frame_start: IntProperty(
        name="Start", default=-1, description="-1 = panel's range", options=_SKIP_SAVE
    )
    frame_end: IntProperty(
        name="End", default=-1, description="-1 = panel's range", options=_SKIP_SAVE
    )
    decoding: StringProperty(
        name="Decoding",
        description=(
            "autoregressive, parallel or checkpoint, in any case (empty = panel's)"
        ),
        options=_SKIP_SAVE,
        search=_decoding_search,
        search_options={"SUGGESTION"},
    )
    body: EnumProperty(
        name="Body",
        description="Whose proportions the predicted follower gets",
        items=(
            ("PANEL", "Panel's choice", "As 'Keep follower's body' in the panel"),
            ("FOLLOWER", "Follower's", "The existing follower's bone lengths"),
            ("MODEL", "Model's", "The average body the model learnt"),
        ),
        default="PANEL",
        options=_SKIP_SAVE,
    )
    floor: EnumProperty(
        name="Floor",
        description="Where the predicted follower stands",
        items=(
            ("PANEL", "Panel's choice", "As 'Keep model's height' in the panel"),
            ("LEADER", "Leader's floor", "Shifted onto the leader's floor"),
            ("MODEL", "Model's height", "The height the network predicts"),
        ),
        default="PANEL",
        options=_SKIP_SAVE,
    )

    def _arguments(self) -> tuple:
        start = self.frame_start if self.frame_start >= 0 else None
        end = self.frame_end if self.frame_end >= 0 else None
        return (
            self.leader,
            self.checkpoint,
            self.action,
            start,
            end,
            self.decoding,
            {"PANEL": None, "FOLLOWER": True, "MODEL": False}[self.body],
            {"PANEL": None, "LEADER": True, "MODEL": False}[self.floor],
        )

    def execute(self, context):
        try:
            res = predict(context, *self._arguments())
        except Exception as exc:  # noqa: BLE001 - every error becomes a report
            return self._failed(context, exc)
        return self._finished(context, res)

    def invoke(self, context, event):
        """From the UI: the model runs in a thread while this operator waits modally,
        so Esc stops it (between two predicted windows) and nothing is keyed. Without a
        window (background Blender, scripts) the prediction runs at once, as ``execute``."""
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            self._steps = predict_steps(context, *self._arguments())
            self._step = next(self._steps)
        except Exception as exc:  # noqa: BLE001
            return self._failed(context, exc)
        self._job = ModelJob(self._step)
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        _say(context, "Predict Reaction: the model is predicting (Esc cancels)")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC" and event.value == "PRESS":
            self._job.cancel()
            _say(context, "Predict Reaction: cancelling after the current window…")
        if event.type == "TIMER":
            self._step.show(self._job.fraction)
            if self._job.done():
                return self._resume(context)
        # Every other event is swallowed: the scene must not change under the prediction.
        return {"RUNNING_MODAL"}

    def _resume(self, context):
        context.window_manager.event_timer_remove(self._timer)
        _say(context, None)
        try:
            res = finish_steps(self._steps, self._job.result, context, self._job.error)
        except PredictionCancelled:
            msg = "Predict Reaction cancelled (Esc): nothing was keyed"
            context.scene.topoformer.status = msg
            self.report({"INFO"}, msg)
            return {"CANCELLED"}
        except Exception as exc:  # noqa: BLE001
            return self._failed(context, exc)
        return self._finished(context, res)

    def cancel(self, context):
        """Blender ends the modal operator (its window closed): the model is stopped and
        the prediction dropped, cleaning up as a cancelled one."""
        self._job.cancel()
        self._job.wait()
        context.window_manager.event_timer_remove(self._timer)
        with contextlib.suppress(Exception):
            finish_steps(
                self._steps, None, context, PredictionCancelled("window closed")
            )

    def _failed(self, context, exc):
        # The status line under the button must not keep showing an earlier success.
        context.scene.topoformer.status = f"Predict Reaction failed: {exc}"
        self.report({"ERROR"}, f"Predict Reaction failed: {exc}")
        return {"CANCELLED"}

    def _finished(self, context, res):
        msg = (
            f"Predicted '{res['follower'].name}' for '{res['leader_name']}': "
            f"{len(res['frames'])} frames of '{res['label']}' in "
            f"{res['seconds']:.2f} s "
            f"(model {res['seconds_model']:.2f} s, {res['decoding']}, "
            f"{res['body']} body, on {res['height']}"
            + (f", resampled {res['resampled']}" if res["resampled"] else "")
            + "); "
            f"{res['kind']} {res['mean']:.4f}"
        )
        if res["note"]:
            msg += f" ({res['note']})"
        context.scene.topoformer.status = msg
        self.report({"WARNING"} if res["warn"] else {"INFO"}, msg)
        return {"FINISHED"}


class TOPOFORMER_OT_show_interpenetrations(bpy.types.Operator):
    """Key limb colours red on the frames where the core flags their chain pair"""

    bl_idname = "topoformer.show_interpenetrations"
    bl_label = "Show Interpenetrations"
    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012

    def execute(self, context):
        try:
            res = show_interpenetrations(context)
        except Exception as exc:  # noqa: BLE001
            context.scene.topoformer.status = f"Show interpenetrations failed: {exc}"
            self.report({"ERROR"}, f"Show interpenetrations failed: {exc}")
            return {"CANCELLED"}
        level = {"WARNING"} if res["skipped"] else {"INFO"}
        self.report(level, context.scene.topoformer.status)
        return {"FINISHED"}


class TOPOFORMER_OT_clear_interpenetrations(bpy.types.Operator):
    """Remove the interpenetration colours"""

    bl_idname = "topoformer.clear_interpenetrations"
    bl_label = "Clear Interpenetrations"
    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012

    def execute(self, context):
        try:
            clear_interpenetrations(context)
        except Exception as exc:  # noqa: BLE001
            context.scene.topoformer.status = f"Clear interpenetrations failed: {exc}"
            self.report({"ERROR"}, f"Clear interpenetrations failed: {exc}")
            return {"CANCELLED"}
        return {"FINISHED"}


def _norm(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def _table_matches(layout: str, names: list[str]) -> list[str | None]:
    """Per layout joint, the bone the core's BVH joint-name table maps to it (None where it
    finds none, or for every joint of a layout that has no table)."""
    tf = bridge.module()
    try:
        return list(tf.match_joint_names(layout, names))
    except tf.TopoformerError:
        return [None] * len(tf.layout(layout)["joints"])


class TOPOFORMER_OT_mapping_autofill(bpy.types.Operator):
    """Fill the bone mapping of the leader armature by matching joint and bone names"""

    bl_idname = "topoformer.mapping_autofill"
    bl_label = "Auto-fill Mapping"
    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012

    def execute(self, context):
        try:
            obj = leader_object(context)
            props = obj.topoformer
            if not props.layout:
                raise ValueError("choose the armature's layout first")
            joints = list(bridge.module().layout(props.layout)["joints"])
        except Exception as exc:  # noqa: BLE001
            self.report({"ERROR"}, f"Auto-fill failed: {exc}")
            return {"CANCELLED"}
        names = [b.name for b in obj.data.bones]
        bones = {_norm(n): n for n in names}
        table = _table_matches(props.layout, names)
        old = {item.joint: (item.bone, item.use_tail) for item in props.mapping}
        props.mapping.clear()
        missing = []
        for k, j in enumerate(joints):
            item = props.mapping.add()
            item.joint = j
            bone, tail = old.get(j, ("", False))
            if not bone:
                # The core's BVH name table first (CMU, Mixamo, Kinect SDK names, as its
                # BVH reader maps them), then a bone named after the joint.
                bone = table[k] or bones.get(_norm(j), "")
            item.bone, item.use_tail = bone, tail
            if not bone:
                missing.append(j)
        if missing:
            self.report(
                {"WARNING"},
                f"No bone found for: {', '.join(missing)}; pick them by hand",
            )
        else:
            self.report({"INFO"}, f"Mapped all {len(joints)} joints")
        return {"FINISHED"}


class TOPOFORMER_OT_mapping_clear(bpy.types.Operator):
    """Clear the bone mapping (bones named after the layout's joints are then used)"""

    bl_idname = "topoformer.mapping_clear"
    bl_label = "Clear Mapping"
    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012

    def execute(self, context):
        try:
            leader_object(context).topoformer.mapping.clear()
        except Exception as exc:  # noqa: BLE001
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"FINISHED"}


classes = (
    TOPOFORMER_OT_predict_reaction,
    TOPOFORMER_OT_show_interpenetrations,
    TOPOFORMER_OT_clear_interpenetrations,
    TOPOFORMER_OT_mapping_autofill,
    TOPOFORMER_OT_mapping_clear,
)


@bpy.app.handlers.persistent
def purge_before_save(*_args):
    """Deleted pairs go before a save rather than live on in the file. Not on undo: the
    data an undo step brings back must stay."""
    try:
        scene.purge_deleted_people()
    except Exception as exc:  # noqa: BLE001 - a save must never fail because of this
        print(f"TopoFormer: deleted people not purged before saving: {exc}")


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    if purge_before_save not in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.append(purge_before_save)


def unregister():
    if purge_before_save in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.remove(purge_before_save)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
