"""The panel's interaction class is kept by name, follows the imported take, and the status
line reports a failed prediction."""

import json
import os
import subprocess

import bpy
import pytest
from conftest import ROOT


def _cli():
    path = os.environ.get("TOPOFORMER_CLI") or str(ROOT / "target/release/topoformer")
    if not os.path.isfile(path):
        pytest.skip("no topoformer CLI binary (scripts/test.sh builds it)")
    return path


@pytest.fixture(scope="module")
def own_checkpoint(tmp_path_factory, tf):
    """A tiny checkpoint trained on takes of the user's own classes, 'greet' and 'wave'."""
    import blender_fixtures as fixtures

    root = tmp_path_factory.mktemp("own")
    takes = root / "takes"
    for k in range(3):
        for label in ("greet", "wave"):
            path = fixtures.write_interchange(
                takes / f"pair{k}" / f"{label}-{k}.json", frames=20 + k
            )
            data = json.loads(path.read_text())
            data["action"] = label
            path.write_text(json.dumps(data))
    out = root / "own.safetensors"
    proc = subprocess.run(
        [_cli(), "train", "--data", str(takes), "--protocol", "takes-ct"]
        + ["--output", str(out), "--d-model", "16", "--blocks", "1"]
        + ["--decoder-layers", "1", "--d-ff", "32", "--epochs", "1", "--quiet"],
        check=False,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return {"path": str(out), "take": takes / "pair0" / "wave-0.json"}


def _predict():
    return bpy.ops.topoformer.predict_reaction()


def test_switching_checkpoints_never_predicts_another_class(
    scene, tf, checkpoint, own_checkpoint
):
    props = scene.topoformer
    props.checkpoint = own_checkpoint["path"]
    assert bpy.ops.import_scene.topoformer_interaction(
        filepath=str(own_checkpoint["take"])
    ) == {"FINISHED"}
    props.action = "wave"
    assert _predict() == {"FINISHED"}
    # Back to the shipped model: 'wave' is not one of its classes. A dynamic enum kept by
    # number would now read the shipped model's second class and predict it silently.
    props.checkpoint = ""
    assert props.action == "wave"
    with pytest.raises(RuntimeError, match="'wave' is not in the checkpoint"):
        _predict()
    assert "'wave' is not in the checkpoint" in props.status
    props.action = "05-shaking-hands"
    props.checkpoint = own_checkpoint["path"]
    assert props.action == "05-shaking-hands"
    props.action = "greet"
    assert props.action_name == "greet"


def test_import_sets_the_class_to_the_takes_own(scene, tf, checkpoint, own_checkpoint):
    props = scene.topoformer
    props.checkpoint = own_checkpoint["path"]
    assert props.action == "greet"  # the checkpoint's first class: the UI default
    bpy.ops.import_scene.topoformer_interaction(filepath=str(own_checkpoint["take"]))
    assert props.action == "wave"
    assert _predict() == {"FINISHED"}
    assert "of 'wave'" in props.status
    # A take whose class the checkpoint does not know leaves the choice alone.
    props.checkpoint = ""
    props.action = "04-pushing"
    bpy.ops.import_scene.topoformer_interaction(filepath=str(own_checkpoint["take"]))
    assert props.action == "04-pushing"


def test_status_reports_a_failed_prediction(scene, tf, checkpoint, tmp_path):
    import blender_fixtures as fixtures

    bpy.ops.import_scene.topoformer_interaction(
        filepath=str(fixtures.write_interchange(tmp_path / "take.json"))
    )
    assert _predict() == {"FINISHED"}
    assert scene.topoformer.status.startswith("Predicted")
    with pytest.raises(RuntimeError):
        bpy.ops.topoformer.predict_reaction(
            checkpoint=str(tmp_path / "missing.safetensors")
        )
    assert scene.topoformer.status.startswith("Predict Reaction failed")


def test_the_class_is_resolved_against_the_checkpoint_used(
    scene, tf, checkpoint, own_checkpoint, tmp_path
):
    """With no class chosen, the operator's own checkpoint gives its first class — not the
    panel checkpoint's, and never the chooser's '(no checkpoint)' placeholder."""
    from topoformer_blender import properties

    props = scene.topoformer
    bpy.ops.import_scene.topoformer_interaction(filepath=str(own_checkpoint["take"]))
    props.action_name = ""
    props.checkpoint = str(tmp_path / "missing.safetensors")
    assert bpy.ops.topoformer.predict_reaction(checkpoint=checkpoint) == {"FINISHED"}
    first = next(iter(tf.Model(checkpoint).labels))
    assert f"of '{first}'" in props.status
    props.checkpoint = ""
    assert bpy.ops.topoformer.predict_reaction(checkpoint=own_checkpoint["path"]) == {
        "FINISHED"
    }
    assert "of 'greet'" in props.status
    # A kept class under a checkpoint that does not load says so.
    props.checkpoint = str(tmp_path / "missing.safetensors")
    props.action_name = "wave"
    names = [item[1] for item in properties._action_items(props, bpy.context)]
    assert names == ["wave (the checkpoint did not load)"]


def test_adjust_last_operation_suggests_the_checkpoints_labels(
    scene, tf, checkpoint, own_checkpoint
):
    """The redo panel's Interaction and Decoding are text fields (scripts pass any case)
    with the checkpoint's labels and the decodings as suggestions: the operator's own
    checkpoint first, else the panel's."""
    from types import SimpleNamespace

    from topoformer_blender import operators

    props = bpy.context.scene.topoformer
    props.checkpoint = checkpoint
    shipped = list(tf.Model(checkpoint).labels)
    op = SimpleNamespace(checkpoint="")
    assert operators._action_search(op, bpy.context, "") == shipped
    assert operators._action_search(op, bpy.context, "SHAK") == [
        label for label in shipped if "shak" in label
    ]
    op = SimpleNamespace(checkpoint=own_checkpoint["path"])
    assert operators._action_search(op, bpy.context, "") == ["greet", "wave"]
    op = SimpleNamespace(checkpoint="/nowhere.safetensors")
    assert operators._action_search(op, bpy.context, "") == []
    assert operators._decoding_search(op, bpy.context, "par") == ["parallel"]
    rna = bpy.ops.topoformer.predict_reaction.get_rna_type()
    assert rna.properties["action"].type == "STRING"
