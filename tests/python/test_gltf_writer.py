"""glTF export: validator-clean GLBs (0 errors, 0 warnings) with the documented content."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from conftest import run_cli
from gltf_utils import Evaluator, accessor, gltf_to_z_up, read_glb, tube_errors


@pytest.fixture(scope="module")
def sample(tf):
    return tf.synthetic_sample()


@pytest.fixture(scope="module")
def noisy(sample):
    rng = np.random.default_rng(0)
    pred = dict(sample)
    pred["follower"] = (
        sample["follower"] + rng.normal(0, 0.3, sample["follower"].shape)
    ).astype(np.float32)
    return pred


def validate(validator, path) -> str:
    res = subprocess.run(
        [*validator, str(path)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert res.returncode == 0, f"glTF-Validator: {res.stdout}{res.stderr}"
    assert " 0 errors, 0 warnings" in res.stdout, res.stdout
    return res.stdout


def test_export_is_valid_and_complete(tf, validator, noisy, tmp_path):
    flags = tf.interpenetration_flags("kinect15", noisy["leader"], noisy["follower"])[
        "flags"
    ]
    assert flags.any()
    path = tmp_path / "out.glb"
    tf.export_gltf(path, noisy, flags=flags, aif=0.25)
    validate(validator, path)

    doc, binary = read_glb(path)
    names = [n.get("name") for n in doc["nodes"]]
    assert "leader" in names and "follower" in names
    assert len(doc["skins"]) == 2
    joints = len(tf.layout("kinect15")["joints"])
    assert all(len(s["joints"]) == joints for s in doc["skins"])
    assert doc["extensionsUsed"] == ["KHR_animation_pointer"]
    assert "extensionsRequired" not in doc
    # One material per chain and person.
    mats = [m["name"] for m in doc["materials"]]
    for person in ("leader", "follower"):
        for chain in tf.CHAIN_NAMES:
            assert f"{person}_{chain}" in mats
    # One buffer view per kind.
    kinds = [v["name"] for v in doc["bufferViews"]]
    assert len(kinds) == len(set(kinds))

    extras = doc["extras"]["topoformer"]
    assert extras["layout"] == "kinect15" and extras["aif"] == pytest.approx(0.25)
    assert len(extras["flags"]) == flags.shape[0]
    for t, pairs in enumerate(extras["flags"]):
        assert sorted(map(tuple, pairs)) == sorted(
            map(tuple, np.argwhere(flags[t]).tolist())
        )

    # Times at the source frame rate; colour channels are STEP and follow limb_flags.
    anim = doc["animations"][0]
    limb = tf.limb_flags("kinect15", flags)
    seen = 0
    for ch in anim["channels"]:
        sampler = anim["samplers"][ch["sampler"]]
        times = accessor(doc, binary, sampler["input"])[:, 0]
        np.testing.assert_allclose(
            times, np.arange(len(times)) / noisy["fps"], rtol=1e-6
        )
        if ch["target"]["path"] != "pointer":
            continue
        assert sampler["interpolation"] == "STEP"
        pointer = ch["target"]["extensions"]["KHR_animation_pointer"]["pointer"]
        m = int(pointer.split("/")[2])
        assert pointer == f"/materials/{m}/pbrMetallicRoughness/baseColorFactor"
        person, chain = doc["materials"][m]["name"].split("_", 1)
        expected = limb[person][:, tf.CHAIN_NAMES.index(chain)]
        colors = accessor(doc, binary, sampler["output"])
        red = (colors[:, 0] > 0.9) & (colors[:, 1] < 0.1)
        np.testing.assert_array_equal(red, expected)
        base = doc["materials"][m]["pbrMetallicRoughness"]["baseColorFactor"]
        np.testing.assert_allclose(
            colors[~expected], np.tile(base, ((~expected).sum(), 1))
        )
        seen += 1
    assert seen == 12


@pytest.mark.parametrize("layout", ["expi", "chi3d"])
def test_other_layouts_validate(tf, validator, tmp_path, layout):
    from test_rig import random_motion

    a = random_motion(tf, layout, 30, seed=4)
    b = random_motion(tf, layout, 30, seed=5) + np.float32(1.0)
    it = {
        "layout": layout,
        "fps": 25.0,
        "action": "x",
        "source": "test",
        "leader": a,
        "follower": b,
    }
    flags = tf.interpenetration_flags(layout, a, b)["flags"]
    path = tmp_path / f"{layout}.glb"
    tf.export_gltf(path, it, flags=flags)
    validate(validator, path)
    # Every limb in its chain's material, by the core's rule (as the add-on draws it):
    # ExPI's head-marker bones, in no chain, in the torso's.
    doc, _ = read_glb(path)
    info = tf.layout(layout)
    assert sorted(m["name"] for m in doc["materials"]) == sorted(
        f"{person}_{chain}"
        for person in ("leader", "follower")
        for chain in tf.CHAIN_NAMES
    )
    meshes = {
        n["name"]: doc["meshes"][n["mesh"]]["name"] for n in doc["nodes"] if "mesh" in n
    }
    for person in ("leader", "follower"):
        for (p, c), k in zip(info["bones"], info["limb_chains"], strict=True):
            node = f"{person}.{info['joints'][p]}-{info['joints'][c]}"
            assert meshes[node] == f"{person}_{tf.CHAIN_NAMES[k]}_limb", node
    tf.export_gltf(tmp_path / "noflags.glb", it)
    validate(validator, tmp_path / "noflags.glb")
    doc, _ = read_glb(tmp_path / "noflags.glb")
    assert "extensionsUsed" not in doc and "flags" not in doc["extras"]["topoformer"]


def test_cli_export_matches_module(tf, cli, validator, sample, noisy, tmp_path):
    pred, gt = tmp_path / "pred.json", tmp_path / "gt.json"
    tf.write_interaction(pred, noisy)
    tf.write_interaction(gt, sample)
    out = tmp_path / "cli.glb"
    res = run_cli(cli, "export-gltf", pred, "-o", out, "--ground-truth", gt)
    assert res.returncode == 0, res.stderr
    validate(validator, out)
    a = tf.aif(
        "kinect15",
        noisy["leader"],
        noisy["follower"],
        sample["leader"],
        sample["follower"],
    )
    mine = tmp_path / "py.glb"
    tf.export_gltf(mine, noisy, flags=a["flags"], aif=a["mean"])
    doc_cli, bin_cli = read_glb(out)
    doc_py, bin_py = read_glb(mine)
    assert doc_cli["extras"]["topoformer"]["aif"] == pytest.approx(a["mean"], rel=1e-6)
    assert (
        doc_cli["extras"]["topoformer"]["flags"]
        == doc_py["extras"]["topoformer"]["flags"]
    )
    assert bin_cli == bin_py
    # Without ground truth the CLI colours the ground-truth-free flags.
    out2 = tmp_path / "cli_free.glb"
    res = run_cli(cli, "export-gltf", pred, "-o", out2)
    assert res.returncode == 0, res.stderr
    free = tf.interpenetration_flags("kinect15", noisy["leader"], noisy["follower"])[
        "flags"
    ]
    doc2, _ = read_glb(out2)
    assert sum(len(p) for p in doc2["extras"]["topoformer"]["flags"]) == free.sum()


def test_export_errors(tf, cli, sample, tmp_path):
    # A missing output folder is created; a "folder" that is a file is an OSError naming it.
    nested = tmp_path / "new_dir" / "x.glb"
    tf.export_gltf(nested, sample)
    assert nested.is_file()
    (tmp_path / "a_file").write_text("not a folder")
    with pytest.raises(OSError, match="cannot create the folder of .*a_file is a file"):
        tf.export_gltf(tmp_path / "a_file" / "x.glb", sample)
    with pytest.raises(OSError, match="cannot create the folder of .*a_file is a file"):
        tf.write_interaction(tmp_path / "a_file" / "x.json", sample)
    # A GLB under another name is opened by no viewer: refused as the CLI refuses it.
    for name in ("x.gltf", "x", "x.obj"):
        with pytest.raises(tf.TopoformerError, match="name the file .glb"):
            tf.export_gltf(tmp_path / name, sample)
        assert not (tmp_path / name).exists()
    with pytest.raises(tf.TopoformerError, match="flags must be"):
        tf.export_gltf(
            tmp_path / "x.glb", sample, flags=np.zeros((3, 6, 6), dtype=bool)
        )
    with pytest.raises(tf.TopoformerError, match="limb radius"):
        tf.export_gltf(tmp_path / "x.glb", sample, limb_radius=-1.0)
    # The CLI's bound (one check in the writer): a metre-thick limb is a unit mistake.
    with pytest.raises(tf.TopoformerError, match="limb_radius .*at most 1, got 5"):
        tf.export_gltf(tmp_path / "x.glb", sample, limb_radius=5.0)
    flags = np.zeros((sample["leader"].shape[0] - 1, 6, 6), dtype=bool)
    for bad in (float("nan"), float("inf"), -3.0, 37.0):
        with pytest.raises(tf.TopoformerError, match="aif must be .*0 to 36"):
            tf.export_gltf(tmp_path / "x.glb", sample, flags=flags, aif=bad)
    with pytest.raises(tf.TopoformerError, match="aif was given without flags"):
        tf.export_gltf(tmp_path / "x.glb", sample, aif=0.5)
    assert not list(tmp_path.glob("*.glb")) and not list(tmp_path.glob(".*tmp*"))
    res = run_cli(
        cli, "export-gltf", tmp_path / "missing.json", "-o", tmp_path / "y.glb"
    )
    assert res.returncode != 0 and "missing.json" in res.stderr


def _tube_errors(tf, path, it):
    """Worst (surface, gap) of ``gltf_utils.tube_errors`` over all keyframes and people."""
    ev = Evaluator(path)
    bones = tf.layout(it["layout"])["bones"]
    worst = np.zeros(2)
    for t in range(ev.frames):
        meshes = ev.mesh_vertices(t)
        for person in ("leader", "follower"):
            v = np.concatenate([x for n, x in meshes if n.startswith(person)])
            errs = tube_errors(gltf_to_z_up(v), it[person][t], bones, tf.LIMB_RADIUS)
            worst = np.maximum(worst, errs)
    return tuple(worst)


@pytest.mark.parametrize("layout", ["kinect15", "expi", "chi3d"])
def test_limbs_stay_round_tubes_between_their_joints(tf, tmp_path, layout):
    """A bent elbow must not flatten the upper arm: every limb stays a tube of the limb
    radius from joint to joint in every frame (random bends, +-30 % bone lengths)."""
    from test_rig import random_motion

    a = random_motion(tf, layout, 12, seed=31)
    b = random_motion(tf, layout, 12, seed=32) + np.float32(2.0)
    it = {"layout": layout, "fps": 25.0, "leader": a, "follower": b}
    path = tmp_path / "tubes.glb"
    tf.export_gltf(path, it)
    surface, gap = _tube_errors(tf, path, it)
    assert surface < 1e-4, f"a limb leaves its tube by {surface * 1000:.2f} mm"
    assert gap < 1e-4, f"a limb stops {gap * 1000:.2f} mm short of a joint"
    names = [n.get("name") for n in read_glb(path)[0]["nodes"]]
    joints = tf.layout(layout)["joints"]
    p, c = tf.layout(layout)["bones"][0]
    assert f"leader.{joints[p]}-{joints[c]}" in names


def test_names_name_the_people_and_are_checked(tf, validator, sample, tmp_path):
    """``names`` (e.g. the Blender objects') name each person's root node, skin,
    materials, meshes and limbs; the default stays leader/follower."""
    path = tmp_path / "named.glb"
    tf.export_gltf(path, sample, names=("Alice", "Bob.001"))
    validate(validator, path)
    doc, _ = read_glb(path)
    roots = [doc["nodes"][i]["name"] for i in doc["scenes"][0]["nodes"]]
    assert roots == ["Alice", "Bob.001"]
    assert [s["name"] for s in doc["skins"]] == ["Alice_skin", "Bob.001_skin"]
    mats = {m["name"] for m in doc["materials"]}
    meshes = {m["name"] for m in doc["meshes"]}
    for person in ("Alice", "Bob.001"):
        for chain in tf.CHAIN_NAMES:
            assert f"{person}_{chain}" in mats
            assert f"{person}_{chain}_limb" in meshes
    assert not any(
        n.get("name", "").startswith(("leader", "follower")) for n in doc["nodes"]
    )
    assert doc["extras"]["topoformer"]["names"] == ["Alice", "Bob.001"]
    assert doc["extras"]["topoformer"]["persons"] == ["leader", "follower"]
    # A list does as well as a tuple; None is the default.
    tf.export_gltf(tmp_path / "list.glb", sample, names=["Alice", "Bob"])
    tf.export_gltf(tmp_path / "default.glb", sample, names=None)
    doc, _ = read_glb(tmp_path / "default.glb")
    assert doc["extras"]["topoformer"]["names"] == ["leader", "follower"]
    bad = tmp_path / "bad.glb"
    for names, error, match in [
        ("AB", TypeError, "names must be two strings.*the string 'AB'"),
        (("Alice",), TypeError, "names must be two strings.*got 1 items"),
        (("Alice", 3), TypeError, "names must be two strings.*of type int"),
        (5, TypeError, "names must be two strings.*got a int"),
        (("Alice", "Alice"), tf.TopoformerError, 'both named "Alice"'),
        (("", "Bob"), tf.TopoformerError, 'names: the leader\'s name "" is empty'),
        (("Alice", "Bo\tb"), tf.TopoformerError, "follower's name .*control character"),
    ]:
        with pytest.raises(error, match=match):
            tf.export_gltf(bad, sample, names=names)
    assert not bad.exists()
