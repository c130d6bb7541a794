//! `export-bvh`: the conventions (unit, up axis) of a BVH input kept apart from those of the
//! written files.

use std::path::Path;

use topoformer_core::datasets::synthetic;

use crate::helpers::{fails_with, sample_file, scratch, stderr, topoformer};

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

/// `export-gltf --no-flags` with an option that only makes flags is a contradiction clap
/// refuses (exit code 2), as `eval --f16` without `--export`, rather than ignoring it (even
/// a ground truth that does not exist used to pass).
#[test]
fn export_gltf_no_flags_refuses_the_options_of_flags() {
    let dir = scratch("no-flags");
    let sample = sample_file(&dir);
    let s = sample.to_str().unwrap();
    let glb = dir.join("x.glb");
    let g = glb.to_str().unwrap();
    for extra in [
        vec!["--ground-truth", "/does/not/exist.json"],
        vec!["--threshold", "0.3"],
    ] {
        let mut args = vec!["export-gltf", s, "-o", g, "--no-flags"];
        args.extend(&extra);
        let out = topoformer(&args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("cannot be used with"), "{err}");
        assert!(err.contains(extra[0]), "{err}");
    }
    assert!(!glb.exists());
    let out = topoformer(&["export-gltf", s, "-o", g, "--no-flags"]);
    assert!(out.status.success(), "{}", stderr(&out));
}

/// QA C5: `export-gltf --ground-truth` of another frame count says so plainly, as
/// `metrics` does, not the library's "shape mismatch: predicted GLI is [29, 6, 6] …".
#[test]
fn export_gltf_names_a_ground_truth_of_another_length() {
    use ndarray::s;
    use topoformer_core::datasets::interchange;

    let dir = scratch("gltf-gt-length");
    let gt = sample_file(&dir);
    let take = interchange::read(&gt).unwrap();
    let short = topoformer_core::Interaction::new(
        take.layout,
        take.fps,
        take.action.clone(),
        "first frames",
        take.leader.slice(s![..29, .., ..]).to_owned(),
        take.follower.slice(s![..29, .., ..]).to_owned(),
    )
    .unwrap();
    let pred = dir.join("short.json");
    interchange::write(&pred, &short).unwrap();
    let glb = dir.join("x.glb");
    let (p, g) = (pred.to_str().unwrap(), gt.to_str().unwrap());
    for args in [
        vec![
            "export-gltf",
            p,
            "--ground-truth",
            g,
            "-o",
            glb.to_str().unwrap(),
        ],
        vec!["metrics", "--prediction", p, "--ground-truth", g],
    ] {
        let err = fails_with(
            &args,
            &[&format!("{p} has 29 frames but {g} has {}", take.frames())],
        );
        assert!(!err.contains("shape mismatch"), "{err}");
    }
    assert!(!glb.exists());
}
