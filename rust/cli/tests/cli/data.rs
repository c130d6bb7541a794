//! `convert`, `info`, `gli` and `metrics` on takes and checkpoints, the BVH readers, and
//! takes folders of your own: what `info`, `train` and `eval` make of them.

use std::path::PathBuf;
use std::process::Output;

use topoformer_core::datasets::interchange;
use topoformer_core::gli::cross_gli;
use topoformer_core::Interaction;

use crate::helpers::{
    fails_with, metrics_json, sample_file, scratch, shipped_model, stderr, takes_folder,
    topoformer, train_tiny, train_tiny_ok, whole_sequence_ame, with_config_edited, write_take,
};

// ---------------------------------------------------------------------------------------
// convert, gli and metrics on takes.

#[test]
fn convert_then_info_round_trip() {
    let dir = scratch("convert");
    let input = sample_file(&dir);
    let output = dir.join("converted.json");
    let out = topoformer(&[
        "convert",
        input.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let original = interchange::read(&input).unwrap();
    let converted = interchange::read(&output).unwrap();
    assert_eq!(original.leader, converted.leader);
    assert_eq!(original.follower, converted.follower);

    let info = topoformer(&["info", output.to_str().unwrap(), "--json"]);
    assert!(info.status.success(), "{}", stderr(&info));
    let summary: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(summary["layout"], "kinect15");
    assert_eq!(summary["frames"], original.frames());
}

/// `convert` counts in the singular too: "1 frame", not "1 frames" (review QA s25,
/// finding 10).
#[test]
fn convert_of_one_frame_says_1_frame() {
    use ndarray::s;

    let dir = scratch("convert-one-frame");
    let mut take = interchange::read(&sample_file(&dir)).unwrap();
    take.leader = take.leader.slice(s![..1, .., ..]).to_owned();
    take.follower = take.follower.slice(s![..1, .., ..]).to_owned();
    let one = dir.join("one.json");
    interchange::write(&one, &take).unwrap();
    let output = dir.join("converted.json");
    let out = topoformer(&[
        "convert",
        one.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("(1 frame, kinect15 at"), "{err}");
}

/// A label with a comma could never be named in `train --swap-roles a,b`: refused where
/// it is given, as an empty one and one with a control character are.
#[test]
fn a_class_label_with_a_comma_or_empty_is_refused() {
    let dir = scratch("labels");
    let sample = sample_file(&dir);
    let s = sample.to_str().unwrap();
    let out = dir.join("o.json");
    let o = out.to_str().unwrap();
    fails_with(
        &["convert", s, "--action", "a,b", "-o", o],
        &["--action \"a,b\"", "holds a comma"],
    );
    // A newline or tab would print the class over two lines or break a table.
    fails_with(
        &["convert", s, "--action", "push\nhard", "-o", o],
        &["--action \"push\\nhard\"", "holds the control character"],
    );
    fails_with(
        &["convert", s, "--action", "  ", "-o", o],
        &["must not be empty"],
    );
    assert!(!out.exists());
    fails_with(
        &[
            "train",
            "--data",
            s,
            "--output",
            dir.join("m.safetensors").to_str().unwrap(),
            "--swap-roles",
            "05,,07",
        ],
        &["--swap-roles 05,,07", "must not be empty"],
    );
}

#[test]
fn gli_json_matches_the_library() {
    let dir = scratch("gli");
    let input = sample_file(&dir);
    let out = topoformer(&[
        "gli",
        input.to_str().unwrap(),
        "--format",
        "json",
        "--pairs",
        "cross",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let interaction = interchange::read(&input).unwrap();
    let leader = interaction.leader.mapv(f64::from);
    let follower = interaction.follower.mapv(f64::from);
    let expected = cross_gli(interaction.layout(), leader.view(), follower.view()).unwrap();
    // Nested lists [T][6][6], as json.load and numpy.asarray read them.
    let frames = report["cross"].as_array().expect("nested lists");
    assert_eq!(frames.len(), expected.shape()[0]);
    for (t, frame) in frames.iter().enumerate() {
        let rows = frame.as_array().unwrap();
        assert_eq!(rows.len(), 6);
        for (i, row) in rows.iter().enumerate() {
            let row = row.as_array().unwrap();
            assert_eq!(row.len(), 6);
            for (j, got) in row.iter().enumerate() {
                assert!((got.as_f64().unwrap() - expected[[t, i, j]]).abs() < 1e-12);
            }
        }
    }
    assert!(report.get("leader_intra").is_none());

    let csv = topoformer(&["gli", input.to_str().unwrap(), "--pairs", "intra"]);
    let text = String::from_utf8_lossy(&csv.stdout).into_owned();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), interaction.frames() + 1);
    assert_eq!(lines[0].split(',').count(), 1 + 2 * 15);
}

#[test]
fn metrics_of_ground_truth_against_itself_are_zero_and_of_a_shift_are_not() {
    let dir = scratch("metrics");
    let input = sample_file(&dir);
    let mut shifted = interchange::read(&input).unwrap();
    shifted.follower.mapv_inplace(|v| v + 0.01);
    let shifted_path = dir.join("shifted.json");
    interchange::write(&shifted_path, &shifted).unwrap();

    let report = metrics_json(&shifted_path, &input);
    let ame = report["errors"]["ame_mean"].as_f64().unwrap();
    let jme = report["errors"]["jme_mean"].as_f64().unwrap();
    // A pure translation of every joint by (1, 1, 1) cm: rigid alignment removes it.
    assert!(ame < 1e-4, "AME {ame}");
    assert!((jme - 0.01 * 3f64.sqrt()).abs() < 1e-5, "JME {jme}");

    let table = topoformer(&[
        "metrics",
        "--prediction",
        input.to_str().unwrap(),
        "--ground-truth",
        input.to_str().unwrap(),
    ]);
    assert!(table.status.success());
    assert!(String::from_utf8_lossy(&table.stdout).contains("AME 0.0 mm"));
}

/// `metrics --horizons` gives the horizons asked for, in its JSON and its table, whose
/// columns are AME and JME each at and up to the horizon (JME up to was missing); a list
/// that is not positive, finite and increasing is refused, naming the option.
#[test]
fn metrics_takes_the_horizons_asked_for_and_tables_jme_up_to_them() {
    let dir = scratch("metrics-horizons");
    let input = sample_file(&dir);
    let mut shifted = interchange::read(&input).unwrap();
    shifted.follower.mapv_inplace(|v| v + 0.01);
    let shifted_path = dir.join("shifted.json");
    interchange::write(&shifted_path, &shifted).unwrap();
    let (p, g) = (shifted_path.to_str().unwrap(), input.to_str().unwrap());
    let args = |extra: &[&'static str]| {
        let mut a = vec!["metrics", "--prediction", p, "--ground-truth", g];
        a.extend_from_slice(extra);
        a
    };
    let out = topoformer(&args(&["--horizons", "0.2,0.5", "--json"]));
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let horizons = report["errors"]["horizons"].as_array().unwrap();
    let seconds: Vec<f64> = horizons
        .iter()
        .map(|h| h["horizon_s"].as_f64().unwrap())
        .collect();
    assert_eq!(seconds.len(), 2, "{report}");
    assert!((seconds[0] - 0.2).abs() < 1e-6 && (seconds[1] - 0.5).abs() < 1e-6);

    let out = topoformer(&args(&["--horizons", "0.2,0.5"]));
    assert!(out.status.success(), "{}", stderr(&out));
    let table = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        table.contains(
            "| horizon (s) | AME at (mm) | AME up to (mm) | JME at (mm) | JME up to (mm) |"
        ),
        "{table}"
    );
    // Every joint moved by (1, 1, 1) cm: JME 17.3 mm at every frame, AME 0.
    assert!(
        table.contains("| 0.2 | 0.0 | 0.0 | 17.3 | 17.3 |"),
        "{table}"
    );
    assert!(
        table.contains("| 0.5 | 0.0 | 0.0 | 17.3 | 17.3 |"),
        "{table}"
    );
    assert!(!table.contains("| 0.6 |"), "{table}");
    assert!(!stderr(&out).contains("note:"), "{}", stderr(&out));
    // A horizon past the clip has no row (the JSON's has `sequences` 0): a note names it
    // and the clip's length (review QA s25, finding 6), even when no row is left.
    let clip = interchange::read(&input).unwrap();
    let length = format!(
        "the clip is {} frames ({:.2} s at {} fps)",
        clip.frames(),
        clip.frames() as f32 / clip.fps,
        clip.fps
    );
    for (horizons, named) in [
        ("0.2,1000", "no row for horizon 1000.0 s"),
        ("1000,2000", "no row for horizons 1000.0, 2000.0 s"),
    ] {
        let out = topoformer(&args(&["--horizons", horizons]));
        assert!(out.status.success(), "{}", stderr(&out));
        let err = stderr(&out);
        assert!(
            err.contains(&format!("note: the table has {named}: {length}")),
            "{err}"
        );
        let table = String::from_utf8_lossy(&out.stdout).into_owned();
        assert_eq!(
            table.contains("| 0.2 |"),
            horizons.starts_with("0.2"),
            "{table}"
        );
        assert!(!table.contains("| 1000"), "{table}");
    }

    fails_with(
        &args(&["--horizons", "0.5,0.2"]),
        &["--horizons 0.5,0.2", "must increase"],
    );
    fails_with(
        &args(&["--horizons", "0.2,-1"]),
        &["--horizons 0.2,-1", "positive, finite"],
    );
    fails_with(
        &args(&["--horizons", "0.2,x"]),
        &["--horizons", "\"x\" is not a number"],
    );
    fails_with(
        &args(&["--horizons", "0.001"]),
        &["--horizons", "shorter than one frame"],
    );
}

#[test]
fn metrics_and_export_refuse_a_prediction_for_another_leader() {
    let dir = scratch("other-leader");
    let gt_path = sample_file(&dir);
    let gt = interchange::read(&gt_path).unwrap();
    let (p, g) = (dir.join("p.json"), gt_path.to_str().unwrap());
    let glb = dir.join("x.glb");
    let run_both = |pred: &Interaction| {
        interchange::write(&p, pred).unwrap();
        let ps = p.to_str().unwrap();
        let metrics = topoformer(&["metrics", "--prediction", ps, "--ground-truth", g]);
        let export = topoformer(&[
            "export-gltf",
            ps,
            "--ground-truth",
            g,
            "-o",
            glb.to_str().unwrap(),
        ]);
        (metrics, export)
    };
    // Roles swapped: the prediction's leader is the ground truth's follower.
    let swapped = Interaction::new(
        gt.layout,
        gt.fps,
        gt.action.clone(),
        "swapped",
        gt.follower.clone(),
        gt.leader.clone(),
    )
    .unwrap();
    for out in <[Output; 2]>::from(run_both(&swapped)) {
        assert!(!out.status.success());
        let err = stderr(&out);
        assert!(err.contains("roles swapped"), "{err}");
        assert!(
            err.contains(&p.display().to_string()) && err.contains(g),
            "{err}"
        );
    }
    // Another leader altogether (moved by 20 cm).
    let mut moved = gt.clone();
    moved.leader.mapv_inplace(|v| v + 0.2);
    for out in <[Output; 2]>::from(run_both(&moved)) {
        assert!(!out.status.success());
        let err = stderr(&out);
        assert!(err.contains("is not the leader of"), "{err}");
    }
    assert!(!glb.exists());
    // Rounding-sized differences of the leader (a rebake) are accepted.
    let mut rebaked = gt.clone();
    rebaked.leader.mapv_inplace(|v| v + 1e-4);
    for out in <[Output; 2]>::from(run_both(&rebaked)) {
        assert!(out.status.success(), "{}", stderr(&out));
    }
}

// ---------------------------------------------------------------------------------------
// One-person BVH files, and how each command pairs them.

/// `convert A --second B` with a file that is not BVH says what --second is for, not the
/// BVH reader's "no MOTION section".
#[test]
fn convert_second_names_the_bvh_pairing() {
    let dir = scratch("second");
    let sample = sample_file(&dir);
    let bvh = dir.join("b.bvh");
    std::fs::write(&bvh, "HIERARCHY\n").unwrap();
    let o = dir.join("o.json");
    let err = fails_with(
        &[
            "convert",
            sample.to_str().unwrap(),
            "--second",
            bvh.to_str().unwrap(),
            "-o",
            o.to_str().unwrap(),
        ],
        &[
            "--second pairs two one-person BVH files",
            "sample.json",
            "not BVH",
        ],
    );
    assert!(!err.contains("MOTION"), "{err}");
}

/// A one-person BVH where a pair is needed: the core's message is the same for every
/// command (no `--second`, which only `convert` has); `convert` adds `--second`, the
/// commands without it the `convert` command that pairs the files first.
#[test]
fn a_one_person_bvh_is_told_how_each_command_pairs_it() {
    let dir = scratch("one-person");
    let one = dir.join("leader.bvh");
    std::fs::write(
        &one,
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition \
         Zrotation Xrotation Yrotation\n  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\nMOTION\n\
         Frames: 2\nFrame Time: 0.0333333\n0 1 0 0 0 0\n0.1 1 0 0 0 0\n",
    )
    .unwrap();
    let b = one.to_str().unwrap();
    let (glb, json) = (dir.join("o.glb"), dir.join("o.json"));
    let convert_first = format!("topoformer convert {b} --second FOLLOWER.bvh -o pair.json");
    for args in [
        vec!["gli", b],
        vec!["export-gltf", b, "-o", glb.to_str().unwrap()],
        vec!["metrics", "--prediction", b, "--ground-truth", b],
    ] {
        let err = fails_with(&args, &["one person", &convert_first]);
        assert_eq!(err.matches("--second").count(), 1, "{err}");
    }
    let err = fails_with(
        &["convert", b, "-o", json.to_str().unwrap()],
        &[
            "one person",
            "give the follower's file too: --second FOLLOWER.bvh",
        ],
    );
    assert!(!err.contains("topoformer convert"), "{err}");
}

// ---------------------------------------------------------------------------------------
// info on a checkpoint.

#[cfg(feature = "model")]
#[test]
fn info_describes_a_checkpoint_and_refuses_a_truncated_one() {
    let shipped =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/topoformer-sbu.safetensors");
    let out = topoformer(&["info", shipped.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    for expected in [
        "TopoFormer checkpoint",
        "kinect15 (15 joints)",
        "05-shaking-hands",
        "AME",
    ] {
        assert!(text.contains(expected), "{expected:?} in {text}");
    }
    // The shipped model is stored in f16, which nothing else in the metadata says.
    assert!(
        text.contains("  weights       f16 (widened to f32 when loaded)"),
        "{text}"
    );
    let out = topoformer(&["info", shipped.to_str().unwrap(), "--json"]);
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(meta["precision"], "f16");
    assert_eq!(meta["layout"], "kinect15");
    assert_eq!(meta["labels"].as_array().map(Vec::len), Some(7));
    // A download cut short: a one-line error naming the file, no panic.
    let dir = scratch("truncated");
    let cut = dir.join("cut.safetensors");
    let bytes = std::fs::read(&shipped).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = topoformer(&["info", cut.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.starts_with("error: ")
            && err.contains("cut.safetensors")
            && err.trim_end().lines().count() == 1,
        "{err}"
    );
}

/// A checkpoint whose stored config is out of range (review QA s25, finding 2: forged, the
/// metadata checksum dropped as older files lack it) aborted `info` and `predict` in a
/// memory allocation; both refuse it, naming the file and the field. So does `train` asked
/// for such a width, which used to abort after loading the data.
#[cfg(feature = "model")]
#[test]
fn a_checkpoint_with_an_out_of_range_config_is_refused_not_an_abort() {
    let dir = scratch("absurd-config");
    let bytes = std::fs::read(shipped_model()).unwrap();
    let take = sample_file(&dir);
    type Edit = fn(&mut serde_json::Value);
    let cases: [(&str, Edit, &str); 3] = [
        ("d_model", |c| c["d_model"] = (1u64 << 31).into(), "d_model"),
        (
            "blocks",
            |c| c["encoder"]["blocks"] = 1_000_000_000_000u64.into(),
            "encoder.blocks",
        ),
        (
            "max_frames",
            |c| c["max_frames"] = (1u64 << 62).into(),
            "max_frames",
        ),
    ];
    for (name, edit, field) in cases {
        let forged = dir.join(format!("{name}.safetensors"));
        std::fs::write(&forged, with_config_edited(&bytes, edit)).unwrap();
        let f = forged.to_str().unwrap();
        let expected = [f, "stored model config is invalid", field];
        fails_with(&["info", f], &expected);
        let output = dir.join(format!("{name}.json"));
        fails_with(
            &[
                "predict",
                "--checkpoint",
                f,
                "--input",
                take.to_str().unwrap(),
                "-o",
                output.to_str().unwrap(),
            ],
            &expected,
        );
        assert!(!output.exists());
    }
    let takes = takes_folder(&dir);
    let wide = dir.join("wide.safetensors");
    let out = topoformer(&[
        "train",
        "--data",
        takes.to_str().unwrap(),
        "--output",
        wide.to_str().unwrap(),
        "--d-model",
        "1000000000",
        "--epochs",
        "1",
        "--quiet",
    ]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("--d-model") && err.contains("4096"), "{err}");
}

/// `train --d-model 15` named `encoder.heads 4`, which no train option sets (review QA s25
/// train, finding 8): the message says that the paper's 4 heads are kept and what
/// `--d-model` must be.
#[cfg(feature = "model")]
#[test]
fn a_width_the_heads_do_not_divide_says_what_d_model_must_be() {
    let dir = scratch("d-model-heads");
    let takes = takes_folder(&dir);
    let output = dir.join("m.safetensors");
    let err = fails_with(
        &[
            "train",
            "--data",
            takes.to_str().unwrap(),
            "--output",
            output.to_str().unwrap(),
            "--d-model",
            "18",
        ],
        &[
            "invalid model configuration",
            "train keeps the paper's 4 attention heads (no option sets them), so --d-model \
             must be a multiple of 4",
        ],
    );
    assert_eq!(err.matches("multiple of").count(), 2, "{err}");
    assert!(!output.exists());
}

/// `info` on a checkpoint shows the data folder it was trained on and the per-epoch
/// validation figures of its last epoch, besides the rest of its metadata.
#[cfg(feature = "model")]
#[test]
fn info_shows_the_data_folder_and_the_last_validation() {
    let dir = scratch("info-validation");
    let takes = takes_folder(&dir);
    let checkpoint = dir.join("m.safetensors");
    let _ = std::fs::remove_dir_all(dir.join("m.state"));
    train_tiny_ok(
        takes.to_str().unwrap(),
        &checkpoint,
        &["--epochs", "2", "--val-fraction", "0.3"],
    );
    let out = topoformer(&["info", checkpoint.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let root = std::fs::canonicalize(&takes).unwrap();
    let meta = topoformer_model::checkpoint::read_meta(&checkpoint).unwrap();
    let held_out = meta.data["validation_sequences"].as_array().unwrap().len();
    let ame = meta.training["last_epoch"]["val_ame_parallel"]
        .as_f64()
        .unwrap();
    for expected in [
        format!(
            "data          takes in {}, protocol takes-ct",
            root.display()
        ),
        format!(
            "validation    {held_out} held-out sequences; epoch 2: AME parallel {:.1} / \
             autoregressive",
            ame * 1e3
        ),
        // train's default precision.
        "weights       f32\n".to_string(),
        "2 epochs, ".to_string(),
    ] {
        assert!(text.contains(&expected), "{expected:?} in {text}");
    }
}

// ---------------------------------------------------------------------------------------
// Takes folders of your own: what info, train and eval make of them.

/// Your own data: takes converted with `convert --action` into a folder, then `train` and
/// `eval` on it with the cross-trial protocol; the checkpoint's classes are the folder's.
#[cfg(feature = "model")]
#[test]
fn train_and_eval_on_a_folder_of_your_own_takes() {
    let dir = scratch("takes");
    let takes = dir.join("takes");
    let _ = std::fs::remove_dir_all(&takes);
    let sample = sample_file(&dir);
    for group in ["pairA", "pairB"] {
        for (class, n) in [("greet", 1), ("greet", 2), ("shove", 1), ("shove", 2)] {
            // The group's folder does not exist yet: convert creates it.
            let out_path = takes.join(format!("{group}/{class}-{n}.json"));
            let out = topoformer(&[
                "convert",
                sample.to_str().unwrap(),
                "--action",
                class,
                "-o",
                out_path.to_str().unwrap(),
            ]);
            assert!(out.status.success(), "convert: {}", stderr(&out));
        }
    }
    let out = topoformer(&["info", takes.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "info: {}", stderr(&out));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["dataset"], "takes");
    assert_eq!(summary["actions"]["shove"], 4);

    let checkpoint = dir.join("mine.safetensors");
    let takes_arg = takes.to_str().unwrap();
    let out = train_tiny(
        takes_arg,
        &checkpoint,
        &["--max-steps", "2", "--val-fraction", "0"],
    );
    assert!(out.status.success(), "train: {}", stderr(&out));
    let out = topoformer(&["info", checkpoint.to_str().unwrap(), "--json"]);
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(meta["labels"], serde_json::json!(["greet", "shove"]));
    // No --protocol: the folder's own, the cross-trial rule (it has no split.csv).
    assert_eq!(meta["data"]["protocol"], "takes_cross_trial");

    let eval = |extra: &[&str]| {
        let checkpoint = checkpoint.to_str().unwrap();
        let mut args = vec!["eval", "--data", takes_arg, "--protocol", "takes-ct"];
        args.extend_from_slice(&["-c", checkpoint]);
        args.extend_from_slice(extra);
        topoformer(&args)
    };
    let json = dir.join("eval.json");
    let markdown = dir.join("eval.md");
    let out = eval(&[
        "--json",
        json.to_str().unwrap(),
        "--markdown",
        markdown.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "eval: {}", stderr(&out));
    // 4 takes per class → 3 train, 1 test (the later trial, pairB's 2 after pairA's).
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(
        report["test_sequences"],
        serde_json::json!(["pairB/greet-2", "pairB/shove-2"])
    );
    let table = std::fs::read_to_string(&markdown).unwrap();
    assert!(
        table.contains("takes folder, cross-trial (7:3) — 2 test sequences"),
        "{table}"
    );
    // --follower-body: every method also scored on the test followers' own bodies.
    let out = eval(&["--follower-body", "--json", json.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "eval --follower-body: {}",
        stderr(&out)
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let ame = |name: &str| whole_sequence_ame(&report, name);
    for method in [
        "mine (parallel)",
        "mine (autoregressive)",
        "baseline: class mean pose",
    ] {
        let (own, given) = (
            ame(method),
            ame(&format!("{method} — follower's body given")),
        );
        assert!(given != own, "{method}: {own} both ways");
    }

    // Converting at another frame rate, into the same folder, is refused by name.
    let fast = takes.join("pairA/fast.json");
    let out = topoformer(&[
        "convert",
        sample.to_str().unwrap(),
        "--action",
        "greet",
        "--fps",
        "30",
        "-o",
        fast.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "convert --fps: {}", stderr(&out));
    let out = eval(&[]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("pairA/fast.json is at 30 fps")
            && stderr(&out).contains("topoformer convert FILE --fps 15 -o FILE"),
        "{}",
        stderr(&out)
    );
}

/// M4: one take trains (with a note) but evaluates nothing, which is an error; a protocol
/// with no training sequence is refused by `train`. M5: 15.0001 fps is 15 fps. L5: `info`
/// lists every bad take and fails.
#[cfg(feature = "model")]
#[test]
fn a_folder_with_nothing_to_test_or_train_is_refused_clearly() {
    let dir = scratch("nothing-to-test");
    let takes = dir.join("one");
    let _ = std::fs::remove_dir_all(&takes);
    write_take(&takes, "pairA/greet-001", "greet", 15.0);
    let t = takes.to_str().unwrap();
    let checkpoint = dir.join("one.safetensors");
    let out = train_tiny(t, &checkpoint, &["--max-steps", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("class 'greet' has 1 take: takes-ct trains on it"),
        "{}",
        stderr(&out)
    );
    let c = checkpoint.to_str().unwrap();
    fails_with(
        &["eval", "--data", t, "-c", c],
        &["no test sequence in", "under takes-ct", "greet ×1"],
    );
    // `info` says both before: the class of one take, and that eval has nothing to score.
    let out = topoformer(&["info", t]);
    assert!(out.status.success(), "{}", stderr(&out));
    for note in [
        "note: class 'greet' has 1 take",
        "note: no test sequence under takes-ct, the default protocol: `eval` will have \
         nothing to score",
    ] {
        assert!(stderr(&out).contains(note), "{}", stderr(&out));
    }

    // A rate within 0.1 % is the folder's; a bad take is listed with the others summarised.
    write_take(&takes, "pairB/greet-001", "greet", 15.0001);
    let out = topoformer(&["info", t]);
    assert!(out.status.success(), "{}", stderr(&out));
    write_take(&takes, "pairB/greet-002", "greet", 25.0);
    std::fs::write(takes.join("pairB/broken.json"), "{").unwrap();
    let out = topoformer(&["info", t]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        text.contains("sequences: 2")
            && text.contains("bad takes: 2")
            && text.contains("broken.json")
            && text.contains("greet-002.json: is at 25 fps"),
        "{text}"
    );
    assert!(
        stderr(&out).contains("2 take(s) cannot be used"),
        "{}",
        stderr(&out)
    );

    // SBU fold 1 of a folder holding only fold 1's pairs: nothing to train on.
    let sbu = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/sbu-kinect");
    if sbu.join("s01s02").is_dir() {
        let fold = dir.join("fold1");
        let _ = std::fs::remove_dir_all(&fold);
        std::fs::create_dir_all(&fold).unwrap();
        std::os::unix::fs::symlink(sbu.join("s01s02"), fold.join("s01s02")).unwrap();
        fails_with(
            &[
                "train",
                "--data",
                fold.to_str().unwrap(),
                "--protocol",
                "sbu-fold1",
                "--output",
                dir.join("f.safetensors").to_str().unwrap(),
                "--quiet",
            ],
            &["no training sequence in", "under sbu-fold1"],
        );
    }
}

/// Takes a split.csv does not list are left out on purpose or by mistake: `info`, `train`
/// and `eval` note how many and which (not an error). `info` gives the default protocol's
/// notes for takes-split too: a class it tests but never trains.
#[cfg(feature = "model")]
#[test]
fn takes_a_split_csv_does_not_list_are_noted() {
    let dir = scratch("unlisted-takes");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    std::fs::write(
        takes.join("split.csv"),
        "take,split\npairA/greet-1,train\npairA/greet-2,train\npairB/greet-1,train\n\
         pairB/greet-2,test\npairA/shove-1,test\npairB/shove-1,test\n",
    )
    .unwrap();
    let unlisted = "split.csv does not list 2 of the 8 takes (pairA/shove-2, pairB/shove-2)";
    let out = topoformer(&["info", t]);
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(err.contains(unlisted), "{err}");
    assert!(
        err.contains("class 'shove' has no training take under takes-split (2 test takes)"),
        "{err}"
    );
    let out = topoformer(&["info", t, "--json"]);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary["notes"].to_string().contains(unlisted), "{summary}");
    let out = train_tiny(
        t,
        &dir.join("m.safetensors"),
        &["--max-steps", "1", "--val-fraction", "0"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains(unlisted), "{}", stderr(&out));
    let out = topoformer(&["eval", "--data", t]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains(unlisted), "{}", stderr(&out));
    // Every take listed: no note.
    let mut csv = std::fs::read_to_string(takes.join("split.csv")).unwrap();
    csv.push_str("pairA/shove-2,train\npairB/shove-2,train\n");
    std::fs::write(takes.join("split.csv"), csv).unwrap();
    let out = topoformer(&["info", t]);
    assert!(!stderr(&out).contains("does not list"), "{}", stderr(&out));
}

/// `info` exits non-zero when the folder's default protocol cannot split it (train and
/// eval would refuse it), naming the line; with --json the error does not point "above".
#[test]
fn info_fails_when_the_default_protocol_cannot_split_the_folder() {
    let dir = scratch("info-split-fails");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let mut csv = String::from("take,split\n");
    for take in ["greet-1", "greet-2", "shove-1", "shove-2"] {
        csv.push_str(&format!("pairA/{take},train\npairB/{take},test\n"));
    }
    std::fs::write(takes.join("split.csv"), &csv).unwrap();
    let out = topoformer(&["info", t]);
    assert!(out.status.success(), "{}", stderr(&out));
    csv.push_str("s09s09/ghost,test\n");
    std::fs::write(takes.join("split.csv"), &csv).unwrap();
    fails_with(
        &["info", t],
        &[
            "default protocol takes-split cannot split it",
            "split.csv:10: no take 's09s09/ghost'",
        ],
    );
    let err = fails_with(&["info", t, "--json"], &["split.csv:10"]);
    assert!(!err.contains("listed above"), "{err}");
    let out = topoformer(&["info", t, "--json"]);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary["protocols"][0]["error"].is_string(), "{summary}");
    // A bad take, with --json: the list is in the JSON, not above.
    std::fs::remove_file(takes.join("split.csv")).unwrap();
    std::fs::write(takes.join("pairA/broken.json"), "{").unwrap();
    let err = fails_with(&["info", t, "--json"], &["listed in bad_takes of the JSON"]);
    assert!(!err.contains("listed above"), "{err}");
}

/// A protocol of another dataset says what the folder is and which protocols fit it.
#[cfg(feature = "model")]
#[test]
fn the_wrong_protocol_names_the_folder_and_its_protocols() {
    let dir = scratch("wrong-protocol");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    fails_with(
        &["eval", "--data", t, "--protocol", "sbu-fold1"],
        &["holds no sbu sequences: it is a takes folder, whose protocols are takes-ct"],
    );
}

/// A `predict` output written into a takes folder is read as a take like any other; its
/// source marks it, and `train` notes that the folder holds a model's follower.
#[cfg(feature = "model")]
#[test]
fn a_prediction_in_a_takes_folder_is_noted() {
    let dir = scratch("prediction-in-takes");
    let takes = takes_folder(&dir);
    let predicted = takes.join("pairB/greet-3.json");
    let out = topoformer(&[
        "predict",
        "--checkpoint",
        shipped_model().to_str().unwrap(),
        "--input",
        takes.join("pairA/greet-1.json").to_str().unwrap(),
        "--action",
        "05-shaking-hands",
        "-o",
        predicted.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let mut take = interchange::read(&predicted).unwrap();
    assert!(
        topoformer_core::interaction::is_predicted_source(&take.source),
        "{}",
        take.source
    );
    take.action = "greet".into();
    interchange::write(&predicted, &take).unwrap();
    let checkpoint = dir.join("m.safetensors");
    let _ = std::fs::remove_dir_all(dir.join("m.state"));
    let out = train_tiny(takes.to_str().unwrap(), &checkpoint, &["--epochs", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains(
            "note: takes with a follower predicted by TopoFormer, not captured (their source \
             says so): 1 test (pairB/greet-3);"
        ),
        "{err}"
    );
    // `info`, what a user runs on a folder before a long run, says it too (the folder as a
    // whole: no split yet), on stderr and in the JSON's notes.
    let out = topoformer(&["info", takes.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let wanted = "takes with a follower predicted by TopoFormer, not captured (their source \
                  says so): 1 (pairB/greet-3);";
    let notes = summary["notes"].as_array().unwrap();
    assert!(
        notes
            .iter()
            .any(|n| n.as_str().unwrap().starts_with(wanted)),
        "{summary}"
    );
    assert!(stderr(&out).contains(wanted), "{}", stderr(&out));
}

// ---------------------------------------------------------------------------------------
// QA findings of the second round: dataset folders in `info`, and `metrics` on what it
// cannot compare as such.

/// An SBU `skeleton_pos.txt` line of frame `frame`: 1 + 2 × 15 × 3 normalised coordinates.
fn sbu_line(frame: usize) -> String {
    let mut fields = vec![frame.to_string()];
    for person in 0..2 {
        for j in 0..15 {
            let (p, j) = (person as f64, j as f64);
            fields.push(format!(
                "{}",
                0.2 + 0.5 * p + 0.01 * j + 0.01 * p * frame as f64
            ));
            fields.push(format!("{}", 0.3 + 0.05 * j));
            fields.push(format!("{}", 1.5 + 0.02 * j));
        }
    }
    fields.join(",")
}

/// QA F8: `info` on a dataset folder (here SBU) lists every unreadable sequence, one line
/// each naming the file and the place, still prints the JSON, and exits 1, as for a takes
/// folder (docs/cli.md, "JSON outputs"); it used to stop at the first bad file.
#[test]
fn info_on_a_dataset_folder_lists_every_bad_sequence_and_prints_the_json() {
    let dir = scratch("info-dataset-bad");
    let sbu = dir.join("sbu");
    let _ = std::fs::remove_dir_all(&sbu);
    let write = |id: &str, text: String| {
        let path = sbu.join(id).join("skeleton_pos.txt");
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, text).unwrap();
        path
    };
    let good: String = (1..=3).map(|t| sbu_line(t) + "\n").collect();
    write("s01s02/05/001", good.clone());
    write("s03s04/05/001", good);
    let short = write("s01s02/05/002", format!("{}\n1,2,3\n", sbu_line(1)));
    let bad_number = write(
        "s03s04/08/002",
        format!(
            "{}\n{}\n",
            sbu_line(1),
            sbu_line(2).replacen(",0.", ",x", 1)
        ),
    );
    let s = sbu.to_str().unwrap();
    let out = topoformer(&["info", s, "--json"]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("no JSON ({e}): {}", stderr(&out)));
    assert_eq!(summary["sequences"], 2);
    let bad: Vec<&str> = summary["bad_takes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b.as_str().unwrap())
        .collect();
    assert_eq!(bad.len(), 2, "{bad:?}");
    assert!(
        bad[0].starts_with(&format!("{}: line 2: expected 91", short.display())),
        "{bad:?}"
    );
    assert!(
        bad[1].starts_with(&format!("{}: line 2, field 2", bad_number.display())),
        "{bad:?}"
    );
    let err = stderr(&out);
    assert!(
        err.contains("2 take(s) cannot be used (listed in bad_takes of the JSON)"),
        "{err}"
    );
    // The summary lists them too, one line each.
    let out = topoformer(&["info", s]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("bad takes: 2, left out of the figures above"),
        "{text}"
    );
    assert!(text.contains(&short.display().to_string()), "{text}");
}

/// QA F6: `metrics` on a 1-frame take reports AME and JME; AIF, which counts GLI jumps
/// between frames, is not defined: `null` in the JSON, "n/a" with the reason in the table.
#[test]
fn metrics_of_one_frame_report_ame_and_jme_and_no_aif() {
    use topoformer_core::LayoutId;

    let dir = scratch("metrics-one-frame");
    let gt = crate::helpers::walk_take(
        &dir.join("gt.json"),
        LayoutId::Kinect15,
        15.0,
        "greet",
        1,
        7,
    );
    let mut shifted = interchange::read(&gt).unwrap();
    shifted.follower.mapv_inplace(|v| v + 0.01);
    let pred = dir.join("pred.json");
    interchange::write(&pred, &shifted).unwrap();
    let (p, g) = (pred.to_str().unwrap(), gt.to_str().unwrap());
    let out = topoformer(&["metrics", "--prediction", p, "--ground-truth", g, "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["frames"], 1);
    assert!(report["aif"].is_null(), "{report}");
    let jme = report["errors"]["jme_mean"].as_f64().unwrap();
    assert!((jme - 0.01 * 3f64.sqrt()).abs() < 1e-5, "JME {jme}");
    assert!(report["errors"]["ame_mean"].as_f64().is_some(), "{report}");
    let out = topoformer(&["metrics", "--prediction", p, "--ground-truth", g]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.contains("JME 17.3 mm") && table.contains("AIF n/a (1 frame"),
        "{table}"
    );
}

/// QA F5: `metrics` on a prediction made for an ExPI take (retargeted to Kinect-15 for the
/// shipped model) against the ExPI take says how to compare them, as `eval` does: convert
/// the ground truth to the prediction's layout first.
#[test]
fn metrics_of_another_layout_says_how_to_convert_the_ground_truth() {
    use topoformer_core::LayoutId;

    let dir = scratch("metrics-layout-hint");
    let gt = crate::helpers::walk_take(&dir.join("gt.json"), LayoutId::Expi, 15.0, "greet", 20, 5);
    let g = gt.to_str().unwrap();
    let pred = dir.join("pred.json");
    let p = pred.to_str().unwrap();
    let out = topoformer(&["convert", g, "--layout", "kinect15", "-o", p]);
    assert!(out.status.success(), "{}", stderr(&out));
    for args in [
        vec!["metrics", "--prediction", p, "--ground-truth", g],
        vec![
            "export-gltf",
            p,
            "--ground-truth",
            g,
            "-o",
            "/nowhere/x.glb",
        ],
    ] {
        fails_with(
            &args,
            &[
                "uses layout kinect15 but",
                "uses expi",
                &format!("topoformer convert {g} --layout kinect15 -o gt-kinect15.json`"),
            ],
        );
    }
    // The hint works.
    let converted = dir.join("gt-kinect15.json");
    let c = converted.to_str().unwrap();
    let out = topoformer(&["convert", g, "--layout", "kinect15", "-o", c]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = topoformer(&["metrics", "--prediction", p, "--ground-truth", c]);
    assert!(out.status.success(), "{}", stderr(&out));
}

/// QA F7: `convert` and `gli` read a file the name misleads (an SBU take saved as `.tsv`,
/// ExPI's extension) with `--input-format`, as `predict` and the exporters do; with
/// `--second` (two BVH files) it is a contradiction clap refuses.
#[test]
fn convert_and_gli_take_an_input_format() {
    let dir = scratch("input-format");
    let take = dir.join("take.tsv");
    let text: String = (1..=3).map(|t| sbu_line(t) + "\n").collect();
    std::fs::write(&take, text).unwrap();
    let (t, o) = (take.to_str().unwrap(), dir.join("take.json"));
    let o = o.to_str().unwrap();
    fails_with(&["convert", t, "-o", o], &["take.tsv"]);
    let out = topoformer(&["convert", t, "--input-format", "sbu", "-o", o]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(
        interchange::read(std::path::Path::new(o)).unwrap().frames(),
        3
    );
    let out = topoformer(&["gli", t, "--input-format", "sbu", "--pairs", "cross"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 4);
    let out = topoformer(&[
        "convert",
        t,
        "--input-format",
        "sbu",
        "--second",
        t,
        "-o",
        o,
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("cannot be used with"),
        "{}",
        stderr(&out)
    );
}

/// `info`, `metrics` and `export-gltf --ground-truth` read a file the name misleads with a
/// format option, as `convert` and `gli` do (the detection error asks for one); a format
/// for a folder or a checkpoint, which it would not change, is refused.
#[test]
fn info_metrics_and_export_take_each_files_format() {
    let dir = scratch("formats-of-files");
    let take = dir.join("take.tsv");
    let text: String = (1..=3).map(|t| sbu_line(t) + "\n").collect();
    std::fs::write(&take, text).unwrap();
    let t = take.to_str().unwrap();
    fails_with(
        &["info", t],
        &["take.tsv", "SBU Kinect row", "format `sbu`"],
    );
    let out = topoformer(&["info", t, "--input-format", "sbu", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["frames"], 3, "{summary}");
    assert_eq!(summary["format"], "sbu", "{summary}");
    let d = dir.to_str().unwrap();
    fails_with(&["info", d, "--input-format", "sbu"], &["is a folder"]);
    fails_with(
        &["info", "model.safetensors", "--input-format", "sbu"],
        &["model.safetensors", "checkpoint"],
    );

    fails_with(
        &["metrics", "--prediction", t, "--ground-truth", t],
        &["take.tsv"],
    );
    let metrics = |extra: &[&str]| {
        let mut args = vec!["metrics", "--prediction", t, "--ground-truth", t, "--json"];
        args.extend(extra);
        topoformer(&args)
    };
    // Only one of the two named: the other is still detected, and refused.
    let out = metrics(&["--prediction-format", "sbu"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("take.tsv"), "{}", stderr(&out));
    let out = metrics(&["--prediction-format", "sbu", "--ground-truth-format", "sbu"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["frames"], 3, "{report}");
    assert_eq!(report["errors"]["jme_mean"], 0.0, "{report}");

    let converted = dir.join("take.json");
    let c = converted.to_str().unwrap();
    let out = topoformer(&["convert", t, "--input-format", "sbu", "-o", c]);
    assert!(out.status.success(), "{}", stderr(&out));
    let glb = dir.join("take.glb");
    let g = glb.to_str().unwrap();
    fails_with(
        &["export-gltf", c, "-o", g, "--ground-truth", t],
        &["take.tsv"],
    );
    assert!(!glb.exists());
    let out = topoformer(&[
        "export-gltf",
        c,
        "-o",
        g,
        "--ground-truth",
        t,
        "--ground-truth-format",
        "sbu",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(glb.exists());
    // A ground truth's format without a ground truth: clap's contradiction, exit 2.
    let out = topoformer(&["export-gltf", c, "-o", g, "--ground-truth-format", "sbu"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
}

/// `info --write-split` pins a takes folder's split: written as the folder's `split.csv`,
/// `takes-split` gives the parts `takes-ct` gave, and a take added later moves none.
#[test]
fn a_folder_split_is_pinned_with_write_split() {
    let dir = scratch("pin-split");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let parts = |protocol: &str| {
        let out = topoformer(&["info", t, "--json"]);
        assert!(out.status.success(), "{}", stderr(&out));
        let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let row = summary["protocols"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["protocol"] == protocol)
            .cloned()
            .unwrap_or_else(|| panic!("no {protocol} in {summary}"));
        (
            row["train"].as_u64().unwrap(),
            row["test"].as_u64().unwrap(),
        )
    };
    let before = parts("takes_cross_trial");
    let split = takes.join("split.csv");
    let s = split.to_str().unwrap();
    let out = topoformer(&["info", t, "--write-split", s]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("takes-ct's split"),
        "{}",
        stderr(&out)
    );
    let text = std::fs::read_to_string(&split).unwrap();
    assert!(text.starts_with("take,split\n"), "{text}");
    assert_eq!(parts("takes_split"), before);
    // A new take (a group of its own): takes-ct would split anew, the pinned split does not.
    let mut take = interchange::read(&takes.join("pairA/greet-1.json")).unwrap();
    take.action = "greet".into();
    interchange::write(&takes.join("pairC/greet-1.json"), &take).unwrap();
    assert_eq!(parts("takes_split"), before);
    // Onto the folder's own split.csv (its input), or for what is not a takes folder: refused.
    fails_with(
        &["info", t, "--write-split", s],
        &["same file as the folder's own split.csv"],
    );
    let sample = sample_file(&dir);
    fails_with(
        &["info", sample.to_str().unwrap(), "--write-split", "x.csv"],
        &["is not a folder of your own takes"],
    );
    let out = topoformer(&["info", t, "--write-split", "y.csv", "--json"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
}
