"""``convert``: an ExPI or CHI3D take in the shipped model's Kinect-15 layout and rate."""

from __future__ import annotations

import numpy as np
import pytest
from module_fixtures import write_chi3d, write_expi


def test_expi_take_retargeted_and_resampled_for_kinect15(tf, tmp_path):
    take = tf.read(
        str(write_expi(tmp_path / "acro1" / "a-frame1" / "mocap_cleaned.tsv", 25))
    )
    out = tf.convert(take, "kinect15", 15.0)
    assert out["layout"] == "kinect15" and out["fps"] == 15.0
    assert "retargeted from expi to kinect15" in out["source"]
    # 25 frames at 25 fps span 0.96 s: 15 frames at 15 fps.
    assert np.asarray(out["leader"]).shape == (15, 15, 3)
    # Same rate: frame by frame, the Kinect joints are the ExPI ones (or their means).
    same = tf.convert(take, "kinect15")
    src, dst = np.asarray(take["follower"]), np.asarray(same["follower"])
    e = {n: i for i, n in enumerate(tf.layout("expi")["joints"])}
    k = {n: i for i, n in enumerate(tf.layout("kinect15")["joints"])}
    np.testing.assert_allclose(dst[:, k["LEFT_ELBOW"]], src[:, e["lelbow"]], atol=1e-6)
    neck = 0.5 * (src[:, e["lshoulder"]] + src[:, e["rshoulder"]])
    hips = 0.5 * (src[:, e["lhip"]] + src[:, e["rhip"]])
    np.testing.assert_allclose(dst[:, k["NECK"]], neck, atol=1e-5)
    np.testing.assert_allclose(dst[:, k["TORSO"]], 0.5 * (neck + hips), atol=1e-5)


def test_chi3d_take_retargets_and_unsupported_maps_are_refused(tf, tmp_path):
    path = write_chi3d(tmp_path / "s02" / "joints3d_25" / "Hug 1.json")
    out = tf.convert(tf.read(str(path)), "kinect15")
    assert out["layout"] == "kinect15"
    assert np.isfinite(np.asarray(out["leader"])).all()
    with pytest.raises(tf.TopoformerError, match="cannot retarget kinect15 to chi3d"):
        tf.convert(out, "chi3d")
    with pytest.raises(tf.TopoformerError):
        tf.convert(out, "no-such-layout")
