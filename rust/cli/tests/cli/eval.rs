//! `eval`: its arguments, checkpoints loaded before any is evaluated, the rows and tables
//! it writes, and checkpoints of another frame rate or layout than the data.

use std::path::Path;

use crate::helpers::{
    fails_with, refused_value, scratch, shipped_model, stderr, takes_folder, topoformer,
    train_tiny, walk_take, whole_sequence_ame, write_take,
};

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
    refused_value(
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
        "foo",
        &["parallel", "autoregressive"],
    );
    refused_value(
        &["eval", "--data", missing, "-c", m, "--decoding", "foo"],
        "foo",
        &["both", "parallel", "autoregressive"],
    );
    refused_value(
        &[
            "eval",
            "--data",
            missing,
            "-c",
            m,
            "--protocol",
            "sbu-fold6",
        ],
        "sbu-fold6",
        &["sbu-fold1", "sbu-fold5"],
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
    refused_value(
        &["eval", "--data", missing, "--backend", "foo"],
        "foo",
        &[topoformer_model::CpuBackend::default_backend()
            .unwrap()
            .as_str()],
    );
    assert!(!Path::new(x).exists());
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
