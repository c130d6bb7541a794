//! BVH input through the `topoformer` binary (review of the BVH reader): `--bvh-unit`,
//! `--bvh-up` and `--bvh-any-height` on every command that reads a motion file, one-person
//! files for `info` and `predict`, rounded frame times.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use topoformer_core::datasets::interchange;
use topoformer_core::skeleton::KINECT15;

fn topoformer(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_topoformer"))
        .args(args)
        .output()
        .expect("the topoformer binary runs")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("topoformer-cli-bvh-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// (name, parent, offset in metres, Y up): a 1.54 m person (head 1.65 m, feet 0.11 m).
const BONES: &[(&str, Option<&str>, [f64; 3])] = &[
    ("Hips", None, [0.0, 0.0, 0.0]),
    ("Spine", Some("Hips"), [0.0, 0.1, 0.0]),
    ("Neck", Some("Spine"), [0.0, 0.4, 0.0]),
    ("Head", Some("Neck"), [0.0, 0.15, 0.0]),
    ("LeftArm", Some("Neck"), [0.18, 0.0, 0.0]),
    ("LeftForeArm", Some("LeftArm"), [0.28, 0.0, 0.0]),
    ("LeftHand", Some("LeftForeArm"), [0.25, 0.0, 0.0]),
    ("RightArm", Some("Neck"), [-0.18, 0.0, 0.0]),
    ("RightForeArm", Some("RightArm"), [-0.28, 0.0, 0.0]),
    ("RightHand", Some("RightForeArm"), [-0.25, 0.0, 0.0]),
    ("LeftUpLeg", Some("Hips"), [0.1, -0.05, 0.0]),
    ("LeftLeg", Some("LeftUpLeg"), [0.0, -0.42, 0.0]),
    ("LeftFoot", Some("LeftLeg"), [0.0, -0.42, 0.0]),
    ("RightUpLeg", Some("Hips"), [-0.1, -0.05, 0.0]),
    ("RightLeg", Some("RightUpLeg"), [0.0, -0.42, 0.0]),
    ("RightFoot", Some("RightLeg"), [0.0, -0.42, 0.0]),
];

/// A BVH file of `people` persons in `unit` metres per unit, Z up when `z_up` (as Blender's
/// exporter writes: metres, Z up, `%.6f` frame time), else Y up.
fn write_bvh(path: &Path, people: usize, unit: f64, z_up: bool, frames: usize) -> PathBuf {
    let native = |p: [f64; 3]| {
        let q = if z_up { [p[0], -p[2], p[1]] } else { p };
        q.map(|v| v / unit)
    };
    fn emit(
        i: usize,
        depth: usize,
        prefix: &str,
        native: &dyn Fn([f64; 3]) -> [f64; 3],
        out: &mut String,
    ) {
        let (name, parent, off) = BONES[i];
        let pad = "  ".repeat(depth);
        let o = native(off);
        let kw = if parent.is_none() { "ROOT" } else { "JOINT" };
        out.push_str(&format!("{pad}{kw} {prefix}{name}\n{pad}{{\n"));
        out.push_str(&format!("{pad}  OFFSET {} {} {}\n", o[0], o[1], o[2]));
        if parent.is_none() {
            out.push_str(&format!(
                "{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
            ));
        } else {
            out.push_str(&format!(
                "{pad}  CHANNELS 3 Zrotation Xrotation Yrotation\n"
            ));
        }
        let kids: Vec<usize> = (0..BONES.len())
            .filter(|&k| BONES[k].1 == Some(BONES[i].0))
            .collect();
        for k in &kids {
            emit(*k, depth + 1, prefix, native, out);
        }
        if kids.is_empty() {
            out.push_str(&format!(
                "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 0 0\n{pad}  }}\n"
            ));
        }
        out.push_str(&format!("{pad}}}\n"));
    }
    let mut text = String::from("HIERARCHY\n");
    for p in 0..people {
        emit(0, 0, if p == 0 { "" } else { "B:" }, &native, &mut text);
    }
    text.push_str(&format!("MOTION\nFrames: {frames}\nFrame Time: 0.033333\n"));
    for t in 0..frames {
        let mut values = Vec::new();
        for p in 0..people {
            let x0 = if p == 0 { -0.6 } else { 0.6 };
            let root = native([x0 + 0.02 * t as f64, 1.0, 0.0]);
            values.extend(root.iter().map(|v| format!("{v:.6}")));
            values.extend(["0", "0", "0"].map(String::from));
            for (name, _, _) in &BONES[1..] {
                let arm = if name.ends_with("ForeArm") {
                    3.0 * t as f64
                } else {
                    0.0
                };
                values.extend([format!("{arm}"), "0".into(), "0".into()]);
            }
        }
        text.push_str(&values.join(" "));
        text.push('\n');
    }
    std::fs::write(path, text).unwrap();
    path.to_path_buf()
}

const FLAGS: [&str; 4] = ["--bvh-up", "z", "--bvh-unit", "1"];

#[test]
fn every_reading_command_takes_the_bvh_unit_and_up_axis() {
    let dir = scratch("flags");
    for command in [
        "convert",
        "info",
        "export-gltf",
        "gli",
        "metrics",
        "predict",
    ] {
        let out = topoformer(&[command, "--help"]);
        let help = stdout(&out);
        for flag in ["--bvh-unit", "--bvh-up", "--bvh-any-height"] {
            if command == "predict" && !out.status.success() {
                continue; // built without the model
            }
            assert!(
                help.contains(flag),
                "{command} --help lacks {flag}:\n{help}"
            );
        }
    }
    // Blender's exporter: Z up, metres. The defaults refuse it and name the flags.
    let duo = write_bvh(&dir.join("duo.bvh"), 2, 1.0, true, 20);
    let out_json = dir.join("duo.json");
    let out = topoformer(&["convert", s(&duo), "-o", s(&out_json)]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("--bvh-up z --bvh-unit 1 ")
            && err.contains("--bvh-any-height")
            && err.contains(s(&duo)),
        "{err}"
    );
    // The CLI's flags only: Python's keywords are the module's to add.
    assert!(!err.contains("unit_to_metres"), "{err}");
    assert!(!out_json.exists());

    let mut args = vec!["convert", s(&duo), "-o", s(&out_json), "--fps", "30"];
    args.extend(FLAGS);
    let out = topoformer(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let it = interchange::read(&out_json).unwrap();
    // 0.033333 s is 30 fps, and --fps 30 keeps all 20 frames.
    assert_eq!((it.fps, it.frames()), (30.0, 20));
    let head = KINECT15.joint_index("HEAD").unwrap();
    assert!(
        (it.leader[[0, head, 2]] - 1.65).abs() < 1e-4,
        "{}",
        it.leader[[0, head, 2]]
    );

    // A pair of one-person files.
    let a = write_bvh(&dir.join("a.bvh"), 1, 1.0, true, 20);
    let b = write_bvh(&dir.join("b.bvh"), 1, 1.0, true, 20);
    let pair_json = dir.join("pair.json");
    let mut args = vec!["convert", s(&a), "--second", s(&b), "-o", s(&pair_json)];
    args.extend(FLAGS);
    let out = topoformer(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(interchange::read(&pair_json).unwrap().leader, it.leader);

    // info, export-gltf, gli and metrics read it with the flags too.
    let mut args = vec!["info", s(&duo)];
    args.extend(FLAGS);
    let out = topoformer(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("persons:   2"), "{}", stdout(&out));
    assert!(stdout(&out).contains("1.54 m, 1.54 m"), "{}", stdout(&out));
    let glb = dir.join("duo.glb");
    let mut args = vec!["export-gltf", s(&duo), "-o", s(&glb)];
    args.extend(FLAGS);
    let out = topoformer(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(glb.exists());
    let mut args = vec!["gli", s(&duo), "--pairs", "cross"];
    args.extend(FLAGS);
    assert!(topoformer(&args).status.success());
    let out = topoformer(&["gli", s(&duo)]);
    assert!(stderr(&out).contains("--bvh-up z"), "{}", stderr(&out));
    let mut args = vec![
        "metrics",
        "--prediction",
        s(&duo),
        "--ground-truth",
        s(&duo),
    ];
    args.extend(FLAGS);
    let out = topoformer(&args);
    assert!(out.status.success(), "{}", stderr(&out));

    // Bad values and flags that would change nothing are refused.
    let out = topoformer(&["convert", s(&duo), "-o", s(&out_json), "--bvh-unit", "-1"]);
    assert!(stderr(&out).contains("--bvh-unit is the metres per BVH length unit"));
    let out = topoformer(&["convert", s(&duo), "-o", s(&out_json), "--bvh-up", "w"]);
    assert!(!out.status.success());
    let out = topoformer(&[
        "convert",
        s(&out_json),
        "-o",
        s(&dir.join("x.json")),
        "--bvh-unit",
        "1",
    ]);
    assert!(
        stderr(&out).contains("applies to BVH input") && stderr(&out).contains("interchange"),
        "{}",
        stderr(&out)
    );
    // Only the flags given are named; a missing input is reported as
    // missing, not as "not BVH"; a folder is not BVH.
    assert!(
        stderr(&out).contains("error: --bvh-unit applies to BVH input;"),
        "{}",
        stderr(&out)
    );
    let out = topoformer(&[
        "convert",
        s(&out_json),
        "-o",
        s(&dir.join("x.json")),
        "--bvh-up",
        "z",
        "--bvh-any-height",
    ]);
    assert!(
        stderr(&out).contains(&format!(
            "error: --bvh-up and --bvh-any-height apply to BVH input; {} is interchange, not BVH",
            s(&out_json)
        )),
        "{}",
        stderr(&out)
    );
    for (command, name) in [
        ("convert", "nothere.json"),
        ("info", "nothere.json"),
        ("export-gltf", "nothere.txt"),
        ("convert", "nothere.tsv"),
    ] {
        let missing = dir.join(name);
        let mut args = vec![command, s(&missing)];
        // An output of the command's own extension, so that the missing input is the error.
        match command {
            "convert" => args.extend(["-o", "x.json"]),
            "export-gltf" => args.extend(["-o", "x.glb"]),
            _ => {}
        }
        args.extend(["--bvh-up", "z"]);
        let out = topoformer(&args);
        let err = stderr(&out);
        assert!(
            !out.status.success()
                && err.contains(&format!("{}: ", s(&missing)))
                && err.contains("No such file")
                && !err.contains("apply to BVH")
                && !err.contains("applies to BVH"),
            "{command} {name}: {err}"
        );
    }
    let out = topoformer(&["info", s(&dir), "--bvh-up", "z"]);
    assert!(
        stderr(&out).contains(&format!(
            "--bvh-up applies to BVH input; {} is a folder, not a BVH file",
            s(&dir)
        )),
        "{}",
        stderr(&out)
    );
    // --bvh-any-height reads the file as the defaults say, lying flat.
    let flat = dir.join("flat.json");
    let out = topoformer(&["convert", s(&duo), "-o", s(&flat), "--bvh-any-height"]);
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn info_describes_a_one_person_bvh() {
    let dir = scratch("info-one");
    let one = write_bvh(&dir.join("leader.bvh"), 1, 0.01, false, 12);
    let out = topoformer(&["info", s(&one)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    assert!(text.contains("persons:   1 (the leader only"), "{text}");
    assert!(text.contains("fps:       30 "), "{text}");
    let out = topoformer(&["info", s(&one), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["persons"], 1);
    assert_eq!(v["frames"], 12);
    assert_eq!(v["format"], "bvh");
    // convert still needs two people, and says how to give them.
    let out = topoformer(&["convert", s(&one), "-o", s(&dir.join("x.json"))]);
    let err = stderr(&out);
    assert!(
        err.contains("--second FOLLOWER.bvh") && err.contains("Follower BVH"),
        "{err}"
    );
}

#[cfg(feature = "model")]
#[test]
fn predict_takes_a_one_person_bvh_as_the_leader() {
    let dir = scratch("predict-one");
    let shipped =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/topoformer-sbu.safetensors");
    let leader = write_bvh(&dir.join("leader.bvh"), 1, 1.0, true, 20);
    let follower = write_bvh(&dir.join("follower.bvh"), 1, 1.0, true, 20);
    let out_json = dir.join("p.json");
    let base = [
        "predict",
        "--checkpoint",
        s(&shipped),
        "--input",
        s(&leader),
        "--action",
        "04-pushing",
        "-o",
        s(&out_json),
    ];
    // Without the flags: the height check, with the flags to pass.
    let out = topoformer(&base);
    assert!(
        stderr(&out).contains("--bvh-up z --bvh-unit 1 "),
        "{}",
        stderr(&out)
    );
    let mut args = base.to_vec();
    args.extend(FLAGS);
    let out = topoformer(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let p = interchange::read(&out_json).unwrap();
    // Written at the input's rate: the leader as given, one follower pose per leader frame
    // (predicted at the model's 15 fps and resampled back).
    assert_eq!(p.frames(), 20, "the 20 frames of the 30 fps leader");
    assert_eq!(p.fps, 30.0);
    // The follower's body from the follower's own one-person file.
    let mut with_body = args.clone();
    with_body.extend(["--follower-body", s(&follower)]);
    let out = topoformer(&with_body);
    assert!(out.status.success(), "{}", stderr(&out));
    // A one-person file has no second person nor a follower's body of its own.
    let mut second = args.clone();
    second.push("--second-person");
    let out = topoformer(&second);
    assert!(
        stderr(&out).contains("holds one person"),
        "{}",
        stderr(&out)
    );
    let mut own_body = args.clone();
    own_body.extend(["--follower-body", s(&leader)]);
    let out = topoformer(&own_body);
    assert!(
        stderr(&out).contains("the input holds one person"),
        "{}",
        stderr(&out)
    );
}
