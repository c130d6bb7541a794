//! `predict`: the checkpoint it uses, the follower's body and floor, the input's frame rate,
//! and takes of another layout retargeted for the model.

use std::path::{Path, PathBuf};
use std::process::Command;

use topoformer_core::datasets::{interchange, synthetic};

use crate::helpers::{sample_file, scratch, stderr, topoformer, walk_take};

#[cfg(feature = "model")]
#[test]
fn predict_uses_the_shipped_model_unless_given_one() {
    let dir = scratch("default-checkpoint");
    let sample = sample_file(&dir);
    let out = dir.join("pred.json");
    let run = |env: Option<&std::ffi::OsStr>| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_topoformer"));
        cmd.args(["predict", "--input", sample.to_str().unwrap(), "-o"])
            .arg(&out)
            .env_remove("TOPOFORMER_CHECKPOINT");
        if let Some(path) = env {
            cmd.env("TOPOFORMER_CHECKPOINT", path);
        }
        cmd.output().unwrap()
    };
    // Unset, and set empty (how a script clears it): the shipped model.
    for env in [None, Some(std::ffi::OsStr::new(""))] {
        let done = run(env);
        assert!(done.status.success(), "{env:?}: {}", stderr(&done));
        let take = interchange::read(&out).unwrap();
        assert!(
            take.source
                .contains("with the default checkpoint topoformer-sbu.safetensors (")
                && !take.source.contains(env!("CARGO_MANIFEST_DIR")),
            "{}",
            take.source
        );
    }
    // $TOPOFORMER_CHECKPOINT names another; one that is not a file is refused, by name.
    let missing = dir.join("nowhere.safetensors");
    let refused = run(Some(missing.as_os_str()));
    assert!(!refused.status.success());
    assert!(
        stderr(&refused).contains("TOPOFORMER_CHECKPOINT is set to '")
            && stderr(&refused).contains("nowhere.safetensors'"),
        "{}",
        stderr(&refused)
    );
}

/// `predict --follower-body`: the reaction on the given follower's bone lengths, the
/// leader untouched; a body file that cannot be read is named.
#[cfg(feature = "model")]
#[test]
fn predict_puts_the_reaction_on_the_followers_body() {
    use topoformer_core::body::bone_lengths;
    use topoformer_core::skeleton::KINECT15;

    let shipped =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/topoformer-sbu.safetensors");
    let dir = scratch("follower-body");
    let sample = sample_file(&dir);
    let predict = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "predict",
            "--checkpoint",
            shipped.to_str().unwrap(),
            "--input",
            sample.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        topoformer(&args)
    };
    let (plain, on_body) = (dir.join("plain.json"), dir.join("body.json"));
    let out = predict(&plain, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = predict(&on_body, &["--follower-body", sample.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));

    let input = interchange::read(&sample).unwrap();
    let plain = interchange::read(&plain).unwrap();
    let on_body = interchange::read(&on_body).unwrap();
    let wanted = bone_lengths(&KINECT15, input.follower.view()).unwrap();
    let model_body = bone_lengths(&KINECT15, plain.follower.view()).unwrap();
    let got = bone_lengths(&KINECT15, on_body.follower.view()).unwrap();
    for (b, (g, w)) in got.iter().zip(&wanted).enumerate() {
        assert!((g - w).abs() < 1e-4, "bone {b}: {g} against {w}");
    }
    let largest_change = model_body
        .iter()
        .zip(&wanted)
        .map(|(m, w)| (m - w).abs())
        .fold(0.0f32, f32::max);
    assert!(
        largest_change > 0.01,
        "the model's body is the sample's already"
    );
    assert_eq!(on_body.leader, input.leader);
    assert!(
        on_body.source.contains("on the follower's body of"),
        "{}",
        on_body.source
    );

    let out = predict(
        &dir.join("x.json"),
        &["--follower-body", "no-such-take.json"],
    );
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("no-such-take.json"),
        "{}",
        stderr(&out)
    );

    // A body file its name misleads (read as ExPI by its extension) is named; with its
    // format it gives the same body.
    let misnamed = dir.join("body.tsv");
    std::fs::copy(&sample, &misnamed).unwrap();
    let m = misnamed.to_str().unwrap();
    let out = predict(&dir.join("x.json"), &["--follower-body", m]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("body.tsv"), "{}", stderr(&out));
    let named = dir.join("named.json");
    let with_format = [
        "--follower-body",
        m,
        "--follower-body-format",
        "interchange",
    ];
    let out = predict(&named, &with_format);
    assert!(out.status.success(), "{}", stderr(&out));
    let named = interchange::read(&named).unwrap();
    let got = bone_lengths(&KINECT15, named.follower.view()).unwrap();
    for (b, (g, w)) in got.iter().zip(&wanted).enumerate() {
        assert!((g - w).abs() < 1e-4, "bone {b}: {g} against {w}");
    }
}

/// `predict` stands the follower on the leader's floor (after `--follower-body`, which
/// moves the feet); `--keep-model-height` gives the network's own height, the same motion
/// one vertical shift away.
#[cfg(feature = "model")]
#[test]
fn predict_stands_the_follower_on_the_leaders_floor() {
    use topoformer_core::floor::floor_height;

    let shipped =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/topoformer-sbu.safetensors");
    let dir = scratch("floor");
    // The demo's leader (and so its follower's body) on a floor 1 m up.
    let mut take = synthetic::handshake().unwrap();
    for person in [&mut take.leader, &mut take.follower] {
        person
            .slice_mut(ndarray::s![.., .., 2])
            .mapv_inplace(|z| z + 1.0);
    }
    let sample = dir.join("raised.json");
    interchange::write(&sample, &take).unwrap();
    let predict = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = vec![
            "predict",
            "--checkpoint",
            shipped.to_str().unwrap(),
            "--input",
            sample.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let res = topoformer(&args);
        assert!(res.status.success(), "{}", stderr(&res));
        interchange::read(&out).unwrap()
    };
    let leaders = floor_height(take.leader.view()).unwrap();
    let on_floor = predict("floor.json", &[]);
    let own = predict("own.json", &["--keep-model-height"]);
    let body = predict("body.json", &["--follower-body", sample.to_str().unwrap()]);
    for (what, it) in [("default", &on_floor), ("--follower-body", &body)] {
        let leaders = floor_height(it.leader.view()).unwrap();
        let floor = floor_height(it.follower.view()).unwrap();
        assert!(
            (floor - leaders).abs() < 1e-3,
            "{what}: the follower's floor {floor} m, the leader's {leaders} m"
        );
        assert!(it.source.contains("on the leader's floor"), "{}", it.source);
    }
    let own_floor = floor_height(own.follower.view()).unwrap();
    assert!(
        (own_floor - leaders).abs() > 0.3,
        "the network alone followed the raised leader ({own_floor} m)"
    );
    assert!(
        own.source.contains("network's own height"),
        "{}",
        own.source
    );
    let shift = on_floor.follower[[0, 0, 2]] - own.follower[[0, 0, 2]];
    for ((idx, a), b) in on_floor.follower.indexed_iter().zip(own.follower.iter()) {
        let d = a - b - if idx.2 == 2 { shift } else { 0.0 };
        assert!(d.abs() < 1e-4, "{idx:?}: {a} against {b}");
    }
}

/// `predict` on a 30 fps leader writes the leader as given and one follower pose per leader
/// frame at 30 fps (the library's `predict_at_rate`, as the Python module and the add-on),
/// not both people resampled to the model's 15 fps.
#[cfg(feature = "model")]
#[test]
fn predict_writes_at_the_inputs_frame_rate() {
    let shipped =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/topoformer-sbu.safetensors");
    let dir = scratch("predict-rate");
    let input = walk_take(
        &dir.join("walk30.json"),
        topoformer_core::LayoutId::Kinect15,
        30.0,
        "05-shaking-hands",
        61,
        7,
    );
    let output = dir.join("out.json");
    let out = topoformer(&[
        "predict",
        "--checkpoint",
        shipped.to_str().unwrap(),
        "--input",
        input.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    // A note, as every other such line: scripts filtering stderr on `note:` see it.
    assert!(
        stderr(&out).contains("note: predicting at the model's 15 fps"),
        "{}",
        stderr(&out)
    );
    let given = interchange::read(&input).unwrap();
    let written = interchange::read(&output).unwrap();
    assert_eq!(written.fps, 30.0);
    assert_eq!(written.frames(), given.frames());
    assert_eq!(written.leader, given.leader);
    assert!(written.follower.iter().all(|v| v.is_finite()));
}

/// An ExPI take with the shipped Kinect-15 model: `convert --layout kinect15` retargets it,
/// `predict` does so by itself (with a note); a map that does not exist is an error.
#[cfg(feature = "model")]
#[test]
fn an_expi_take_is_retargeted_for_the_kinect_model() {
    use topoformer_core::LayoutId;

    let dir = scratch("retarget");
    let expi = walk_take(
        &dir.join("expi.json"),
        LayoutId::Expi,
        25.0,
        "05-shaking-hands",
        50,
        3,
    );

    let kinect = dir.join("kinect.json");
    let out = topoformer(&[
        "convert",
        expi.to_str().unwrap(),
        "--layout",
        "kinect15",
        "--fps",
        "15",
        "-o",
        kinect.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "convert: {}", stderr(&out));
    let converted = interchange::read(&kinect).unwrap();
    assert_eq!(converted.layout, LayoutId::Kinect15);
    assert_eq!(converted.frames(), 30);
    assert!(converted
        .source
        .contains("retargeted from expi to kinect15"));

    let shipped =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/topoformer-sbu.safetensors");
    let predicted = dir.join("predicted.json");
    let out = topoformer(&[
        "predict",
        "--checkpoint",
        shipped.to_str().unwrap(),
        "--input",
        expi.to_str().unwrap(),
        "-o",
        predicted.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "predict: {}", stderr(&out));
    assert!(
        stderr(&out).contains("note: retargeting")
            && stderr(&out).contains("from expi to the model's kinect15"),
        "{}",
        stderr(&out)
    );
    let predicted = interchange::read(&predicted).unwrap();
    assert_eq!(predicted.layout, LayoutId::Kinect15);
    // The leader retargeted but at its own 25 fps (predict writes at the input's rate): the
    // conversion to kinect15 without --fps.
    let retargeted = dir.join("retargeted.json");
    let out = topoformer(&[
        "convert",
        expi.to_str().unwrap(),
        "--layout",
        "kinect15",
        "-o",
        retargeted.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "convert: {}", stderr(&out));
    let retargeted = interchange::read(&retargeted).unwrap();
    assert_eq!((predicted.fps, predicted.frames()), (25.0, 50));
    assert_eq!(predicted.leader, retargeted.leader);
    assert!(predicted.follower.iter().all(|v| v.is_finite()));

    let back = dir.join("back.json");
    let out = topoformer(&[
        "convert",
        kinect.to_str().unwrap(),
        "--layout",
        "expi",
        "-o",
        back.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("cannot retarget kinect15 to expi"),
        "{}",
        stderr(&out)
    );
    assert!(!back.exists());

    // The take's own class from another dataset is no label of the checkpoint: the error
    // names the option (the walk above used an SBU label).
    let a_frame = walk_take(
        &dir.join("a-frame.json"),
        LayoutId::Expi,
        25.0,
        "a-frame",
        20,
        3,
    );
    let refused = dir.join("refused.json");
    let out = topoformer(&[
        "predict",
        "--checkpoint",
        shipped.to_str().unwrap(),
        "--input",
        a_frame.to_str().unwrap(),
        "-o",
        refused.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("class \"a-frame\" is not one of the checkpoint's; pass --action"),
        "{}",
        stderr(&out)
    );
    assert!(!refused.exists());
}

/// A bad input is named once (it was `reading F: F: line …`), and a one-frame prediction is
/// "1 frame", not "1 frames".
#[cfg(feature = "model")]
#[test]
fn predict_names_a_bad_file_once_and_counts_in_the_singular() {
    use ndarray::s;

    let dir = scratch("predict-once");
    let bad = dir.join("skeleton_pos.txt");
    std::fs::write(&bad, "1,0.5,0.5\n").unwrap();
    let b = bad.to_str().unwrap();
    let out = dir.join("o.json");
    let o = out.to_str().unwrap();
    let err = crate::helpers::fails_with(&["predict", "--input", b, "-o", o], &[b]);
    assert_eq!(err.matches(b).count(), 1, "{err}");
    let mut take = interchange::read(&sample_file(&dir)).unwrap();
    take.leader = take.leader.slice(s![..1, .., ..]).to_owned();
    take.follower = take.follower.slice(s![..1, .., ..]).to_owned();
    let one = dir.join("one.json");
    interchange::write(&one, &take).unwrap();
    let done = crate::helpers::topoformer(&["predict", "--input", one.to_str().unwrap(), "-o", o]);
    assert!(done.status.success(), "{}", stderr(&done));
    assert!(stderr(&done).contains("(1 frame)"), "{}", stderr(&done));
}

/// QA F7: the input format is chosen with `--input-format`, as in `export-gltf` and
/// `export-bvh`; `--format`, its old name, still works but is no longer in the help.
#[cfg(feature = "model")]
#[test]
fn predict_takes_the_input_format_as_input_format() {
    let dir = scratch("predict-input-format");
    let sample = sample_file(&dir);
    let s = sample.to_str().unwrap();
    let out = dir.join("pred.json");
    let o = out.to_str().unwrap();
    for option in ["--input-format", "--format"] {
        let _ = std::fs::remove_file(&out);
        let done = topoformer(&["predict", "--input", s, option, "interchange", "-o", o]);
        assert!(done.status.success(), "{option}: {}", stderr(&done));
        assert!(out.is_file(), "{option}");
    }
    let help = topoformer(&["predict", "--help"]);
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(help.contains("--input-format <"), "{help}");
    assert!(!help.contains("--format"), "{help}");
    crate::helpers::refused_value(
        &["predict", "--input", s, "--input-format", "xyz", "-o", o],
        "xyz",
        &["sbu", "interchange"],
    );
}

/// QA s25 finding 8: `--action " 03-kicking "` is the label with its spaces trimmed, as
/// `convert --action` and the takes folders read one (it was refused as an unknown action);
/// a blank one is refused by name.
#[cfg(feature = "model")]
#[test]
fn predict_trims_the_action_label() {
    let dir = scratch("predict-action-trim");
    let sample = sample_file(&dir);
    let s = sample.to_str().unwrap();
    let shipped = crate::helpers::shipped_model();
    let (trimmed, plain) = (dir.join("trimmed.json"), dir.join("plain.json"));
    for (action, out) in [(" 03-kicking ", &trimmed), ("03-kicking", &plain)] {
        let done = topoformer(&[
            "predict",
            "--checkpoint",
            shipped.to_str().unwrap(),
            "--input",
            s,
            "--action",
            action,
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(done.status.success(), "{action:?}: {}", stderr(&done));
    }
    let (trimmed, plain) = (
        interchange::read(&trimmed).unwrap(),
        interchange::read(&plain).unwrap(),
    );
    assert_eq!(trimmed.action, "03-kicking");
    assert_eq!(trimmed.follower, plain.follower);
    crate::helpers::fails_with(
        &["predict", "--input", s, "--action", "  ", "-o", "x.json"],
        &["--action \"  \"", "must not be empty"],
    );
}

/// QA s25 train #4: a take in millimetres was predicted (and converted) without a word; the
/// commands that read it now note the unit that fits, and a take in metres gets no note.
#[cfg(feature = "model")]
#[test]
fn a_take_in_millimetres_gets_a_note_from_the_commands_that_read_it() {
    let dir = scratch("predict-millimetres");
    let sample = sample_file(&dir);
    let mut mm = interchange::read(&sample).unwrap();
    mm.leader.mapv_inplace(|v| v * 1000.0);
    mm.follower.mapv_inplace(|v| v * 1000.0);
    let mm_path = dir.join("mm.json");
    interchange::write(&mm_path, &mm).unwrap();
    let note = "in millimetres the leader would be 1.54 m tall: multiply the coordinates by 0.001";
    for (path, noted) in [(&mm_path, true), (&sample, false)] {
        let p = path.to_str().unwrap();
        let out = dir.join("out.json");
        let o = out.to_str().unwrap();
        for args in [
            vec!["predict", "--input", p, "-o", o],
            vec!["convert", p, "-o", o],
            vec!["info", p],
        ] {
            let done = topoformer(&args);
            assert!(done.status.success(), "{args:?}: {}", stderr(&done));
            assert_eq!(
                stderr(&done).contains(note),
                noted,
                "{args:?}: {}",
                stderr(&done)
            );
        }
    }
}
