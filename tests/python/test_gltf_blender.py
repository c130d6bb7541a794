"""Blender (``bpy``) checks: its glTF importer reads our GLB with both armatures, the right
bone count and the motion to 1 mm; an armature built from ``rest_armature`` and posed with
``pose_basis`` reproduces the joints to 1 mm (Blender's own evaluation)."""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip(
    "bpy", reason="the bpy module (Blender as a Python module) is needed"
)

from gltf_utils import tube_errors
from test_rig import random_motion


def _fresh_scene(fps: int):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps = fps
    scene.render.fps_base = 1.0
    return scene


def _heads(obj, names) -> np.ndarray:
    mw = obj.matrix_world
    return np.array([tuple(mw @ obj.pose.bones[n].head) for n in names])


def _limb_vertices(role: str) -> np.ndarray:
    """World positions of the evaluated (posed, skinned) vertices of every mesh object
    Blender's importer made for ``role`` (the armature's own name as their prefix)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    out = []
    for obj in bpy.data.objects:
        if obj.type != "MESH" or not obj.name.startswith(role):
            continue
        ev = obj.evaluated_get(depsgraph)
        mesh = ev.to_mesh()
        co = np.zeros(len(mesh.vertices) * 3)
        mesh.vertices.foreach_get("co", co)
        mw = np.array(ev.matrix_world)
        out.append(co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3])
        ev.to_mesh_clear()
    assert out, f"no limb meshes for {role}"
    return np.concatenate(out)


@pytest.mark.parametrize("case", ["synthetic", "chi3d_random"])
def test_blender_imports_our_glb(tf, tmp_path, case):
    if case == "synthetic":
        it = tf.synthetic_sample()
        flags = tf.interpenetration_flags(it["layout"], it["leader"], it["follower"])[
            "flags"
        ]
    else:
        # Random poses, bone lengths varying +-30 % per frame.
        a = random_motion(tf, "chi3d", 40, seed=8)
        b = random_motion(tf, "chi3d", 40, seed=9)
        it = {
            "layout": "chi3d",
            "fps": 25.0,
            "action": "",
            "source": "t",
            "leader": a,
            "follower": b,
        }
        flags = tf.interpenetration_flags("chi3d", a, b)["flags"]
    path = tmp_path / "x.glb"
    tf.export_gltf(path, it, flags=flags)
    names = tf.layout(it["layout"])["joints"]
    frames = it["leader"].shape[0]

    scene = _fresh_scene(int(it["fps"]))
    result = bpy.ops.import_scene.gltf(filepath=str(path))
    assert result == {"FINISHED"}
    arms = {o.name: o for o in bpy.data.objects if o.type == "ARMATURE"}
    assert set(arms) == {"leader", "follower"}
    for role, obj in arms.items():
        assert len(obj.data.bones) == len(names)
        assert obj.animation_data is not None and obj.animation_data.action is not None
    worst = 0.0
    tube = np.zeros(2)
    bones = tf.layout(it["layout"])["bones"]
    for frame in sorted({0, 1, frames // 3, frames // 2, frames - 1}):
        scene.frame_set(frame)
        for role, obj in arms.items():
            err = np.abs(_heads(obj, names) - it[role][frame]).max()
            worst = max(worst, err)
            verts = _limb_vertices(role)
            tube = np.maximum(
                tube, tube_errors(verts, it[role][frame], bones, tf.LIMB_RADIUS)
            )
    assert worst < 1e-3, f"joint positions differ by {worst * 1000:.3f} mm"
    # The limbs Blender builds are round tubes from joint to joint (a bent elbow must not
    # flatten the upper arm).
    assert tube[0] < 1e-3, f"a limb leaves its tube by {tube[0] * 1000:.2f} mm"
    assert tube[1] < 1e-3, f"a limb stops {tube[1] * 1000:.2f} mm short of a joint"


def test_armature_from_rest_and_pose_basis(tf):
    m = random_motion(tf, "kinect15", 12, seed=21)
    rest = tf.rest_armature("kinect15", m)
    basis = tf.pose_basis("kinect15", m, 30.0)
    _fresh_scene(15)
    arm = bpy.data.armatures.new("rig")
    obj = bpy.data.objects.new("rig", arm)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    bones = []
    for j, name in enumerate(rest["names"]):
        eb = arm.edit_bones.new(name)
        eb.head = rest["heads"][j].tolist()
        eb.tail = rest["tails"][j].tolist()
        eb.roll = float(rest["rolls"][j])
        bones.append(eb)
    for j, p in enumerate(rest["parents"]):
        if p is not None:
            bones[j].parent = bones[p]
            bones[j].use_connect = False
    bpy.ops.object.mode_set(mode="OBJECT")
    # Blender computes the same rest matrices as the core.
    for j, name in enumerate(rest["names"]):
        np.testing.assert_allclose(
            np.array(arm.bones[name].matrix_local), rest["matrices"][j], atol=1e-4
        )
    worst = 0.0
    for t in range(m.shape[0]):
        for j, name in enumerate(rest["names"]):
            pb = obj.pose.bones[name]
            pb.rotation_mode = "QUATERNION"
            pb.location = basis["location"][t, j].tolist()
            pb.rotation_quaternion = basis["rotation"][t, j].tolist()
        bpy.context.view_layer.update()
        worst = max(worst, np.abs(_heads(obj, rest["names"]) - m[t]).max())
    assert worst < 1e-3, f"pose-bone heads differ by {worst * 1000:.3f} mm"


def test_real_sbu_sequence_round_trips_through_blender(
    tf, sbu_dir, validator, tmp_path
):
    import subprocess

    path = min(sbu_dir.rglob("skeleton_pos.txt"))
    it = tf.read(path)
    flags = tf.interpenetration_flags(it["layout"], it["leader"], it["follower"])[
        "flags"
    ]
    out = tmp_path / "sbu.glb"
    tf.export_gltf(out, it, flags=flags)
    res = subprocess.run(
        [*validator, str(out)], capture_output=True, text=True, timeout=300, check=False
    )
    assert res.returncode == 0 and " 0 errors, 0 warnings" in res.stdout, res.stdout
    scene = _fresh_scene(round(it["fps"]))
    scene.render.fps_base = round(it["fps"]) / it["fps"]
    assert bpy.ops.import_scene.gltf(filepath=str(out)) == {"FINISHED"}
    names = tf.layout("kinect15")["joints"]
    arms = {o.name: o for o in bpy.data.objects if o.type == "ARMATURE"}
    assert set(arms) == {"leader", "follower"}
    frames = it["leader"].shape[0]
    worst = 0.0
    for frame in (0, frames // 2, frames - 1):
        scene.frame_set(frame)
        for role, obj in arms.items():
            worst = max(worst, np.abs(_heads(obj, names) - it[role][frame]).max())
    assert worst < 1e-3, f"{path}: joints differ by {worst * 1000:.3f} mm"
