"""Rig (bone rotations) through the Python module: forward kinematics in numpy reproduces
the joints, for glTF local TRS and for Blender's pose-bone basis."""

from __future__ import annotations

import numpy as np
import pytest


def quat_to_mat(q: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` of unit quaternions in ``wxyz`` or ``xyzw`` order."""
    if order == "xyzw":
        x, y, z, w = np.moveaxis(q, -1, 0)
    else:
        w, x, y, z = np.moveaxis(q, -1, 0)
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def order_of(parents):
    done, order = set(), []
    while len(order) < len(parents):
        for j, p in enumerate(parents):
            if j not in done and (p is None or p in done):
                done.add(j)
                order.append(j)
    return order


def random_motion(tf, layout: str, frames: int, seed: int) -> np.ndarray:
    """Random bone directions per frame with +-30 % bone-length variation."""
    rng = np.random.default_rng(seed)
    lay = tf.layout(layout)
    j = len(lay["joints"])
    m = np.zeros((frames, j, 3))
    m[:, lay["root"]] = rng.normal(0, 0.5, (frames, 3)) + [0, 0, 1]
    base = rng.uniform(0.1, 0.5, j)
    for p, c in lay["bones"]:
        d = rng.normal(size=(frames, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        m[:, c] = m[:, p] + d * (base[c] * rng.uniform(0.7, 1.3, (frames, 1)))
    return m.astype(np.float32)


def fk_local_trs(parents, trs) -> np.ndarray:
    t, r = trs["translation"].astype(np.float64), quat_to_mat(trs["rotation"], "xyzw")
    out = np.zeros_like(t)
    rot = np.zeros(t.shape[:2] + (3, 3))
    for j in order_of(parents):
        p = parents[j]
        if p is None:
            out[:, j], rot[:, j] = t[:, j], r[:, j]
        else:
            out[:, j] = out[:, p] + np.einsum("tab,tb->ta", rot[:, p], t[:, j])
            rot[:, j] = rot[:, p] @ r[:, j]
    return out


def fk_blender(rest, basis) -> np.ndarray:
    """Blender's pose evaluation: P_j = P_parent @ inv(B_parent) @ B_j @ basis_j."""
    parents = rest["parents"]
    b = rest["matrices"].astype(np.float64)
    frames, joints = basis["location"].shape[:2]
    local = np.zeros((frames, joints, 4, 4))
    local[..., :3, :3] = quat_to_mat(basis["rotation"], "wxyz")
    local[..., :3, 3] = basis["location"]
    local[..., 3, 3] = 1
    posed = np.zeros_like(local)
    for j in order_of(parents):
        p = parents[j]
        if p is None:
            posed[:, j] = b[j] @ local[:, j]
        else:
            posed[:, j] = posed[:, p] @ np.linalg.inv(b[p]) @ b[j] @ local[:, j]
    return posed[..., :3, 3]


@pytest.mark.parametrize("layout", ["expi", "chi3d", "kinect15"])
def test_fk_reproduces_random_motions(tf, layout):
    m = random_motion(tf, layout, 100, seed=len(layout))
    rest = tf.rest_armature(layout, m)
    trs = tf.local_trs(layout, m, 30.0)
    np.testing.assert_allclose(fk_local_trs(rest["parents"], trs), m, atol=1e-5)
    basis = tf.pose_basis(layout, m, 30.0)
    assert basis["rotation"].shape == (100, m.shape[1], 4)
    np.testing.assert_allclose(
        np.linalg.norm(basis["rotation"], axis=-1), 1.0, atol=1e-5
    )
    np.testing.assert_allclose(fk_blender(rest, basis), m, atol=1e-5)


def test_rest_armature(tf):
    s = tf.synthetic_sample()
    m = s["leader"]
    rest = tf.rest_armature("kinect15", m)
    lay = tf.layout("kinect15")
    assert rest["names"] == lay["joints"]
    assert rest["parents"] == lay["parents"]
    np.testing.assert_allclose(rest["heads"][lay["root"]], m[0, lay["root"]], atol=1e-6)
    np.testing.assert_array_equal(rest["rolls"], 0)
    # Tails = heads + length * direction; Y axis of the rest matrix is the bone direction
    # (Blender's convention), translation the head.
    np.testing.assert_allclose(
        rest["tails"],
        rest["heads"] + rest["lengths"][:, None] * rest["directions"],
        atol=1e-6,
    )
    np.testing.assert_allclose(
        rest["matrices"][:, :3, 1], rest["directions"], atol=1e-4
    )
    np.testing.assert_allclose(rest["matrices"][:, :3, 3], rest["heads"], atol=1e-6)
    # Each bone points at its first child in frame 0; mean lengths over the motion.
    first_child = {}
    for p, c in lay["bones"]:
        first_child.setdefault(p, c)
    for j, c in first_child.items():
        d = m[0, c] - m[0, j]
        np.testing.assert_allclose(
            rest["directions"][j], d / np.linalg.norm(d), atol=1e-5
        )
        mean_len = np.linalg.norm(m[:, c] - m[:, j], axis=1).mean()
        assert rest["lengths"][j] == pytest.approx(max(mean_len, 0.02), rel=1e-4)


def test_pose_basis_with_other_rest_motion(tf):
    a = random_motion(tf, "kinect15", 20, seed=1)
    b = random_motion(tf, "kinect15", 30, seed=2)
    rest = tf.rest_armature("kinect15", a)
    basis = tf.pose_basis("kinect15", b, 30.0, rest_motion=a)
    np.testing.assert_allclose(fk_blender(rest, basis), b, atol=1e-5)


def test_rig_errors(tf):
    with pytest.raises(tf.TopoformerError, match="15, 3"):
        tf.rest_armature("kinect15", np.zeros((3, 14, 3)))
    with pytest.raises(tf.TopoformerError, match="unknown skeleton layout"):
        tf.pose_basis("nope", np.zeros((3, 15, 3)), 30.0)
    bad = np.zeros((3, 15, 3))
    bad[1, 2, 0] = np.inf
    with pytest.raises(tf.TopoformerError, match="frame 1"):
        tf.pose_basis("kinect15", bad, 30.0)
    still = np.zeros((3, 15, 3))
    for fn in (tf.pose_basis, tf.local_trs):
        for fps in (0.0, -24.0, float("nan")):
            with pytest.raises(tf.TopoformerError, match="frame rate"):
                fn("kinect15", still, fps)
