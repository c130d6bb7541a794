"""The headless scripts on bad arguments: one clear line and a non-zero exit, before any
work where the problem is in the arguments; and outputs that cover exactly `--frames`."""

import pytest
from conftest import run_script


def _fails(proc, *needles):
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0, out[-2000:]
    assert "Traceback" not in out, out[-3000:]
    for needle in needles:
        assert needle in out, out[-2000:]


def test_an_input_without_a_class_needs_action(tf, checkpoint, tmp_path):
    """The panel's default class (the checkpoint's first) is not the data's: a take with no
    label is refused rather than silently predicted as that class."""
    data = tf.synthetic_sample()
    data["action"] = ""
    take = tmp_path / "no class.json"
    tf.write_interaction(str(take), data)
    proc = run_script(
        "predict.py", "--input", str(take), "--checkpoint", checkpoint,
        "--output", str(tmp_path / "out"), "--no-blend",
    )  # fmt: skip
    labels = list(tf.Model(checkpoint).labels)
    _fails(proc, "has no interaction class: pass --action", labels[0], labels[-1])
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("frames", "needle"),
    [
        ("100:200", "is outside the take's frames 1–"),
        ("-5:10", "is outside the take's frames 1–"),
        ("7:7", "has one frame"),
        ("7", "--frames must be START:END"),
    ],
)
def test_frames_outside_the_take_are_refused(tf, fixture_dir, tmp_path, frames, needle):
    proc = run_script(
        "predict.py", "--input", str(fixture_dir["sbu"]), f"--frames={frames}",
        "--output", str(tmp_path / "out"), "--no-blend",
    )  # fmt: skip
    _fails(proc, needle)


def test_outputs_cover_exactly_the_frames_asked_for(
    tf, checkpoint, fixture_dir, tmp_path
):
    out = tmp_path / "out"
    proc = run_script(
        "predict.py", "--input", str(fixture_dir["sbu"]), "--checkpoint", checkpoint,
        "--frames", "5:20", "--output", str(out), "--no-blend",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    written = tf.read(str(out / "prediction.json"))
    assert len(written["leader"]) == len(written["follower"]) == 16
    source = tf.read(str(fixture_dir["sbu"]))
    # Scene frame 5 is the take's fifth pose.
    diff = abs(written["leader"][0] - source["leader"][4]).max()
    assert diff < 1e-3, diff
    glb = tmp_path / "x.glb"
    proc = run_script(
        "export.py", "--input", str(fixture_dir["sbu"]), "--frames", "5:20",
        "--output", str(glb),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "frames 5–20 (16)" in proc.stdout + proc.stderr


def test_output_paths_that_cannot_be_written_are_refused_before_any_work(
    fixture_dir, tmp_path
):
    a_file = tmp_path / "a file"
    a_file.write_text("x", encoding="utf-8")
    for script, output, needle in (
        ("predict.py", a_file / "out", "is a file"),
        ("predict.py", a_file, "is a file"),
        ("render.py", a_file / "render", "is a file"),
        ("export.py", a_file / "x.glb", "is a file"),
        ("export.py", tmp_path, "it is a folder"),
    ):
        proc = run_script(
            script, "--input", str(fixture_dir["sbu"]), "--output", str(output)
        )
        _fails(proc, needle)
        # Refused before the prediction ran.
        assert "Predicted" not in proc.stdout + proc.stderr, script


def test_blend_files_in_the_wrong_place(fixture_dir, tmp_path):
    proc = run_script("predict.py", "--blend", str(fixture_dir["sbu"]))
    _fails(proc, "cannot open", "as a .blend file")
    fake = tmp_path / "scene.blend"
    fake.write_bytes(b"BLENDER-v300")
    proc = run_script("predict.py", "--input", str(fake))
    _fails(proc, "is a .blend file: pass it with --blend")


def test_options_that_need_an_input_file(tmp_path):
    proc = run_script(
        "predict.py", "--sample", "--for-checkpoint", "--output", str(tmp_path)
    )
    _fails(proc, "--for-checkpoint: only with --input FILE")


def test_a_bad_checkpoint_is_not_blamed_on_the_input(fixture_dir, tmp_path):
    proc = run_script(
        "predict.py", "--input", str(fixture_dir["sbu"]), "--for-checkpoint",
        "--checkpoint", str(tmp_path / "missing.safetensors"),
        "--output", str(tmp_path / "out"),
    )  # fmt: skip
    _fails(proc, "--for-checkpoint: checkpoint not found")
    assert "cannot read" not in proc.stdout + proc.stderr


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--resolution", "0x10"], "--resolution must be at least 16x16"),
        (["--samples", "0"], "--samples must be at least 1"),
        (["--sheet", "0"], "--sheet must be at least 1"),
    ],
)
def test_render_numbers_blender_would_clamp(fixture_dir, tmp_path, args, needle):
    proc = run_script(
        "render.py", "--input", str(fixture_dir["sbu"]), "--output", str(tmp_path),
        *args,
    )  # fmt: skip
    _fails(proc, needle)


def test_a_second_render_replaces_the_first_runs_frames(tf, fixture_dir, tmp_path):
    out = tmp_path / "render"
    for count in (4, 3):
        proc = run_script(
            "render.py", "--input", str(fixture_dir["sbu"]), "--output", str(out),
            "--resolution", "32x24", "--samples", "1", "--max-frames", str(count),
            "--sheet", "2", "--no-video",
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert len(list((out / "frames").glob("frame_*.png"))) == count


@pytest.mark.parametrize("script", ["export.py", "render.py"])
def test_prediction_options_without_predict_are_refused(tf, tmp_path, script):
    """Without --predict the input's own follower is written: a --checkpoint or --action
    that would be ignored is an error, not a silent ground-truth export."""
    out = tmp_path / ("x.glb" if script == "export.py" else "render")
    proc = run_script(
        script, "--sample", "--checkpoint", "mine.safetensors", "--action", "greet",
        "--output", str(out),
    )  # fmt: skip
    _fails(proc, "--action, --checkpoint only apply to a prediction: add --predict")
    assert not out.exists()


def test_export_adds_the_glb_extension(tf, tmp_path):
    proc = run_script("export.py", "--sample", "--output", str(tmp_path / "take"))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert (tmp_path / "take.glb").is_file()
    assert f"glb: {tmp_path / 'take.glb'}" in proc.stdout


def test_bvh_options_need_a_bvh_input(fixture_dir, tmp_path):
    proc = run_script(
        "predict.py", "--input", str(fixture_dir["sbu"]), "--bvh-up", "z",
        "--output", str(tmp_path / "out"),
    )  # fmt: skip
    _fails(proc, "--bvh-up: only with a BVH --input")
    proc = run_script("predict.py", "--sample", "--bvh-unit", "1")
    _fails(proc, "--bvh-unit: only with --input FILE")
