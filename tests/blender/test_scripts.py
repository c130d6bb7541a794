"""Headless scripts: --help, render.py writes a non-blank image and an MP4, export.py a GLB,
predict.py a prediction + .blend (with the checkpoint)."""

import bpy
import numpy as np
import pytest
from conftest import ROOT, run_python, run_script

SCRIPTS = ["predict.py", "render.py", "export.py"]


@pytest.mark.parametrize("script", SCRIPTS)
def test_help(script):
    proc = run_script(script, "--help", timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (
        "usage:" in proc.stdout
        and "--input" in proc.stdout
        and "--sample" in proc.stdout
    )


@pytest.mark.parametrize("script", SCRIPTS)
def test_args_after_double_dash(script):
    """As under `blender -b -P script.py -- ARGS`: only the args after `--` are parsed."""
    proc = run_script(script, "--not-mine", "--", "--help", timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "usage:" in proc.stdout


def test_bad_input_is_a_message(tmp_path):
    bad = tmp_path / "bad.tsv"
    bad.write_text("nope\n1,2\n", encoding="utf-8")
    proc = run_script(
        "export.py", "--input", str(bad), "--output", str(tmp_path / "x.glb")
    )
    assert proc.returncode != 0
    assert "bad.tsv" in proc.stderr and "Traceback" not in proc.stderr


def _image_stats(path):
    img = bpy.data.images.load(str(path))
    w, h = img.size
    px = np.empty(w * h * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    rgb = px.reshape(h, w, 4)[..., :3]
    return w, h, rgb


def test_render_writes_a_non_blank_image_and_video(tf, tmp_path, fixture_dir):
    out = tmp_path / "render"
    proc = run_script(
        "render.py", "--input", str(fixture_dir["overlap"]), "--output", str(out),
        "--resolution", "96x72", "--samples", "2", "--max-frames", "4", "--sheet", "4",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    frames = sorted((out / "frames").glob("frame_*.png"))
    assert len(frames) == 4
    w, h, rgb = _image_stats(out / "contact_sheet.png")
    assert w > 96 * 3 and h >= 72
    assert rgb.std() > 0.02, "contact sheet is blank"
    # Limbs are drawn: some pixels are strongly coloured (not grey floor/background).
    sat = rgb.max(axis=-1) - rgb.min(axis=-1)
    assert (sat > 0.25).mean() > 0.001
    # Progress, frame by frame, with what is left.
    progress = [
        ln for ln in proc.stdout.splitlines() if ln.startswith("rendered frame")
    ]
    assert len(progress) == 4, proc.stdout[-2000:]
    assert "(4/4, " in progress[-1] and "about 0 s left" in progress[-1]
    assert "video:" in proc.stdout
    if "skipped" not in proc.stdout:
        assert (out / "interaction.mp4").stat().st_size > 1000


def test_export_script_writes_glb(tf, tmp_path, fixture_dir):
    out = tmp_path / "x.glb"
    proc = run_script(
        "export.py", "--input", str(fixture_dir["sbu"]), "--output", str(out)
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert out.read_bytes()[:4] == b"glTF"


def test_predict_script(tf, checkpoint, tmp_path):
    labels = list(tf.Model(checkpoint).labels)
    out = tmp_path / "pred"
    proc = run_script(
        "predict.py", "--sample", "--action", labels[0], "--checkpoint", checkpoint,
        "--output", str(out),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    data = tf.read(str(out / "prediction.json"))
    model = tf.Model(checkpoint)
    want = np.asarray(
        model.predict(np.asarray(tf.synthetic_sample()["leader"]), labels[0])
    )
    assert np.abs(np.asarray(data["follower"]) - want).max() < 1e-3
    assert (out / "prediction.blend").stat().st_size > 10_000
    assert "the model's body, on the leader's floor" in proc.stdout
    proc = run_script(
        "predict.py", "--sample", "--action", labels[0], "--checkpoint", checkpoint,
        "--keep-model-height", "--no-blend", "--output", str(out),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "on the model's height" in proc.stdout
    want = np.asarray(
        model.predict(
            np.asarray(tf.synthetic_sample()["leader"]), labels[0], floor_contact=False
        )
    )
    data = tf.read(str(out / "prediction.json"))
    assert np.abs(np.asarray(data["follower"]) - want).max() < 1e-3


def test_predict_script_on_the_followers_body(tf, checkpoint, tmp_path):
    label = next(iter(tf.Model(checkpoint).labels))
    out = tmp_path / "pred"
    proc = run_script(
        "predict.py", "--sample", "--action", label, "--checkpoint", checkpoint,
        "--follower-body", "--output", str(out),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "the follower's body" in proc.stdout
    sample = tf.synthetic_sample()
    got = tf.bone_lengths("kinect15", tf.read(str(out / "prediction.json"))["follower"])
    want = tf.bone_lengths("kinect15", sample["follower"])
    assert np.abs(np.asarray(got) - np.asarray(want)).max() < 1e-3


def test_script_argv():
    from topoformer_blender import headless

    assert headless.script_argv(
        ["/opt/blender", "-b", "-P", "x.py", "--", "--sample"]
    ) == ["--sample"]
    assert headless.script_argv(["/opt/blender/blender", "-b", "-P", "x.py"]) == []
    assert headless.script_argv(["scripts/x.py", "--sample"]) == ["--sample"]


def test_contact_sheet_includes_flagged_frames():
    import sys

    sys.path.insert(0, str(ROOT / "scripts"))
    import render

    frames = list(range(1, 31))
    assert render.key_frames(frames, set(), 4) == [1, 11, 20, 30]
    picked = render.key_frames(frames, {7, 8, 9, 20}, 4)
    assert len(picked) == 4 and {7, 20} <= set(picked)
    assert render.key_frames([5], {5}, 8) == [5]


def test_predict_script_on_an_expi_take_for_the_checkpoint(
    tf, checkpoint, tmp_path, fixture_dir
):
    label = next(iter(tf.Model(checkpoint).labels))
    out = tmp_path / "pred"
    args = ["--input", str(fixture_dir["expi"]), "--action", label,
            "--checkpoint", checkpoint, "--output", str(out)]  # fmt: skip
    refused = run_script("predict.py", *args)
    assert refused.returncode != 0
    assert "choose a matching checkpoint" in refused.stdout + refused.stderr
    proc = run_script("predict.py", *args, "--for-checkpoint")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    data = tf.read(str(out / "prediction.json"))
    assert str(data["layout"]) == str(tf.Model(checkpoint).layout)
    assert "AIF" in proc.stdout


def _predict_args(tf, checkpoint, out):
    label = next(iter(tf.Model(checkpoint).labels))
    return ["--sample", "--action", label, "--checkpoint", checkpoint,
            "--output", str(out)]  # fmt: skip


def test_predict_reruns_leave_no_blend_backup(tf, checkpoint, tmp_path):
    """Blender keeps the replaced file as prediction.blend1 by default: not the scripts."""
    out = tmp_path / "pred"
    for _ in range(2):
        proc = run_script("predict.py", *_predict_args(tf, checkpoint, out))
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert sorted(p.name for p in out.iterdir()) == [
        "prediction.blend",
        "prediction.json",
    ]


def test_a_failed_write_leaves_no_earlier_runs_prediction(tf, checkpoint, tmp_path):
    """The earlier prediction.json goes before this run's first write: a failure (or kill)
    after the .blend is saved leaves that .blend alone, not beside the old JSON."""
    out = tmp_path / "pred"
    args = _predict_args(tf, checkpoint, out)
    proc = run_script("predict.py", *args)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    old_blend = (out / "prediction.blend").stat().st_mtime_ns
    code = f"""
import sys
sys.path[:0] = [{str(ROOT / "scripts")!r}, {str(ROOT / "addon")!r}]
from topoformer_blender import headless
def fails(*args):
    raise OSError("disk full")
headless.write_scene_interaction = fails
import predict
sys.exit(predict.main(["predict.py", *{args!r}]))
"""
    proc = run_python(code)
    out_text = proc.stdout + proc.stderr
    assert proc.returncode == 1, out_text[-2000:]
    assert "cannot write" in out_text and "disk full" in out_text
    assert "Traceback" not in out_text
    assert not (out / "prediction.json").exists()
    assert (out / "prediction.blend").stat().st_mtime_ns != old_blend
    assert sorted(p.name for p in out.iterdir()) == ["prediction.blend"]
