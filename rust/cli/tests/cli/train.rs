//! `train`: its arguments, the default recipe, training beside the takes, `--swap-roles`,
//! validation, `--resume`, the recorded command, and forks (`--init-from`) averaged with
//! `average` or kept whole with `ensemble`.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use topoformer_core::datasets::{interchange, synthetic};

use crate::common;
use crate::helpers::{
    eval_json, fails_with, refused_value, scratch, stderr, takes_folder, topoformer, train_tiny,
    train_tiny_ok, whole_sequence_ame, write_take, TinyTrain,
};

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
    let options: [(&str, &str, &str); 16] = [
        ("--lr", "nan", "--lr must be a positive"),
        ("--lr", "-1", "--lr must be a positive"),
        (
            "--adam-epsilon",
            "0",
            "--adam-epsilon must be a positive number, got 0",
        ),
        (
            "--adam-epsilon",
            "nan",
            "--adam-epsilon must be a positive number, got NaN",
        ),
        (
            "--adam-epsilon",
            "-1",
            "--adam-epsilon must be a positive number, got -1",
        ),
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
    ];
    for (option, value, expected) in options {
        fails_with(
            &["train", "--data", missing, "--output", ok, option, value],
            &[expected],
        );
    }
    // Options with a fixed set of values: clap's refusal, exit code 2, listing them.
    let backends: Vec<&str> = topoformer_model::CpuBackend::available()
        .into_iter()
        .map(topoformer_model::CpuBackend::as_str)
        .collect();
    let choices: [(&str, &[&str]); 7] = [
        ("--loss", &["aligned", "root-relative", "distance", "mpjpe"]),
        ("--class-prior-start", &["mean", "median"]),
        ("--decoding", &["parallel", "autoregressive"]),
        ("--backend", &backends),
        ("--ablation", &["full", "no-tst", "mlp-pe"]),
        (
            "--normalisation",
            &["leader-mean-facing", "first-person-facing"],
        ),
        ("--protocol", &["sbu-interformer", "sbu-fold5", "takes-ct"]),
    ];
    for (option, listed) in choices {
        refused_value(
            &["train", "--data", missing, "--output", ok, option, "foo"],
            "foo",
            listed,
        );
    }
    // The libraries' aliases and spellings still parse (the run fails on the data).
    for (option, value) in [
        ("--protocol", "SBU_FOLD2"),
        ("--normalisation", "leadermeanfacing"),
        ("--decoding", "ar"),
    ] {
        fails_with(
            &["train", "--data", missing, "--output", ok, option, value],
            &[missing],
        );
    }
    assert!(!dir.join("m.safetensors").exists());
    assert!(!dir.join("new").exists());
}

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
    train_tiny_ok(sbu, &checkpoint, &["--epochs", "1", "--max-steps", "3"]);
    let (_, report) = eval_json(
        &[
            "--data",
            sbu,
            "-c",
            &format!("tiny={}", checkpoint.display()),
        ],
        &dir.join("eval.json"),
    );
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
    let out = TinyTrain::new(t, &checkpoint)
        .width("16", "64")
        .args(&["--resume"])
        .output();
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
    train_tiny_ok(takes.to_str().unwrap(), &checkpoint, &by_groups);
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

/// H2 and L1: `--resume` says where it resumes, and refuses a state written for other
/// classes (a class renamed in the folder) or another protocol, naming the difference.
#[cfg(feature = "model")]
#[test]
fn resume_refuses_other_classes_or_protocol_and_says_where_it_resumes() {
    let dir = scratch("resume-data");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let checkpoint = dir.join("m.safetensors");
    let _ = std::fs::remove_dir_all(dir.join("m.state"));
    train_tiny_ok(t, &checkpoint, &["--epochs", "1"]);
    // Not --quiet: the resume line is printed (on stderr, which is not a terminal here).
    let resume = |data: &str, extra: &[&str]| {
        TinyTrain::new(data, &checkpoint)
            .loud()
            .args(&["--resume", "--epochs", "2"])
            .args(extra)
            .output()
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
        stderr(&out).contains("protocol: takes-ct → takes-split"),
        "{}",
        stderr(&out)
    );
    // QA C6: the state file is called the resume state, not a checkpoint.
    let state = dir.join("m.state/state.json");
    assert!(
        stderr(&out).contains(&format!(
            "error: resume state {}: was written for other training data",
            state.display()
        )),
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
    train_tiny_ok(t, &checkpoint, &["--resume", "--epochs", "5"]);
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
        described.contains("1 epoch, 4 steps")
            && described.contains("stopped by --max-steps after 1 of the 3 steps of epoch 2")
            && described.contains("validation    none (no sequence held out)"),
        "{described}"
    );
    // --quiet: the resume line is a log line, said without the progress bar too.
    let checkpoint = dir.join("stopped.safetensors");
    let out = train_tiny(t, &checkpoint, &[&["--resume"][..], &flags].concat());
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
    train_tiny_ok(t, &checkpoint, &["--epochs", "1", "--backend", first]);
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
    train_tiny_ok(
        t,
        &checkpoint,
        &["--epochs", "2", "--backend", first, "--resume"],
    );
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
    train_tiny_ok(
        takes.to_str().unwrap(),
        &checkpoint,
        &["--max-steps", "1", "--swap-roles", "High Five"],
    );
    let meta = topoformer_model::checkpoint::read_meta(&checkpoint).unwrap();
    let command = meta.training["command"].as_str().unwrap().to_string();
    assert!(command.contains("--swap-roles 'High Five'"), "{command}");
    // Run again from scratch: the state left would be refused (`--resume` or `--overwrite`).
    std::fs::remove_file(&checkpoint).unwrap();
    std::fs::remove_dir_all(dir.join("m.state")).unwrap();
    let out = Command::new("sh").args(["-c", &command]).output().unwrap();
    assert!(out.status.success(), "{command}: {}", stderr(&out));
    let again = topoformer_model::checkpoint::read_meta(&checkpoint).unwrap();
    assert_eq!(
        again.data["role_swapped_classes"],
        serde_json::json!(["High Five"])
    );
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
    train_tiny_ok(
        t,
        &start,
        &[&["--epochs", "1", "--seed", "1"], &held_out[..]].concat(),
    );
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
    train_tiny_ok(
        t,
        &same_split,
        &[
            &["--epochs", "1", "--seed", "3", "--split-seed", "1"],
            &held_out[..],
        ]
        .concat(),
    );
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
            && text.contains("1 epoch,")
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
    train_tiny_ok(t, &wider, &["--epochs", "1", "--dropout", "0.3"]);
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
            && text.contains("fork2.safetensors: 1 epoch, 1 step,")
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

/// A tiny, quiet run on `data` into `output`, narrower than [`train_tiny`]'s (these runs
/// are killed, or race one another), then `extra`; not started.
fn tiny_run(data: &str, output: &Path, extra: &[&str]) -> Command {
    TinyTrain::new(data, output)
        .width("16", "32")
        .args(extra)
        .command()
}

/// A run this test started, killed when the test ends however it ends (a failed assertion
/// would otherwise leave a run of 100000 epochs behind).
struct Running(Option<std::process::Child>);

impl Running {
    fn start(command: &mut Command) -> Self {
        Running(Some(command.spawn().unwrap()))
    }

    fn id(&self) -> u32 {
        self.0.as_ref().map_or(0, std::process::Child::id)
    }

    /// Waits for its end, with what it wrote.
    fn output(mut self) -> std::process::Output {
        self.0.take().unwrap().wait_with_output().unwrap()
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(child) = &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Waits (up to a minute) until `done` holds, polling.
fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !done() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The epochs of a run's JSONL log, in order.
fn logged_epochs(log: &Path) -> Vec<u64> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["epoch"].as_u64().unwrap()
        })
        .collect()
}

/// QA s25 finding 1: a second `train` on an output a live run is writing is refused at once,
/// naming the output and the run's pid (fresh or `--resume`: both used to run alongside,
/// each epoch logged twice); once that run is killed, its lock stands in no one's way.
#[cfg(all(unix, feature = "model"))]
#[test]
fn a_second_train_on_an_output_being_written_is_refused() {
    let dir = scratch("train-lock");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let checkpoint = dir.join("m.safetensors");
    let first = Running::start(
        tiny_run(t, &checkpoint, &["--epochs", "100000"])
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    );
    let pid = first.id();
    let lock = dir.join("m.state/lock");
    wait_for("the first run's lock", || {
        std::fs::read_to_string(&lock).is_ok_and(|s| s.trim() == pid.to_string())
    });
    // Its first epoch saved, so that a fresh second run would have had something to spoil.
    wait_for("the first run's first epoch", || {
        dir.join("m.state/state.json").is_file()
    });
    for extra in [&["--epochs", "3"][..], &["--epochs", "100000", "--resume"]] {
        let out = tiny_run(t, &checkpoint, extra).output().unwrap();
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{extra:?}: {err}");
        assert!(
            err.contains(&format!(
                "error: --output {}: another `topoformer train` (pid {pid}) is writing it",
                checkpoint.display()
            )),
            "{extra:?}: {err}"
        );
        // Refused before loading the data.
        assert!(!err.contains("loading"), "{err}");
    }
    drop(first);
    // The killed run's lock file is left, its lock gone with the process.
    let out = tiny_run(t, &checkpoint, &["--epochs", "1", "--resume"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let epochs = logged_epochs(&dir.join("m.log.jsonl"));
    assert!(
        !epochs.is_empty() && epochs.iter().zip(1..).all(|(&e, n)| e == n),
        "each epoch once, in order: {epochs:?}"
    );
}

/// QA s25 findings 2 and 6: a run without `--resume` on an output whose state holds a
/// resumable run is refused, saying how far that run got and the two ways on, and leaves its
/// state and log as they were (they used to go at once); `--overwrite` starts over, replacing
/// them at its first save; a run stopped inside its first epoch says there is no log yet (it
/// named a log that did not exist).
#[cfg(feature = "model")]
#[test]
fn a_fresh_run_over_a_resumable_state_is_refused_without_overwrite() {
    let dir = scratch("train-overwrite");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    // 5 training takes in batches of 2: 3 steps an epoch, so 1 step stops inside the first.
    let inside_the_first_epoch = ["--batch-size", "2", "--max-steps", "1"];
    let first = dir.join("first.safetensors");
    let out = tiny_run(t, &first, &inside_the_first_epoch)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("no log yet (no epoch finished)"),
        "{}",
        stderr(&out)
    );
    assert!(!dir.join("first.log.jsonl").exists());

    let checkpoint = dir.join("m.safetensors");
    let (state, log) = (dir.join("m.state/state.json"), dir.join("m.log.jsonl"));
    let out = tiny_run(t, &checkpoint, &["--epochs", "2", "--batch-size", "2"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let (state_before, log_before) = (std::fs::read(&state).unwrap(), std::fs::read(&log).unwrap());
    let out = tiny_run(t, &checkpoint, &["--epochs", "2", "--batch-size", "2"])
        .output()
        .unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "error: --output {}: {} holds a resumable run (2 of 2 epochs done): pass --resume \
             to continue it, or --overwrite to start over",
            checkpoint.display(),
            dir.join("m.state").display()
        )),
        "{err}"
    );
    assert_eq!(std::fs::read(&state).unwrap(), state_before);
    assert_eq!(std::fs::read(&log).unwrap(), log_before);

    let mut args = vec!["--overwrite"];
    args.extend_from_slice(&inside_the_first_epoch);
    let out = tiny_run(t, &checkpoint, &args).output().unwrap();
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("note: --overwrite: the run in")
            && err.contains("(2 of 2 epochs done) and its log are replaced")
            && err.contains("no log yet (no epoch finished)"),
        "{err}"
    );
    assert!(!log.exists(), "the old run's log went with its state");
    assert_ne!(std::fs::read(&state).unwrap(), state_before);
    // Now the state is of 0 epochs and 1 step: said so.
    let out = tiny_run(t, &checkpoint, &[]).output().unwrap();
    assert!(
        stderr(&out).contains("(0 of 50 epochs done and 1 steps of epoch 1)"),
        "{}",
        stderr(&out)
    );
    let both = tiny_run(t, &checkpoint, &["--overwrite", "--resume"])
        .output()
        .unwrap();
    assert_eq!(both.status.code(), Some(2), "{}", stderr(&both));
}

/// QA s25 finding 7: where stderr is not a terminal (a batch job's log), each epoch line
/// says which epoch of how many and the time left; a run ended by SIGTERM says so in one
/// last line, with the epoch `--resume` continues from, which it then does.
#[cfg(all(unix, feature = "model"))]
#[test]
fn epoch_lines_give_position_and_eta_and_an_interrupted_run_says_how_to_go_on() {
    use std::os::unix::process::ExitStatusExt;
    let dir = scratch("train-progress");
    let takes = takes_folder(&dir);
    let t = takes.to_str().unwrap();
    let checkpoint = dir.join("m.safetensors");
    let out = tiny_run(t, &dir.join("three.safetensors"), &["--epochs", "3"])
        .output()
        .unwrap();
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("epoch")).collect();
    assert_eq!(lines.len(), 3, "{err}");
    for (n, line) in lines.iter().enumerate() {
        assert!(
            line.starts_with(&format!("epoch   {}/3: ", n + 1)),
            "{line}"
        );
        assert!(line.contains(" s elapsed"), "{line}");
        assert_eq!(
            line.contains(", ETA "),
            n < 2,
            "no time left after the last: {line}"
        );
    }

    let child = Running::start(
        tiny_run(t, &checkpoint, &["--epochs", "100000"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
    );
    let state = dir.join("m.state/state.json");
    wait_for("the run's first epoch", || state.is_file());
    // SAFETY: a signal to the child this test started and has not waited for.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let out = child.output();
    assert_eq!(out.status.signal(), Some(libc::SIGTERM));
    let err = stderr(&out);
    let last = err.lines().last().unwrap_or_default();
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&state).unwrap()).unwrap();
    let next = saved["epochs_done"].as_u64().unwrap() + 1;
    assert!(
        last.starts_with("interrupted ")
            && last.ends_with(&format!("of 100000; --resume continues from epoch {next}")),
        "{err}"
    );
    let next = next.to_string();
    let out = tiny_run(t, &checkpoint, &["--epochs", &next, "--resume"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains(&format!("resuming at epoch {next} of {next}")),
        "{}",
        stderr(&out)
    );
}

/// QA s25 finding 5: the validation hold-out keeps a training take of every class of two
/// or more (it could take all of them), and a class whose only training take it holds out
/// gets a note naming the take (it went silently).
#[cfg(feature = "model")]
#[test]
fn the_validation_hold_out_leaves_every_class_a_training_take_or_says_so() {
    let dir = scratch("train-hold-out");
    let takes = dir.join("takes");
    let _ = std::fs::remove_dir_all(&takes);
    for (id, class) in [
        ("g/solo-1", "solo"),
        ("g/pair-1", "pair"),
        ("g/pair-2", "pair"),
        ("g/pair-3", "pair"),
    ] {
        write_take(&takes, id, class, 15.0);
    }
    std::fs::write(
        takes.join("split.csv"),
        "take,split\ng/solo-1,train\ng/pair-1,train\ng/pair-2,train\ng/pair-3,test\n",
    )
    .unwrap();
    let t = takes.to_str().unwrap();
    // 90 % of 3 takes: 2 held out, the pair's both in a third of the draws.
    let (mut solo_held, mut pair_kept) = (false, false);
    for seed in 1..=6 {
        let checkpoint = dir.join(format!("s{seed}.safetensors"));
        let seed = seed.to_string();
        let out = tiny_run(
            t,
            &checkpoint,
            &[
                "--max-steps",
                "1",
                "--val-fraction",
                "0.9",
                "--split-seed",
                &seed,
            ],
        )
        .output()
        .unwrap();
        let err = stderr(&out);
        assert!(out.status.success(), "{err}");
        let meta = topoformer_model::checkpoint::read_meta(&checkpoint).unwrap();
        let ids = |field: &str| -> Vec<String> {
            serde_json::from_value(meta.data[field].clone()).unwrap()
        };
        let (trained, validation) = (ids("train_ids"), ids("validation_sequences"));
        assert!(
            trained.iter().any(|id| id.starts_with("g/pair")),
            "seed {seed}: {trained:?}"
        );
        let note = "note: --val-fraction 0.9 held out every training take of 'solo' (g/solo-1)";
        let solo = validation.contains(&"g/solo-1".to_string());
        assert_eq!(err.contains(note), solo, "seed {seed}: {err}");
        solo_held |= solo;
        pair_kept |= validation.len() == 1;
    }
    assert!(solo_held && pair_kept, "the seeds tried cover both cases");
}
