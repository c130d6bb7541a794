"""BVH output (`topoformer export-bvh`, the module's ``write_bvh``) read by Blender's own
BVH importer (``bpy``) and by the module: the imported armature's bone heads are the
people's joints to 1 mm in every frame, in the BVH convention (centimetres, Y up) and in
Blender's (metres, Z up)."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip(
    "bpy", reason="the bpy module (Blender as a Python module) is needed"
)

from conftest import run_cli
from module_fixtures import write_sbu


def _import_heads(path, scale: float, up: str, names, frames: int) -> np.ndarray:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    forward = "-Z" if up == "Y" else "Y"
    result = bpy.ops.import_anim.bvh(
        filepath=str(path),
        global_scale=scale,
        axis_forward=forward,
        axis_up=up,
        frame_start=1,
        rotate_mode="NATIVE",
        update_scene_fps=True,
    )
    assert result == {"FINISHED"}
    (arm,) = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    scene = bpy.context.scene
    heads = []
    for f in range(1, frames + 1):
        scene.frame_set(f)
        heads.append([tuple(arm.matrix_world @ arm.pose.bones[n].head) for n in names])
    return np.array(heads)


@pytest.mark.parametrize(
    "unit, up, scale",
    [(None, "Y", 0.01), ("1", "Z", 1.0)],
    ids=["centimetres-y-up", "metres-z-up"],
)
def test_blender_imports_the_written_bvh_at_the_joints(
    tf, cli, tmp_path, unit, up, scale
):
    # Random poses: no bone keeps its length, so the file is exact only through its
    # position channels on every joint.
    src = write_sbu(tmp_path / "take" / "skeleton_pos.txt", frames=12)
    take = tf.read(str(src))
    names = tf.layout("kinect15")["joints"]
    leader, follower = tmp_path / "leader.bvh", tmp_path / "follower.bvh"
    args = ["export-bvh", src, "--leader", leader, "--follower", follower]
    if unit is not None:
        args += ["--unit", unit, "--up", up.lower()]
    done = run_cli(cli, *args)
    assert done.returncode == 0, done.stderr
    for path, person in [(leader, "leader"), (follower, "follower")]:
        joints = np.asarray(take[person])
        heads = _import_heads(path, scale, up, names, len(joints))
        gap = float(np.abs(heads - joints).max())
        assert gap < 1e-3, f"{person}: Blender's joints are {gap} m from the take's"


def test_refusals_name_the_option_and_write_nothing(cli, tmp_path):
    src = write_sbu(tmp_path / "take" / "skeleton_pos.txt", frames=4)
    cases = [
        ([], "nothing to write"),
        (["--leader", tmp_path / "a.txt"], "--leader"),
        (
            ["--leader", tmp_path / "a.bvh", "--follower", tmp_path / "a.bvh"],
            "same file",
        ),
        (["--leader", tmp_path / "a.bvh", "--unit", "-1"], "--unit"),
    ]
    for extra, expected in cases:
        done = run_cli(cli, "export-bvh", src, *extra)
        assert done.returncode != 0
        assert expected in done.stderr, done.stderr
        assert "panicked" not in done.stderr
    assert not list(tmp_path.glob("*.bvh")) and not list(tmp_path.glob("*.txt"))


def test_the_module_writes_what_it_reads_back(tf, tmp_path):
    src = write_sbu(tmp_path / "take" / "skeleton_pos.txt", frames=9)
    take = tf.read(str(src))
    leader, follower = (
        tmp_path / "out" / "leader.bvh",
        tmp_path / "out" / "follower.bvh",
    )
    tf.write_bvh(leader, take, "leader", unit_to_metres=1.0, up="z")
    tf.write_bvh(follower, take, unit_to_metres=1.0, up="z")
    # The fixture's random people are under half a metre tall: no height check.
    back = tf.read_bvh_pair(
        leader, follower, unit_to_metres=1.0, up="z", check_height=False
    )
    assert back["fps"] == pytest.approx(take["fps"])
    for person in ("leader", "follower"):
        gap = float(np.abs(np.asarray(back[person]) - take[person]).max())
        assert gap < 2e-5, f"{person}: {gap} m"
    heads = _import_heads(follower, 1.0, "Z", tf.layout("kinect15")["joints"], 9)
    assert float(np.abs(heads - take["follower"]).max()) < 1e-3
    with pytest.raises(tf.TopoformerError, match="leader' or 'follower"):
        tf.write_bvh(tmp_path / "x.bvh", take, "both")
    with pytest.raises(tf.TopoformerError, match="unit"):
        tf.write_bvh(tmp_path / "x.bvh", take, "leader", unit_to_metres=-1.0)
    assert not (tmp_path / "x.bvh").exists()
    # Another extension: refused, as the CLI's export-bvh refuses it, and nothing written.
    with pytest.raises(tf.TopoformerError, match="name the file .bvh"):
        tf.write_bvh(tmp_path / "x.txt", take, "leader")
    assert not (tmp_path / "x.txt").exists()
    tf.write_bvh(tmp_path / "X.BVH", take, "leader")
