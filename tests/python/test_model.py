"""Checkpoint lookup and, in builds with the ``model`` feature, ``Model`` against the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, model_checkpoint, read_interchange_json, run_cli


def test_default_checkpoint_env(tf, tmp_path, monkeypatch):
    ckpt = tmp_path / "mine.safetensors"
    ckpt.write_bytes(b"x")
    monkeypatch.setenv("TOPOFORMER_CHECKPOINT", str(ckpt))
    assert tf.default_checkpoint() == str(ckpt)
    monkeypatch.setenv("TOPOFORMER_CHECKPOINT", str(tmp_path / "missing.safetensors"))
    with pytest.raises(OSError, match="missing.safetensors"):
        tf.default_checkpoint()
    # Empty counts as unset (how a script clears it): the search, not an error.
    monkeypatch.delenv("TOPOFORMER_CHECKPOINT")
    try:
        unset = tf.default_checkpoint()
    except OSError as e:
        unset = e.args
    monkeypatch.setenv("TOPOFORMER_CHECKPOINT", "")
    try:
        empty = tf.default_checkpoint()
    except OSError as e:
        empty = e.args
    assert empty == unset


def test_default_checkpoint_search(tf, monkeypatch):
    monkeypatch.delenv("TOPOFORMER_CHECKPOINT", raising=False)
    package = Path(tf.__file__).parent / "checkpoints"
    candidates = sorted(package.glob("*.safetensors")) or sorted(
        (REPO / "models").glob("*.safetensors")
    )
    if candidates:
        assert Path(tf.default_checkpoint()).resolve() == candidates[0].resolve()
    else:
        with pytest.raises(OSError, match="no default checkpoint"):
            tf.default_checkpoint()


def test_model_loads_and_predicts_like_the_cli(tf, cli, tmp_path):
    path = model_checkpoint(tf)
    model = tf.Model(path)
    assert model.layout in tf.layouts()
    assert model.labels and all(isinstance(x, str) for x in model.labels)
    assert model.fps > 0
    lay = tf.layout(model.layout)
    sample = tf.synthetic_sample()
    if sample["layout"] != model.layout:
        pytest.skip(
            f"the checkpoint is for {model.layout}, the sample is {sample['layout']}"
        )
    action = sample["action"] if sample["action"] in model.labels else model.labels[0]
    pred = model.predict(sample["leader"], action)
    assert pred.dtype == np.float32
    assert pred.shape == (sample["leader"].shape[0], len(lay["joints"]), 3)
    assert np.isfinite(pred).all()
    assert model.decoding in ("autoregressive", "parallel")
    np.testing.assert_array_equal(
        pred, model.predict(sample["leader"], action, model.decoding)
    )
    other = "parallel" if model.decoding == "autoregressive" else "autoregressive"
    assert np.abs(pred - model.predict(sample["leader"], action, other)).max() > 1e-3
    with pytest.raises(ValueError, match="unknown decoding"):
        model.predict(sample["leader"], action, "beam")

    help_text = run_cli(cli, "predict", "--help")
    if help_text.returncode != 0:
        pytest.skip("the CLI binary was built without the model (no `predict` command)")
    info = run_cli(cli, "info", path, "--json")
    assert info.returncode == 0, info.stderr
    assert model.networks == json.loads(info.stdout)["networks"] >= 1
    if abs(sample["fps"] - model.fps) > 1e-6:
        pytest.skip(f"the sample is at {sample['fps']} fps, the model at {model.fps}")
    src = tmp_path / "in.json"
    tf.write_interaction(src, sample)
    out = tmp_path / "out.json"
    res = run_cli(
        cli,
        "predict",
        "--checkpoint",
        path,
        "--input",
        src,
        "--action",
        action,
        "--output",
        out,
    )
    assert res.returncode == 0, res.stderr
    doc = read_interchange_json(out)
    np.testing.assert_allclose(pred, doc["follower"], atol=1e-3)
    assert json.loads(out.read_text())["layout"] == model.layout


def test_model_errors(tf, tmp_path):
    if not tf.has_model():
        assert not hasattr(tf, "Model")
        pytest.skip("module built without the `model` feature")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises((tf.TopoformerError, OSError)) as info:
        tf.Model(bad)
    assert "bad.safetensors" in str(info.value)
    with pytest.raises(OSError):
        tf.Model(tmp_path / "missing.safetensors")


def test_predict_at_another_frame_rate(tf):
    """A leader at twice the model's rate: the core resamples it to the model's rate (every
    second frame, exactly), predicts there and resamples back, one pose per leader frame —
    so the even frames are the model-rate prediction itself and the odd ones lie between
    (compared at the network's height: the floor step is taken last, on the leader as
    given)."""
    model = tf.Model(model_checkpoint(tf))
    sample = tf.synthetic_sample()
    label = next(iter(model.labels))
    leader = np.asarray(sample["leader"], np.float32)
    twice = np.empty((2 * len(leader) - 1, *leader.shape[1:]), np.float32)
    twice[0::2] = leader
    twice[1::2] = 0.5 * (leader[:-1] + leader[1:])
    at_model_rate = np.asarray(model.predict(leader, label, floor_contact=False))
    out = np.asarray(
        model.predict(twice, label, fps=2 * model.fps, floor_contact=False)
    )
    assert out.shape == twice.shape
    np.testing.assert_allclose(out[0::2], at_model_rate, atol=1e-5)
    np.testing.assert_allclose(
        out[1::2], 0.5 * (at_model_rate[:-1] + at_model_rate[1:]), atol=1e-5
    )
    # With the step: that motion shifted vertically onto the leader's floor at this rate.
    stepped = np.asarray(model.predict(twice, label, fps=2 * model.fps))
    np.testing.assert_allclose(tf.on_floor_of(out, twice), stepped, atol=1e-6)
    # The model's own rate is the plain prediction; a rate leaving one frame is an error.
    np.testing.assert_array_equal(
        np.asarray(model.predict(leader, label, fps=model.fps)),
        np.asarray(model.predict(leader, label)),
    )
    with pytest.raises(tf.TopoformerError, match="fewer than 2 frames"):
        model.predict(leader[:2], label, fps=10 * model.fps)


def test_predict_puts_the_follower_on_the_leaders_floor(tf):
    """The floor step (on by default): the follower's floor — the median over the frames of
    its lowest joint's height — is the leader's, on any floor; ``floor_contact=False`` keeps
    the network's own height, which the step only shifts."""
    model = tf.Model(model_checkpoint(tf))
    sample = tf.synthetic_sample()
    if sample["layout"] != model.layout:
        pytest.skip(
            f"the checkpoint is for {model.layout}, the sample {sample['layout']}"
        )
    action = sample["action"] if sample["action"] in model.labels else model.labels[0]
    leader = np.asarray(sample["leader"], np.float32)
    raised = leader.copy()
    raised[..., 2] += 1.0

    def floor(m):
        return float(np.median(np.asarray(m)[:, :, 2].min(axis=1)))

    assert tf.floor_height(raised) == pytest.approx(floor(raised), abs=1e-6)
    on_ground = np.asarray(model.predict(leader, action))
    lifted = np.asarray(model.predict(raised, action))
    assert floor(on_ground) == pytest.approx(floor(leader), abs=1e-3)
    assert floor(lifted) == pytest.approx(floor(raised), abs=1e-3)
    assert floor(lifted) - floor(on_ground) == pytest.approx(1.0, abs=1e-3)

    own = np.asarray(model.predict(raised, action, floor_contact=False))
    np.testing.assert_array_equal(own[..., :2], lifted[..., :2])
    shift = lifted[..., 2] - own[..., 2]
    np.testing.assert_allclose(shift, shift.flat[0], atol=1e-5)
    assert abs(floor(own) - floor(raised)) > 0.3, (
        "the network alone followed the leader"
    )
    # The module function is the same step (for use after with_bone_lengths).
    np.testing.assert_allclose(tf.on_floor_of(own, raised), lifted, atol=1e-5)
    # At another rate: the step is taken last, against the leader as given, so the floors
    # agree exactly there too (taken at the model's rate, resampling back
    # moved the floor by a fraction of a millimetre).
    for factor in (2.0, 1.6):
        frames = int((len(raised) - 1) * factor) + 1
        src = np.linspace(0.0, len(raised) - 1, frames)
        lo = np.floor(src).astype(int)
        hi = np.minimum(lo + 1, len(raised) - 1)
        w = (src - lo)[:, None, None].astype(np.float32)
        at_rate = ((1 - w) * raised[lo] + w * raised[hi]).astype(np.float32)
        out = np.asarray(model.predict(at_rate, action, fps=factor * model.fps))
        assert floor(out) == pytest.approx(floor(at_rate), abs=1e-5)


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="no fork here")
def test_a_process_forked_after_a_prediction_predicts(tf):
    """A multiprocessing worker under the default `fork` start method, after its parent
    predicted: it predicts the same follower (it used to wait for ever on the parent's
    compute threads, which do not survive a fork)."""
    import os
    import pickle
    import signal
    import time

    model = tf.Model(model_checkpoint(tf))
    leader = np.asarray(tf.synthetic_sample()["leader"])
    label = next(iter(model.labels))
    want = np.asarray(model.predict(leader, label))
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: predict with the parent's model and a new one
        try:
            got = [
                np.asarray(m.predict(leader, label))
                for m in (model, tf.Model(model_checkpoint(tf)))
            ]
            os.write(write_end, pickle.dumps(got))
        finally:
            os._exit(0)
    os.close(write_end)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        done, _ = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        time.sleep(0.05)
    else:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        pytest.fail("the forked process's predict did not return in 120 s")
    with os.fdopen(read_end, "rb") as pipe:
        got = pickle.loads(pipe.read())
    for g in got:
        np.testing.assert_array_equal(g, want)


def test_a_frame_rate_that_is_none_is_refused(tf):
    """inf and NaN are not rates: refused by predict and resamples as 0 and 1e6 are (inf
    was taken for the model's own rate and predicted unresampled)."""
    model = tf.Model(model_checkpoint(tf))
    leader = np.asarray(tf.synthetic_sample()["leader"])
    label = next(iter(model.labels))
    for bad in (float("inf"), float("nan"), 1e39, 0.0, -15.0, 1e6):
        with pytest.raises(tf.TopoformerError, match="frame rate must be positive"):
            model.predict(leader, label, fps=bad)
        with pytest.raises(tf.TopoformerError, match="frame rate must be positive"):
            model.resamples(bad)
    assert model.resamples(30.0) and not model.resamples(15.0001)


def test_predict_reports_progress_and_stops_on_the_callbacks_exception(tf):
    """A long take is predicted window by window: ``progress`` hears each, in order, while
    the prediction runs without the GIL; an exception it raises stops the prediction and
    reaches the caller as it was raised (how a front end cancels)."""
    model = tf.Model(model_checkpoint(tf))
    label = next(iter(model.labels))
    leader = np.asarray(tf.synthetic_sample()["leader"], np.float32)
    # Ten times the sample, end to end: longer than one window.
    long = np.concatenate([leader] * 10)
    told = []
    out = model.predict(
        long, label, progress=lambda done, total: told.append((done, total))
    )
    total = told[-1][1]
    assert total > 1 and told == [(k, total) for k in range(1, total + 1)]
    np.testing.assert_array_equal(out, model.predict(long, label))

    class Stop(Exception):
        pass

    def stop_at_two(done, total):
        if done == 2:
            raise Stop(f"{done} of {total}")

    with pytest.raises(Stop, match=f"2 of {total}"):
        model.predict(long, label, progress=stop_at_two)
    # The model is usable afterwards.
    np.testing.assert_array_equal(model.predict(long, label), out)
