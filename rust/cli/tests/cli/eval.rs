//! `eval`: its arguments, checkpoints loaded before any is evaluated, the rows and tables
//! it writes, and checkpoints of another frame rate or layout than the data.

use std::path::Path;

use crate::helpers::{
    eval_json, fails_with, metrics_json, refused_value, scratch, shipped_model, stderr, succeeds,
    takes_folder, takes_folder_at, topoformer, train_tiny, train_tiny_ok, walk_take,
    whole_sequence_ame, write_take,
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
    train_tiny_ok(t, &good, &["--epochs", "1"]);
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
        // Refused when its metadata is read, where the weights' shapes are checked against
        // the config, before any network is built.
        err.contains("-c bad=") && err.contains("weights do not match the stored config"),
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

/// A class the protocol tests none of (every take of it in training: `split.csv` lists
/// them for training only, or the cross-trial rule trains on a class's only take) is in no
/// per-class report and not averaged across actions: `eval` says so on stderr, in the
/// markdown and in the JSON (`empty_classes`, `notes`), naming the class, its takes and
/// why; `train` says so beforehand. (The class used to vanish from the tables unsaid.)
#[cfg(feature = "model")]
#[test]
fn eval_notes_a_class_with_no_test_take() {
    let dir = scratch("eval-untested-class");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let mut csv = String::from("take,split\n");
    for group in ["pairA", "pairB"] {
        for n in 1..=2 {
            let greet = if group == "pairA" { "train" } else { "test" };
            csv.push_str(&format!(
                "{group}/greet-{n},{greet}\n{group}/shove-{n},train\n"
            ));
        }
    }
    std::fs::write(takes.join("split.csv"), csv).unwrap();
    let note = "class 'shove' has no test take under takes-split: split.csv lists its 4 takes \
                for training only; eval scores nothing of it, and the means across actions \
                average 1 of the 2 classes";
    let markdown = dir.join("e.md");
    let (out, report) = eval_json(
        &["--data", t, "--markdown", markdown.to_str().unwrap()],
        &dir.join("e.json"),
    );
    assert!(
        stderr(&out).contains(&format!("note: {note}")),
        "{}",
        stderr(&out)
    );
    assert_eq!(
        report["empty_classes"],
        serde_json::json!([{
            "class": "shove",
            "train_takes": 4,
            "why": "split.csv lists its 4 takes for training only",
        }])
    );
    assert!(
        report["notes"]
            .as_array()
            .unwrap()
            .iter()
            .any(|n| n == note),
        "{}",
        report["notes"]
    );
    for row in report["results"].as_array().unwrap() {
        assert_eq!(row["class_mean"]["classes"], 1, "{}", row["name"]);
        assert!(row["per_class"].get("shove").is_none(), "{}", row["name"]);
    }
    let table = std::fs::read_to_string(&markdown).unwrap();
    assert!(table.contains(&format!("Note: {note}.")), "{table}");
    let out = train_tiny(t, &dir.join("m.safetensors"), &["--max-steps", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains(
            "note: class 'shove' has no test take under takes-split (split.csv lists its 4 \
             takes for training only): `eval` will score nothing of it"
        ),
        "{}",
        stderr(&out)
    );

    // The cross-trial rule: a class of one take is trained on, never tested.
    std::fs::remove_file(takes.join("split.csv")).unwrap();
    write_take(&takes, "pairA/wave-1", "wave", 15.0);
    let (out, report) = eval_json(&["--data", t], &dir.join("e.json"));
    assert!(
        stderr(&out).contains(
            "note: class 'wave' has no test take under takes-ct: takes-ct trains on its 1 take \
             (the 7:3 rule tests a class's later takes, from 2 takes of the class on); eval \
             scores nothing of it, and the means across actions average 2 of the 3 classes"
        ),
        "{}",
        stderr(&out)
    );
    assert_eq!(report["empty_classes"][0]["class"], "wave");
    assert_eq!(report["empty_classes"][0]["train_takes"], 1);
    // Every class tested: nothing noted.
    std::fs::remove_file(takes.join("pairA/wave-1.json")).unwrap();
    let (out, report) = eval_json(&["--data", t], &dir.join("e.json"));
    assert!(!stderr(&out).contains("no test take"), "{}", stderr(&out));
    assert_eq!(report["empty_classes"], serde_json::json!([]));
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
    train_tiny_ok(t, &checkpoint, &["--max-steps", "1", "--val-fraction", "0"]);
    let mut csv = String::from("take,split\n");
    for (group, split) in [("pairA", "train"), ("pairB", "test")] {
        for take in ["greet-1", "greet-2", "shove-1", "shove-2"] {
            csv.push_str(&format!("{group}/{take},{split}\n"));
        }
    }
    std::fs::write(takes.join("split.csv"), csv).unwrap();
    let markdown = dir.join("t.md");
    let c = format!("leaky={}", checkpoint.display());
    let (_, report) = eval_json(
        &[
            "--data",
            t,
            "-c",
            &c,
            "--markdown",
            markdown.to_str().unwrap(),
        ],
        &dir.join("t.json"),
    );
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
    let (takes25, takes15) = (
        takes_folder_at(&dir, "takes25", 25.0),
        takes_folder_at(&dir, "takes15", 15.0),
    );
    let checkpoint = dir.join("m25.safetensors");
    let _ = std::fs::remove_dir_all(dir.join("m25.state"));
    train_tiny_ok(
        takes25.to_str().unwrap(),
        &checkpoint,
        &["--epochs", "1", "--val-fraction", "0"],
    );
    let c = checkpoint.to_str().unwrap();
    let (out, report) = eval_json(
        &[
            "--data",
            takes15.to_str().unwrap(),
            "-c",
            &format!("m={c}"),
            "--decoding",
            "parallel",
            "--no-baselines",
        ],
        &dir.join("report.json"),
    );
    let err = stderr(&out);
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
        succeeds(&[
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
        let metrics = metrics_json(&prediction, &take);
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

/// A takes folder of random walks at 15 fps in two of the shipped model's classes, with
/// unequal test counts (3 approaching, 1 shaking hands) and lengths, so that the mean over
/// classes is not the mean over sequences; pairA trains, pairB tests (`split.csv`).
#[cfg(feature = "model")]
fn two_class_takes(dir: &Path) -> std::path::PathBuf {
    use topoformer_core::LayoutId;

    let takes = dir.join("takes");
    let _ = std::fs::remove_dir_all(&takes);
    let mut csv = String::from("take,split\n");
    let mut seed = 10;
    for (group, split) in [("pairA", "train"), ("pairB", "test")] {
        for (class, n, frames) in [
            ("01-approaching", 1, 40),
            ("01-approaching", 2, 18),
            ("01-approaching", 3, 25),
            ("05-shaking-hands", 1, 33),
        ] {
            let id = format!("{group}/{class}-{n}");
            seed += 1;
            walk_take(
                &takes.join(format!("{id}.json")),
                LayoutId::Kinect15,
                15.0,
                class,
                frames,
                seed,
            );
            csv.push_str(&format!("{id},{split}\n"));
        }
    }
    std::fs::write(takes.join("split.csv"), csv).unwrap();
    takes
}

/// `--horizons` sets the columns of every table and of the JSON (`horizons_s`, each row's
/// and class mean's horizons); a list that is not positive, finite and increasing, or a
/// horizon shorter than one frame of the data, is refused before anything is evaluated.
#[cfg(feature = "model")]
#[test]
fn eval_takes_the_horizons_asked_for() {
    let dir = scratch("eval-horizons");
    let takes = two_class_takes(&dir);
    let t = takes.to_str().unwrap();
    let (markdown, json) = (dir.join("h.md"), dir.join("h.json"));
    let (out, report) = eval_json(
        &[
            "--data",
            t,
            "--horizons",
            "0.2, 0.6,1.0,3.0",
            "--markdown",
            markdown.to_str().unwrap(),
        ],
        &json,
    );
    let table = std::fs::read_to_string(&markdown).unwrap();
    let heading = "| method | 0.2 s | 0.6 s | 1.0 s | 3.0 s |";
    assert_eq!(table.matches(heading).count(), 4, "{table}");
    assert!(!table.contains("| 1.4 s |"), "{table}");
    let seconds = |v: &serde_json::Value| -> Vec<String> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|h| {
                format!(
                    "{:.1}",
                    h.as_f64()
                        .unwrap_or_else(|| h["horizon_s"].as_f64().unwrap())
                )
            })
            .collect()
    };
    assert_eq!(seconds(&report["horizons_s"]), ["0.2", "0.6", "1.0", "3.0"]);
    for row in report["results"].as_array().unwrap() {
        assert_eq!(
            seconds(&row["report"]["horizons"]),
            ["0.2", "0.6", "1.0", "3.0"]
        );
        assert_eq!(
            seconds(&row["class_mean"]["horizons"]),
            ["0.2", "0.6", "1.0", "3.0"]
        );
    }

    // 3.0 s is past every test sequence (pairB's longest is 40 frames): its columns are
    // dashes, which a note explains (review QA s25 train, finding 8).
    let err = stderr(&out);
    assert!(
        err.contains(
            "note: no test sequence reaches horizon 3.0 s: the longest is 40 frames (2.67 s at \
             15 fps); those columns are empty"
        ),
        "{err}"
    );

    let missing = "/definitely/not/a/dataset";
    for (horizons, expected) in [
        ("0.6,0.2", "0.6 s is followed by 0.2 s"),
        ("0.2,0.2", "must increase"),
        ("0,1", "horizon 0 is not a positive, finite number"),
        ("-0.2", "horizon -0.2 is not a positive, finite number"),
        ("0.2,inf", "horizon inf is not a positive, finite number"),
        ("", "no horizon given"),
        ("0.2;0.6", "\"0.2;0.6\" is not a number of seconds"),
    ] {
        // Checked first, before the data is looked at.
        fails_with(
            &["eval", "--data", missing, "--horizons", horizons],
            &["--horizons", expected],
        );
    }
    // 0.03 s is no frame at 15 fps: refused once the data's rate is known, before scoring.
    let err = fails_with(
        &[
            "eval",
            "--data",
            t,
            "--horizons",
            "0.03,1",
            "--json",
            json.to_str().unwrap(),
        ],
        &["--horizons", "shorter than one frame at 15 fps"],
    );
    assert!(!err.contains("whole-sequence AME"), "{err}");
}

/// Every JSON row has, beside the figures over sequences, each class's report and their
/// mean, the spread and each sequence's figures, the AIF's counts and the checkpoint it
/// came from — consistent with one another; the markdown adds the JME table and the table
/// averaged across classes, with its class counts.
#[cfg(feature = "model")]
#[test]
fn eval_reports_classes_sequences_spread_and_sources() {
    let dir = scratch("eval-classes");
    let takes = two_class_takes(&dir);
    let t = takes.to_str().unwrap();
    let markdown = dir.join("c.md");
    let shipped = shipped_model();
    let given = format!("sbu={}", shipped.display());
    let (out, report) = eval_json(
        &[
            "--data",
            t,
            "-c",
            &given,
            "--decoding",
            "parallel",
            "--markdown",
            markdown.to_str().unwrap(),
        ],
        &dir.join("c.json"),
    );
    // The handshake's one test take (33 frames) ends before 2.4 s (36 frames), which the
    // 40-frame approach reaches: from there the means across actions are the approach's
    // alone, which the count row shows and this note names.
    let dropping = "the means across actions average fewer classes at the later horizons, a \
                    class dropping out at the first its test takes do not reach: \
                    '05-shaking-hands' from 2.4 s, its longest test take being 33 frames (2.20 \
                    s at 15 fps)";
    assert!(stderr(&out).contains(dropping), "{}", stderr(&out));
    assert!(
        report["notes"]
            .as_array()
            .unwrap()
            .iter()
            .any(|n| n == dropping),
        "{}",
        report["notes"]
    );
    assert_eq!(report["empty_classes"], serde_json::json!([]));
    let rows = report["results"].as_array().unwrap();
    assert_eq!(rows.len(), 5, "the model and four baselines");
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    for row in rows {
        let name = row["name"].as_str().unwrap();
        let per_sequence = row["per_sequence"].as_array().unwrap();
        let ids: Vec<&str> = per_sequence
            .iter()
            .map(|s| s["id"].as_str().unwrap())
            .collect();
        assert_eq!(
            ids,
            [
                "pairB/01-approaching-1",
                "pairB/01-approaching-2",
                "pairB/01-approaching-3",
                "pairB/05-shaking-hands-1"
            ],
            "{name}"
        );
        assert_eq!(per_sequence[3]["class"], "05-shaking-hands");
        assert_eq!(per_sequence[1]["frames"], 18);
        // The whole-sequence means are the means of the sequences' own.
        let ame: Vec<f64> = per_sequence.iter().map(|s| f(&s["ame_mean"])).collect();
        let jme: Vec<f64> = per_sequence.iter().map(|s| f(&s["jme_mean"])).collect();
        assert!(
            (mean(&ame) - f(&row["report"]["ame_mean"])).abs() < 1e-6,
            "{name}"
        );
        assert!(
            (mean(&jme) - f(&row["report"]["jme_mean"])).abs() < 1e-6,
            "{name}"
        );
        // Their sample standard deviation.
        let std = |v: &[f64]| {
            let m = mean(v);
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
        };
        assert_eq!(row["spread"]["sequences"], 4);
        assert!(
            (std(&ame) - f(&row["spread"]["ame_std"])).abs() < 1e-6,
            "{name}"
        );
        assert!(
            (std(&jme) - f(&row["spread"]["jme_std"])).abs() < 1e-6,
            "{name}"
        );
        // The class mean is the mean of the classes' reports, which are their sequences'.
        let per_class = row["per_class"].as_object().unwrap();
        assert_eq!(
            per_class.keys().collect::<Vec<_>>(),
            ["01-approaching", "05-shaking-hands"]
        );
        assert_eq!(per_class["01-approaching"]["sequences"], 3);
        assert!((f(&per_class["01-approaching"]["ame_mean"]) - mean(&ame[..3])).abs() < 1e-6);
        let classes: Vec<f64> = per_class.values().map(|c| f(&c["ame_mean"])).collect();
        let class_mean = &row["class_mean"];
        assert_eq!(class_mean["classes"], 2);
        assert!(
            (mean(&classes) - f(&class_mean["ame_mean"])).abs() < 1e-6,
            "{name}"
        );
        assert!(
            (f(&class_mean["ame_mean"]) - mean(&ame)).abs() > 1e-6,
            "{name}: no weighting"
        );
        for (k, h) in class_mean["horizons"]
            .as_array()
            .unwrap()
            .iter()
            .enumerate()
        {
            let reaching: Vec<f64> = per_class
                .values()
                .filter(|c| c["horizons"][k]["sequences"].as_u64().unwrap() > 0)
                .map(|c| f(&c["horizons"][k]["ame_at"]))
                .collect();
            assert_eq!(
                h["classes"].as_u64().unwrap() as usize,
                reaching.len(),
                "{name}"
            );
            if reaching.is_empty() {
                assert!(h["ame_at"].is_null());
            } else {
                assert!((mean(&reaching) - f(&h["ame_at"])).abs() < 1e-6, "{name}");
            }
        }
        // The AIF's counts: events over the 39 + 17 + 24 + 32 transitions.
        assert_eq!(row["aif_transitions"], 112, "{name}");
        let rate = row["aif_flagged"].as_u64().unwrap() as f64 / 112.0;
        assert!((rate - f(&row["aif"])).abs() < 1e-6, "{name}");
        assert!(
            row["predictions"].is_null(),
            "no --export-predictions: {name}"
        );
    }
    let model = &rows[0];
    assert_eq!(model["checkpoint"], shipped.display().to_string());
    assert_eq!(model["checkpoint_summary"]["ablation"], "full");
    assert_eq!(model["checkpoint_summary"]["config"]["d_model"], 256);
    assert!(rows[1]["checkpoint"].is_null() && rows[1]["checkpoint_summary"].is_null());

    let table = std::fs::read_to_string(&markdown).unwrap();
    let lines: Vec<&str> = table.lines().collect();
    let under = |heading: &str, row: &str| -> String {
        let from = lines
            .iter()
            .position(|l| l.starts_with(heading))
            .unwrap_or_else(|| panic!("no {heading:?} in {table}"));
        lines[from..]
            .iter()
            .find(|l| l.starts_with(row))
            .unwrap_or_else(|| panic!("no {row:?} under {heading:?} in {table}"))
            .to_string()
    };
    let mm = |v: &serde_json::Value| format!("{:.1}", f(v) * 1000.0);
    // The cells of a row (its name marked † here: the shipped model trained on SBU).
    let cells =
        |line: String| -> Vec<String> { line.split('|').map(|c| c.trim().to_string()).collect() };
    let model_row = "| sbu (parallel)";
    let jme = cells(under("JME (mm) at the prediction horizon", model_row));
    assert_eq!(
        jme[2],
        mm(&model["report"]["horizons"][0]["jme_at"]),
        "{table}"
    );
    assert_eq!(jme[12], mm(&model["report"]["jme_mean"]), "{table}");
    // 0.2 s to 1.0 s: both classes; 1.4 s (21 frames): the 40- and 25-frame approaches and
    // the 33-frame handshake; 2.4 s (36 frames): the 40-frame approach alone.
    let across = "AME (mm) averaged across actions (the paper's tables)";
    assert_eq!(
        under(across, "| *classes* |"),
        "| *classes* | *2* | *2* | *2* | *2* | *2* | *1* | *0* | *0* | *0* | *0* | *2* |"
    );
    let by_class = cells(under(across, model_row));
    assert_eq!(
        by_class[2],
        mm(&model["class_mean"]["horizons"][0]["ame_at"]),
        "{table}"
    );
    assert_eq!(
        by_class[12],
        mm(&model["class_mean"]["ame_mean"]),
        "{table}"
    );
}

/// `--export-predictions DIR` writes every row's prediction of every test sequence as an
/// interchange take marked as predicted, with the leader as evaluated, and the test
/// sequences as scored under DIR/ground-truth: `metrics` on the two gives the row's figure
/// of the sequence. A DIR inside --data, and a checkpoint name that cannot name a folder,
/// are refused before anything is evaluated.
#[cfg(feature = "model")]
#[test]
fn eval_exports_every_rows_predictions() {
    use topoformer_core::datasets::interchange;
    use topoformer_core::interaction::is_predicted_source;

    let dir = scratch("eval-export-predictions");
    let takes = two_class_takes(&dir);
    let t = takes.to_str().unwrap();
    let predictions = dir.join("predictions");
    let _ = std::fs::remove_dir_all(&predictions);
    let shipped = format!("sbu={}", shipped_model().display());
    let (_, report) = eval_json(
        &[
            "--data",
            t,
            "-c",
            &shipped,
            "--export-predictions",
            predictions.to_str().unwrap(),
        ],
        &dir.join("e.json"),
    );
    let truth = predictions.join("ground-truth");
    assert_eq!(report["ground_truth"], truth.display().to_string());
    let rows = report["results"].as_array().unwrap();
    let folders: Vec<&str> = rows
        .iter()
        .map(|r| r["predictions"].as_str().unwrap())
        .collect();
    let under = |name: &str| predictions.join(name).display().to_string();
    assert_eq!(
        folders,
        [
            under("sbu-parallel"),
            under("sbu-autoregressive"),
            under("baseline-mean-training-pose"),
            under("baseline-class-mean-pose"),
            under("baseline-class-median-pose"),
            under("baseline-mirrored-leader"),
        ]
    );
    for row in rows {
        for sequence in row["per_sequence"].as_array().unwrap() {
            let id = sequence["id"].as_str().unwrap();
            let predicted =
                Path::new(row["predictions"].as_str().unwrap()).join(format!("{id}.json"));
            let truth_file = truth.join(format!("{id}.json"));
            let take = interchange::read(&predicted).unwrap();
            let original = interchange::read(&takes.join(format!("{id}.json"))).unwrap();
            assert!(is_predicted_source(&take.source), "{}", take.source);
            assert!(take.source.contains(id), "{}", take.source);
            assert_eq!(take.leader, original.leader, "{id}: the leader as given");
            assert_eq!(take.action, original.action);
            assert_eq!(take.fps, 15.0);
            assert_ne!(
                take.follower, original.follower,
                "{id}: the follower predicted"
            );
            let scored = interchange::read(&truth_file).unwrap();
            assert!(!is_predicted_source(&scored.source), "{}", scored.source);
            let metrics = metrics_json(&predicted, &truth_file);
            let (a, b) = (
                metrics["errors"]["ame_mean"].as_f64().unwrap(),
                sequence["ame_mean"].as_f64().unwrap(),
            );
            assert!(
                (a - b).abs() < 1e-6,
                "{id} of {}: {a} against {b}",
                row["name"]
            );
        }
    }
    let model_row = rows[0]["predictions"].as_str().unwrap();
    assert!(
        interchange::read(&Path::new(model_row).join("pairB/05-shaking-hands-1.json"))
            .unwrap()
            .source
            .contains("-c sbu="),
    );

    // Refused before any work: inside the data (also where its folders do not exist yet),
    // and names that are no folder names.
    let inside = takes.join("pairB/new");
    fails_with(
        &[
            "eval",
            "--data",
            t,
            "-c",
            &shipped,
            "--export-predictions",
            inside.to_str().unwrap(),
        ],
        &["--export-predictions", "is inside --data"],
    );
    assert!(!inside.exists());
    let elsewhere = dir.join("refused");
    for name in ["a/b", "..", ".hidden", "a:b"] {
        let c = format!("{name}={}", shipped_model().display());
        let err = fails_with(
            &[
                "eval",
                "--data",
                t,
                "-c",
                &c,
                "--export-predictions",
                elsewhere.to_str().unwrap(),
            ],
            &["--checkpoint", "cannot be"],
        );
        assert!(!err.contains("whole-sequence AME"), "{err}");
    }
    let (upper, lower) = (
        format!("A={}", shipped_model().display()),
        format!("a={}", shipped_model().display()),
    );
    fails_with(
        &[
            "eval",
            "--data",
            t,
            "-c",
            &upper,
            "-c",
            &lower,
            "--export-predictions",
            elsewhere.to_str().unwrap(),
        ],
        &["ignores case"],
    );
    assert!(!elsewhere.exists());
    let file = dir.join("e.json");
    fails_with(
        &[
            "eval",
            "--data",
            t,
            "--export-predictions",
            file.to_str().unwrap(),
        ],
        &["--export-predictions", "is a file"],
    );
    // Data in a folder that would be written: by its name, or through a link.
    let holder = dir.join("holder");
    let _ = std::fs::remove_dir_all(&holder);
    std::fs::create_dir_all(&holder).unwrap();
    let named = holder.join("ground-truth");
    std::fs::rename(two_class_takes(&holder), &named).unwrap();
    let (n, h) = (named.to_str().unwrap(), holder.to_str().unwrap());
    fails_with(
        &["eval", "--data", n, "--export-predictions", h],
        &["is inside ground-truth, one of the folders it writes"],
    );
    #[cfg(unix)]
    {
        let linked = dir.join("linked");
        let _ = std::fs::remove_dir_all(&linked);
        std::fs::create_dir_all(&linked).unwrap();
        std::os::unix::fs::symlink(&takes, linked.join("ground-truth")).unwrap();
        let err = fails_with(
            &[
                "eval",
                "--data",
                t,
                "--export-predictions",
                linked.to_str().unwrap(),
            ],
            &["would be written inside --data"],
        );
        assert!(!err.contains("whole-sequence AME"), "{err}");
    }
}
