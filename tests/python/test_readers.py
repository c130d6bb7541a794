"""Readers through the Python module: equal to the CLI's on the same files, round trips."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import read_interchange_json, run_cli
from module_fixtures import write_bvh, write_chi3d, write_expi, write_sbu


def _assert_same(a: dict, b: dict) -> None:
    assert a["layout"] == b["layout"]
    assert a["fps"] == pytest.approx(b["fps"])
    assert a["action"] == b["action"]
    for key in ("leader", "follower"):
        assert a[key].dtype == np.float32
        assert a[key].shape == b[key].shape, key
        np.testing.assert_allclose(a[key], b[key], rtol=0, atol=1e-6, err_msg=key)


def _fixture(kind: str, tmp_path):
    if kind == "expi":
        return write_expi(tmp_path / "acro1" / "around-the-back5" / "mocap_cleaned.tsv")
    if kind == "sbu":
        return write_sbu(tmp_path / "s01s02" / "03" / "001" / "skeleton_pos.txt")
    if kind == "chi3d":
        return write_chi3d(
            tmp_path / "train" / "s02" / "joints3d_25" / "Handshake 1.json"
        )
    raise AssertionError(kind)


@pytest.mark.parametrize(
    ("kind", "layout", "joints"),
    [("expi", "expi", 18), ("sbu", "kinect15", 15), ("chi3d", "chi3d", 19)],
)
def test_reader_matches_cli_and_round_trips(tf, cli, tmp_path, kind, layout, joints):
    path = _fixture(kind, tmp_path)
    got = tf.read(path)
    assert got["layout"] == layout
    assert got["leader"].shape[1:] == (joints, 3)
    assert tf.read(path, format=kind)["leader"].shape == got["leader"].shape

    out = tmp_path / "cli.json"
    res = run_cli(cli, "convert", path, "-o", out)
    assert res.returncode == 0, res.stderr
    _assert_same(got, read_interchange_json(out))

    again = tmp_path / "py.json"
    tf.write_interaction(again, got)
    back = tf.read(again)
    _assert_same(back, got)
    assert back["source"] == got["source"]
    np.testing.assert_array_equal(back["leader"], got["leader"])


def test_expi_values_are_metres_in_canonical_frame(tf, tmp_path):
    got = tf.read(_fixture("expi", tmp_path))
    # Frame 0, person 0 (leader), joint 0, x = (0 + 0 + 0 + 0 - 3.5) mm.
    assert got["leader"][0, 0, 0] == pytest.approx(-3.5e-3, abs=1e-7)
    assert got["fps"] == pytest.approx(25.0)


def test_bvh_pair_matches_cli(tf, cli, tmp_path):
    a = write_bvh(tmp_path / "a.bvh", x0=-60.0)
    b = write_bvh(tmp_path / "b.bvh", x0=60.0, phase=1.0)
    got = tf.read_bvh_pair(a, b)
    assert got["layout"] == "kinect15"
    assert got["leader"].shape == (6, 15, 3)
    # The BVH root (TORSO) starts 1 m up (Y up in the file, Z up here) at x = -0.6 m.
    torso = tf.layout("kinect15")["joints"].index("TORSO")
    np.testing.assert_allclose(got["leader"][0, torso], [-0.6, 0.0, 1.0], atol=1e-5)
    out = tmp_path / "cli.json"
    res = run_cli(cli, "convert", a, "--second", b, "-o", out)
    assert res.returncode == 0, res.stderr
    _assert_same(got, read_interchange_json(out))


def test_synthetic_sample(tf, tmp_path):
    s = tf.synthetic_sample()
    assert s["layout"] == "kinect15"
    assert s["source"] == "synthetic"
    assert s["leader"].shape == s["follower"].shape
    assert s["leader"].shape[0] >= 2
    p = tmp_path / "s.json"
    tf.write_interaction(p, s)
    _assert_same(tf.read(p), s)


def test_real_sbu_files_match_cli_and_round_trip(tf, cli, sbu_dir, tmp_path):
    files = sorted(sbu_dir.rglob("skeleton_pos.txt"))
    assert files, f"no skeleton_pos.txt under {sbu_dir}"
    # A spread of sequences: every 40th file (7 of 261).
    for i, path in enumerate(files[::40]):
        got = tf.read(path)
        assert got["layout"] == "kinect15"
        assert np.isfinite(got["leader"]).all()
        out = tmp_path / f"cli{i}.json"
        res = run_cli(cli, "convert", path, "-o", out)
        assert res.returncode == 0, res.stderr
        _assert_same(got, read_interchange_json(out))
        mine = tmp_path / f"py{i}.json"
        tf.write_interaction(mine, got)
        _assert_same(tf.read(mine), got)


def test_reader_errors_are_exceptions_with_the_cli_message(tf, cli, tmp_path):
    missing = tmp_path / "missing.tsv"
    with pytest.raises(OSError, match="missing.tsv"):
        tf.read(missing)

    bad = write_expi(tmp_path / "acro2" / "noser1" / "mocap_cleaned.tsv")
    lines = bad.read_text().splitlines()
    lines[3] = lines[3].replace(lines[3].split(",")[6], "abc", 1)
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(tf.TopoformerError) as info:
        tf.read(bad)
    msg = str(info.value)
    assert "line 4" in msg and str(bad) in msg
    res = run_cli(cli, "convert", bad, "-o", tmp_path / "x.json")
    assert res.returncode != 0
    assert msg in res.stderr

    assert issubclass(tf.TopoformerError, ValueError)
    with pytest.raises(tf.TopoformerError, match="unknown format"):
        tf.read(bad, format="nope")
    with pytest.raises(tf.TopoformerError, match="unknown skeleton layout"):
        tf.layout("smpl")
    with pytest.raises(tf.TopoformerError, match="no 'leader'"):
        tf.write_interaction(tmp_path / "y.json", {"layout": "expi", "fps": 25.0})


def test_read_says_when_an_sbu_leader_is_guessed(tf, tmp_path):
    """A take outside its dataset folder has no annotations.csv above it: its leader is
    guessed (the person who travels farther) and ``notes`` says so."""
    inside = write_sbu(tmp_path / "data" / "s01s02" / "03" / "001" / "skeleton_pos.txt")
    (tmp_path / "data" / "annotations.csv").write_text(
        "sequence,actor,interformer_split\ns01s02/03/001,1,train\n"
    )
    assert tf.read(inside)["notes"] == []
    staged = tmp_path / "staging" / "s01s02" / "03" / "001" / "skeleton_pos.txt"
    staged.parent.mkdir(parents=True)
    staged.write_bytes(inside.read_bytes())
    notes = tf.read(staged)["notes"]
    assert len(notes) == 1 and "no annotations.csv at" in notes[0], notes
    assert "travels farther" in notes[0]
    # Every returned interaction has the key; other formats never need it.
    assert tf.synthetic_sample()["notes"] == []


def test_a_take_in_millimetres_is_read_with_a_note(tf, tmp_path):
    """Interchange positions are metres: a take written in millimetres reads (the range
    check lets it through), with a note naming the unit, as the CLI's commands say it."""
    sample = tf.synthetic_sample()
    path = tmp_path / "mm.json"
    mm = dict(sample)
    for key in ("leader", "follower"):
        mm[key] = np.asarray(sample[key]) * 1000.0
    tf.write_interaction(path, mm)
    notes = tf.read(path)["notes"]
    assert any("in millimetres the leader would be 1.54 m tall" in n for n in notes), (
        notes
    )
    tf.write_interaction(tmp_path / "m.json", sample)
    assert tf.read(tmp_path / "m.json")["notes"] == []
