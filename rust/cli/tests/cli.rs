//! End-to-end tests of the `topoformer` binary's core commands.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use topoformer_core::datasets::{interchange, synthetic};
use topoformer_core::gli::cross_gli;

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
    for command in ["info", "convert", "gli", "metrics", "export-gltf"] {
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
    let data = report["cross"]["data"]
        .as_array()
        .expect("ndarray serde layout");
    assert_eq!(data.len(), expected.len());
    for (got, want) in data.iter().zip(expected.iter()) {
        assert!((got.as_f64().unwrap() - want).abs() < 1e-12);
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
        stderr(&out).contains("pairA/fast' is kinect15 at 30 fps"),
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

/// An ExPI take with the shipped Kinect-15 model: `convert --layout kinect15` retargets it,
/// `predict` does so by itself (with a note); a map that does not exist is an error.
#[cfg(feature = "model")]
#[test]
fn an_expi_take_is_retargeted_for_the_kinect_model() {
    use topoformer_core::gli::synthetic::random_walk_pair;
    use topoformer_core::skeleton::EXPI;
    use topoformer_core::{Interaction, LayoutId};

    let dir = scratch("retarget");
    let (a, b) = random_walk_pair(&EXPI, 50, 3, 0.8);
    let take = Interaction::new(
        LayoutId::Expi,
        25.0,
        "05-shaking-hands",
        "synthetic ExPI",
        a.mapv(|v| v as f32),
        b.mapv(|v| v as f32),
    )
    .unwrap();
    let expi = dir.join("expi.json");
    interchange::write(&expi, &take).unwrap();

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
        stderr(&out).contains("from expi to the model's kinect15"),
        "{}",
        stderr(&out)
    );
    let predicted = interchange::read(&predicted).unwrap();
    assert_eq!(predicted.layout, LayoutId::Kinect15);
    assert_eq!(predicted.leader, converted.leader);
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
}
