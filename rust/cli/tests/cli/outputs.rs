//! Where the commands write: an output that is (or would be read as) an input, symbolic
//! links and named pipes, the extensions outputs are read back by, outputs that cannot be
//! written, and a closed stdout or stderr.

use std::process::Command;

use topoformer_core::datasets::interchange;

use crate::helpers::{
    fails_with, sample_file, scratch, shipped_model, stderr, takes_folder, topoformer,
    train_tiny_ok, walk_take,
};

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
    // Also into a folder of it that is yet to be made (it used to pass, the folder's path
    // resolving to nothing, and the report was written among the takes).
    let deeper = takes.join("reports/new/results.json");
    fails_with(
        &["eval", "--data", t, "--json", deeper.to_str().unwrap()],
        &["--json", "inside the takes folder"],
    );
    assert!(!takes.join("reports").exists());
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
    train_tiny_ok(t, &checkpoint, &["--max-steps", "1"]);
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

/// An output under an existing file: one message from every command, naming the output
/// and the file in its way; an output in a folder that takes no file names that folder.
#[cfg(feature = "model")]
#[test]
fn an_output_under_a_file_gets_one_message_from_every_command() {
    let dir = scratch("under-file");
    let sample = sample_file(&dir);
    let s = sample.to_str().unwrap();
    let m = shipped_model();
    let m = m.to_str().unwrap();
    let under = |name: &str| format!("{s}/{name}");
    let (json, csv, glb, bvh, ckpt) = (
        under("x.json"),
        under("x.csv"),
        under("x.glb"),
        under("x.bvh"),
        under("x.safetensors"),
    );
    let commands: [Vec<&str>; 6] = [
        vec!["convert", s, "-o", &json],
        vec!["gli", s, "-o", &csv],
        vec!["export-gltf", s, "-o", &glb],
        vec!["export-bvh", s, "--leader", &bvh],
        vec!["predict", "--checkpoint", m, "--input", s, "-o", &json],
        vec!["train", "--data", s, "--output", &ckpt],
    ];
    for args in commands {
        let out = args.last().unwrap().to_string();
        let expected = format!("cannot create the folder of {out}: {s} is a file");
        let err = fails_with(&args, &[&expected]);
        assert!(!err.contains("os error"), "{err}");
    }
    #[cfg(target_os = "linux")]
    fails_with(
        &["convert", s, "-o", "/proc/x.json"],
        &["/proc/x.json: cannot write a file in /proc"],
    );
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

/// SIGINT, SIGTERM and SIGHUP during a write: the process ends as killed by the signal,
/// the output is untouched and no hidden temporary file is left beside it. (The write of a
/// 100-MB GLB takes a few hundred milliseconds; the signal is sent once its temporary file
/// exists, and a run that finishes before it is seen is tried again.)
#[cfg(unix)]
#[test]
fn a_terminating_signal_during_a_write_leaves_no_temporary_file() {
    use std::os::unix::process::ExitStatusExt;
    use std::time::{Duration, Instant};

    let dir = scratch("signals");
    let mut take = topoformer_core::datasets::synthetic::handshake().unwrap();
    let tile = |a: &ndarray::Array3<f32>| {
        let views: Vec<_> = (0..1100).map(|_| a.view()).collect();
        ndarray::concatenate(ndarray::Axis(0), &views).unwrap()
    };
    (take.leader, take.follower) = (tile(&take.leader), tile(&take.follower));
    let input = dir.join("long.json");
    interchange::write(&input, &take).unwrap();
    let output = dir.join("long.glb");
    std::fs::write(&output, b"the earlier export").unwrap();
    let temporaries = || {
        std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| {
                e.file_name()
                    .to_string_lossy()
                    .starts_with(".long.glb.tmp-")
            })
            .count()
    };
    for (signal, name) in [(2, "SIGINT"), (15, "SIGTERM"), (1, "SIGHUP")] {
        let mut caught = false;
        for _attempt in 0..5 {
            let mut child = Command::new(env!("CARGO_BIN_EXE_topoformer"))
                .args(["export-gltf", input.to_str().unwrap(), "-o"])
                .arg(&output)
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .unwrap();
            let started = Instant::now();
            while temporaries() == 0 && started.elapsed() < Duration::from_secs(60) {
                if child.try_wait().unwrap().is_some() {
                    break;
                }
                std::thread::sleep(Duration::from_micros(200));
            }
            if child.try_wait().unwrap().is_some() {
                // Done before the temporary file was seen: restore the output, try again.
                std::fs::write(&output, b"the earlier export").unwrap();
                continue;
            }
            let pid = child.id() as i32;
            assert_eq!(unsafe { libc::kill(pid, signal) }, 0);
            let status = child.wait().unwrap();
            caught = true;
            assert_eq!(status.signal(), Some(signal), "{name}: {status:?}");
            assert_eq!(temporaries(), 0, "{name} left a temporary file");
            // The rename may have come first; otherwise the earlier file is intact.
            let now = std::fs::read(&output).unwrap();
            assert!(
                now == b"the earlier export" || now.starts_with(b"glTF"),
                "{name}: the output is neither the earlier one nor a whole GLB"
            );
            std::fs::write(&output, b"the earlier export").unwrap();
            break;
        }
        assert!(
            caught,
            "{name}: the write was never seen under way in 5 runs"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
