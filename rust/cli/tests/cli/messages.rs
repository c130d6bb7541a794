//! What the CLI says: help for every command (and help that matches the docs), one-line
//! errors without panics, numbers out of range, and messages in the CLI's own terms.

use std::path::{Path, PathBuf};

use topoformer_core::datasets::interchange;

use crate::helpers::{
    fails_with, refused_value, sample_file, scratch, shipped_model, stderr, topoformer,
};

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
        &["--fps 0.000001", "at least 0.01 and at most 10000 fps"],
    );
    fails_with(
        &["convert", s, "--fps", "0.02", "-o", o],
        &["--fps 0.02", "fewer than 2 frames"],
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
    // One frame: the metrics say why AIF is not given (QA F6: AME and JME are; it used to
    // be refused whole).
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
    let out = topoformer(&["metrics", "--prediction", p, "--ground-truth", p]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(
        table.contains("AIF n/a (1 frame: AIF counts GLI jumps between consecutive frames)"),
        "{table}"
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
    let predict = |option: &'static str, value: &'static str| {
        [
            "predict",
            "--checkpoint",
            m,
            "--input",
            s,
            "-o",
            o,
            option,
            value,
        ]
    };
    refused_value(
        &predict("--decoding", "foo"),
        "foo",
        &["parallel", "autoregressive"],
    );
    refused_value(
        &predict("--format", "foo"),
        "foo",
        &["expi", "chi3d", "sbu", "bvh", "interchange"],
    );
    let err = refused_value(&predict("--backend", "foo"), "foo", &[]);
    // Only the backends compiled in (wgpu is not, in the default build).
    let listed = format!(
        "[possible values: {}]",
        topoformer_model::CpuBackend::available_names()
    );
    assert!(err.contains(&listed), "{err}");
    for command in [
        vec!["export-gltf", s, "-o", "x.glb"],
        vec!["export-bvh", s, "--leader", "x.bvh"],
    ] {
        let mut args = command.clone();
        args.extend(["--input-format", "foo"]);
        refused_value(&args, "foo", &["expi", "bvh", "interchange"]);
    }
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
