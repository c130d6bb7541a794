"""GLI, srRPE and metrics through the Python module against the CLI and numpy."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_cli


@pytest.fixture(scope="module")
def sample(tf):
    return tf.synthetic_sample()


@pytest.fixture(scope="module")
def noisy(tf, sample):
    """A 'prediction': the follower with 0.3 m noise, enough for GLI jumps (flags)."""
    rng = np.random.default_rng(0)
    pred = dict(sample)
    pred["follower"] = (
        sample["follower"] + rng.normal(0, 0.3, sample["follower"].shape)
    ).astype(np.float32)
    return pred


def _ring(center, normal_axis, radius=1.0, n=64):
    t = np.linspace(0, 2 * np.pi, n + 1)
    c, s = radius * np.cos(t), radius * np.sin(t)
    pts = np.zeros((n + 1, 3))
    a, b = [i for i in range(3) if i != normal_axis]
    pts[:, a], pts[:, b] = c, s
    return pts + np.asarray(center, dtype=float)


def test_gli_of_two_chains(tf):
    # Two linked closed rings (a Hopf link): |GLI| is the linking number 1.
    r1 = _ring([0, 0, 0], 2)
    r2 = _ring([1, 0, 0], 1)
    assert abs(tf.gli(r1, r2)) == pytest.approx(1.0, abs=1e-3)
    # Unlinked rings far apart: ~0.
    assert abs(tf.gli(r1, _ring([10, 0, 0], 1))) < 1e-2
    with pytest.raises(tf.TopoformerError, match=r"\[N, 3\]"):
        tf.gli(np.zeros((3, 2)), r1)
    with pytest.raises(tf.TopoformerError, match="non-finite"):
        tf.gli(np.full((2, 3), np.nan), r1)


def test_gli_matches_cli_and_chain_polylines(tf, cli, sample, tmp_path):
    path = tmp_path / "s.json"
    tf.write_interaction(path, sample)
    res = run_cli(cli, "gli", path, "--format", "json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    lay = tf.layout("kinect15")
    intra = tf.intra_gli("kinect15", sample["leader"])
    cross = tf.cross_gli("kinect15", sample["leader"], sample["follower"])
    assert intra.shape == (sample["leader"].shape[0], 15)
    assert cross.shape == (sample["leader"].shape[0], 6, 6)
    np.testing.assert_allclose(intra, np.asarray(doc["leader_intra"]), atol=1e-9)
    np.testing.assert_allclose(
        tf.intra_gli("kinect15", sample["follower"]),
        np.asarray(doc["follower_intra"]),
        atol=1e-9,
    )
    np.testing.assert_allclose(cross, np.asarray(doc["cross"]), atol=1e-9)
    # The per-motion functions are the two-chain GLI of the chain polylines.
    t = sample["leader"].shape[0] // 2
    for k, (a, b) in enumerate(lay["intra_pairs"]):
        ca = sample["leader"][t, lay["chains"][a]]
        cb = sample["leader"][t, lay["chains"][b]]
        assert intra[t, k] == pytest.approx(tf.gli(ca, cb), abs=1e-6)
    ca = sample["leader"][t, lay["chains"][2]]
    cb = sample["follower"][t, lay["chains"][3]]
    assert cross[t, 2, 3] == pytest.approx(tf.gli(ca, cb), abs=1e-6)


def test_srrpe_is_the_min_chain_distance(tf, sample):
    lay = tf.layout("kinect15")
    m = sample["leader"]
    d = tf.srrpe("kinect15", m)
    assert d.shape == (m.shape[0], 15) and d.dtype == np.float32
    for k, (a, b) in enumerate(lay["intra_pairs"]):
        pa, pb = m[:, lay["chains"][a]], m[:, lay["chains"][b]]
        ref = np.linalg.norm(pa[:, :, None] - pb[:, None, :], axis=-1).min(axis=(1, 2))
        np.testing.assert_allclose(d[:, k], ref, atol=1e-6)
    b = tf.srrpe("kinect15", m, buckets=True)
    assert b.dtype == np.int64 and b.min() >= 0 and b.max() <= 90
    # Chains sharing a joint have distance 0, bucket 0; larger distances, larger buckets.
    assert (b[d == 0] == 0).all()
    order = np.argsort(d.ravel())
    assert (np.diff(b.ravel()[order]) >= 0).all()


def test_ame_jme_aif_match_cli(tf, cli, sample, noisy, tmp_path):
    gt, pred = tmp_path / "gt.json", tmp_path / "pred.json"
    tf.write_interaction(gt, sample)
    tf.write_interaction(pred, noisy)
    res = run_cli(cli, "metrics", "--prediction", pred, "--ground-truth", gt, "--json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    ame = tf.ame(noisy["follower"], sample["follower"])
    jme = tf.jme(noisy["follower"], sample["follower"])
    assert ame["per_frame"].shape == (sample["leader"].shape[0],)
    assert ame["mean"] == pytest.approx(doc["errors"]["ame_mean"], rel=1e-5)
    assert jme["mean"] == pytest.approx(doc["errors"]["jme_mean"], rel=1e-5)
    # JME by numpy.
    ref = np.linalg.norm(noisy["follower"] - sample["follower"], axis=-1).mean(axis=1)
    np.testing.assert_allclose(jme["per_frame"], ref, rtol=1e-5)
    assert (ame["per_frame"] <= jme["per_frame"] + 1e-6).all()

    a = tf.aif(
        "kinect15",
        sample["leader"],
        noisy["follower"],
        sample["leader"],
        sample["follower"],
    )
    assert a["flags"].dtype == np.bool_ and a["flags"].shape == (
        sample["leader"].shape[0] - 1,
        6,
        6,
    )
    assert a["flags"].any(), (
        "the noisy prediction must produce flags for this test to mean much"
    )
    np.testing.assert_array_equal(
        a["flags"], np.asarray(doc["aif"]["flags"]).astype(bool)
    )
    assert a["mean"] == pytest.approx(doc["aif"]["mean"], rel=1e-6)
    np.testing.assert_array_equal(a["per_frame"], a["flags"].sum(axis=(1, 2)))
    assert a["mean"] == pytest.approx(a["flags"].sum() / a["flags"].shape[0], rel=1e-6)


def _kabsch_ame(pred, gt):
    """Per-frame AME by SVD Kabsch (rotation + translation, det = +1), in float64."""
    out = []
    for p, g in zip(pred.astype(np.float64), gt.astype(np.float64)):
        pc, gc = p - p.mean(axis=0), g - g.mean(axis=0)
        u, _, vt = np.linalg.svd(pc.T @ gc)
        d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
        rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
        out.append(np.linalg.norm(pc @ rot.T - gc, axis=1).mean())
    return np.asarray(out)


def test_ame_matches_numpy_kabsch(tf, sample, noisy):
    """Independent of the Rust code: SVD Kabsch with the reflection fix."""
    np.testing.assert_allclose(
        tf.ame(noisy["follower"], sample["follower"])["per_frame"],
        _kabsch_ame(noisy["follower"], sample["follower"]),
        atol=2e-6,
    )
    rng = np.random.default_rng(4)
    gt = rng.normal(size=(20, 15, 3)).astype(np.float32)
    # Mirror images: an aligner allowing reflections would give 0.
    mirrored = gt * np.array([-1.0, 1.0, 1.0], dtype=np.float32)
    got = tf.ame(mirrored, gt)["per_frame"]
    np.testing.assert_allclose(got, _kabsch_ame(mirrored, gt), atol=2e-6)
    assert got.min() > 0.1
    # Collinear joints (rotation about the line is free) and scaled copies (no scale).
    line = (np.linspace(0, 1, 8)[:, None] * [1.0, 2.0, 3.0]).astype(np.float32)[None]
    np.testing.assert_allclose(
        tf.ame(0.5 * line, line)["per_frame"], _kabsch_ame(0.5 * line, line), atol=1e-6
    )


def test_aif_flags_match_numpy_definition(tf, sample, noisy):
    lead = sample["leader"]
    a = tf.aif("kinect15", lead, noisy["follower"], lead, sample["follower"])
    gp = np.abs(np.diff(tf.cross_gli("kinect15", lead, noisy["follower"]), axis=0))
    gg = np.abs(np.diff(tf.cross_gli("kinect15", lead, sample["follower"]), axis=0))
    ref = (gp > 0.5) & (gg <= 0.5)
    assert ref.any()
    np.testing.assert_array_equal(a["flags"], ref)
    assert a["mean"] == pytest.approx(ref.sum() / ref.shape[0], rel=1e-6)


def test_ground_truth_free_flags_are_gli_jumps(tf, sample, noisy):
    f = tf.interpenetration_flags("kinect15", sample["leader"], noisy["follower"])
    g = tf.cross_gli("kinect15", sample["leader"], noisy["follower"])
    ref = np.abs(np.diff(g, axis=0)) > tf.DEFAULT_AIF_THRESHOLD
    np.testing.assert_array_equal(f["flags"], ref)
    assert f["threshold"] == pytest.approx(0.5)
    loose = tf.interpenetration_flags(
        "kinect15", sample["leader"], noisy["follower"], 0.1
    )
    assert loose["flags"].sum() >= f["flags"].sum()


def test_limb_flags(tf, sample, noisy):
    f = tf.interpenetration_flags("kinect15", sample["leader"], noisy["follower"])[
        "flags"
    ]
    lf = tf.limb_flags("kinect15", f)
    t = f.shape[0] + 1
    assert lf["leader"].shape == (t, 6) and lf["follower"].shape == (t, 6)
    assert not lf["leader"][0].any() and not lf["follower"][0].any()
    np.testing.assert_array_equal(lf["leader"][1:], f.any(axis=2))
    np.testing.assert_array_equal(lf["follower"][1:], f.any(axis=1))
    assert lf["chain_names"] == tf.CHAIN_NAMES
    with pytest.raises(tf.TopoformerError, match=r"\[T-1=4, 6, 6\]"):
        tf.limb_flags("kinect15", np.zeros((4, 6, 5), dtype=bool))


def test_metric_errors_are_exceptions(tf, sample):
    with pytest.raises(tf.TopoformerError, match="shape"):
        tf.ame(sample["leader"], sample["leader"][:-1])
    with pytest.raises(tf.TopoformerError, match="at least two frames"):
        tf.interpenetration_flags(
            "kinect15", sample["leader"][:1], sample["follower"][:1]
        )
    with pytest.raises(tf.TopoformerError, match="threshold"):
        tf.interpenetration_flags(
            "kinect15", sample["leader"], sample["follower"], -1.0
        )
    bad = sample["leader"].copy()
    bad[3, 2, 1] = np.nan
    with pytest.raises(tf.TopoformerError, match="frame 3"):
        tf.intra_gli("kinect15", bad)
    with pytest.raises(tf.TopoformerError, match="15, 3"):
        tf.cross_gli("kinect15", sample["leader"][:, :10], sample["follower"])
    with pytest.raises(tf.TopoformerError, match=r"\[T, J, 3\]"):
        tf.srrpe("kinect15", np.zeros((5, 3)))
    with pytest.raises(tf.TopoformerError, match="not a numeric array"):
        tf.srrpe("kinect15", [["a"]])


def test_layouts(tf):
    assert tf.layouts() == ["expi", "chi3d", "kinect15"]
    for name in tf.layouts():
        lay = tf.layout(name)
        assert lay["name"] == name
        j = len(lay["joints"])
        assert len(lay["bones"]) == j - 1 and len(lay["mirror"]) == j
        assert lay["parents"][lay["root"]] is None
        assert len(lay["chains"]) == 6 and lay["chain_names"] == tf.CHAIN_NAMES
        assert len(lay["intra_pairs"]) == 15
    assert tf.layout("sbu")["name"] == "kinect15"
    assert tf.layout("kinect15")["fps"] == pytest.approx(15.0)


def test_errors_name_which_motion_is_wrong(tf):
    """aif's four motions, and on_floor_of's two, are named in their errors (with the
    frame and joint of a bad value), and the floor functions keep the ±1e6 m bound."""
    sample = tf.synthetic_sample()
    leader = np.asarray(sample["leader"], np.float32)
    follower = np.asarray(sample["follower"], np.float32)
    for k, name in enumerate(
        [
            "predicted leader",
            "predicted follower",
            "ground-truth leader",
            "ground-truth follower",
        ]
    ):
        motions = [leader.copy(), follower.copy(), leader.copy(), follower.copy()]
        motions[k][2, 3, 0] = np.nan
        with pytest.raises(tf.TopoformerError, match=f"{name} at frame 2, joint 3"):
            tf.aif("kinect15", *motions)
    with pytest.raises(
        tf.TopoformerError, match="the prediction has 53 frames, the ground truth 54"
    ):
        tf.aif("kinect15", leader[:53], follower[:53], leader, follower)
    bad = leader.copy()
    bad[4, 1, 2] = np.inf
    with pytest.raises(tf.TopoformerError, match="the reference .*frame 4, joint 1"):
        tf.on_floor_of(follower, bad)
    with pytest.raises(tf.TopoformerError, match="the motion .*frame 4, joint 1"):
        tf.on_floor_of(bad, follower)
    with pytest.raises(tf.TopoformerError, match="1e6|±"):
        tf.floor_height(np.full((3, 15, 3), 1e30, np.float32))


def test_gli_refuses_what_is_no_polyline_and_rates_read_back_as_written(tf, tmp_path):
    """gli of a point (no segment) or of coordinates beyond ±1e6 m is an error, not 0.0;
    a frame rate and a threshold come back as the decimals given, not their float32."""
    line = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    for bad, why in [
        (np.zeros((1, 3)), "at least 2 points"),
        (np.zeros((0, 3)), "at least 2 points"),
        (np.array([[0.0, 0.0, 0.0], [1e7, 0.0, 0.0]]), "beyond"),
    ]:
        with pytest.raises(tf.TopoformerError, match=why):
            tf.gli(bad, line)
    take = tf.synthetic_sample()
    take["fps"] = 29.97
    path = tmp_path / "ntsc.json"
    tf.write_interaction(str(path), take)
    assert tf.read(str(path))["fps"] == 29.97
    leader = np.asarray(take["leader"], np.float32)
    follower = np.asarray(take["follower"], np.float32)
    assert (
        tf.aif("kinect15", leader, follower, leader, follower, 0.3)["threshold"] == 0.3
    )
