//! End-to-end tests of the `topoformer` binary's core commands.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use topoformer_core::datasets::{interchange, synthetic};
use topoformer_core::gli::cross_gli;
use topoformer_core::Interaction;

fn topoformer(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_topoformer"))
        .args(args)
        .output()
        .expect("the topoformer binary runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("topoformer-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn sample_file(dir: &Path) -> PathBuf {
    let path = dir.join("sample.json");
    interchange::write(&path, &synthetic::handshake().unwrap()).unwrap();
    path
}

/// A take of two random walks of `frames` frames in `layout` (seeded), written to `path`.
fn walk_take(
    path: &Path,
    layout: topoformer_core::LayoutId,
    fps: f32,
    action: &str,
    frames: usize,
    seed: u64,
) -> PathBuf {
    let (a, b) =
        topoformer_core::gli::synthetic::random_walk_pair(layout.layout(), frames, seed, 0.5);
    let take = topoformer_core::Interaction::new(
        layout,
        fps,
        action,
        "random walks",
        a.mapv(|v| v as f32),
        b.mapv(|v| v as f32),
    )
    .unwrap();
    interchange::write(path, &take).unwrap();
    path.to_path_buf()
}

/// `train` on `data` with the default recipe cut to a tiny network, quietly.
fn train_tiny(data: &str, checkpoint: &Path, extra: &[&str]) -> Output {
    let checkpoint = checkpoint.to_str().unwrap();
    let mut args = vec![
        "train",
        "--data",
        data,
        "--output",
        checkpoint,
        "--d-model",
        "32",
        "--blocks",
        "1",
        "--decoder-layers",
        "1",
        "--d-ff",
        "64",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    topoformer(&args)
}

/// The whole-sequence AME (metres) of the row `name` of an `eval --json` report.
fn whole_sequence_ame(report: &serde_json::Value, name: &str) -> f64 {
    report["results"]
        .as_array()
        .expect("a results list")
        .iter()
        .find(|r| r["name"] == name)
        .unwrap_or_else(|| panic!("no row {name:?} in {report}"))["report"]["ame_mean"]
        .as_f64()
        .expect("a number")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn every_command_has_help() {
    let out = topoformer(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    for command in [
        "info",
        "convert",
        "gli",
        "metrics",
        "export-gltf",
        "export-bvh",
    ] {
        assert!(text.contains(command), "top-level help lists {command}");
        let sub = topoformer(&[command, "--help"]);
        assert!(sub.status.success(), "{command} --help: {}", stderr(&sub));
        assert!(String::from_utf8_lossy(&sub.stdout).contains("Usage"));
    }
}

#[test]
fn bad_input_is_one_line_error_and_nonzero_exit() {
    let dir = scratch("bad");
    let bad = dir.join("skeleton_pos.txt");
    std::fs::write(&bad, "1,0.5,0.5\n").unwrap();
    for args in [
        vec!["info", "/definitely/not/here.tsv"],
        vec!["info", bad.to_str().unwrap()],
        vec!["gli", bad.to_str().unwrap()],
        vec![
            "convert",
            bad.to_str().unwrap(),
            "-o",
            "/tmp/never-written.json",
        ],
    ] {
        let out = topoformer(&args);
        assert!(!out.status.success(), "{args:?} must fail");
        let err = stderr(&out);
        assert_eq!(
            err.trim_end().lines().count(),
            1,
            "{args:?}: one line, got {err:?}"
        );
        assert!(err.starts_with("error: "), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let err = stderr(&topoformer(&["info", bad.to_str().unwrap()]));
    assert!(
        err.contains("skeleton_pos.txt") && err.contains("line 1"),
        "{err}"
    );
}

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

    let out = topoformer(&[
        "metrics",
        "--prediction",
        shifted_path.to_str().unwrap(),
        "--ground-truth",
        input.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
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

#[path = "../../core/tests/common/mod.rs"]
mod common;

/// `train` with its defaults (the shipped recipe: aligned loss, class prior) on the real SBU
/// data, cut to a tiny network and three steps, then `eval` of the result beside the
/// baselines. Skips where the data is absent.
#[test]
fn train_with_the_default_recipe_then_eval_on_sbu() {
    let Some(sbu) = common::sbu_root() else {
        return;
    };
    let dir = scratch("train-eval");
    let checkpoint = dir.join("tiny.safetensors");
    let sbu = sbu.to_str().unwrap();
    let out = train_tiny(sbu, &checkpoint, &["--epochs", "1", "--max-steps", "3"]);
    assert!(out.status.success(), "train failed: {}", stderr(&out));
    let json = dir.join("eval.json");
    let out = topoformer(&[
        "eval",
        "--data",
        sbu,
        "-c",
        &format!("tiny={}", checkpoint.display()),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "eval failed: {}", stderr(&out));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let names: Vec<&str> = report["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    for expected in [
        "tiny (parallel)",
        "tiny (autoregressive)",
        "baseline: mean training pose",
        "baseline: class mean pose",
        "baseline: class median pose",
        "baseline: mirrored leader",
    ] {
        assert!(
            names.contains(&expected),
            "{expected} missing from {names:?}"
        );
    }
    // Three steps from the class prior: close to the class mean pose, far below the plain
    // mean pose (whole-sequence AME, metres).
    let ame = |name: &str| whole_sequence_ame(&report, name);
    let (tiny, class_mean, mean) = (
        ame("tiny (parallel)"),
        ame("baseline: class mean pose"),
        ame("baseline: mean training pose"),
    );
    assert!(
        (tiny - class_mean).abs() < 0.01 && tiny < mean - 0.01,
        "tiny {tiny}, class mean {class_mean}, mean pose {mean}"
    );
}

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
    let out = topoformer(&["info", shipped.to_str().unwrap(), "--json"]);
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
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

// ---------------------------------------------------------------------------------------
// Review findings: refusals before any work, clear messages, no panics, inputs kept.

#[cfg(feature = "model")]
#[test]
fn predict_uses_the_shipped_model_unless_given_one() {
    let dir = scratch("default-checkpoint");
    let sample = sample_file(&dir);
    let out = dir.join("pred.json");
    let run = |env: Option<&Path>| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_topoformer"));
        cmd.args(["predict", "--input", sample.to_str().unwrap(), "-o"])
            .arg(&out)
            .env_remove("TOPOFORMER_CHECKPOINT");
        if let Some(path) = env {
            cmd.env("TOPOFORMER_CHECKPOINT", path);
        }
        cmd.output().unwrap()
    };
    let done = run(None);
    assert!(done.status.success(), "{}", stderr(&done));
    let take = interchange::read(&out).unwrap();
    assert!(
        take.source.contains("topoformer-sbu.safetensors"),
        "{}",
        take.source
    );
    // $TOPOFORMER_CHECKPOINT names another; one that is not a file is refused, by name.
    let missing = dir.join("nowhere.safetensors");
    let refused = run(Some(&missing));
    assert!(!refused.status.success());
    assert!(
        stderr(&refused).contains("TOPOFORMER_CHECKPOINT is set to")
            && stderr(&refused).contains("nowhere.safetensors"),
        "{}",
        stderr(&refused)
    );
}

fn shipped_model() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/topoformer-sbu.safetensors")
}

/// A fresh takes folder: pairA and pairB, two takes each of greet and shove.
fn takes_folder(dir: &Path) -> PathBuf {
    let takes = dir.join("takes");
    let _ = std::fs::remove_dir_all(&takes);
    let mut take = synthetic::handshake().unwrap();
    for group in ["pairA", "pairB"] {
        for (class, n) in [("greet", 1), ("greet", 2), ("shove", 1), ("shove", 2)] {
            take.action = class.to_string();
            interchange::write(&takes.join(format!("{group}/{class}-{n}.json")), &take).unwrap();
        }
    }
    takes
}

/// `args` fails with one line on stderr containing every one of `expected`, and no panic.
fn fails_with(args: &[&str], expected: &[&str]) -> String {
    let out = topoformer(args);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    for e in expected {
        assert!(err.contains(e), "{args:?}: {e:?} missing from {err}");
    }
    err
}

#[test]
fn a_closed_stdout_is_not_a_panic() {
    use std::process::Stdio;
    use topoformer_core::LayoutId;

    let dir = scratch("broken-pipe");
    let sample = sample_file(&dir);
    // Long enough that `metrics --json` (per-frame flags) overflows any pipe buffer, so the
    // write fails however the reader's exit and the writes interleave.
    let long_path = walk_take(
        &dir.join("long.json"),
        LayoutId::Kinect15,
        15.0,
        "x",
        3000,
        7,
    );
    let (sample, long_path) = (sample.to_str().unwrap(), long_path.to_str().unwrap());
    for args in [
        vec!["info", sample],
        vec!["info", sample, "--json"],
        vec![
            "metrics",
            "--prediction",
            long_path,
            "--ground-truth",
            long_path,
            "--json",
        ],
        vec!["metrics", "--prediction", sample, "--ground-truth", sample],
        // serde_json's writer wraps the broken pipe in its own error.
        vec!["gli", long_path, "--format", "json"],
        vec!["gli", long_path],
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_topoformer"))
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // The reader goes away at once, as `| true` does.
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let err = stderr(&out);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_eq!(out.status.code(), Some(0), "{args:?}: {err}");
    }
}

#[cfg(feature = "model")]
#[test]
fn an_output_that_is_an_input_is_refused_and_the_input_kept() {
    let dir = scratch("same-file");
    let sample = sample_file(&dir);
    let original = std::fs::read(&sample).unwrap();
    let s = sample.to_str().unwrap();
    // `./` in the middle: the same file under another spelling.
    let same = format!("{}/./sample.json", dir.display());
    fails_with(&["gli", s, "-o", &same], &["same file as the input"]);
    fails_with(&["export-gltf", s, "-o", s], &["same file as the input"]);
    fails_with(
        &["export-bvh", s, "--follower", &same],
        &["same file as the input"],
    );
    fails_with(
        &["export-gltf", s, "--ground-truth", s, "-o", s],
        &["same file"],
    );
    let checkpoint = dir.join("victim.safetensors");
    std::fs::copy(shipped_model(), &checkpoint).unwrap();
    let c = checkpoint.to_str().unwrap();
    fails_with(
        &["predict", "--checkpoint", c, "--input", s, "-o", c],
        &["same file as the --checkpoint"],
    );
    fails_with(
        &["predict", "--checkpoint", c, "--input", s, "-o", s],
        &["same file as the --input"],
    );
    let body = dir.join("body.json");
    std::fs::copy(&sample, &body).unwrap();
    let b = body.to_str().unwrap();
    fails_with(
        &[
            "predict",
            "--checkpoint",
            c,
            "--input",
            s,
            "--follower-body",
            b,
            "-o",
            b,
        ],
        &["same file as the --follower-body"],
    );
    let data = "/definitely/not/a/dataset";
    fails_with(
        &["eval", "--data", data, "-c", c, "--markdown", c],
        &["--markdown", "same file as the checkpoint"],
    );
    fails_with(
        &["eval", "--data", data, "-c", c, "--export", c],
        &["--export", "same file as the checkpoint"],
    );
    let report = dir.join("report").to_str().unwrap().to_string();
    fails_with(
        &[
            "eval",
            "--data",
            data,
            "--markdown",
            &report,
            "--json",
            &report,
        ],
        &["--markdown and --json both name"],
    );
    assert_eq!(std::fs::read(&sample).unwrap(), original);
    assert_eq!(
        std::fs::read(&checkpoint).unwrap(),
        std::fs::read(shipped_model()).unwrap()
    );
    // A take rewritten in place (to set its class) is still fine: its content is the take's.
    let out = topoformer(&["convert", s, "--action", "greet", "-o", s]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(interchange::read(&sample).unwrap().action, "greet");
}

/// `train` checks its output and numbers before loading anything (the data folder here
/// does not exist, so any later check would report that instead).
#[cfg(feature = "model")]
#[test]
fn train_refuses_bad_outputs_and_numbers_before_loading_data() {
    let dir = scratch("train-args");
    let missing = "/definitely/not/a/dataset";
    let folder = dir.join("existing");
    std::fs::create_dir_all(&folder).unwrap();
    let ok = dir.join("m.safetensors");
    let ok = ok.to_str().unwrap();
    let folder = folder.display().to_string();
    let new_folder = format!("{}/new/", dir.display());
    let json = dir.join("m.json").display().to_string();
    // Each bad output path alone, then each bad option with a good output path.
    let outputs: [(&str, &str); 3] = [
        (&folder, "is a folder; give a file name"),
        (&new_folder, "names a folder"),
        (&json, "ending in .safetensors"),
    ];
    for (output, expected) in outputs {
        fails_with(
            &["train", "--data", missing, "--output", output],
            &[expected],
        );
    }
    let options: [(&str, &str, &str); 17] = [
        ("--lr", "nan", "--lr must be a positive"),
        ("--lr", "-1", "--lr must be a positive"),
        ("--loss-weight", "-5", "--loss-weight"),
        ("--val-fraction", "1.5", "--val-fraction"),
        ("--parallel-prob", "7", "--parallel-prob"),
        ("--blocks", "0", "--blocks must be at least 1"),
        ("--decoder-layers", "0", "--decoder-layers"),
        ("--d-model", "0", "--d-model"),
        ("--d-ff", "0", "--d-ff"),
        ("--batch-size", "0", "--batch-size"),
        ("--window", "1", "--window"),
        ("--dropout", "-0.1", "--dropout"),
        ("--dropout", "1", "--dropout"),
        ("--loss", "foo", "unknown loss"),
        ("--class-prior-start", "foo", "mean, median"),
        ("--decoding", "foo", "parallel or autoregressive"),
        ("--backend", "foo", "this build has"),
    ];
    for (option, value, expected) in options {
        fails_with(
            &["train", "--data", missing, "--output", ok, option, value],
            &[expected],
        );
    }
    assert!(!dir.join("m.safetensors").exists());
    assert!(!dir.join("new").exists());
}

/// The model beside its takes: the resume state and log do not become takes, so `info`,
/// `eval` and another `train` on the folder still work; `--resume` without a state says so;
/// a diverging run stops without a checkpoint.
#[cfg(feature = "model")]
#[test]
fn training_into_the_takes_folder_keeps_the_folder_usable() {
    let dir = scratch("train-in-takes");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let checkpoint = takes.join("model.safetensors");
    let out = train_tiny(t, &checkpoint, &["--max-steps", "1", "--resume"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("no saved state") && stderr(&out).contains("fresh run"),
        "{}",
        stderr(&out)
    );
    assert!(takes.join("model.state/state.json").is_file());
    let out = topoformer(&["info", t, "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["actions"]["greet"], 4);
    let c = checkpoint.to_str().unwrap();
    let out = topoformer(&["eval", "--data", t, "-c", c]);
    assert!(out.status.success(), "{}", stderr(&out));
    // The progress line shows numbers, not Rust's Option.
    let err = stderr(&out);
    assert!(err.contains("AIF ") && !err.contains("Some("), "{err}");

    // A resume with another width names the option.
    let out = topoformer(&[
        "train",
        "--data",
        t,
        "--output",
        c,
        "--resume",
        "--d-model",
        "16",
        "--blocks",
        "1",
        "--decoder-layers",
        "1",
        "--d-ff",
        "64",
        "--quiet",
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("--d-model: 32 → 16"),
        "{}",
        stderr(&out)
    );

    // A learning rate that blows the weights up: an error, and no checkpoint.
    let diverged = dir.join("diverged.safetensors");
    let out = train_tiny(t, &diverged, &["--max-steps", "1", "--lr", "1e30"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("diverged"), "{}", stderr(&out));
    assert!(!diverged.exists());
}

/// `--swap-roles` trains on a leader/follower-exchanged copy of the named classes' training
/// takes only (validation takes stay as they are), `--mirror` mirrors those copies too, the
/// checkpoint records both, and a class the data does not have is refused by name.
#[cfg(feature = "model")]
#[test]
fn swapping_roles_adds_exchanged_copies_of_the_named_classes_only() {
    let dir = scratch("swap-roles");
    let takes = takes_folder(&dir);
    // One step of a run into `name`, with every take a training take.
    let train_one_step = |name: &str, augmentation: &[&str]| {
        let checkpoint = dir.join(name);
        let mut extra = vec!["--max-steps", "1", "--val-fraction", "0"];
        extra.extend_from_slice(augmentation);
        let out = train_tiny(takes.to_str().unwrap(), &checkpoint, &extra);
        (checkpoint, out)
    };
    let trained_on = |checkpoint: &Path| -> Vec<String> {
        let state = checkpoint.with_extension("state").join("state.json");
        let state: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(state).unwrap()).unwrap();
        let mut ids: Vec<String> =
            serde_json::from_value(state["trained_on"]["train_ids"].clone()).unwrap();
        ids.sort();
        ids
    };

    let (swapped, out) = train_one_step("swapped.safetensors", &["--swap-roles", "greet"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("--swap-roles greet: 3 role-swapped copies"),
        "{}",
        stderr(&out)
    );
    // The cross-trial rule trains on 3 of each class's 4 takes (pairB's trial 2 is tested).
    let originals = [
        "pairA/greet-1",
        "pairA/greet-2",
        "pairA/shove-1",
        "pairA/shove-2",
        "pairB/greet-1",
        "pairB/shove-1",
    ];
    let mut expected: Vec<String> = originals.iter().map(|s| s.to_string()).collect();
    for greet in ["pairA/greet-1", "pairA/greet-2", "pairB/greet-1"] {
        expected.push(format!("{greet} (roles swapped)"));
    }
    expected.sort();
    assert_eq!(trained_on(&swapped), expected);
    let out = topoformer(&["info", swapped.to_str().unwrap(), "--json"]);
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        meta["data"]["role_swapped_classes"],
        serde_json::json!(["greet"])
    );
    let out = topoformer(&["info", swapped.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("9 training sequences, role-swapped copies of greet"),
        "{text}"
    );
    // The sequences `eval` counts as trained on are the takes, not the copies.
    let mut recorded: Vec<String> =
        serde_json::from_value(meta["data"]["train_ids"].clone()).unwrap();
    recorded.sort();
    assert_eq!(recorded, originals);

    let (both, out) = train_one_step(
        "both.safetensors",
        &["--swap-roles", "greet,shove", "--mirror"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let ids = trained_on(&both);
    assert_eq!(
        ids.len(),
        24,
        "6 takes, 6 swapped, all 12 mirrored: {ids:?}"
    );
    assert!(
        ids.contains(&"pairB/shove-1 (roles swapped) (mirrored)".to_string()),
        "{ids:?}"
    );

    let (refused, out) = train_one_step("refused.safetensors", &["--swap-roles", "greet,hug"]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("--swap-roles") && err.contains("\"hug\""),
        "{err}"
    );
    assert!(!err.contains("panicked") && !refused.exists(), "{err}");
}

/// `--val-by groups` holds out whole groups (a takes folder's first folders): every
/// validation take is of a held-out group, no training take is, the checkpoint and `info`
/// name the groups, and data of one group is refused.
#[cfg(feature = "model")]
#[test]
fn validation_by_groups_holds_out_whole_groups() {
    let dir = scratch("val-by-groups");
    let takes = takes_folder(&dir);
    let checkpoint = dir.join("groups.safetensors");
    let by_groups = [
        "--max-steps",
        "1",
        "--val-by",
        "groups",
        "--val-fraction",
        "0.5",
    ];
    let out = train_tiny(takes.to_str().unwrap(), &checkpoint, &by_groups);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = topoformer(&["info", checkpoint.to_str().unwrap(), "--json"]);
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let list = |field: &str| -> Vec<String> {
        serde_json::from_value(meta["data"][field].clone()).unwrap()
    };
    let groups = list("validation_groups");
    assert_eq!(groups.len(), 1, "half of pairA, pairB: {groups:?}");
    let held = &groups[0];
    let of_held = |id: &String| id.starts_with(&format!("{held}/"));
    let (validation, trained) = (list("validation_sequences"), list("train_ids"));
    assert!(
        !validation.is_empty() && validation.iter().all(of_held),
        "{validation:?}"
    );
    assert!(
        !trained.is_empty() && !trained.iter().any(of_held),
        "{trained:?}"
    );
    // The cross-trial rule trains on pairA's 4 takes and pairB's 2 (its trial 2 is tested),
    // each on one side of the split.
    assert_eq!(validation.len() + trained.len(), 6);
    let out = topoformer(&["info", checkpoint.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains(&format!("validation on the held-out groups {held}")),
        "{text}"
    );

    std::fs::remove_dir_all(takes.join("pairB")).unwrap();
    let refused = dir.join("one-group.safetensors");
    let out = train_tiny(takes.to_str().unwrap(), &refused, &by_groups);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("--val-by groups") && err.contains("two or more groups"),
        "{err}"
    );
    assert!(!err.contains("panicked") && !refused.exists(), "{err}");
}

#[cfg(feature = "model")]
#[test]
fn eval_checks_its_arguments_before_evaluating() {
    let missing = "/definitely/not/a/dataset";
    let m = shipped_model();
    let m = m.to_str().unwrap();
    let dir = scratch("eval-args");
    let x = dir.join("x.safetensors");
    let x = x.to_str().unwrap();
    fails_with(
        &["eval", "--data", missing, "--export", x],
        &["--export needs a --checkpoint"],
    );
    fails_with(
        &[
            "eval",
            "--data",
            missing,
            "-c",
            m,
            "--export-decoding",
            "foo",
            "--export",
            x,
        ],
        &["unknown decoding \"foo\"", "parallel or autoregressive"],
    );
    let d = dir.to_str().unwrap();
    fails_with(
        &["eval", "--data", missing, "-c", m, "--markdown", d],
        &["is a folder"],
    );
    fails_with(
        &["eval", "--data", missing, "-c", m, "--json", d],
        &["is a folder"],
    );
    let a = format!("a={m}");
    fails_with(
        &["eval", "--data", missing, "-c", &a, "-c", &a],
        &["the name \"a\" is already"],
    );
    fails_with(
        &["eval", "--data", missing, "-c", "="],
        &["name before '=' is empty"],
    );
    fails_with(
        &["eval", "--data", missing, "-c", "a="],
        &["no file after '='"],
    );
    fails_with(
        &["eval", "--data", missing, "--decoding", "foo"],
        &["both, parallel or autoregressive"],
    );
    assert!(!Path::new(x).exists());
}

#[test]
fn numbers_out_of_range_get_their_own_message() {
    let dir = scratch("numbers");
    let sample = sample_file(&dir);
    let s = sample.to_str().unwrap();
    let o = dir.join("o.json");
    let o = o.to_str().unwrap();
    // Negative values reach the range check instead of clap's "unexpected argument '-1'".
    fails_with(&["convert", s, "--fps", "-15", "-o", o], &["--fps", "-15"]);
    fails_with(
        &[
            "metrics",
            "--prediction",
            s,
            "--ground-truth",
            s,
            "--threshold",
            "-1",
        ],
        &["non-negative", "-1"],
    );
    fails_with(
        &["convert", s, "--fps", "1e-6", "-o", o],
        &["--fps 0.000001", "fewer than 2 frames"],
    );
    // 5000 / 15 fps of the 54-frame sample is 333 times the frames: the core's bound.
    fails_with(
        &["convert", s, "--fps", "5000", "-o", o],
        &["--fps 5000", "54 frames", "more than 100"],
    );
    fails_with(
        &["convert", s, "--fps", "100000", "-o", o],
        &["--fps", "at most 10000"],
    );
    let glb = dir.join("x.glb");
    let g = glb.to_str().unwrap();
    for radius in ["0", "-1", "100"] {
        let err = fails_with(
            &["export-gltf", s, "-o", g, "--limb-radius", radius],
            &["--limb-radius", "metres"],
        );
        assert!(!err.contains("sides"), "{err}");
    }
    assert!(!Path::new(o).exists() && !glb.exists());
}

#[test]
fn messages_name_the_file_and_the_real_command() {
    use ndarray::s;
    use topoformer_core::Interaction;

    let dir = scratch("messages");
    let sample = sample_file(&dir);
    let s = sample.to_str().unwrap();
    // `-o folder/`: the folder is named as such, not "Not a directory".
    let out_dir = dir.join("out");
    std::fs::create_dir_all(&out_dir).unwrap();
    let slash = format!("{}/", out_dir.display());
    fails_with(
        &["convert", s, "-o", &slash],
        &["is a folder; give a file name"],
    );
    fails_with(
        &["gli", s, "-o", &slash],
        &["is a folder; give a file name"],
    );
    // A folder where a file is expected points to the CLI's own command.
    let err = fails_with(&["gli", dir.to_str().unwrap()], &["topoformer info"]);
    assert!(!err.contains("`describe`"), "{err}");
    // One frame: the metrics say which file and why.
    let take = interchange::read(&sample).unwrap();
    let one = Interaction::new(
        take.layout,
        take.fps,
        "x",
        "one frame",
        take.leader.slice(s![..1, .., ..]).to_owned(),
        take.follower.slice(s![..1, .., ..]).to_owned(),
    )
    .unwrap();
    let one_path = dir.join("one-frame.json");
    interchange::write(&one_path, &one).unwrap();
    let p = one_path.to_str().unwrap();
    fails_with(
        &["metrics", "--prediction", p, "--ground-truth", p],
        &["one-frame.json", "at least two frames"],
    );
}

#[cfg(feature = "model")]
#[test]
fn predict_and_info_speak_the_cli_s_language() {
    let dir = scratch("predict-messages");
    let sample = sample_file(&dir);
    let s = sample.to_str().unwrap();
    let m = shipped_model();
    let m = m.to_str().unwrap();
    let o = dir.join("o.json");
    let o = o.to_str().unwrap();
    fails_with(
        &[
            "predict",
            "--checkpoint",
            m,
            "--input",
            s,
            "-o",
            o,
            "--decoding",
            "foo",
        ],
        &["parallel or autoregressive"],
    );
    let err = fails_with(
        &[
            "predict",
            "--checkpoint",
            m,
            "--input",
            s,
            "-o",
            o,
            "--backend",
            "foo",
        ],
        &["this build has"],
    );
    // Only the backends compiled in (wgpu is not, in the default build).
    let listed = format!(
        "this build has {})",
        topoformer_model::CpuBackend::available_names()
    );
    assert!(err.contains(&listed), "{err}");
    // A follower body that has collapsed to a point: the file is named.
    let mut take = interchange::read(&sample).unwrap();
    take.follower.fill(0.0);
    let collapsed = dir.join("collapsed.json");
    interchange::write(&collapsed, &take).unwrap();
    let c = collapsed.to_str().unwrap();
    fails_with(
        &[
            "predict",
            "--checkpoint",
            m,
            "--input",
            s,
            "-o",
            o,
            "--follower-body",
            c,
        ],
        &["collapsed.json"],
    );
    assert!(!Path::new(o).exists());

    let out = topoformer(&["info", m]);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(text.contains("leader-mean-facing"), "{text}");
    assert!(text.contains("protocol sbu-interformer"), "{text}");
    assert!(
        !text.contains("sbu_interformer") && !text.contains("leadermeanfacing"),
        "{text}"
    );
}

// ---------------------------------------------------------------------------------------
// Review of training and evaluating on your own takes (/tmp/review-own/findings.md).

/// Writes the synthetic handshake as `<takes>/<id>.json` with class `action` at `fps`.
fn write_take(takes: &Path, id: &str, action: &str, fps: f32) {
    let mut take = synthetic::handshake().unwrap();
    take.action = action.to_string();
    take.fps = fps;
    interchange::write(&takes.join(format!("{id}.json")), &take).unwrap();
}

/// H2 and L1: `--resume` says where it resumes, and refuses a state written for other
/// classes (a class renamed in the folder) or another protocol, naming the difference.
#[cfg(feature = "model")]
#[test]
fn resume_refuses_other_classes_or_protocol_and_says_where_it_resumes() {
    let dir = scratch("resume-data");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let checkpoint = dir.join("m.safetensors");
    let c = checkpoint.to_str().unwrap();
    let _ = std::fs::remove_dir_all(dir.join("m.state"));
    let out = train_tiny(t, &checkpoint, &["--epochs", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    // Not --quiet: the resume line is printed (on stderr, which is not a terminal here).
    let resume = |data: &str, extra: &[&str]| {
        let mut args = vec![
            "train",
            "--data",
            data,
            "--output",
            c,
            "--resume",
            "--epochs",
            "2",
            "--d-model",
            "32",
            "--blocks",
            "1",
            "--decoder-layers",
            "1",
            "--d-ff",
            "64",
        ];
        args.extend_from_slice(extra);
        topoformer(&args)
    };
    let split = takes.join("split.csv");
    std::fs::write(
        &split,
        "take,split\npairA/greet-1,train\npairA/shove-1,train\npairA/greet-2,train\n\
         pairA/shove-2,train\npairB/greet-1,train\npairB/shove-1,train\npairB/greet-2,test\n\
         pairB/shove-2,test\n",
    )
    .unwrap();
    let out = resume(t, &["--protocol", "takes-split"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains(r#"protocol: "takes_cross_trial" → "takes_split""#),
        "{}",
        stderr(&out)
    );
    std::fs::remove_file(&split).unwrap();
    let renamed = dir.join("renamed");
    let _ = std::fs::remove_dir_all(&renamed);
    for entry in ["pairA", "pairB"] {
        for (class, new) in [("greet", "greet"), ("shove", "wave")] {
            for n in 1..=2 {
                write_take(&renamed, &format!("{entry}/{class}-{n}"), new, 15.0);
            }
        }
    }
    let out = resume(renamed.to_str().unwrap(), &[]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("for other training data (classes: [greet, shove] → [greet, wave]")
            && err.contains("data folder:"),
        "{err}"
    );
    let out = resume(t, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("resuming at epoch 2 of 2 (1 done"),
        "{}",
        stderr(&out)
    );
    let log = std::fs::read_to_string(dir.join("m.log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 2, "{log}");
    // Raising --epochs moves the default averaging window (epochs / 5 + 1); a resume keeps
    // the one its run began with instead of refusing the change.
    let out = train_tiny(t, &checkpoint, &["--resume", "--epochs", "5"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let log = std::fs::read_to_string(dir.join("m.log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 5, "{log}");
    // A take edited under its id (here its follower moved by 2 cm) is other data too.
    let mut edited = synthetic::handshake().unwrap();
    edited.action = "greet".into();
    edited.follower.mapv_inplace(|v| v + 0.02);
    interchange::write(&takes.join("pairA/greet-1.json"), &edited).unwrap();
    let out = train_tiny(t, &checkpoint, &["--resume", "--epochs", "6"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("sequences: the same ids with other contents"),
        "{}",
        stderr(&out)
    );
}

/// M1, M3, L3: a class with no training take trains with a note and evaluates with the
/// class-pose rows on the other classes' sequences (the tables written); labels that
/// differ only in case are noted by `info` and `train`, and surrounding whitespace is
/// trimmed; a checkpoint of other classes is refused by its `-c` name before any work.
#[cfg(feature = "model")]
#[test]
fn a_class_tested_but_never_trained_still_gets_its_tables() {
    let dir = scratch("untrained-class");
    let takes = dir.join("takes");
    let _ = std::fs::remove_dir_all(&takes);
    for group in ["pairA", "pairB"] {
        for n in 1..=2 {
            write_take(&takes, &format!("{group}/greet-{n}"), "greet", 15.0);
            write_take(&takes, &format!("{group}/wave-{n}"), "wave ", 15.0);
        }
    }
    write_take(&takes, "pairA/greet-3", "Greet", 15.0);
    let mut csv = String::from("take,split\n");
    for group in ["pairA", "pairB"] {
        for n in 1..=2 {
            csv.push_str(&format!("{group}/greet-{n},train\n{group}/wave-{n},test\n"));
        }
    }
    std::fs::write(takes.join("split.csv"), csv).unwrap();
    let t = takes.to_str().unwrap();

    let out = topoformer(&["info", t, "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["actions"]["wave"], 4, "trimmed: {summary}");
    assert!(
        stderr(&out).contains("'Greet' (1 take) and 'greet' (4 takes) differ only in case"),
        "{}",
        stderr(&out)
    );

    let checkpoint = dir.join("m.safetensors");
    let out = train_tiny(t, &checkpoint, &["--max-steps", "1", "--val-fraction", "0"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("class 'wave' has no training take under takes-split (4 test takes)"),
        "{err}"
    );
    let markdown = dir.join("eval.md");
    let c = format!("mine={}", checkpoint.display());
    let out = topoformer(&[
        "eval",
        "--data",
        t,
        "-c",
        &c,
        "--markdown",
        markdown.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = std::fs::read_to_string(&markdown).unwrap();
    assert!(table.contains("baseline: mean training pose"), "{table}");
    // Every test take is a wave, which has no pose: the class-pose rows are left out.
    assert!(!table.contains("class mean pose"), "{table}");
    assert!(
        stderr(&out).contains("no training take of class 'wave'"),
        "{}",
        stderr(&out)
    );

    let shipped = format!("sbu={}", shipped_model().display());
    fails_with(
        &["eval", "--data", t, "-c", &c, "-c", &shipped],
        &["-c sbu=", "lack 'wave'"],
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

/// `train --init-from` forks a run (on the same data it validates on the start's held-out
/// takes, whatever its seed) and `average` writes one checkpoint of the forks' mean weights,
/// refusing a single checkpoint or networks of another config.
#[cfg(feature = "model")]
#[test]
fn forks_of_a_run_average_into_one_checkpoint() {
    use topoformer_model::checkpoint::read_meta;
    let dir = scratch("soup");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let held_out = ["--val-fraction", "0.34"];
    let start = dir.join("start.safetensors");
    let out = train_tiny(
        t,
        &start,
        &[&["--epochs", "1", "--seed", "1"], &held_out[..]].concat(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let start_arg = start.to_str().unwrap();
    let mut forks = Vec::new();
    for seed in ["2", "3"] {
        let fork = dir.join(format!("fork{seed}.safetensors"));
        let _ = std::fs::remove_dir_all(dir.join(format!("fork{seed}.state")));
        let args = [
            &["--epochs", "1", "--seed", seed, "--init-from", start_arg],
            &held_out[..],
        ];
        let out = train_tiny(t, &fork, &args.concat());
        assert!(out.status.success(), "{}", stderr(&out));
        forks.push(fork);
    }
    let weights = |p: &Path| {
        let device = topoformer_model::CpuBackend::default_backend()
            .unwrap()
            .device()
            .unwrap();
        topoformer_model::checkpoint::weights(
            &topoformer_model::checkpoint::load(p, &device).unwrap().0,
        )
    };
    assert_ne!(
        weights(&forks[0]),
        weights(&forks[1]),
        "the forks trained apart"
    );
    let validation = |p: &Path| read_meta(p).unwrap().data["validation_sequences"].clone();
    assert_eq!(validation(&forks[0]), validation(&start));
    assert_eq!(validation(&forks[1]), validation(&start));
    // Another seed alone holds out other takes: the fork's split is the start's, not chance.
    let other = dir.join("other.safetensors");
    let out = train_tiny(
        t,
        &other,
        &[&["--epochs", "1", "--seed", "3"], &held_out[..]].concat(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert_ne!(validation(&other), validation(&start));
    // --split-seed: another seed holding out the start's takes (an ensemble's members).
    let same_split = dir.join("same-split.safetensors");
    let out = train_tiny(
        t,
        &same_split,
        &[
            &["--epochs", "1", "--seed", "3", "--split-seed", "1"],
            &held_out[..],
        ]
        .concat(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(validation(&same_split), validation(&start));
    assert_ne!(
        weights(&same_split),
        weights(&start),
        "seed 3 trained apart"
    );
    let both = topoformer(&[
        "train",
        "--data",
        t,
        "--output",
        same_split.to_str().unwrap(),
        "--split-seed",
        "1",
        "--init-from",
        start_arg,
    ]);
    assert_eq!(both.status.code(), Some(2), "{}", stderr(&both));
    assert!(stderr(&both).contains("--init-from"), "{}", stderr(&both));

    let soup = dir.join("soup.safetensors");
    let (a, b, s) = (
        forks[0].to_str().unwrap(),
        forks[1].to_str().unwrap(),
        soup.to_str().unwrap(),
    );
    let out = topoformer(&["average", a, b, "--output", s]);
    assert!(out.status.success(), "{}", stderr(&out));
    let meta = read_meta(&soup).unwrap();
    assert_eq!(meta.training["soup_of"].as_array().map(Vec::len), Some(2));
    assert!(meta.training["command"]
        .as_str()
        .unwrap()
        .contains("average"));
    let info = topoformer(&["info", s]);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        text.contains("the mean of the weights of 2 runs:")
            && text.contains("1 epochs")
            && text.contains("seed 2, started from")
            && !text.contains("NaN"),
        "{text}"
    );
    fails_with(
        &["average", a, a, "--output", s],
        &["are the same checkpoint"],
    );
    fails_with(
        &[
            "train",
            "--data",
            t,
            "--output",
            start_arg,
            "--init-from",
            start_arg,
        ],
        &["--output", "is the same file as the --init-from"],
    );
    let alone = topoformer(&["average", a, "--output", s]);
    assert!(!alone.status.success());
    assert!(stderr(&alone).contains("CHECKPOINTS"), "{}", stderr(&alone));
    let wider = dir.join("wider.safetensors");
    let out = train_tiny(t, &wider, &["--epochs", "1", "--dropout", "0.3"]);
    assert!(out.status.success(), "{}", stderr(&out));
    fails_with(
        &["average", a, wider.to_str().unwrap(), "--output", s],
        &["wider.safetensors", "they differ in model config"],
    );
    fails_with(
        &[
            "train",
            "--data",
            t,
            "--output",
            s,
            "--init-from",
            start_arg,
            "--epochs",
            "1",
        ],
        &["start.safetensors", "another model config", "--d-model"],
    );

    // Independent runs go into an ensemble instead: every network kept, evaluated whole,
    // kept whole by eval --export, refused where one network is needed.
    let ensemble = dir.join("ensemble.safetensors");
    let e = ensemble.to_str().unwrap();
    let out = topoformer(&["ensemble", a, other.to_str().unwrap(), "--output", e]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("an ensemble of 2 networks"),
        "{}",
        stderr(&out)
    );
    let info = topoformer(&["info", e]);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        text.contains("an ensemble of 2 networks (the mean of their predictions) from 2")
            && text.contains("fork2.safetensors: 1 epochs")
            && !text.contains("NaN"),
        "{text}"
    );
    let info = topoformer(&["info", e, "--json"]);
    let json: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(json["networks"], 2);
    let exported = dir.join("exported.safetensors");
    let out = topoformer(&[
        "eval",
        "--data",
        t,
        "-c",
        e,
        "--no-baselines",
        "--export",
        exported.to_str().unwrap(),
        "--f16",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(
        topoformer_model::checkpoint::read_meta_and_networks(&exported)
            .unwrap()
            .1,
        2
    );
    fails_with(
        &["average", e, a, "--output", s],
        &["ensemble.safetensors", "an ensemble of 2 networks"],
    );
    fails_with(
        &[
            "train",
            "--data",
            t,
            "--output",
            s,
            "--init-from",
            e,
            "--epochs",
            "1",
        ],
        &["ensemble.safetensors", "an ensemble of 2 networks"],
    );
}

#[cfg(unix)]
#[test]
fn an_output_through_a_symbolic_link_or_into_a_pipe_keeps_the_target() {
    use std::io::Read;
    use std::os::unix::fs::FileTypeExt;
    let dir = scratch("link-output");
    let input = sample_file(&dir);
    let input = input.to_str().unwrap();
    std::fs::write(dir.join("real.csv"), b"old").unwrap();
    let _ = std::fs::remove_file(dir.join("link.csv"));
    std::os::unix::fs::symlink("real.csv", dir.join("link.csv")).unwrap();
    let link = dir.join("link.csv");
    let out = topoformer(&["gli", input, "-o", link.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let meta = std::fs::symlink_metadata(&link).unwrap();
    assert!(meta.file_type().is_symlink(), "the link was replaced");
    let text = std::fs::read_to_string(dir.join("real.csv")).unwrap();
    assert!(text.starts_with("frame,"), "{text}");

    // A named pipe is written into (a reader on the other end), not replaced.
    let fifo = dir.join("pipe.csv");
    let _ = std::fs::remove_file(&fifo);
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || {
            let mut text = String::new();
            std::fs::File::open(&fifo)
                .unwrap()
                .read_to_string(&mut text)
                .unwrap();
            text
        })
    };
    let out = topoformer(&["gli", input, "-o", fifo.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(reader.join().unwrap(), text);
    assert!(std::fs::symlink_metadata(&fifo)
        .unwrap()
        .file_type()
        .is_fifo());
}

#[test]
fn eval_refuses_an_output_that_is_a_take_of_its_data() {
    let dir = scratch("eval-over-data");
    let takes = dir.join("takes");
    let _ = std::fs::remove_dir_all(&takes);
    for group in ["pairA", "pairB"] {
        for (class, n) in [("greet", 1), ("greet", 2), ("shove", 1), ("shove", 2)] {
            let path = takes.join(format!("{group}/{class}-{n}.json"));
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            walk_take(
                &path,
                topoformer_core::LayoutId::Kinect15,
                15.0,
                class,
                40,
                n,
            );
        }
    }
    let victim = takes.join("pairB/shove-2.json");
    let before = std::fs::read(&victim).unwrap();
    for option in ["--json", "--markdown"] {
        let out = topoformer(&[
            "eval",
            "--data",
            takes.to_str().unwrap(),
            option,
            victim.to_str().unwrap(),
        ]);
        assert!(!out.status.success());
        let err = stderr(&out);
        assert!(
            err.contains(&format!(
                "{option} {} is the same file as the --data file",
                victim.display()
            )),
            "{err}"
        );
        assert_eq!(
            std::fs::read(&victim).unwrap(),
            before,
            "the take was replaced"
        );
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

/// Outputs are named so that they can be read back: interchange `.json`, checkpoints
/// `.safetensors`, GLB `.glb`; `eval --f16` without `--export` is refused, not ignored.
#[test]
fn outputs_need_the_extension_they_are_read_back_by() {
    let dir = scratch("extensions");
    let sample = sample_file(&dir);
    let s = sample.to_str().unwrap();
    for name in ["x.bvh", "x.tsv", "skeleton_pos.txt", "x"] {
        let out = dir.join(name);
        let o = out.to_str().unwrap();
        fails_with(
            &["convert", s, "-o", o],
            &["--output", name, "ending in .json"],
        );
        assert!(!out.exists(), "{name} was written");
    }
    // Any case of the extension is one the readers recognise.
    let upper = dir.join("X.JSON");
    let out = topoformer(&["convert", s, "-o", upper.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json = dir.join("x.json");
    fails_with(
        &["export-gltf", s, "-o", json.to_str().unwrap()],
        &["x.json", "ending in .glb"],
    );
    assert!(!json.exists());
    fails_with(
        &["eval", "--data", s, "-c", s, "--export", "x.txt"],
        &["--export x.txt", "ending in .safetensors"],
    );
    let out = topoformer(&["eval", "--data", s, "--f16"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--export"), "{}", stderr(&out));
}

#[cfg(feature = "model")]
#[test]
fn predict_output_needs_json() {
    let dir = scratch("predict-ext");
    let sample = sample_file(&dir);
    let out = dir.join("x.bvh");
    fails_with(
        &[
            "predict",
            "--input",
            sample.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ],
        &["ending in .json"],
    );
    assert!(!out.exists());
}

/// A label with a comma could never be named in `train --swap-roles a,b`: refused where
/// it is given, as an empty one is.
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

/// `--bvh-unit`'s help names every unit of the core's one list (it once lacked millimetres).
#[test]
fn bvh_unit_help_lists_every_known_unit() {
    let out = topoformer(&["convert", "--help"]);
    let help = String::from_utf8_lossy(&out.stdout).into_owned();
    for unit in topoformer_core::datasets::bvh::BVH_UNITS {
        assert!(
            help.contains(&format!("{} {}", unit.metres, unit.name)),
            "{} missing from {help}",
            unit.name
        );
    }
}

/// docs/cli.md's `gli --pairs` values are the ones the CLI takes (it once said `all`).
#[test]
fn the_documented_gli_pairs_are_the_clis() {
    let doc = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/cli.md"),
    )
    .unwrap();
    let line = doc
        .lines()
        .find(|l| l.contains("`gli IN"))
        .expect("docs/cli.md documents gli");
    let values = line
        .split("--pairs ")
        .nth(1)
        .and_then(|r| r.split(']').next())
        .expect("the --pairs values");
    let help = String::from_utf8_lossy(&topoformer(&["gli", "--help"]).stdout).into_owned();
    let possible = help
        .lines()
        .find(|l| l.contains("--pairs"))
        .and_then(|l| l.split("[possible values: ").nth(1))
        .and_then(|r| r.split(']').next())
        .expect("gli --help lists the --pairs values");
    let possible: Vec<&str> = possible.split(", ").collect();
    let documented: Vec<&str> = values.split("\\|").collect();
    assert_eq!(documented, possible, "docs/cli.md against gli --help");
}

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

/// A checkpoint trained on some of the test takes has its rows marked in the files people
/// paste into reports, not only on stderr: `†` and a footnote in the markdown, and
/// `trained_on_test` in the JSON.
#[cfg(feature = "model")]
#[test]
fn eval_marks_the_rows_of_a_model_trained_on_its_test_takes() {
    let dir = scratch("trained-on-test");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    // No split.csv yet: takes-ct trains on 3 of the 4 takes of each class.
    let checkpoint = dir.join("leaky.safetensors");
    let out = train_tiny(t, &checkpoint, &["--max-steps", "1", "--val-fraction", "0"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let mut csv = String::from("take,split\n");
    for (group, split) in [("pairA", "train"), ("pairB", "test")] {
        for take in ["greet-1", "greet-2", "shove-1", "shove-2"] {
            csv.push_str(&format!("{group}/{take},{split}\n"));
        }
    }
    std::fs::write(takes.join("split.csv"), csv).unwrap();
    let (markdown, json) = (dir.join("t.md"), dir.join("t.json"));
    let c = format!("leaky={}", checkpoint.display());
    let out = topoformer(&[
        "eval",
        "--data",
        t,
        "-c",
        &c,
        "--markdown",
        markdown.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = std::fs::read_to_string(&markdown).unwrap();
    assert!(table.contains("| leaky (parallel) † |"), "{table}");
    assert!(
        table.contains("| baseline: mean training pose |"),
        "{table}"
    );
    assert!(
        table.contains(
            "† leaky: trained on 2 of the 4 test sequences (pairB/greet-1, pairB/shove-1)"
        ),
        "{table}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let rows = report["results"].as_array().unwrap();
    let row = |name: &str| rows.iter().find(|r| r["name"] == name).unwrap();
    let leaked = &row("leaky (autoregressive)")["trained_on_test"];
    assert_eq!(leaked["sequences"], 2, "{leaked}");
    assert_eq!(leaked["of"], 4, "{leaked}");
    assert_eq!(
        leaked["ids"],
        serde_json::json!(["pairB/greet-1", "pairB/shove-1"])
    );
    assert!(row("baseline: mean training pose")
        .get("trained_on_test")
        .is_none());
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

/// A stray JSON in a takes folder (an `eval --json` report saved in it) is named as no take
/// to move out; `eval` refuses to write a report where it would be read as a take.
#[cfg(feature = "model")]
#[test]
fn a_report_in_a_takes_folder_is_named_and_eval_will_not_write_one_there() {
    let dir = scratch("stray-json");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let inside = takes.join("results.json");
    fails_with(
        &["eval", "--data", t, "--json", inside.to_str().unwrap()],
        &[
            "--json",
            "results.json",
            "inside the takes folder",
            "outside the folder",
        ],
    );
    assert!(!inside.exists());
    // Markdown is no take, and a `.state` folder is skipped: both fine.
    let md = takes.join("results.md");
    let out = topoformer(&["eval", "--data", t, "--markdown", md.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    std::fs::remove_file(&md).unwrap();
    // A report saved there anyway: `info` says what it is.
    std::fs::write(
        &inside,
        r#"{"protocol": "takes_cross_trial", "results": []}"#,
    )
    .unwrap();
    let err = fails_with(&["info", t], &["take(s) cannot be used"]);
    let out = topoformer(&["info", t]);
    let listing = String::from_utf8_lossy(&out.stdout);
    assert!(
        listing.contains("results.json: top level: is not an interchange take (no \"format\"")
            && listing.contains("move it out of the takes folder"),
        "{listing}\n{err}"
    );
    assert!(!listing.contains("key format: missing"), "{listing}");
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

/// A checkpoint trained at another frame rate than the test takes is evaluated as
/// `predict` uses it: the leader resampled to the network's rate, the follower back to the
/// take's, with a note. (`eval` used to feed the takes' frames to the network as they were,
/// scoring a network that saw every motion faster or slower than it learnt it.)
#[cfg(feature = "model")]
#[test]
fn eval_predicts_at_the_rate_the_checkpoint_learnt() {
    let dir = scratch("eval-rate");
    let at = |fps: f32, name: &str| {
        let takes = dir.join(name);
        let _ = std::fs::remove_dir_all(&takes);
        for group in ["pairA", "pairB"] {
            for (class, n) in [("greet", 1), ("greet", 2), ("shove", 1), ("shove", 2)] {
                write_take(&takes, &format!("{group}/{class}-{n}"), class, fps);
            }
        }
        takes
    };
    let (takes25, takes15) = (at(25.0, "takes25"), at(15.0, "takes15"));
    let checkpoint = dir.join("m25.safetensors");
    let _ = std::fs::remove_dir_all(dir.join("m25.state"));
    let out = train_tiny(
        takes25.to_str().unwrap(),
        &checkpoint,
        &["--epochs", "1", "--val-fraction", "0"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let c = checkpoint.to_str().unwrap();
    let report = dir.join("report.json");
    let out = topoformer(&[
        "eval",
        "--data",
        takes15.to_str().unwrap(),
        "-c",
        &format!("m={c}"),
        "--decoding",
        "parallel",
        "--no-baselines",
        "--json",
        report.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let ids: Vec<String> = report["test_sequences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    assert!(!ids.is_empty());
    // The same figures as `predict` (at the network's own height, as `eval` measures it)
    // scored take by take with `metrics`.
    let mut sum = 0.0;
    for id in &ids {
        let take = takes15.join(format!("{id}.json"));
        let prediction = dir.join("prediction.json");
        let out = topoformer(&[
            "predict",
            "--checkpoint",
            c,
            "--input",
            take.to_str().unwrap(),
            "--decoding",
            "parallel",
            "--keep-model-height",
            "-o",
            prediction.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let out = topoformer(&[
            "metrics",
            "--prediction",
            prediction.to_str().unwrap(),
            "--ground-truth",
            take.to_str().unwrap(),
            "--json",
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let metrics: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        sum += metrics["errors"]["ame_mean"].as_f64().unwrap();
    }
    let by_predict = sum / ids.len() as f64;
    let by_eval = whole_sequence_ame(&report, "m (parallel)");
    assert!(
        (by_eval - by_predict).abs() < 1e-6,
        "eval {by_eval} against predict {by_predict}"
    );
    assert!(
        err.contains("-c m: its network learnt motion at 25 fps, the test sequences are at 15 fps"),
        "{err}"
    );
}

/// With stderr a pipe nobody reads any more (`train … 2>&1 | head` once `head` is done, a
/// killed `| tee`), a run trains to its end and `eval` writes its report: their notes and
/// progress lines are dropped, not a panic (std's `eprintln!` panicked, exit code 101, the
/// run stopped at its first line).
#[cfg(feature = "model")]
#[test]
fn a_closed_stderr_does_not_stop_a_run() {
    let dir = scratch("closed-stderr");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let checkpoint = dir.join("m.safetensors");
    let c = checkpoint.to_str().unwrap();
    let _ = std::fs::remove_dir_all(dir.join("m.state"));
    let report = dir.join("report.md");
    let _ = std::fs::remove_file(&report);
    for args in [
        vec![
            "train",
            "--data",
            t,
            "--output",
            c,
            "--d-model",
            "32",
            "--blocks",
            "1",
            "--decoder-layers",
            "1",
            "--d-ff",
            "64",
            "--epochs",
            "2",
        ],
        vec![
            "eval",
            "--data",
            t,
            "-c",
            c,
            "--markdown",
            report.to_str().unwrap(),
        ],
    ] {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader); // gone before the command writes anything
        let status = Command::new(env!("CARGO_BIN_EXE_topoformer"))
            .args(&args)
            .stdout(std::process::Stdio::null())
            .stderr(writer)
            .status()
            .unwrap();
        assert_eq!(status.code(), Some(0), "{args:?}");
    }
    let meta = topoformer_model::checkpoint::read_meta(&checkpoint).unwrap();
    assert_eq!(meta.training["epochs_done"], 2);
    let log = std::fs::read_to_string(dir.join("m.log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 2, "{log}");
    assert!(std::fs::read_to_string(&report)
        .unwrap()
        .contains("| m (parallel) |"));
}

/// The weights of a checkpoint file: its bytes after the safetensors header (the metadata,
/// which holds the command and the time, left out).
fn weight_bytes(path: &Path) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap();
    let header = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    bytes[8 + header..].to_vec()
}

/// A run stopped by `--max-steps` inside an epoch resumes inside it: `--resume` says where,
/// and the run ends with the weights and the log of an uninterrupted one. (The stopped
/// epoch used to be recorded as done: the resumed run skipped the rest of its batches and
/// ended elsewhere.)
#[cfg(feature = "model")]
#[test]
fn a_run_stopped_by_max_steps_resumes_inside_its_epoch() {
    let dir = scratch("max-steps-resume");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    // 3 steps an epoch (batches of 2), 3 epochs.
    let flags = ["--epochs", "3", "--batch-size", "2", "--val-fraction", "0"];
    let run = |name: &str, extra: &[&str]| {
        let checkpoint = dir.join(format!("{name}.safetensors"));
        let mut args = flags.to_vec();
        args.extend_from_slice(extra);
        let out = train_tiny(t, &checkpoint, &args);
        assert!(out.status.success(), "{}", stderr(&out));
        (checkpoint, stderr(&out))
    };
    for name in ["straight", "stopped"] {
        let _ = std::fs::remove_dir_all(dir.join(format!("{name}.state")));
    }
    let (straight, _) = run("straight", &[]);
    let (stopped_checkpoint, stopped) = run("stopped", &["--max-steps", "4"]);
    let out = topoformer(&["info", stopped_checkpoint.to_str().unwrap()]);
    let described = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        described.contains("1 epochs, 4 steps")
            && described.contains("stopped by --max-steps after 1 of the 3 steps of epoch 2")
            && described.contains("validation    none (no sequence held out)"),
        "{described}"
    );
    // --quiet: the resume line is a log line, said without the progress bar too.
    let checkpoint = dir.join("stopped.safetensors");
    let mut args = vec![
        "train",
        "--data",
        t,
        "--output",
        checkpoint.to_str().unwrap(),
        "--d-model",
        "32",
        "--blocks",
        "1",
        "--decoder-layers",
        "1",
        "--d-ff",
        "64",
        "--resume",
        "--quiet",
    ];
    args.extend_from_slice(&flags);
    let out = topoformer(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(weight_bytes(&straight) == weight_bytes(&checkpoint));
    let log = |path: &Path| -> Vec<(u64, f64)> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .map(|l| {
                let v: serde_json::Value = serde_json::from_str(l).unwrap();
                (
                    v["epoch"].as_u64().unwrap(),
                    v["train_loss"].as_f64().unwrap(),
                )
            })
            .collect()
    };
    let logged = log(&dir.join("stopped.log.jsonl"));
    assert_eq!(logged, log(&dir.join("straight.log.jsonl")));
    assert_eq!(logged.len(), 3);
    assert!(
        stopped.contains("stopped by --max-steps after 1 of the 3 steps of epoch 2"),
        "{stopped}"
    );
    assert!(
        stderr(&out).contains("resuming at epoch 2 of 3, at step 2 of 3 (1 done"),
        "{}",
        stderr(&out)
    );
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
    let out = train_tiny(
        takes.to_str().unwrap(),
        &checkpoint,
        &["--epochs", "2", "--val-fraction", "0.3"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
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
    ] {
        assert!(text.contains(&expected), "{expected:?} in {text}");
    }
}

/// The command a checkpoint records runs again when pasted into a shell, also with a class
/// label holding a space (`--swap-roles 'High Five'`), which used to be recorded unquoted
/// and so split into two arguments.
#[cfg(feature = "model")]
#[test]
fn the_recorded_training_command_runs_again_in_a_shell() {
    let dir = scratch("recorded-command");
    let takes = dir.join("takes");
    let _ = std::fs::remove_dir_all(&takes);
    for group in ["pairA", "pairB"] {
        for n in 1..=2 {
            write_take(&takes, &format!("{group}/high-five-{n}"), "High Five", 15.0);
            write_take(&takes, &format!("{group}/greet-{n}"), "greet", 15.0);
        }
    }
    let checkpoint = dir.join("m.safetensors");
    let _ = std::fs::remove_dir_all(dir.join("m.state"));
    let out = train_tiny(
        takes.to_str().unwrap(),
        &checkpoint,
        &["--max-steps", "1", "--swap-roles", "High Five"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let meta = topoformer_model::checkpoint::read_meta(&checkpoint).unwrap();
    let command = meta.training["command"].as_str().unwrap().to_string();
    assert!(command.contains("--swap-roles 'High Five'"), "{command}");
    std::fs::remove_file(&checkpoint).unwrap();
    let out = Command::new("sh").args(["-c", &command]).output().unwrap();
    assert!(out.status.success(), "{command}: {}", stderr(&out));
    let again = topoformer_model::checkpoint::read_meta(&checkpoint).unwrap();
    assert_eq!(
        again.data["role_swapped_classes"],
        serde_json::json!(["High Five"])
    );
}

/// A resume on another CPU backend than the run began on is refused, naming both: the
/// backends' arithmetic differs, so the run would end with the weights of neither (it used to
/// go on, and the checkpoint recorded the last backend only).
#[cfg(feature = "model")]
#[test]
fn resume_refuses_another_backend() {
    let names: Vec<&str> = topoformer_model::CpuBackend::available()
        .into_iter()
        .map(topoformer_model::CpuBackend::as_str)
        .collect();
    let [first, second, ..] = names.as_slice() else {
        return; // one backend in this build: nothing to change
    };
    let (first, second) = (*first, *second);
    let dir = scratch("resume-backend");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let checkpoint = dir.join("m.safetensors");
    let _ = std::fs::remove_dir_all(dir.join("m.state"));
    let out = train_tiny(t, &checkpoint, &["--epochs", "1", "--backend", first]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = train_tiny(
        t,
        &checkpoint,
        &["--epochs", "2", "--backend", second, "--resume"],
    );
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(
        stderr(&out).contains(&format!("--backend: {first} → {second}")),
        "{}",
        stderr(&out)
    );
    let out = train_tiny(
        t,
        &checkpoint,
        &["--epochs", "2", "--backend", first, "--resume"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
}

/// An output that cannot be written (here in `/proc`, which takes no new file, also for
/// root) is refused before the work: `eval` used to evaluate every checkpoint and fail on
/// writing, `train` to load the data and train an epoch first.
#[cfg(all(feature = "model", target_os = "linux"))]
#[test]
fn an_output_that_cannot_be_written_is_refused_before_the_work() {
    let dir = scratch("unwritable");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let checkpoint = dir.join("m.safetensors");
    let _ = std::fs::remove_dir_all(dir.join("m.state"));
    let out = train_tiny(t, &checkpoint, &["--max-steps", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let c = checkpoint.to_str().unwrap();
    let err = fails_with(
        &[
            "eval",
            "--data",
            t,
            "-c",
            c,
            "--json",
            "/proc/topoformer-report.json",
        ],
        &["--json /proc/topoformer-report.json: cannot write a file in /proc"],
    );
    assert!(
        !err.contains("whole-sequence AME"),
        "evaluated first: {err}"
    );
    let err = fails_with(
        &[
            "train",
            "--data",
            t,
            "--output",
            "/proc/topoformer/m.safetensors",
            "--epochs",
            "1",
        ],
        &["--output /proc/topoformer/m.safetensors: cannot write a file in /proc"],
    );
    assert!(!err.contains("loading"), "loaded the data first: {err}");
    let copy = dir.join("copy.safetensors");
    std::fs::copy(&checkpoint, &copy).unwrap();
    fails_with(
        &[
            "average",
            c,
            copy.to_str().unwrap(),
            "-o",
            "/proc/soup.safetensors",
        ],
        &["--output /proc/soup.safetensors: cannot write a file in /proc"],
    );
}

/// A checkpoint whose metadata and checksum read but whose weights do not fit its config
/// (here the config's feed-forward width edited, 64 → 65) is refused by its `-c` name
/// before any checkpoint is evaluated.
#[cfg(feature = "model")]
#[test]
fn eval_loads_every_checkpoint_before_evaluating_any() {
    let dir = scratch("eval-broken-weights");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let good = dir.join("good.safetensors");
    let _ = std::fs::remove_dir_all(dir.join("good.state"));
    let out = train_tiny(t, &good, &["--epochs", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    // The same length, so every offset stays (the weights' checksum covers the tensors only).
    let mut bytes = std::fs::read(&good).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = String::from_utf8(bytes[8..8 + n].to_vec()).unwrap();
    let (from, to) = (r#"\"d_ff\":64"#, r#"\"d_ff\":65"#);
    let at = header.find(from).expect("d_ff in the header") + 8;
    bytes[at..at + from.len()].copy_from_slice(to.as_bytes());
    // Read as a file written before the metadata checksum (which would refuse the edit
    // when the metadata is read), so that the weights are what fails, when loaded.
    let (from, to) = (r#""meta_checksum""#, r#""meta_checksuX""#);
    let at = header.find(from).expect("meta_checksum in the header") + 8;
    bytes[at..at + from.len()].copy_from_slice(to.as_bytes());
    let bad = dir.join("bad.safetensors");
    std::fs::write(&bad, &bytes).unwrap();
    // `info` refuses it as `predict` would, rather than describe a network it is not.
    let out = topoformer(&["info", bad.to_str().unwrap()]);
    assert!(
        !out.status.success() && stderr(&out).contains("do not match"),
        "{}",
        stderr(&out)
    );
    let json = dir.join("report.json");
    let out = topoformer(&[
        "eval",
        "--data",
        t,
        "-c",
        &format!("good={}", good.display()),
        "-c",
        &format!("bad={}", bad.display()),
        "--no-baselines",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("-c bad=") && err.contains("loading the checkpoint"),
        "{err}"
    );
    assert!(
        !err.contains("whole-sequence AME"),
        "evaluated first: {err}"
    );
    assert!(!json.exists());
}

/// A Kinect-15 model on an ExPI folder: refused, saying how to evaluate it on the takes
/// retargeted (eval does not retarget a dataset's test set behind the user's back).
#[cfg(feature = "model")]
#[test]
fn eval_of_a_model_for_another_layout_says_how_to_retarget() {
    use topoformer_core::LayoutId;

    let dir = scratch("eval-other-layout");
    let takes = dir.join("takes");
    let _ = std::fs::remove_dir_all(&takes);
    for (n, seed) in [(1, 3), (2, 4), (3, 5)] {
        walk_take(
            &takes.join(format!("pairA/05-shaking-hands-{n}.json")),
            LayoutId::Expi,
            15.0,
            "05-shaking-hands",
            30,
            seed,
        );
    }
    let shipped = shipped_model();
    fails_with(
        &[
            "eval",
            "--data",
            takes.to_str().unwrap(),
            "-c",
            &format!("sbu={}", shipped.display()),
        ],
        &[
            "the model is for layout kinect15, the data is expi",
            "topoformer convert FILE --layout kinect15",
        ],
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
}

#[test]
fn export_bvh_keeps_input_and_output_conventions_apart() {
    use topoformer_core::datasets::bvh::{self, BvhOptions};
    use topoformer_core::skeleton::Axis;

    let dir = scratch("export-bvh");
    let sample = sample_file(&dir);
    let s = sample.to_str().unwrap();
    let path = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let take = synthetic::handshake().unwrap();
    // Blender's convention (metres, Z up) out; then that file in, the BVH convention out:
    // --bvh-unit / --bvh-up describe the input, --unit / --up the written files.
    let blender = path("leader-m-z.bvh");
    let out = topoformer(&[
        "export-bvh",
        s,
        "--leader",
        &blender,
        "--unit",
        "1",
        "--up",
        "z",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let back = path("leader-cm-y.bvh");
    let out = topoformer(&[
        "export-bvh",
        &blender,
        "--bvh-unit",
        "1",
        "--bvh-up",
        "z",
        "--leader",
        &back,
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    for (file, unit, up) in [(&blender, 1.0, Axis::Z), (&back, 0.01, Axis::Y)] {
        let options = BvhOptions {
            unit_to_metres: unit,
            up,
            ..BvhOptions::default()
        };
        let read = bvh::read_people(Path::new(file), &options).unwrap();
        let gap = topoformer_core::rig::max_distance(read.people[0].view(), take.leader.view());
        assert!(gap < 1e-4, "{file}: {gap} m");
    }
    // The input options on a file that is not BVH are refused, not taken for the output's.
    fails_with(
        &[
            "export-bvh",
            s,
            "--leader",
            &path("x.bvh"),
            "--bvh-unit",
            "1",
        ],
        &["--bvh-unit"],
    );
    // A one-person file gives its leader, and has no follower.
    fails_with(
        &[
            "export-bvh",
            &blender,
            "--bvh-unit",
            "1",
            "--bvh-up",
            "z",
            "--follower",
            &path("f.bvh"),
        ],
        &["holds one person", "--follower"],
    );
    // One file under two spellings, before it exists.
    let twice = format!("{}/./twice.bvh", dir.display());
    fails_with(
        &[
            "export-bvh",
            s,
            "--leader",
            &path("twice.bvh"),
            "--follower",
            &twice,
        ],
        &["name the same file"],
    );
    fails_with(
        &[
            "export-bvh",
            s,
            "--leader",
            &path("u.bvh"),
            "--unit",
            "1e-310",
        ],
        &["--unit"],
    );
    assert!(!dir.join("x.bvh").exists() && !dir.join("f.bvh").exists());
    assert!(!dir.join("twice.bvh").exists() && !dir.join("u.bvh").exists());
}
