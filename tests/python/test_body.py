"""Bodies through the Python module: bone lengths measured from a motion, and a motion
carried over to another body (directions kept, root in place)."""

from __future__ import annotations

import numpy as np
import pytest


def bones_of(tf, layout: str, motion: np.ndarray) -> np.ndarray:
    """Per-frame bone lengths ``[T, B]`` in numpy, in the layout's bone order."""
    bones = tf.layout(layout)["bones"]
    return np.stack(
        [np.linalg.norm(motion[:, c] - motion[:, p], axis=-1) for p, c in bones], axis=1
    )


def test_bone_lengths_are_each_bones_median(tf):
    data = tf.synthetic_sample()
    motion = np.asarray(data["follower"], np.float32).copy()
    # Stretch one bone on a few frames: its median over 54 frames does not move much.
    motion[:5, 5] = motion[:5, 4] + 2.0 * (motion[:5, 5] - motion[:5, 4])
    got = np.asarray(tf.bone_lengths("kinect15", motion))
    assert got.shape == (len(tf.layout("kinect15")["bones"]),)
    np.testing.assert_allclose(
        got, np.median(bones_of(tf, "kinect15", motion), axis=0), rtol=1e-5
    )


def test_with_bone_lengths_gives_the_body_keeps_directions_and_root(tf):
    data = tf.synthetic_sample()
    leader = np.asarray(data["leader"], np.float32)
    body = np.asarray(tf.bone_lengths("kinect15", np.asarray(data["follower"])))
    body = body * np.linspace(0.8, 1.2, body.size, dtype=np.float32)
    out = np.asarray(tf.with_bone_lengths("kinect15", leader, body))
    assert out.shape == leader.shape
    np.testing.assert_allclose(
        bones_of(tf, "kinect15", out), np.broadcast_to(body, (leader.shape[0], body.size)),
        atol=1e-5,
    )  # fmt: skip
    root = tf.layout("kinect15")["joints"].index("TORSO")
    np.testing.assert_array_equal(out[:, root], leader[:, root])
    for p, c in tf.layout("kinect15")["bones"]:
        a, b = out[:, c] - out[:, p], leader[:, c] - leader[:, p]
        cos = (a * b).sum(-1) / (
            np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1)
        )
        assert cos.min() > 1 - 1e-5


def test_bad_bodies_are_refused_by_name(tf):
    leader = np.asarray(tf.synthetic_sample()["leader"], np.float32)
    body = np.asarray(tf.bone_lengths("kinect15", leader))
    with pytest.raises(tf.TopoformerError, match="14 bones"):
        tf.with_bone_lengths("kinect15", leader, body[:-1])
    bad = body.copy()
    bad[0] = -0.1
    with pytest.raises(tf.TopoformerError, match="TORSO → NECK"):
        tf.with_bone_lengths("kinect15", leader, bad)
    with pytest.raises(tf.TopoformerError, match="sequence of numbers"):
        tf.with_bone_lengths("kinect15", leader, "long")
    with pytest.raises(tf.TopoformerError, match=r"18, 3\]"):
        tf.bone_lengths("expi", leader)
