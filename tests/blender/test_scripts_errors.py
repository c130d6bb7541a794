"""The headless scripts on bad arguments: one clear line and a non-zero exit, before any
work where the problem is in the arguments; and outputs that cover exactly `--frames`."""

import shutil

import pytest
from conftest import ROOT, run_python, run_script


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
    # A checkpoint of the user's own name: the prediction names it, not the shipped one.
    mine = tmp_path / "mine.safetensors"
    shutil.copyfile(checkpoint, mine)
    proc = run_script(
        "predict.py", "--input", str(fixture_dir["sbu"]), "--checkpoint", str(mine),
        "--frames", "5:20", "--output", str(out), "--no-blend",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    written = tf.read(str(out / "prediction.json"))
    assert len(written["leader"]) == len(written["follower"]) == 16
    # Marked as a prediction: copied into a takes folder, train and eval note it.
    assert written["source"].startswith(
        tf.PREDICTED_SOURCE + ": mine.safetensors from "
    )
    assert str(tmp_path) not in written["source"]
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
    # Found before the input is read (so before --for-checkpoint uses it).
    _fails(proc, "--checkpoint: checkpoint not found")
    assert "cannot read" not in proc.stdout + proc.stderr


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--resolution", "0x10"], "--resolution must be at least 16x16"),
        (["--samples", "0"], "--samples must be at least 1"),
        (["--sheet", "0"], "--sheet must be at least 1"),
        # Blender's RNA maxima (65536 pixels, 2^24 samples), which it would clamp to.
        # `--frames 7:7` is refused only after the scene is loaded: were the check gone,
        # the test would fail there instead of rendering 100000 pixels wide.
        (
            ["--resolution", "100000x48", "--frames", "7:7"],
            "--resolution must be at most 65536x65536",
        ),
        (
            ["--resolution", "48x70000", "--frames", "7:7"],
            "--resolution must be at most 65536x65536",
        ),
        (
            ["--samples", "20000000", "--frames", "7:7"],
            "--samples must be at most 16777216",
        ),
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


def test_one_prediction_option_without_predict_is_named_in_the_singular(tf, tmp_path):
    out = tmp_path / "x.glb"
    proc = run_script(
        "export.py", "--sample", "--keep-model-height", "--output", str(out)
    )
    _fails(proc, "--keep-model-height only applies to a prediction: add --predict")
    assert not out.exists()


def test_an_empty_decoding_is_refused_not_read_as_the_checkpoints(tf, tmp_path):
    out = tmp_path / "x.glb"
    proc = run_script(
        "export.py", "--sample", "--predict", "--decoding", "", "--output", str(out)
    )
    _fails(proc, "--decoding: invalid choice")
    assert not out.exists()


def test_export_of_one_frame_is_a_still_pose_but_a_prediction_needs_two(tf, tmp_path):
    """As the add-on's export: one frame is a pose to export (no flags); predicting it
    is refused."""
    import json
    import struct

    out = tmp_path / "still.glb"
    proc = run_script("export.py", "--sample", "--frames", "7:7", "--output", str(out))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    data = out.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    extras = json.loads(data[20 : 20 + length])["extras"]["topoformer"]
    assert (extras["frames"], extras["frame_start"]) == (1, 7)
    assert not extras.get("flags")
    proc = run_script(
        "export.py", "--sample", "--predict", "--frames", "7:7",
        "--output", str(tmp_path / "predicted.glb"),
    )  # fmt: skip
    _fails(proc, "has one frame")
    assert not (tmp_path / "predicted.glb").exists()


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


def test_a_render_replaces_the_earlier_runs_sheet_and_video(tf, fixture_dir, tmp_path):
    """An earlier take's sheet and video are removed with its frames (else they would sit
    beside new frames after a kill, or stay silently under --no-video); the new ones are
    written under a temporary name and renamed, none of which is left behind."""
    out = tmp_path / "render"
    (out / "frames").mkdir(parents=True)
    (out / "frames" / "frame_0999.png").write_bytes(b"old")
    (out / "contact_sheet.png").write_bytes(b"old")
    (out / "interaction.mp4").write_bytes(b"old")
    args = ["--input", str(fixture_dir["sbu"]), "--output", str(out),
            "--resolution", "32x24", "--samples", "1", "--max-frames", "2",
            "--sheet", "2"]  # fmt: skip
    proc = run_script("render.py", *args, "--no-video")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert not (out / "interaction.mp4").exists()
    assert (
        "removed" in proc.stdout and "interaction.mp4 of an earlier run" in proc.stdout
    )
    assert (out / "contact_sheet.png").read_bytes()[:4] == b"\x89PNG"
    assert not (out / "frames" / "frame_0999.png").exists()
    proc = run_script("render.py", *args)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    expected = {"contact_sheet.png", "frames"}
    if "video: skipped" not in proc.stdout:
        assert (out / "interaction.mp4").read_bytes()[4:8] == b"ftyp"
        expected.add("interaction.mp4")
    assert "earlier run" not in proc.stdout
    # No temporary file left beside them.
    assert {p.name for p in out.iterdir()} == expected


@pytest.mark.parametrize("script", ["render.py", "export.py"])
def test_a_one_person_bvh_names_the_scripts_follower_option(
    tf, fixture_dir, tmp_path, script
):
    """The core's hint names the CLI's option for the follower's file; the scripts add
    theirs."""
    out = tmp_path / ("x.glb" if script == "export.py" else "render")
    proc = run_script(
        script, "--input", str(fixture_dir["bvh_leader"]), "--output", str(out)
    )
    _fails(proc, "in this script: --follower-input FILE")


def test_a_bvh_pair_error_gets_the_scripts_hint_only_where_it_helps(
    tf, fixture_dir, tmp_path
):
    """Two one-person files of other lengths: the core's message alone (it says what to
    do); a two-person file as one of the pair: how this script takes it."""
    import blender_fixtures as fixtures

    short = fixtures.write_bvh(tmp_path / "short.bvh", 1, frames=20)
    proc = run_script(
        "predict.py", "--input", str(fixture_dir["bvh_leader"]),
        "--follower-input", str(short), "--output", str(tmp_path / "a"), "--no-blend",
    )  # fmt: skip
    _fails(proc, "frames")
    assert "follower-input" not in proc.stderr, proc.stderr
    both = tmp_path / "both.bvh"
    both.write_text(
        _two_person_bvh(fixture_dir["bvh_leader"], fixture_dir["bvh_follower"])
    )
    proc = run_script(
        "predict.py", "--input", str(both), "--follower-input",
        str(fixture_dir["bvh_follower"]), "--output", str(tmp_path / "b"), "--no-blend",
    )  # fmt: skip
    _fails(proc, "without --follower-input")


def test_a_bvh_read_in_the_wrong_unit_names_the_scripts_flags(fixture_dir, tmp_path):
    """The module's height refusal names its keywords; a script's user gets its flags."""
    proc = run_script(
        "predict.py", "--input", str(fixture_dir["bvh_leader"]),
        "--follower-input", str(fixture_dir["bvh_follower"]), "--bvh-unit", "1",
        "--output", str(tmp_path / "a"), "--no-blend",
    )  # fmt: skip
    _fails(
        proc,
        "read as Y up in centimetres it is",
        "(here: --bvh-up y --bvh-unit 0.01 reads it so; --bvh-any-height turns the "
        "check off)",
    )
    assert "unit_to_metres" not in proc.stderr, proc.stderr


def _two_person_bvh(leader, follower) -> str:
    """One BVH file holding both one-person fixtures (the second's joints prefixed B:)."""
    parts = []
    for k, path in enumerate((leader, follower)):
        lines = path.read_text().splitlines()
        motion = lines.index("MOTION")
        hierarchy = lines[1:motion]
        if k:
            hierarchy = [
                ln.replace("ROOT ", "ROOT B:").replace("JOINT ", "JOINT B:")
                for ln in hierarchy
            ]
        parts.append((hierarchy, lines[motion + 1 : motion + 3], lines[motion + 3 :]))
    (h1, header, rows1), (h2, _, rows2) = parts
    rows = [f"{a} {b}" for a, b in zip(rows1, rows2, strict=True) if a.strip()]
    return "\n".join(["HIERARCHY", *h1, *h2, "MOTION", *header, *rows]) + "\n"


@pytest.mark.parametrize(
    "script", [["predict.py"], ["export.py", "--predict"], ["render.py", "--predict"]]
)
def test_a_corrupt_checkpoint_is_found_before_the_scene_is_loaded(tf, tmp_path, script):
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"\xff" * 64)
    out = tmp_path / ("x.glb" if script[0] == "export.py" else "out")
    args = [*script[1:], "--sample", "--action", "x", "--checkpoint", str(bad),
            "--output", str(out)]  # fmt: skip
    code = f"""
import sys
sys.path[:0] = [{str(ROOT / "scripts")!r}, {str(ROOT / "addon")!r}]
from topoformer_blender import headless
def loaded(args):
    raise SystemExit("the scene was loaded before the checkpoint was checked")
headless.load_scene = loaded
import {script[0].removesuffix(".py")} as script
sys.exit(script.main([{script[0]!r}, *{args!r}]))
"""
    proc = run_python(code)
    _fails(proc, "--checkpoint: checkpoint", "bad.safetensors")
    assert "scene was loaded" not in proc.stdout + proc.stderr


def test_a_class_the_checkpoint_lacks_needs_action(
    tf, checkpoint, fixture_dir, tmp_path
):
    """An ExPI take's own class (`a-frame`) is no label of the SBU checkpoint: the script
    names the option, as it does for a take with no class."""
    proc = run_script(
        "predict.py", "--input", str(fixture_dir["expi"]), "--for-checkpoint",
        "--checkpoint", checkpoint, "--output", str(tmp_path / "out"), "--no-blend",
    )  # fmt: skip
    labels = list(tf.Model(checkpoint).labels)
    _fails(
        proc, "class 'a-frame' is not one of the checkpoint's: pass --action", labels[0]
    )
    assert not (tmp_path / "out").exists()


def test_the_readers_notes_reach_the_scripts_stderr(checkpoint, fixture_dir, tmp_path):
    """An SBU take outside its dataset's annotations has a guessed leader: the scripts say
    so on stderr as the CLI does (the import operator's warning is not printed here)."""
    proc = run_script(
        "predict.py", "--input", str(fixture_dir["sbu"]), "--checkpoint", checkpoint,
        "--output", str(tmp_path / "out"), "--no-blend",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "note: " in proc.stderr, proc.stderr[-2000:]
    assert "the annotated actor" in proc.stderr, proc.stderr[-2000:]


def _empty_blend(tmp_path):
    """A saved .blend with no TopoFormer pair (the factory scene)."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    path = tmp_path / "empty.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.mark.parametrize(
    "script",
    [["render.py"], ["render.py", "--predict"], ["predict.py"], ["export.py"]],
)
def test_a_blend_without_a_pair_is_one_line(tmp_path, script):
    blend = _empty_blend(tmp_path)
    out = tmp_path / ("x.glb" if script[0] == "export.py" else "out")
    extra = ["--action", "05-shaking-hands"] if "--predict" in script else []
    proc = run_script(*script, "--blend", str(blend), *extra, "--output", str(out))
    _fails(proc, f"{blend} has no TopoFormer pair")
    assert not out.exists()


def test_a_blend_relative_output_is_next_to_the_blend(tf, checkpoint, tmp_path):
    pred = tmp_path / "pred"
    proc = run_script(
        "predict.py", "--sample", "--action", "05-shaking-hands",
        "--checkpoint", checkpoint, "--output", str(pred),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    blend = pred / "prediction.blend"
    proc = run_script("export.py", "--blend", str(blend), "--output", "//next.glb")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (pred / "next.glb").read_bytes()[:4] == b"glTF"
    # Without --blend there is no .blend to be next to.
    proc = run_script("export.py", "--sample", "--output", "//next.glb")
    _fails(proc, "is relative to the .blend file (//), which only --blend gives")
    # The .blend remembers the class it was predicted with: no --action needed again.
    proc = run_script(
        "predict.py", "--blend", str(blend), "--output", str(tmp_path / "again")
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    again = tf.read(str(tmp_path / "again" / "prediction.json"))
    assert again["action"] == "05-shaking-hands"


def test_exporting_beyond_the_predicted_frames_is_noted(tf, checkpoint, tmp_path):
    pred = tmp_path / "pred"
    proc = run_script(
        "predict.py", "--sample", "--action", "05-shaking-hands",
        "--checkpoint", checkpoint, "--frames", "5:20", "--output", str(pred),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    blend = pred / "prediction.blend"
    proc = run_script(
        "export.py", "--blend", str(blend), "--frames", "15:40",
        "--output", str(tmp_path / "a.glb"),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "beyond the predicted follower's frames 5–20" in proc.stderr, proc.stderr
    proc = run_script(
        "export.py", "--blend", str(blend), "--frames", "6:19",
        "--output", str(tmp_path / "b.glb"),
    )  # fmt: skip
    assert proc.returncode == 0 and "beyond" not in proc.stderr, proc.stderr


def test_only_a_glb_name_is_exported(tmp_path):
    proc = run_script("export.py", "--sample", "--output", str(tmp_path / "x.obj"))
    _fails(proc, "the file name must end in .glb (not .obj)")
    assert not (tmp_path / "x.obj").exists()


def test_a_take_converted_for_the_checkpoint_is_noted(tf, fixture_dir, tmp_path):
    proc = run_script(
        "predict.py", "--input", str(fixture_dir["expi"]), "--for-checkpoint",
        "--action", "05-shaking-hands", "--output", str(tmp_path / "out"), "--no-blend",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "converted for the checkpoint from expi at 25 fps" in proc.stderr
    assert "to kinect15 at 15 fps" in proc.stderr, proc.stderr


def test_rendered_frames_reach_the_end_of_the_range(tf, fixture_dir, tmp_path):
    out = tmp_path / "render"
    proc = run_script(
        "render.py", "--input", str(fixture_dir["sbu"]), "--output", str(out),
        "--resolution", "32x24", "--samples", "1", "--max-frames", "4",
        "--sheet", "4", "--no-video",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    frames = sorted(int(p.stem.split("_")[1]) for p in (out / "frames").glob("*.png"))
    last = len(tf.read(str(fixture_dir["sbu"]))["leader"])
    assert frames[0] == 1 and frames[-1] == last and len(frames) == 4, frames
