"""BVH through the Python module: unit and up axis on ``read``, the height check, snapped
frame rates and the core's joint-name matcher."""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pytest
from conftest import read_interchange_json, run_cli
from module_fixtures import bvh_hierarchy, write_bvh, write_sbu

# (name, parent, offset in metres, Y up): head 1.65 m, feet 0.11 m, so 1.54 m tall.
_BONES = [
    ("Hips", None, (0.0, 0.0, 0.0)),
    ("Spine", "Hips", (0.0, 0.1, 0.0)),
    ("Neck", "Spine", (0.0, 0.4, 0.0)),
    ("Head", "Neck", (0.0, 0.15, 0.0)),
    ("LeftShoulder", "Neck", (0.05, 0.0, 0.0)),
    ("LeftArm", "LeftShoulder", (0.13, 0.0, 0.0)),
    ("LeftForeArm", "LeftArm", (0.28, 0.0, 0.0)),
    ("LeftHand", "LeftForeArm", (0.25, 0.0, 0.0)),
    ("RightShoulder", "Neck", (-0.05, 0.0, 0.0)),
    ("RightArm", "RightShoulder", (-0.13, 0.0, 0.0)),
    ("RightForeArm", "RightArm", (-0.28, 0.0, 0.0)),
    ("RightHand", "RightForeArm", (-0.25, 0.0, 0.0)),
    ("LeftUpLeg", "Hips", (0.1, -0.05, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.0, -0.42, 0.0)),
    ("LeftFoot", "LeftLeg", (0.0, -0.42, 0.0)),
    ("RightUpLeg", "Hips", (-0.1, -0.05, 0.0)),
    ("RightLeg", "RightUpLeg", (0.0, -0.42, 0.0)),
    ("RightFoot", "RightLeg", (0.0, -0.42, 0.0)),
]


def _blender_bvh(path: Path, people: int = 2, frames: int = 20) -> Path:
    """What Blender's own BVH exporter writes: Z up, metres, ``%.6f`` frame time."""

    def native(p):  # Y-up metres -> Z-up metres
        return (p[0], -p[2], p[1])

    native_bones = [(name, parent, native(off)) for name, parent, off in _BONES]
    lines = ["HIERARCHY"]
    for p in range(people):
        hierarchy, _ = bvh_hierarchy(
            native_bones,
            root_channels="6 Xposition Yposition Zposition Xrotation Yrotation Zrotation",
            joint_channels="3 Xrotation Yrotation Zrotation",
            end_site="0 0 0",
            prefix="" if p == 0 else "B:",
            offset_format="{:.6f}",
        )
        lines += hierarchy
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.033333"]
    for t in range(frames):
        vals: list[float] = []
        for p in range(people):
            x0 = -0.6 if p == 0 else 0.6
            vals += [*native((x0 + 0.02 * t, 1.0, 0.0)), 0.0, 0.0, 0.0]
            vals += [0.0] * (3 * (len(_BONES) - 1))
        lines.append(" ".join(f"{v:.6f}" for v in vals))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_read_takes_the_bvh_unit_and_up_axis(tf, cli, tmp_path):
    path = _blender_bvh(tmp_path / "duo.bvh")
    with pytest.raises(tf.BvhHeightError) as info:
        tf.read(path)
    assert isinstance(info.value, tf.TopoformerError)
    msg = str(info.value)
    assert str(path) in msg
    assert "read as Z up in metres it is 1.54 m tall" in msg
    # This module's keywords, not the CLI's flags; the reading as values for front ends.
    assert "up='z', unit_to_metres=1.0, or check_height=False" in msg
    assert "--bvh" not in msg
    assert (info.value.up, info.value.unit_to_metres) == ("z", 1.0)
    assert info.value.reason in msg and "unit_to_metres" not in info.value.reason

    got = tf.read(path, up="z", unit_to_metres=1.0)
    assert tf.read(path, "bvh", up="Z", unit_to_metres=1.0)["leader"].shape == (
        20,
        15,
        3,
    )
    joints = tf.layout("kinect15")["joints"]
    head, torso = joints.index("HEAD"), joints.index("TORSO")
    np.testing.assert_allclose(got["leader"][0, head], [-0.6, 0.0, 1.65], atol=1e-5)
    np.testing.assert_allclose(got["follower"][0, torso], [0.6, 0.0, 1.1], atol=1e-5)
    # 0.033333 s is Blender's rounding of 1/30: 30 fps, not 30.0003.
    assert got["fps"] == 30.0

    # The same as the CLI with the same options.
    out = tmp_path / "cli.json"
    res = run_cli(cli, "convert", path, "--bvh-up", "z", "--bvh-unit", "1", "-o", out)
    assert res.returncode == 0, res.stderr
    want = read_interchange_json(out)
    for key in ("leader", "follower"):
        np.testing.assert_allclose(got[key], want[key], rtol=0, atol=1e-6)

    # The check can be turned off; the options are keyword-only and only for BVH.
    flat = tf.read(path, check_height=False)
    assert np.ptp(flat["leader"][0, :, 2]) < 0.05
    params = inspect.signature(tf.read).parameters
    for name in ("unit_to_metres", "up", "check_height"):
        assert params[name].kind is inspect.Parameter.KEYWORD_ONLY
        assert params[name].default is None
    sbu = write_sbu(tmp_path / "s01s02" / "03" / "001" / "skeleton_pos.txt")
    with pytest.raises(tf.TopoformerError, match="apply to BVH files; this is sbu"):
        tf.read(sbu, up="z")
    with pytest.raises(tf.TopoformerError, match="up axis must be x, y or z"):
        tf.read(path, up="w")


def test_read_bvh_pair_checks_the_height_too(tf, tmp_path):
    a = _blender_bvh(tmp_path / "a.bvh", people=1)
    b = _blender_bvh(tmp_path / "b.bvh", people=1)
    with pytest.raises(tf.TopoformerError, match="unit_to_metres=1.0"):
        tf.read_bvh_pair(a, b)
    pair = tf.read_bvh_pair(a, b, unit_to_metres=1.0, up="z")
    duo = tf.read(_blender_bvh(tmp_path / "duo.bvh"), unit_to_metres=1.0, up="z")
    np.testing.assert_array_equal(pair["leader"], duo["leader"])
    assert tf.read_bvh_pair(a, b, check_height=False)["leader"].shape == (20, 15, 3)
    # The one-person message is the same for every front end ("one person", which the
    # add-on's scripts match on) and names Python's and Blender's routes; the CLI adds its
    # own (only `convert` has --second).
    with pytest.raises(tf.TopoformerError) as info:
        tf.read(write_bvh(tmp_path / "one.bvh"))
    msg = str(info.value)
    assert "one person" in msg and "read_bvh_pair" in msg and "Follower BVH" in msg
    assert "--second" not in msg


def test_match_joint_names_is_the_readers_matcher(tf):
    joints = tf.layout("kinect15")["joints"]
    cmu = [b[0] for b in _BONES]
    got = tf.match_joint_names("kinect15", cmu)
    assert len(got) == len(joints)
    mapped = dict(zip(joints, got))
    # CMU's LeftShoulder is the clavicle: the shoulder joint is LeftArm.
    assert mapped["LEFT_SHOULDER"] == "LeftArm"
    assert mapped["RIGHT_SHOULDER"] == "RightArm"
    assert mapped["TORSO"] == "Spine"
    assert mapped["LEFT_FOOT"] == "LeftFoot"
    # Mixamo's namespace prefix goes; the names come back as given.
    mixamo = tf.match_joint_names("kinect15", [f"mixamorig:{n}" for n in cmu])
    assert mixamo == [f"mixamorig:{n}" for n in got]
    # Kinect SDK names, case and separators ignored; missing joints are None.
    partial = tf.match_joint_names("kinect15", ["head", "Shoulder_Left", "Hips"])
    assert partial[joints.index("HEAD")] == "head"
    assert partial[joints.index("LEFT_SHOULDER")] == "Shoulder_Left"
    assert sum(n is not None for n in partial) == 2
    assert tf.match_joint_names("kinect15", []) == [None] * len(joints)
    with pytest.raises(tf.TopoformerError, match="no BVH joint-name table"):
        tf.match_joint_names("expi", cmu)
    with pytest.raises(tf.TopoformerError, match="unknown skeleton layout"):
        tf.match_joint_names("smpl", cmu)


def test_one_file_as_both_people_of_a_pair_is_refused_as_the_cli_refuses_it(
    tf, cli, tmp_path
):
    """QA s25 review #4: only `convert --second` refused it; read_bvh_pair (and the
    scripts through it) made a pair of one person standing inside itself."""
    a = _blender_bvh(tmp_path / "a.bvh", people=1)
    expected = f"the follower's file {a} is the same file as the leader's, {a}"
    with pytest.raises(tf.TopoformerError) as info:
        tf.read_bvh_pair(a, a, unit_to_metres=1.0, up="z")
    assert str(info.value).startswith(expected), info.value
    res = run_cli(cli, "convert", a, "--second", a, "--bvh-up", "z", "--bvh-unit", "1",
                  "-o", tmp_path / "pair.json")  # fmt: skip
    assert res.returncode == 1 and expected in res.stderr, res.stderr
    assert not (tmp_path / "pair.json").exists()


def test_joints_nested_thousands_deep_are_an_error_not_a_crash(tf, tmp_path):
    """QA s25 review #1: a BVH nested 20,000 joints deep overflowed the stack and killed
    Python (and Blender) with SIGSEGV."""
    depth = 20_000
    text = [
        "HIERARCHY",
        "ROOT Hips",
        "{",
        "OFFSET 0 0 0",
        "CHANNELS 3 Xposition Yposition Zposition",
    ]
    for i in range(depth - 1):
        text += [f"JOINT j{i}", "{", "OFFSET 0 1 0", "CHANNELS 0"]
    text += ["}"] * depth + [
        "MOTION",
        "Frames: 1",
        "Frame Time: 0.0333333",
        "0 0 0",
        "",
    ]
    path = tmp_path / "deep.bvh"
    path.write_text("\n".join(text))
    with pytest.raises(
        tf.TopoformerError, match=r"deep\.bvh: line \d+: joints nested more than 256"
    ):
        tf.read(path)
