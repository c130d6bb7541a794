"""Predict Reaction: equals the CLI / module prediction, new action, reports, undo."""

import json
import os
import shutil
import subprocess

import bpy
import numpy as np
import pytest
from conftest import ROOT, world_heads
from topoformer_blender import compat


def _label(tf, checkpoint):
    return next(iter(tf.Model(checkpoint).labels))


def _sample_scene(tf):
    from topoformer_blender import io_import

    data = tf.synthetic_sample()
    io_import.add_interaction(bpy.context, data, fmt="synthetic")
    return data


def _assert_follower_follows(tf, layout, expected):
    """The Follower armature's joints equal `expected [T, J, 3]` to 1 mm at 6 frames."""
    follower = bpy.data.objects["Follower"]
    names = list(tf.layout(str(layout))["joints"])
    pick = np.unique(np.linspace(0, expected.shape[0] - 1, 6).round().astype(int))
    got = world_heads(follower, names, bpy.context.scene.frame_start + pick)
    err = np.linalg.norm(got - expected[pick], axis=-1).max()
    assert err < 1e-3, f"{err * 1000:.3f} mm"


def _cli():
    for cand in (
        os.environ.get("TOPOFORMER_CLI"),
        ROOT / "target" / "release" / "topoformer",
        ROOT / "target" / "debug" / "topoformer",
        shutil.which("topoformer"),
    ):
        if cand and os.path.isfile(cand):
            probe = subprocess.run(
                [str(cand), "predict", "--help"],
                check=False,
                capture_output=True,
                text=True,
            )
            if probe.returncode != 0:
                pytest.skip(
                    f"{cand} has no `predict` (built without the model feature)"
                )
            return str(cand)
    return None


def test_predict_equals_module_and_keeps_user_actions(scene, tf, checkpoint):
    data = _sample_scene(tf)
    model = tf.Model(checkpoint)
    if str(model.layout) != str(data["layout"]):
        pytest.skip(
            f"shipped checkpoint is {model.layout}, the sample {data['layout']}"
        )
    label = _label(tf, checkpoint)
    follower = bpy.data.objects["Follower"]
    user_action = follower.animation_data.action
    res = bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, action=label)
    assert res == {"FINISHED"}
    new_action = follower.animation_data.action
    assert new_action != user_action
    assert user_action.name in bpy.data.actions and user_action.use_fake_user
    assert new_action["topoformer_action"] == label
    assert follower.topoformer.predicted
    want = np.asarray(model.predict(np.asarray(data["leader"], np.float32), label))
    _assert_follower_follows(tf, data["layout"], want)
    status = bpy.context.scene.topoformer.status
    assert "Predicted" in status and " s" in status


def test_predict_equals_cli(scene, tf, checkpoint, tmp_path):
    cli = _cli()
    if cli is None:
        pytest.skip(
            "topoformer CLI binary not built (cargo build --release -p topoformer-cli)"
        )
    data = tf.synthetic_sample()
    src = tmp_path / "sample.json"
    tf.write_interaction(str(src), data)
    label = _label(tf, checkpoint)
    out = tmp_path / "cli.json"
    proc = subprocess.run(
        [cli, "predict", "--checkpoint", checkpoint, "--input", str(src), "--action", label,
         "-o", str(out)],
        check=False,
        capture_output=True,
        text=True,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    cli_pred = np.asarray(tf.read(str(out))["follower"])
    bpy.ops.import_scene.topoformer_interaction(filepath=str(src))
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, action=label) == {
        "FINISHED"
    }
    _assert_follower_follows(tf, data["layout"], cli_pred)


def test_predict_without_follower_creates_one(scene, tf, checkpoint, fixture_dir):
    _sample_scene(tf)
    leader = bpy.data.objects["Leader"]
    for child in list(bpy.data.objects["Follower"].children):
        bpy.data.objects.remove(child)
    bpy.data.objects.remove(bpy.data.objects["Follower"])
    leader.topoformer.partner = None
    label = _label(tf, checkpoint)
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, action=label) == {
        "FINISHED"
    }
    follower = leader.topoformer.partner
    assert follower is not None and follower.type == "ARMATURE"
    assert len([c for c in follower.children if c.type == "MESH"]) > 0


def test_mismatched_checkpoint_is_a_report(scene, tf, checkpoint, fixture_dir):
    model = tf.Model(checkpoint)
    other = next(
        f
        for f in ("expi", "chi3d", "sbu")
        if tf.read(str(fixture_dir[f]))["layout"] != model.layout
    )
    bpy.ops.import_scene.topoformer_interaction(filepath=str(fixture_dir[other]))
    with pytest.raises(RuntimeError) as err:
        bpy.ops.topoformer.predict_reaction(
            checkpoint=checkpoint, action=_label(tf, checkpoint)
        )
    assert "Predict Reaction failed" in str(err.value)
    assert "layout" in str(err.value) and "Traceback" not in str(err.value)


def test_unknown_action_is_a_report(scene, tf, checkpoint):
    _sample_scene(tf)
    with pytest.raises(RuntimeError, match="not in the checkpoint"):
        bpy.ops.topoformer.predict_reaction(
            checkpoint=checkpoint, action="no-such-class"
        )


def test_bad_checkpoint_file_is_a_report(scene, tf, tmp_path, fixture_dir):
    """Runs without a trained model: garbage or missing checkpoints are reported."""
    bpy.ops.import_scene.topoformer_interaction(filepath=str(fixture_dir["sbu"]))
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a checkpoint")
    for path in (str(bad), str(tmp_path / "missing.safetensors")):
        before = {a.name for a in bpy.data.actions}
        with pytest.raises(RuntimeError) as err:
            bpy.ops.topoformer.predict_reaction(checkpoint=path, action="x")
        msg = str(err.value)
        assert "Predict Reaction failed" in msg and "Traceback" not in msg
        assert {a.name for a in bpy.data.actions} == before


def test_write_and_read_scene_interaction(scene, tf, fixture_dir, tmp_path):
    """predict.py's output writer gives back the scene's motion through the core."""
    from topoformer_blender import headless

    path = fixture_dir["interchange"]
    bpy.ops.import_scene.topoformer_interaction(filepath=str(path))
    out = tmp_path / "scene.json"
    leader, follower = bpy.data.objects["Leader"], bpy.data.objects["Follower"]
    headless.write_scene_interaction(bpy.context, leader, follower, out)
    back, src = tf.read(str(out)), tf.read(str(path))
    for key in ("leader", "follower"):
        assert np.abs(np.asarray(back[key]) - np.asarray(src[key])).max() < 1e-3
    assert json.loads(out.read_text())["format"] == "topoformer-interaction"
    assert compat.assigned_action(leader) is not None


def test_a_scene_at_another_frame_rate_is_resampled(scene, tf, checkpoint):
    """A 30-fps shot and the 15-fps model: the leader is resampled to the model's rate and
    the prediction back, keyed on every scene frame (the core's `Model.predict(fps=)`)."""
    model = tf.Model(checkpoint)
    data = tf.convert(tf.synthetic_sample(), fps=2 * float(model.fps))
    from topoformer_blender import io_import

    io_import.add_interaction(bpy.context, data, fmt="")
    sc = bpy.context.scene
    assert sc.render.fps / sc.render.fps_base == pytest.approx(2 * model.fps)
    label = _label(tf, checkpoint)
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, action=label) == {
        "FINISHED"
    }
    assert "resampled 30 → 15 → 30 fps" in sc.topoformer.status, sc.topoformer.status
    leader = np.asarray(data["leader"], np.float32)
    want = np.asarray(model.predict(leader, label, fps=2 * float(model.fps)))
    assert want.shape[0] == sc.frame_end - sc.frame_start + 1
    _assert_follower_follows(tf, data["layout"], want)


def test_update_person_keeps_the_users_action_and_data(scene, tf, fixture_dir):
    """What Predict Reaction does to an existing follower, without a model: a NEW action;
    the old action and (if the rest differs) the old armature data survive (fake users)."""
    from topoformer_blender import scene as tscene

    path = fixture_dir["interchange"]
    bpy.ops.import_scene.topoformer_interaction(filepath=str(path))
    follower = bpy.data.objects["Follower"]
    old_action, old_data = follower.animation_data.action, follower.data
    data = tf.read(str(path))
    new_motion = np.asarray(data["follower"], np.float32) * np.float32(
        1.1
    )  # other rest
    action = tscene.update_person(
        bpy.context, follower, "kinect15", new_motion, data["fps"], 1, "New"
    )
    assert follower.animation_data.action == action and action != old_action
    assert old_action.name in bpy.data.actions and old_action.use_fake_user
    assert follower.data != old_data and old_data.use_fake_user
    assert old_data.name in bpy.data.armatures
    names = list(tf.layout("kinect15")["joints"])
    pick = np.array([0, 10, new_motion.shape[0] - 1])
    got = world_heads(follower, names, 1 + pick)
    assert np.linalg.norm(got - new_motion[pick], axis=-1).max() < 1e-3
    # Same rest again: the armature data is reused, only a new action is added.
    data_now = follower.data
    again = tscene.update_person(
        bpy.context, follower, "kinect15", new_motion, data["fps"], 1, "Again"
    )
    assert follower.data == data_now and again != action and action.use_fake_user
    limbs = [c for c in follower.children if c.type == "MESH"]
    assert len(limbs) == len(tf.layout("kinect15")["bones"])


def test_panel_decoding_choice_is_used(scene, tf, checkpoint):
    data = _sample_scene(tf)
    model = tf.Model(checkpoint)
    label = _label(tf, checkpoint)
    leader = np.asarray(data["leader"], np.float32)
    parallel = np.asarray(model.predict(leader, label, "parallel"))
    autoregressive = np.asarray(model.predict(leader, label, "autoregressive"))
    assert np.abs(parallel - autoregressive).max() > 1e-3, "modes should differ"
    bpy.context.scene.topoformer.decoding = "PARALLEL"
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, action=label) == {
        "FINISHED"
    }
    assert "parallel" in bpy.context.scene.topoformer.status
    _assert_follower_follows(tf, data["layout"], parallel)


def test_predict_moves_the_progress_bar_window_by_window(
    scene, tf, checkpoint, monkeypatch
):
    """The model's window count reaches the progress bar (a long take, or autoregressive
    decoding, is seconds to a minute inside the model)."""
    from topoformer_blender import bridge

    _sample_scene(tf)
    label = _label(tf, checkpoint)
    model = bridge.load_model(checkpoint)
    heard = []

    class Watched:
        def __getattr__(self, name):
            return getattr(model, name)

        def predict(self, *args, progress=None, **kwargs):
            def tell(done, total):
                heard.append((done, total))
                return progress(done, total)

            return model.predict(*args, progress=tell, **kwargs)

    monkeypatch.setattr(bridge, "load_model", lambda path: Watched())
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, action=label) == {
        "FINISHED"
    }
    assert heard and heard[-1][0] == heard[-1][1], heard


def test_keep_follower_body_puts_the_reaction_on_the_followers_bones(
    scene, tf, checkpoint
):
    data = _sample_scene(tf)
    model = tf.Model(checkpoint)
    label = _label(tf, checkpoint)
    layout = str(data["layout"])
    leader = np.asarray(data["leader"], np.float32)
    body = np.asarray(tf.bone_lengths(layout, np.asarray(data["follower"], np.float32)))
    on_model_body = np.asarray(model.predict(leader, label))
    # The follower's bones, then back on the leader's floor (new legs move the feet).
    want = np.asarray(
        tf.on_floor_of(tf.with_bone_lengths(layout, on_model_body, body), leader)
    )
    assert np.abs(want - on_model_body).max() > 0.01, "the bodies should differ"
    assert tf.floor_height(want) == pytest.approx(tf.floor_height(leader), abs=1e-4)
    bpy.context.scene.topoformer.keep_follower_body = True
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, action=label) == {
        "FINISHED"
    }
    assert "the follower's body" in bpy.context.scene.topoformer.status
    _assert_follower_follows(tf, layout, want)
    # The operator's own choice overrides the panel's.
    assert bpy.ops.topoformer.predict_reaction(
        checkpoint=checkpoint, action=label, body="MODEL"
    ) == {"FINISHED"}
    assert "the model's body" in bpy.context.scene.topoformer.status
    _assert_follower_follows(tf, layout, on_model_body)


def test_keep_follower_body_without_a_follower_is_a_report(scene, tf, checkpoint):
    _sample_scene(tf)
    leader = bpy.data.objects["Leader"]
    leader.topoformer.partner = None
    before = set(bpy.data.actions)
    with pytest.raises(RuntimeError, match="has no follower yet"):
        bpy.ops.topoformer.predict_reaction(
            checkpoint=checkpoint, action=_label(tf, checkpoint), body="FOLLOWER"
        )
    assert set(bpy.data.actions) == before


@pytest.mark.parametrize("fmt", ["expi", "chi3d"])
def test_import_for_the_checkpoint_then_predict_with_ground_truth(
    scene, tf, checkpoint, fixture_dir, fmt
):
    """An ExPI / CHI3D take imported *for the checkpoint* (retargeted and resampled) runs
    through Predict Reaction, and the ground truth for AIF is re-read the same way."""
    model = tf.Model(checkpoint)
    bpy.context.scene.topoformer.checkpoint = checkpoint
    assert bpy.ops.import_scene.topoformer_interaction(
        filepath=str(fixture_dir[fmt]), match_checkpoint=True
    ) == {"FINISHED"}
    leader = bpy.data.objects["Leader"]
    assert leader.topoformer.layout == str(model.layout)
    sc = bpy.context.scene
    assert abs(sc.render.fps / sc.render.fps_base - float(model.fps)) < 1e-4
    want = tf.convert(
        tf.read(str(fixture_dir[fmt])), str(model.layout), float(model.fps)
    )
    assert sc.frame_end - sc.frame_start + 1 == np.asarray(want["leader"]).shape[0]
    assert bpy.ops.topoformer.predict_reaction(
        checkpoint=checkpoint, action=_label(tf, checkpoint)
    ) == {"FINISHED"}
    status = sc.topoformer.status
    assert "AIF" in status and "no ground truth" not in status, status


def test_the_follower_stands_on_the_leaders_floor_unless_told(scene, tf, checkpoint):
    """A leader on a stage 1 m up gets a follower on the stage, not on the model's floor;
    'Keep model's height' (or the operator's floor=MODEL) leaves the network's height."""
    from topoformer_blender import io_import

    data = tf.synthetic_sample()
    leader = np.asarray(data["leader"], np.float32) + np.float32([0, 0, 1])
    data["leader"], data["follower"] = leader, np.asarray(data["follower"]) + [0, 0, 1]
    io_import.add_interaction(bpy.context, data, fmt="synthetic")
    label = _label(tf, checkpoint)
    layout = str(data["layout"])
    model = tf.Model(checkpoint)
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, action=label) == {
        "FINISHED"
    }
    assert "on the leader's floor" in bpy.context.scene.topoformer.status
    on_floor = np.asarray(model.predict(leader, label))
    assert tf.floor_height(on_floor) == pytest.approx(tf.floor_height(leader), abs=1e-4)
    _assert_follower_follows(tf, layout, on_floor)
    bpy.context.scene.topoformer.keep_model_height = True
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint, action=label) == {
        "FINISHED"
    }
    assert "on the model's height" in bpy.context.scene.topoformer.status
    _assert_follower_follows(
        tf, layout, np.asarray(model.predict(leader, label, floor_contact=False))
    )
    # The operator's own choice overrides the panel's.
    assert bpy.ops.topoformer.predict_reaction(
        checkpoint=checkpoint, action=label, floor="LEADER"
    ) == {"FINISHED"}
    _assert_follower_follows(tf, layout, on_floor)


def test_a_prediction_cancelled_in_the_model_step_keys_nothing(scene, tf, checkpoint):
    """What Esc does in the modal Predict: the model's thread stops at its next window
    (its progress callback raises) and the prediction ends there, the pair untouched."""
    from topoformer_blender import io_import, operators
    from topoformer_blender import scene as tscene

    io_import.add_interaction(bpy.context, tf.synthetic_sample(), fmt="synthetic")
    leader = bpy.data.objects["Leader"]
    follower = tscene.partner_of(leader)
    before = follower.animation_data.action
    actions = set(bpy.data.actions)
    props = bpy.context.scene.topoformer
    props.status = "before"
    steps = operators.predict_steps(bpy.context, checkpoint=checkpoint)
    job = operators.ModelJob(next(steps))
    job.cancel()
    assert job.wait(timeout=300)
    assert isinstance(job.error, operators.PredictionCancelled), job.error
    with pytest.raises(operators.PredictionCancelled, match="cancelled after"):
        operators.finish_steps(steps, job.result, bpy.context, job.error)
    assert follower.animation_data.action == before
    assert set(bpy.data.actions) == actions
    assert not follower.topoformer.predicted
    assert props.status == "before"
    # Not cancelled, the thread's prediction is keyed as the synchronous one is.
    steps = operators.predict_steps(bpy.context, checkpoint=checkpoint)
    job = operators.ModelJob(next(steps))
    assert job.wait(timeout=300) and job.error is None
    res = operators.finish_steps(steps, job.result, bpy.context)
    assert res["follower"] == follower and follower.topoformer.predicted
    assert follower.animation_data.action != before
    want = operators.predict(bpy.context, checkpoint=checkpoint)["prediction"]
    np.testing.assert_allclose(res["prediction"], want, atol=1e-5)


def test_predict_invoked_without_a_window_runs_at_once(scene, tf, checkpoint):
    """Background Blender (scripts, the tests) has no window to run modally in: invoking
    Predict (as a button does) predicts synchronously and finishes."""
    from topoformer_blender import io_import

    io_import.add_interaction(bpy.context, tf.synthetic_sample(), fmt="synthetic")
    res = bpy.ops.topoformer.predict_reaction("INVOKE_DEFAULT", checkpoint=checkpoint)
    assert res == {"FINISHED"}
    assert bpy.context.scene.topoformer.status.startswith("Predicted ")


def _modal_operator(steps, step, job, reports):
    """The modal Predict's state as ``invoke`` leaves it, on a stand-in for the operator
    (Blender runs modal operators only in a window's event loop, which headless Blender
    has not): its own methods, bound to it."""
    import types

    from topoformer_blender import operators

    cls = operators.TOPOFORMER_OT_predict_reaction
    op = types.SimpleNamespace(
        _steps=steps,
        _step=step,
        _job=job,
        _timer=bpy.context.window_manager.event_timer_add(0.1, window=None),
        report=lambda level, msg: reports.append((level, msg)),
    )
    for name in ("modal", "_resume", "_failed", "_finished"):
        setattr(op, name, types.MethodType(getattr(cls, name), op))
    return op


def _event(kind, value="NOTHING"):
    import types

    return types.SimpleNamespace(type=kind, value=value)


def test_the_modal_predict_ends_cancelled_on_esc_and_finished_without(
    scene, tf, checkpoint
):
    """The modal loop: Esc cancels the model's thread and the operator ends CANCELLED
    with nothing keyed; other events are swallowed while it runs; a run not cancelled
    keys the follower and reports as execute does."""
    from topoformer_blender import io_import, operators
    from topoformer_blender import scene as tscene

    io_import.add_interaction(bpy.context, tf.synthetic_sample(), fmt="synthetic")
    follower = tscene.partner_of(bpy.data.objects["Leader"])
    before = follower.animation_data.action
    for esc in (True, False):
        reports = []
        steps = operators.predict_steps(bpy.context, checkpoint=checkpoint)
        step = next(steps)
        op = _modal_operator(steps, step, operators.ModelJob(step), reports)
        if esc:
            assert op.modal(bpy.context, _event("ESC", "PRESS")) == {"RUNNING_MODAL"}
        assert op.modal(bpy.context, _event("LEFTMOUSE", "PRESS")) == {"RUNNING_MODAL"}
        assert op._job.wait(timeout=300)
        result = op.modal(bpy.context, _event("TIMER"))
        status = bpy.context.scene.topoformer.status
        if esc:
            assert result == {"CANCELLED"}
            assert reports == [({"INFO"}, status)]
            assert "cancelled (Esc): nothing was keyed" in status
            assert follower.animation_data.action == before
            assert not follower.topoformer.predicted
        else:
            assert result == {"FINISHED"}
            assert status.startswith(f"Predicted '{follower.name}'"), status
            assert follower.animation_data.action != before
            assert follower.topoformer.predicted
