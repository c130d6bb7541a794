"""Robustness of the ``topoformer`` module: the review's findings 1, 7, 8, 15 and 16.

Each test fails on the module as reviewed. Calls that used to abort the interpreter run in a
child process, so the old behaviour shows up as a failed test (exit code -6), not as a dead
pytest.
"""

from __future__ import annotations

import ast
import inspect
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import topoformer
from conftest import REPO, model_checkpoint

# The stub as shipped next to the installed module (what type checkers read), else the
# source checkout's.
_INSTALLED_STUB = Path(topoformer.__file__).with_name("__init__.pyi")
STUB = (
    _INSTALLED_STUB
    if _INSTALLED_STUB.is_file()
    else REPO / "rust" / "py" / "topoformer.pyi"
)


def _child(code: str) -> subprocess.CompletedProcess:
    """Runs `code` in a fresh interpreter with the same module (an abort kills only it)."""
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def _expect_error_in_child(code: str, *expected: str) -> None:
    body = textwrap.indent(textwrap.dedent(code).strip(), "    ")
    script = (
        "import topoformer as tf\n"
        "try:\n"
        f"{body}\n"
        "except tf.TopoformerError as exc:\n"
        "    print('TopoformerError:', exc)\n"
        "else:\n"
        "    print('no error')\n"
    )
    res = _child(script)
    assert res.returncode == 0, (
        f"the interpreter died (rc {res.returncode}): {res.stderr[-2000:]}"
    )
    out = res.stdout.strip()
    assert out.startswith("TopoformerError:"), out
    for text in expected:
        assert text in out, f"{text!r} missing from {out!r}"


# ------------------------------------------------------------------ resampling


def test_convert_to_an_absurd_rate_is_an_error_not_an_abort():
    # 1e9 fps used to ask for 636 GB and abort; it is beyond the supported rates now.
    _expect_error_in_child(
        "tf.convert(tf.synthetic_sample(), fps=1e9)",
        "target frame rate",
        "at most 10000 fps",
        "1000000000",
    )
    # Within the rates, but 333 times the frames: refused by the resampling bound.
    _expect_error_in_child(
        "tf.convert(tf.synthetic_sample(), fps=5000.0)",
        "resampling 54 frames from 15 to 5000 fps would give 17667 frames",
        "more than 100× the input's frames",
    )
    # Down to a single frame of a 54-frame take.
    _expect_error_in_child(
        "tf.convert(tf.synthetic_sample(), fps=0.1)",
        "would give 1 frame",
        "fewer than 2 frames",
    )


def test_a_file_at_the_lowest_rate_cannot_abort_a_resampling(tmp_path):
    path = tmp_path / "slowfps.json"
    _expect_error_in_child(
        f"""
        s = tf.synthetic_sample()
        s["fps"] = 0.01
        tf.write_interaction({str(path)!r}, s)
        back = tf.read({str(path)!r})
        assert abs(back["fps"] - 0.01) < 1e-9, back["fps"]
        tf.convert(back, fps=15.0)
        """,
        "resampling 54 frames from 0.01 to 15 fps would give 79501 frames",
    )


def test_frame_rates_below_the_minimum_are_refused(tf, tmp_path):
    """QA s25 review #11: 1e-9 fps was written (a BVH Frame Time of 1e9 s) and read back,
    and a GLB exported at 1e-30 fps had animation times near 1e31 s."""
    sample = tf.synthetic_sample()
    writers = (
        (tf.write_interaction, "slow.json"),
        (tf.write_bvh, "slow.bvh"),
        (tf.export_gltf, "slow.glb"),
    )
    for fps in (1e-30, 1e-9, 0.0099):
        for write, name in writers:
            with pytest.raises(
                tf.TopoformerError, match="at least 0.01 and at most 10000 fps"
            ):
                write(tmp_path / name, dict(sample, fps=fps))
    assert not list(tmp_path.iterdir())


def test_frame_rates_beyond_the_supported_range_are_refused(tf, tmp_path):
    sample = tf.synthetic_sample()
    with pytest.raises(tf.TopoformerError, match="at most 10000 fps, got 20000"):
        tf.write_interaction(tmp_path / "fast.json", dict(sample, fps=20000.0))
    assert not (tmp_path / "fast.json").exists()
    # Reasonable resamplings still work.
    assert tf.convert(sample, fps=30.0)["leader"].shape[0] == 107
    assert tf.convert(sample, fps=5.0)["leader"].shape[0] == 18


# ------------------------------------------------------------------ signatures, stub


def _public_callables(tf):
    for name in tf.__all__:
        obj = getattr(tf, name)
        if callable(obj) and not isinstance(obj, type):
            yield name, obj
    if tf.has_model():
        for name, obj in vars(tf.Model).items():
            if callable(obj) and not name.startswith("_"):
                yield f"Model.{name}", obj


def test_signatures_show_every_default(tf):
    for fn in (tf.aif, tf.interpenetration_flags):
        threshold = inspect.signature(fn).parameters["threshold"].default
        assert threshold == tf.DEFAULT_AIF_THRESHOLD == pytest.approx(0.5), fn.__name__
    radius = inspect.signature(tf.export_gltf).parameters["limb_radius"].default
    assert radius == pytest.approx(tf.LIMB_RADIUS)
    for name, obj in _public_callables(tf):
        try:
            sig = inspect.signature(obj)
        except ValueError:  # no text signature at all
            pytest.fail(f"{name} has no signature for help()")
        for p in sig.parameters.values():
            assert p.default is not Ellipsis, f"{name}({p.name}=...)"


def test_typed_dicts_import_at_run_time_and_match_the_returned_dicts(tf):
    from topoformer import (  # noqa: F401  (the import itself is the test)
        Flags,
        Interaction,
        LayoutInfo,
        LimbFlags,
        LocalTrs,
        PerFrame,
        PoseBasis,
        RestArmature,
    )

    s = tf.synthetic_sample()
    leader, follower = s["leader"], s["follower"]
    flags = tf.interpenetration_flags("kinect15", leader, follower)
    returned = {
        "Interaction": s,
        "LayoutInfo": tf.layout("kinect15"),
        "PerFrame": tf.ame(leader, leader),
        "Flags": flags,
        "LimbFlags": tf.limb_flags("kinect15", flags["flags"]),
        "RestArmature": tf.rest_armature("kinect15", leader),
        "PoseBasis": tf.pose_basis("kinect15", leader, 30.0),
        "LocalTrs": tf.local_trs("kinect15", leader, 30.0),
    }
    stub = _stub_typed_dicts()
    assert set(stub) == set(returned), "a TypedDict of the stub without a returned dict"
    for name in stub:
        cls = getattr(tf, name)
        assert cls.__module__ == "topoformer", name
        assert set(cls.__annotations__) == set(returned[name]), name
        assert list(cls.__annotations__) == stub[name], f"{name}: runtime vs stub"
        assert name in tf.__all__


def _stub_tree() -> ast.Module:
    return ast.parse(STUB.read_text())


def _stub_typed_dicts() -> dict[str, list[str]]:
    out = {}
    for node in _stub_tree().body:
        if isinstance(node, ast.ClassDef) and any(
            isinstance(b, ast.Name) and b.id == "TypedDict" for b in node.bases
        ):
            out[node.name] = [
                s.target.id for s in node.body if isinstance(s, ast.AnnAssign)
            ]
    return out


def test_stub_all_matches_the_runtime(tf):
    stub_all = None
    for node in _stub_tree().body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets
        ):
            stub_all = ast.literal_eval(node.value)
    assert stub_all is not None, "the stub has no __all__"
    runtime = list(tf.__all__)
    if not tf.has_model():
        stub_all = [n for n in stub_all if n != "Model"]
    assert sorted(stub_all) == sorted(runtime)


def test_model_is_final_with_new_in_the_stub(tf):
    model = next(
        n
        for n in _stub_tree().body
        if isinstance(n, ast.ClassDef) and n.name == "Model"
    )
    assert any(
        isinstance(d, ast.Name) and d.id == "final" for d in model.decorator_list
    ), "Model is not @final in the stub"
    methods = {f.name for f in model.body if isinstance(f, ast.FunctionDef)}
    assert "__new__" in methods and "__init__" not in methods
    if not tf.has_model():
        pytest.skip("module built without the `model` feature")
    with pytest.raises(TypeError):
        type("Sub", (tf.Model,), {})
    assert str(inspect.signature(tf.Model)) == "(path)"


# ------------------------------------------------------------------ findings 8 and 15: Model


@pytest.fixture(scope="module")
def model(tf):
    return tf.Model(model_checkpoint(tf))


@pytest.mark.parametrize("decoding", ["greedy", "Parallel", ""])
def test_an_unknown_decoding_is_a_topoformer_error(tf, model, decoding):
    leader = tf.synthetic_sample()["leader"]
    with pytest.raises(tf.TopoformerError) as info:
        model.predict(leader, model.labels[0], decoding)
    msg = str(info.value)
    assert repr(decoding).strip("'") in msg
    assert '"autoregressive"' in msg and '"parallel"' in msg and "None" in msg, msg


def _is_clean_absolute(path: str) -> bool:
    return (
        os.path.isabs(path)
        and ".." not in Path(path).parts
        and path == os.path.realpath(path)
    )


def test_default_checkpoint_and_model_path_are_clean(tf, monkeypatch, tmp_path):
    monkeypatch.delenv("TOPOFORMER_CHECKPOINT", raising=False)
    found = model_checkpoint(tf)
    assert _is_clean_absolute(found), found
    # A relative, `..`-laden path in the environment comes back clean too.
    ckpt = tmp_path / "sub" / "mine.safetensors"
    ckpt.parent.mkdir()
    ckpt.write_bytes(b"x")
    monkeypatch.chdir(tmp_path / "sub")
    monkeypatch.setenv("TOPOFORMER_CHECKPOINT", "../sub/./mine.safetensors")
    given = tf.default_checkpoint()
    assert _is_clean_absolute(given) and given == os.path.realpath(ckpt), given


def test_model_path_is_clean_whatever_was_given(tf, tmp_path, monkeypatch):
    found = model_checkpoint(tf)
    folder, name = os.path.split(found)
    crooked = os.path.join(folder, "..", os.path.basename(folder), ".", name)
    m = tf.Model(crooked)
    assert m.path == os.path.realpath(found), m.path
    assert _is_clean_absolute(m.path)


# ------------------------------------------------------------------ huge coordinates


def _frame_rate(name: str) -> tuple:
    """The extra argument of the functions that rig a motion: its frame rate."""
    return (30.0,) if name in ("pose_basis", "local_trs") else ()


@pytest.mark.parametrize(
    "name", ["bone_lengths", "rest_armature", "pose_basis", "local_trs", "srrpe"]
)
def test_huge_coordinates_are_refused_naming_frame_and_joint(tf, name):
    leader = tf.synthetic_sample()["leader"].copy()
    leader[7, 3, 1] = 1e30
    with pytest.raises(tf.TopoformerError) as info:
        getattr(tf, name)("kinect15", leader, *_frame_rate(name))
    msg = str(info.value)
    assert "motion at frame 7, joint 3" in msg, msg
    assert "1e30" in msg and "1e6 m" in msg, msg


def test_huge_rest_motion_is_named(tf):
    leader = tf.synthetic_sample()["leader"]
    with pytest.raises(tf.TopoformerError, match="rest_motion at frame 0, joint 0"):
        tf.pose_basis("kinect15", leader, 30.0, leader * np.float32(1e30))


def test_export_gltf_refuses_huge_coordinates_and_writes_nothing(tf, tmp_path):
    s = tf.synthetic_sample()
    follower = s["follower"].copy()
    follower[2, 5, 0] = -3e29
    out = tmp_path / "big.glb"
    with pytest.raises(tf.TopoformerError, match="follower at frame 2, joint 5"):
        tf.export_gltf(out, dict(s, follower=follower))
    assert not out.exists()


def test_with_bone_lengths_refuses_lengths_that_overflow(tf):
    leader = tf.synthetic_sample()["leader"]
    lengths = tf.bone_lengths("kinect15", leader)
    lengths[0] = 1e38
    with pytest.raises(tf.TopoformerError, match="at most 1e6 m"):
        tf.with_bone_lengths("kinect15", leader, lengths)


def test_ordinary_coordinates_still_work(tf):
    leader = tf.synthetic_sample()["leader"]
    far = leader + np.float32(1000.0)  # a kilometre away: fine
    for name in ["bone_lengths", "rest_armature", "pose_basis", "local_trs", "srrpe"]:
        out = getattr(tf, name)("kinect15", far, *_frame_rate(name))
        values = out.values() if isinstance(out, dict) else [out]
        for v in values:
            if isinstance(v, np.ndarray) and v.dtype.kind == "f":
                assert np.isfinite(v).all(), name


@pytest.mark.parametrize(
    "dtype, name",
    [(bool, "bool"), (str, "str"), (object, "object"), (complex, "complex128")],
)
def test_arrays_that_are_no_numbers_are_refused_naming_the_dtype(
    tf, model, dtype, name
):
    leader = tf.synthetic_sample()["leader"]
    bad = leader.astype(dtype)
    refused = f"not a numeric array \\(dtype {name}"
    with pytest.raises(tf.TopoformerError, match=f"leader: {refused}"):
        model.predict(bad, model.labels[0])
    with pytest.raises(tf.TopoformerError, match=f"motion: {refused}"):
        tf.bone_lengths("kinect15", bad)
    # Float and integer arrays are coordinates.
    assert (
        model.predict(leader.astype(np.float64), model.labels[0]).shape == leader.shape
    )
    assert tf.bone_lengths("kinect15", (leader * 1000).astype(np.int64)).shape == (14,)


def test_flags_must_be_bool_or_0_1_and_a_dict_names_its_flags(tf, tmp_path):
    it = tf.synthetic_sample()
    free = tf.interpenetration_flags(it["layout"], it["leader"], it["follower"])
    flags = free["flags"]
    for value in (0.3, -1.0, np.nan):
        bad = np.full(flags.shape, value)
        not_bool = "flags must be a bool array .*got dtype float64"
        with pytest.raises(tf.TopoformerError, match=not_bool):
            tf.limb_flags(it["layout"], bad)
        with pytest.raises(tf.TopoformerError, match="flags must be a bool array"):
            tf.export_gltf(tmp_path / "x.glb", it, flags=bad)
    with pytest.raises(tf.TopoformerError, match="other than 0 and 1"):
        tf.limb_flags(it["layout"], np.full(flags.shape, 2, dtype=np.int64))
    ints = tf.limb_flags(it["layout"], flags.astype(np.uint8))
    same = tf.limb_flags(it["layout"], flags)
    assert all((ints[k] == same[k]).all() for k in ("leader", "follower"))
    with pytest.raises(tf.TopoformerError, match=r'got a dict: pass its \["flags"\]'):
        tf.export_gltf(tmp_path / "x.glb", it, flags=free)
    assert not list(tmp_path.glob("*.glb"))


def test_a_shape_error_after_resampling_reports_the_callers_shape(tf, model):
    expi = np.zeros((54, 18, 3), dtype=np.float32)
    for fps in (None, 25.0):
        with pytest.raises(tf.TopoformerError, match=r"got \[54, 18, 3\].*expi layout"):
            model.predict(expi, model.labels[0], fps=fps)
