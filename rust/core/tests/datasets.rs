//! Dataset readers in their exact on-disk formats: every test writes its fixtures (header
//! lines, file names with spaces, shapes, units) into a fresh temporary folder and reads
//! them back through the public API.

#![allow(clippy::needless_range_loop)] // index loops mirror the [t, j, c] maths

mod common;
use common::sbu_root;
use std::path::{Path, PathBuf};

use ndarray::Array3;
use topoformer_core::datasets::{
    self, bvh, chi3d, expi, interchange, sbu, synthetic, Dataset, Format, LoadOptions, Protocol,
};
use topoformer_core::skeleton::{CHAIN_NAMES, CHI3D, EXPI, KINECT15};
use topoformer_core::{Error, Interaction, LayoutId};

/// A fresh, empty temporary folder, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static N: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "topoformer-datasets-{name}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    fn path(&self) -> &Path {
        &self.0
    }

    fn write(&self, rel: &str, text: &str) -> PathBuf {
        let p = self.0.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, text).unwrap();
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn format_error(e: Error) -> (PathBuf, String, String) {
    match e {
        Error::Format {
            path,
            location,
            message,
        } => (path, location, message),
        other => panic!("expected a format error, got {other:?}"),
    }
}

fn close(a: f32, b: f64, tol: f64) -> bool {
    (f64::from(a) - b).abs() <= tol
}

// ---------------------------------------------------------------------------------------
// ExPI

/// ExPI value (mm) of frame `t`, person `p`, joint `j`, axis `c`: distinct per position.
fn expi_value(t: usize, p: usize, j: usize, c: usize) -> f64 {
    1000.0 * p as f64 + 10.0 * j as f64 + c as f64 + 0.25 * t as f64 - 3.5
}

fn expi_text(frames: usize) -> String {
    let mut header = Vec::new();
    for prefix in ["m", "f"] {
        for name in EXPI.joints {
            for c in ["x", "y", "z"] {
                header.push(format!("{prefix}-{name}.{c}"));
            }
        }
    }
    let mut s = header.join(",") + "\n";
    for t in 0..frames {
        let row: Vec<String> = (0..2)
            .flat_map(|p| {
                (0..18)
                    .flat_map(move |j| (0..3).map(move |c| format!("{}", expi_value(t, p, j, c))))
            })
            .collect();
        s += &row.join(",");
        s += "\n";
    }
    s
}

#[test]
fn expi_reads_comma_separated_tsv_in_millimetres() {
    let dir = TempDir::new("expi");
    let path = dir.write("acro1/around-the-back5/mocap_cleaned.tsv", &expi_text(4));
    let i = datasets::read(&path, None).unwrap();
    assert_eq!(i.layout, LayoutId::Expi);
    assert_eq!(i.fps, 25.0);
    assert_eq!(i.action, "around-the-back");
    assert_eq!(i.leader.dim(), (4, 18, 3));
    for t in 0..4 {
        for j in 0..18 {
            for c in 0..3 {
                assert!(close(
                    i.leader[[t, j, c]],
                    expi_value(t, 0, j, c) * 1e-3,
                    1e-6
                ));
                assert!(close(
                    i.follower[[t, j, c]],
                    expi_value(t, 1, j, c) * 1e-3,
                    1e-6
                ));
            }
        }
    }
    // The writer used by round trips produces the same on-disk format.
    let again = expi::parse(&path, &expi::to_text(&i).unwrap(), "x", "y").unwrap();
    assert!(again
        .leader
        .iter()
        .zip(i.leader.iter())
        .all(|(a, b)| (a - b).abs() < 1e-6));
}

#[test]
fn expi_bad_number_names_file_line_and_field() {
    let dir = TempDir::new("expi-bad");
    let mut text = expi_text(3);
    // Line 3 is the second frame; replace its 7th field.
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut fields: Vec<String> = lines[2].split(',').map(str::to_string).collect();
    fields[6] = "abc".into();
    lines[2] = fields.join(",");
    text = lines.join("\n");
    let path = dir.write("acro2/noser1/mocap_cleaned.tsv", &text);
    let err = datasets::read(&path, Some(Format::Expi)).unwrap_err();
    let shown = err.to_string();
    let (p, loc, msg) = format_error(err);
    assert_eq!(p, path);
    assert_eq!(loc, "line 3, field 7");
    assert!(msg.contains("'abc'"), "{msg}");
    assert!(shown.contains("mocap_cleaned.tsv") && shown.contains("line 3, field 7"));

    // A short row.
    let mut lines: Vec<String> = expi_text(2).lines().map(str::to_string).collect();
    lines[1] = lines[1].rsplit_once(',').unwrap().0.to_string();
    let path = dir.write("acro2/noser2/mocap_cleaned.tsv", &lines.join("\n"));
    let (_, loc, msg) = format_error(expi::read(&path).unwrap_err());
    assert_eq!(loc, "line 2");
    assert!(
        msg.contains("expected 108") && msg.contains("got 107"),
        "{msg}"
    );

    // Header only.
    let path = dir.write("acro2/noser3/mocap_cleaned.tsv", "m-fhead.x\n");
    let (_, loc, _) = format_error(expi::read(&path).unwrap_err());
    assert_eq!(loc, "line 2");
}

fn write_expi_sequence(dir: &TempDir, couple: &str, action: &str, trial: u32) {
    dir.write(
        &format!("{couple}/{action}{trial}/mocap_cleaned.tsv"),
        &expi_text(2),
    );
}

#[test]
fn expi_cross_subject_is_the_common_action_split() {
    let dir = TempDir::new("expi-cs");
    let trials: [(&str, [u32; 5], [u32; 5]); 7] = [
        ("a-frame", [1, 2, 3, 4, 5], [1, 2, 3, 4, 5]),
        ("around-the-back", [3, 4, 5, 6, 7], [1, 2, 3, 4, 5]),
        ("coochie", [1, 2, 3, 4, 5], [1, 2, 3, 4, 5]),
        ("frog-classic", [3, 4, 5, 6, 7], [1, 2, 4, 5, 6]),
        ("noser", [1, 2, 3, 4, 5], [1, 2, 3, 4, 6]),
        ("toss-out", [1, 2, 3, 4, 5], [1, 2, 3, 4, 5]),
        ("cartwheel", [2, 3, 4, 5, 6], [3, 4, 5, 6, 7]),
    ];
    for (action, train, test) in &trials {
        for t in train {
            write_expi_sequence(&dir, "acro2", action, *t);
        }
        for t in test {
            write_expi_sequence(&dir, "acro1", action, *t);
        }
    }
    // Sequences outside the split are ignored by it.
    write_expi_sequence(&dir, "acro1", "big-ben", 1);
    write_expi_sequence(&dir, "acro1", "noser", 5);
    assert_eq!(datasets::detect_dataset(dir.path()), Some(Dataset::Expi));
    let split = datasets::load_split(dir.path(), Protocol::ExpiCrossSubject).unwrap();
    assert_eq!((split.train.len(), split.test.len()), (35, 35));
    assert!(split.train.iter().all(|s| s.id.starts_with("acro2/")));
    assert!(split.test.iter().all(|s| s.id.starts_with("acro1/")));
    assert!(split.test.iter().any(|s| s.id == "acro1/frog-classic6"));
    assert!(!split.test.iter().any(|s| s.id == "acro1/noser5"));
    assert!(split.train.iter().any(|s| s.id == "acro2/cartwheel6"));
    assert_eq!(split.train[0].interaction.source, "expi/acro2/a-frame1");
    let refs = datasets::enumerate(dir.path(), Dataset::Expi).unwrap();
    assert!(refs.iter().all(|r| datasets::group_of(&r.id) == r.group));

    // A missing sequence is named.
    std::fs::remove_dir_all(dir.path().join("acro1/cartwheel7")).unwrap();
    let err = datasets::load_split(dir.path(), Protocol::ExpiCrossSubject).unwrap_err();
    assert!(err.to_string().contains("acro1/cartwheel7"), "{err}");

    // describe() of the folder.
    let d = datasets::describe(dir.path()).unwrap();
    assert_eq!(d.dataset, Some(Dataset::Expi));
    assert_eq!(d.sequences, 71);
    assert_eq!(d.frames, 142);
    assert_eq!(d.actions["big-ben"], 1);
    assert!(d.to_string().contains("expi (18 joints)"), "{d}");

    // A folder without capture data is not a take; one with data but no trial number in
    // its name is refused by name rather than dropped from the split.
    dir.write("acro1/renders/notes.txt", "not a take\n");
    assert_eq!(
        datasets::enumerate(dir.path(), Dataset::Expi)
            .unwrap()
            .len(),
        71
    );
    dir.write("acro1/a-frame/mocap_cleaned.tsv", &expi_text(2));
    let err = datasets::enumerate(dir.path(), Dataset::Expi).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("acro1/a-frame") && msg.contains("<action><n>"),
        "{msg}"
    );
}

#[test]
fn expi_cross_trial_is_seven_to_three_per_action() {
    let dir = TempDir::new("expi-ct");
    for couple in ["acro1", "acro2"] {
        for action in expi::COMMON_ACTIONS {
            for t in 1..=5 {
                write_expi_sequence(&dir, couple, action, t);
            }
        }
    }
    write_expi_sequence(&dir, "acro2", "ninja-kick", 1);
    let split = datasets::load_split(dir.path(), Protocol::ExpiCrossTrial).unwrap();
    assert_eq!((split.train.len(), split.test.len()), (49, 21));
    for action in expi::COMMON_ACTIONS {
        let mut test: Vec<&str> = split
            .test
            .iter()
            .filter(|s| s.interaction.action == action)
            .map(|s| s.id.as_str())
            .collect();
        test.sort();
        let expected = [
            format!("acro1/{action}5"),
            format!("acro2/{action}4"),
            format!("acro2/{action}5"),
        ];
        assert_eq!(
            test,
            expected.iter().map(String::as_str).collect::<Vec<_>>()
        );
    }
    assert!(!split
        .train
        .iter()
        .chain(&split.test)
        .any(|s| s.interaction.action == "ninja-kick"));
    // Deterministic.
    let again = datasets::load_split(dir.path(), Protocol::ExpiCrossTrial).unwrap();
    assert_eq!(again, split);
    // Needs both couples.
    std::fs::remove_dir_all(dir.path().join("acro1")).unwrap();
    let err = datasets::load_split(dir.path(), Protocol::ExpiCrossTrial).unwrap_err();
    assert!(err.to_string().contains("acro1"), "{err}");
}

// ---------------------------------------------------------------------------------------
// CHI3D

/// A plausible Human3.6M-25 pose in the canonical frame (Z up, person faces +X, so the
/// person's left is +Y), at horizontal offset `x0`, slightly varying with `t`.
fn chi3d_pose(x0: f64, t: usize) -> [[f64; 3]; 25] {
    let w = 0.01 * t as f64;
    let mut p = [[0.0; 3]; 25];
    let mut set = |j: usize, x: f64, y: f64, z: f64| p[j] = [x0 + x, y, z];
    set(0, 0.0, 0.0, 0.95); // pelvis
    set(1, 0.0, -0.10, 0.93); // rhip
    set(2, 0.02, -0.11, 0.50); // rknee
    set(3, 0.0, -0.11, 0.08); // rankle
    set(4, 0.0, 0.10, 0.93); // lhip
    set(5, 0.02 + w, 0.11, 0.50); // lknee
    set(6, 0.0, 0.11, 0.08); // lankle
    set(7, 0.0, 0.0, 1.20); // spine
    set(8, 0.0, 0.0, 1.45); // thorax
    set(9, 0.10, 0.0, 1.58); // nose (ahead of the head–thorax line)
    set(10, 0.0, 0.0, 1.70); // head top
    set(11, 0.0, 0.18, 1.42); // lshoulder
    set(12, 0.0, 0.22, 1.15); // lelbow
    set(13, 0.05 + w, 0.24, 0.90); // lwrist
    set(14, 0.0, -0.18, 1.42); // rshoulder
    set(15, 0.0, -0.22, 1.15); // relbow
    set(16, 0.05, -0.24, 0.90); // rwrist
    set(17, 0.17, -0.11, 0.02); // rankle → toe
    set(18, -0.06, -0.11, 0.02); // rankle → heel
    set(19, 0.17, 0.11, 0.02); // lankle → toe
    set(20, -0.06, 0.11, 0.02); // lankle → heel
    set(21, 0.08, 0.25, 0.82); // wrist points
    set(22, 0.04, 0.27, 0.82);
    set(23, 0.08, -0.25, 0.82);
    set(24, 0.04, -0.27, 0.82);
    p
}

/// Canonical → a native frame whose up is `-Y` (camera-like), a proper rotation:
/// canonical (x, y, z) = (x, -z_n... ) inverse of the reader's `up_to_z(Y, negative)`:
/// native = (x, -z, y).
fn to_native_minus_y(p: [f64; 3]) -> [f64; 3] {
    [p[0], -p[2], p[1]]
}

const H36_MIRROR_25: [usize; 25] = [
    0, 4, 5, 6, 1, 2, 3, 7, 8, 9, 10, 14, 15, 16, 11, 12, 13, 19, 20, 17, 18, 23, 24, 21, 22,
];

fn chi3d_json(frames: usize, mirrored_labels: bool, native: fn([f64; 3]) -> [f64; 3]) -> String {
    let persons: Vec<Vec<Vec<[f64; 3]>>> = [(-0.5, false), (0.5, true)]
        .iter()
        .map(|&(x0, turn)| {
            (0..frames)
                .map(|t| {
                    let pose = chi3d_pose(0.0, t);
                    (0..25)
                        .map(|j| {
                            let src = if mirrored_labels { H36_MIRROR_25[j] } else { j };
                            let mut q = pose[src];
                            if turn {
                                // The second person faces -X: rotate 180° about Z.
                                q = [-q[0], -q[1], q[2]];
                            }
                            q[0] += x0;
                            native(q)
                        })
                        .collect()
                })
                .collect()
        })
        .collect();
    serde_json::json!({ "joints3d_25": persons, "other_key": 1 }).to_string()
}

fn check_chi3d_canonical(i: &Interaction) {
    // Leader faces +X at x = -0.5: left joints on +Y, head up, heels kept.
    let expected = chi3d_pose(0.0, 1);
    let keep: [usize; 19] = [
        0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 18, 20,
    ];
    for (j, &k) in keep.iter().enumerate() {
        for c in 0..3 {
            let want = expected[k][c] + if c == 0 { -0.5 } else { 0.0 };
            assert!(
                close(i.leader[[1, j, c]], want, 1e-6),
                "joint {} axis {c}: {} vs {want}",
                CHI3D.joints[j],
                i.leader[[1, j, c]]
            );
        }
    }
    let lhip = CHI3D.joint_index("lhip").unwrap();
    let rheel = CHI3D.joint_index("rheel").unwrap();
    assert!(i.leader[[0, lhip, 1]] > 0.0);
    assert!(
        i.follower[[0, lhip, 1]] < 0.0,
        "follower faces -X, its left is -Y"
    );
    assert!(close(i.leader[[0, rheel, 0]], -0.56, 1e-6));
}

#[test]
fn chi3d_reads_files_with_spaces_and_decides_from_geometry() {
    let dir = TempDir::new("chi3d");
    let path = dir.write(
        "chi3d/train/s03/joints3d_25/Grab 1.json",
        &chi3d_json(3, false, to_native_minus_y),
    );
    let (i, g) = chi3d::read_with_geometry(&path).unwrap();
    assert_eq!(i.layout, LayoutId::Chi3d);
    assert_eq!(i.fps, 50.0);
    assert_eq!(i.action, "Grab");
    assert_eq!(i.leader.dim(), (3, 19, 3));
    assert_eq!((g.up_axis, g.up_positive), (1, false));
    assert_eq!(g.heel_points, [18, 20]);
    assert!(!g.sides_swapped);
    check_chi3d_canonical(&i);
    // Detection by content.
    let j = datasets::read(&path, None).unwrap();
    assert_eq!(i, j);
}

#[test]
fn chi3d_mirrored_labels_and_other_up_axes_are_corrected() {
    let dir = TempDir::new("chi3d-mirror");
    let p1 = dir.write(
        "train/s02/joints3d_25/Hug 10.json",
        &chi3d_json(4, true, to_native_minus_y),
    );
    let (i, g) = chi3d::read_with_geometry(&p1).unwrap();
    assert!(g.sides_swapped);
    assert_eq!(
        g.heel_points,
        [18, 20],
        "heels are found per foot, before the side swap"
    );
    assert_eq!(i.action, "Hug");
    check_chi3d_canonical(&i);
    // Native Z up (identity) reads the same.
    let p2 = dir.write(
        "train/s02/joints3d_25/Hug 11.json",
        &chi3d_json(4, false, |p| p),
    );
    let (i2, g2) = chi3d::read_with_geometry(&p2).unwrap();
    assert_eq!((g2.up_axis, g2.up_positive), (2, true));
    check_chi3d_canonical(&i2);
    // Native Y up: (x, y, z)_canonical = (x, -z, y)_native  ⇔  native = (x, z, -y).
    let p3 = dir.write(
        "train/s02/joints3d_25/Hug 12.json",
        &chi3d_json(4, false, |p| [p[0], p[2], -p[1]]),
    );
    let (i3, g3) = chi3d::read_with_geometry(&p3).unwrap();
    assert_eq!((g3.up_axis, g3.up_positive), (1, true));
    check_chi3d_canonical(&i3);
}

#[test]
fn chi3d_bad_shapes_name_the_key_path() {
    let dir = TempDir::new("chi3d-bad");
    let mut v: serde_json::Value =
        serde_json::from_str(&chi3d_json(2, false, to_native_minus_y)).unwrap();
    v["joints3d_25"][1][0].as_array_mut().unwrap().pop();
    let path = dir.write("train/s04/joints3d_25/Push 2.json", &v.to_string());
    let (p, loc, msg) = format_error(chi3d::read(&path).unwrap_err());
    assert_eq!(p, path);
    assert_eq!(loc, "key joints3d_25[1][0]");
    assert!(msg.contains("expected 25 joints, got 24"), "{msg}");

    let mut v: serde_json::Value =
        serde_json::from_str(&chi3d_json(2, false, to_native_minus_y)).unwrap();
    v["joints3d_25"][0][1][7][2] = serde_json::json!("x");
    let path = dir.write("train/s04/joints3d_25/Push 3.json", &v.to_string());
    let (_, loc, _) = format_error(chi3d::read(&path).unwrap_err());
    assert_eq!(loc, "key joints3d_25[0][1][7][2]");

    let path = dir.write(
        "train/s04/joints3d_25/Push 4.json",
        "{\"joints3d_25\": [[], []",
    );
    let (_, loc, msg) = format_error(datasets::read(&path, Some(Format::Chi3d)).unwrap_err());
    assert!(loc.starts_with("line 1, column"), "{loc}");
    assert!(msg.contains("invalid JSON"));

    let path = dir.write("train/s04/joints3d_25/Push 5.json", "{\"joints\": 1}");
    let err = datasets::read(&path, None).unwrap_err();
    assert!(err.to_string().contains("joints3d_25"), "{err}");
}

#[test]
fn chi3d_cross_trial_split_and_paper_options() {
    let dir = TempDir::new("chi3d-ct");
    for s in ["s02", "s03", "s04"] {
        for action in ["Grab", "HoldingHands"] {
            for t in 1..=4 {
                dir.write(
                    &format!("chi3d/train/{s}/joints3d_25/{action} {t}.json"),
                    &chi3d_json(5, false, to_native_minus_y),
                );
            }
        }
    }
    let root = dir.path().join("chi3d");
    assert_eq!(datasets::detect_dataset(&root), Some(Dataset::Chi3d));
    let refs = datasets::enumerate(&root, Dataset::Chi3d).unwrap();
    assert_eq!(refs.len(), 24);
    assert_eq!(refs[0].id, "s02/Grab 1");
    assert!(refs.iter().all(|r| datasets::group_of(&r.id) == r.group));
    let split = datasets::load_split(&root, Protocol::Chi3dCrossTrial).unwrap();
    // 12 per action: round(8.4) = 8 train, 4 test; trials sorted (1,s02),(1,s03),…
    assert_eq!((split.train.len(), split.test.len()), (16, 8));
    let test_ids: Vec<&str> = split.test.iter().map(|s| s.id.as_str()).collect();
    assert!(test_ids.contains(&"s04/Grab 3") && test_ids.contains(&"s02/Grab 4"));
    assert!(!test_ids.contains(&"s03/Grab 3"));

    let options = LoadOptions::paper(Protocol::Chi3dCrossTrial);
    let pre = datasets::load_split_with(&root, Protocol::Chi3dCrossTrial, &options).unwrap();
    let s = &pre.train[0].interaction;
    assert_eq!(s.fps, 25.0);
    assert_eq!(s.frames(), 3, "5 frames at 50 fps → frames 0, 2, 4");
    let head = CHI3D.joint_index("head").unwrap();
    let lheel = CHI3D.joint_index("lheel").unwrap();
    let height = (0..s.frames())
        .map(|t| s.leader[[t, head, 2]] - s.leader[[t, lheel, 2]].min(s.leader[[t, 17, 2]]))
        .fold(f32::MIN, f32::max);
    assert!((height - 1.70).abs() < 1e-4, "scaled height {height}");
}

// ---------------------------------------------------------------------------------------
// SBU Kinect

fn sbu_line(frame: usize, values: &[[f64; 3]; 30]) -> String {
    let mut f = vec![frame.to_string()];
    for v in values {
        for c in v {
            f.push(format!("{c}"));
        }
    }
    f.join(",")
}

fn sbu_values(t: usize, shift_second: f64) -> [[f64; 3]; 30] {
    let mut v = [[0.0; 3]; 30];
    for (k, p) in v.iter_mut().enumerate() {
        let (person, j) = (k / 15, k % 15);
        *p = [
            0.2 + 0.5 * person as f64 + 0.01 * j as f64 + shift_second * person as f64 * t as f64,
            0.3 + 0.05 * j as f64,
            1.5 + 0.02 * j as f64,
        ];
    }
    v
}

#[test]
fn sbu_unnormalises_to_metres_z_up_with_the_annotated_actor() {
    let dir = TempDir::new("sbu");
    let text: String = (0..3)
        .map(|t| sbu_line(55 + t, &sbu_values(t, 0.0)) + "\n")
        .collect();
    let path = dir.write("s01s02/05/001/skeleton_pos.txt", &text);
    dir.write(
        "s01s02/08/002/skeleton_pos.txt",
        &(0..3)
            .map(|t| sbu_line(t, &sbu_values(t, 0.01)) + "\n")
            .collect::<String>(),
    );
    dir.write(
        "annotations.csv",
        "sequence,actor,interformer_split\ns01s02/05/001,2,train\ns01s02/08/002,,\n",
    );
    let i = datasets::read(&path, None).unwrap();
    assert_eq!(i.layout, LayoutId::Kinect15);
    assert_eq!(i.fps, 15.0);
    assert_eq!(i.action, "05-shaking-hands");
    // Actor 2 leads: the leader is the second person of the file. Its joints, relative to
    // its head (the levelling's floor shift cancels), are the dataset's inverse in metres,
    // (X, Y, Z) → (X, −Z, Y), then the sensor's tilt undone about X.
    let v = sbu_values(1, 0.0);
    let canonical = |j: usize| {
        let [x, y, z] = v[15 + j];
        let native = [
            1280.0 - 2560.0 * x,
            960.0 - 1920.0 * y,
            10000.0 * z / 7.8125,
        ];
        let (y, z) = (-native[2] * 1e-3, native[1] * 1e-3);
        let (sin, cos) = sbu::SENSOR_TILT_DEGREES.to_radians().sin_cos();
        [native[0] * 1e-3, y * cos + z * sin, z * cos - y * sin]
    };
    for j in 0..15 {
        let (want, head) = (canonical(j), canonical(0));
        for c in 0..3 {
            assert!(
                close(
                    i.leader[[1, j, c]] - i.leader[[1, 0, c]],
                    want[c] - head[c],
                    1e-5
                ),
                "joint {j} axis {c}"
            );
        }
    }
    // Head above torso in the canonical frame (native Y up → Z up).
    assert!(i.leader[[0, 0, 2]] > i.leader[[0, 2, 2]]);
    // Blank actor: the person who travels farther (the second, which moves) leads.
    let (moving, rule) = sbu::read_with_actor(
        &dir.path().join("s01s02/08/002/skeleton_pos.txt"),
        None,
        "08-punching",
        "x",
    )
    .unwrap();
    assert_eq!(rule, sbu::LeaderRule::FartherTravel);
    let direct = datasets::read(dir.path().join("s01s02/08/002/skeleton_pos.txt"), None).unwrap();
    assert_eq!(direct.leader, moving.leader);
    assert!(
        moving.leader[[2, 0, 0]] != moving.leader[[0, 0, 0]],
        "the moving person leads"
    );
    assert_eq!(moving.follower[[2, 0, 0]], moving.follower[[0, 0, 0]]);
}

#[test]
fn sbu_reading_notes_say_when_the_leader_is_guessed() {
    let dir = TempDir::new("sbu-notes");
    let take = |t: usize| sbu_line(t, &sbu_values(t, 0.01)) + "\n";
    let text: String = (0..3).map(take).collect();
    let annotated = dir.write("data/s01s02/05/001/skeleton_pos.txt", &text);
    let blank = dir.write("data/s01s02/08/002/skeleton_pos.txt", &text);
    dir.write(
        "data/annotations.csv",
        "sequence,actor,interformer_split\ns01s02/05/001,2,train\ns01s02/08/002,,\n",
    );
    let copied = dir.write("staging/s01s02/05/001/skeleton_pos.txt", &text);
    let flat = dir.write("flat/skeleton_pos.txt", &text);
    assert!(datasets::reading_notes(&annotated, None).is_empty());
    let note = |path: &Path| datasets::reading_notes(path, None).join(" | ");
    assert!(
        note(&blank).contains("names no actor for s01s02/08/002"),
        "{}",
        note(&blank)
    );
    let staged = note(&copied);
    assert!(
        staged.contains("no annotations.csv at")
            && staged.contains("staging")
            && staged.contains("travels farther"),
        "{staged}"
    );
    assert!(
        note(&flat).contains("is not inside an SBU dataset folder"),
        "{}",
        note(&flat)
    );
    // Other formats name their roles: no notes.
    let json = dir.write("x/take.json", "{}");
    assert!(datasets::reading_notes(&json, Some(Format::Interchange)).is_empty());
}

#[test]
fn sbu_levels_a_tilted_sensor_and_puts_the_floor_at_zero() {
    // Two people standing upright on a floor, seen by a sensor 1.3 m above it whose up axis
    // is tilted by the dataset's tilt: written in the file's normalised values, read back
    // upright (each head straight above its feet) with the feet on z = 0.
    let (sin, cos) = sbu::SENSOR_TILT_DEGREES.to_radians().sin_cos();
    let to_file = |world: [f64; 3]| {
        // World (x right, y away from the sensor, z up), floor at z = 0 → the levelled
        // canonical frame with the sensor at the origin → the tilted one → Kinect (X, Y, Z)
        // in mm → the file's normalised values.
        let (y, z) = (world[1], world[2] - 1.3);
        let (y, z) = (y * cos - z * sin, z * cos + y * sin);
        let native = [world[0] * 1e3, z * 1e3, -y * 1e3];
        [
            (1280.0 - native[0]) / 2560.0,
            (960.0 - native[1]) / 1920.0,
            native[2] * 7.8125 / 10000.0,
        ]
    };
    let mut values = [[0.0; 3]; 30];
    for (k, v) in values.iter_mut().enumerate() {
        let (person, j) = (k / 15, k % 15);
        // Joint j at height 1.6 m − 0.1 m · j, the foot joints 11 and 14 on the floor; the two
        // people 2 and 3 m from the sensor.
        let height = match j {
            11 | 14 => 0.0,
            _ => 1.6 - 0.1 * j as f64,
        };
        let x = 0.1 * (j % 3) as f64 - 0.4 + 0.8 * person as f64;
        *v = to_file([x, -2.0 - person as f64, height]);
    }
    let dir = TempDir::new("sbu-level");
    let text: String = (0..4).map(|t| sbu_line(t, &values) + "\n").collect();
    let path = dir.write("take/skeleton_pos.txt", &text);
    let (i, _) = sbu::read_with_actor(&path, Some(1), "", "").unwrap();
    for person in [&i.leader, &i.follower] {
        for j in [11, 14] {
            assert!(close(person[[3, j, 2]], 0.0, 1e-4), "foot {j} on the floor");
        }
        assert!(close(person[[3, 0, 2]], 1.6, 1e-4), "head height");
        // Upright: every joint at the person's depth (a 9.5° lean would move the head
        // 0.26 m from the feet).
        for j in 0..15 {
            assert!(
                close(person[[3, j, 1]], person[[3, 11, 1]].into(), 1e-4),
                "joint {j} leans"
            );
        }
    }
    assert!(close(
        i.follower[[0, 0, 1]] - i.leader[[0, 0, 1]],
        -1.0,
        1e-4
    ));
}

#[test]
fn sbu_bad_input_names_file_line_and_field() {
    let dir = TempDir::new("sbu-bad");
    let good = sbu_line(1, &sbu_values(0, 0.0));
    let mut fields: Vec<&str> = good.split(',').collect();
    fields[40] = "1.2.3";
    let bad = fields.join(",");
    let path = dir.write(
        "s03s04/01/002/skeleton_pos.txt",
        &format!("{good}\n{good}\n{bad}\n"),
    );
    let (p, loc, msg) = format_error(datasets::read(&path, None).unwrap_err());
    assert_eq!(p, path);
    assert_eq!(loc, "line 3, field 41");
    assert!(msg.contains("'1.2.3'"), "{msg}");
    let path = dir.write(
        "s03s04/01/003/skeleton_pos.txt",
        &format!("{good}\n1,2,3\n"),
    );
    let (_, loc, msg) = format_error(sbu::read(&path).unwrap_err());
    assert_eq!(loc, "line 2");
    assert!(
        msg.contains("expected 91") && msg.contains("got 3"),
        "{msg}"
    );
    let ann = dir.write(
        "annotations.csv",
        "sequence,actor,interformer_split\na,3,train\n",
    );
    let (p, loc, _) = format_error(sbu::read_annotations(&ann).unwrap_err());
    assert_eq!((p, loc.as_str()), (ann, "line 2, field 2"));
}

#[test]
fn sbu_real_data_loads_all_261_sequences() {
    let Some(root) = sbu_root() else { return };
    assert_eq!(datasets::detect_dataset(&root), Some(Dataset::Sbu));
    let all = datasets::load_all(&root, Dataset::Sbu).unwrap();
    assert_eq!(all.len(), 261);
    let refs = datasets::enumerate(&root, Dataset::Sbu).unwrap();
    assert!(refs.iter().all(|r| datasets::group_of(&r.id) == r.group));
    let frames: usize = all.iter().map(|s| s.interaction.frames()).sum();
    assert_eq!(frames, 6179);
    // The shipped model's 7 classes: this copy has no hugging.
    let labels = datasets::labels_of(Dataset::Sbu, &all);
    assert_eq!(labels.len(), 7);
    assert!(!labels.iter().any(|l| l == "06-hugging"));
    assert!(all.iter().all(|s| labels.contains(&s.interaction.action)));
    for label in &labels {
        assert!(
            all.iter().any(|s| &s.interaction.action == label),
            "{label}"
        );
    }
    // Handedness and up axis in the canonical frame: facing the other person, LEFT_ joints
    // are on the person's left ((forward × left) · up > 0) in most person-sequences, and the
    // head is above the feet.
    let (mut agree, mut total, mut upright, mut frames) = (0, 0, 0usize, 0usize);
    for s in &all {
        let i = &s.interaction;
        for (me, other) in [(&i.leader, &i.follower), (&i.follower, &i.leader)] {
            let mut vote = 0.0f64;
            for t in 0..i.frames() {
                let p = |a: &Array3<f32>, j: usize| {
                    [
                        a[[t, j, 0]] as f64,
                        a[[t, j, 1]] as f64,
                        a[[t, j, 2]] as f64,
                    ]
                };
                let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
                let fwd = sub(p(other, 2), p(me, 2));
                let left = sub(p(me, 3), p(me, 6));
                let up = [0.0, 0.0, 1.0];
                let cr = [
                    fwd[1] * left[2] - fwd[2] * left[1],
                    fwd[2] * left[0] - fwd[0] * left[2],
                    fwd[0] * left[1] - fwd[1] * left[0],
                ];
                vote += (cr[0] * up[0] + cr[1] * up[1] + cr[2] * up[2]).signum();
                frames += 1;
                if me[[t, 0, 2]] > me[[t, 11, 2]] && me[[t, 0, 2]] > me[[t, 14, 2]] {
                    upright += 1;
                }
            }
            total += 1;
            if vote > 0.0 {
                agree += 1;
            }
        }
    }
    assert!(
        agree * 10 >= total * 8,
        "left on the left in {agree} of {total}"
    );
    // (A handful of frames have tracking glitches where a foot is above the head.)
    assert!(
        upright * 1000 >= frames * 999,
        "head above the feet in {upright} of {frames}"
    );
    // Levelled (see `sbu::SENSOR_TILT_DEGREES`): the mean direction from the feet to the head
    // is within 1° of the vertical (9.3° from it before levelling, 0.1° after), and the foot
    // joints' height hardly changes with the distance from the sensor (a slope of 0.21
    // before, 0.05 after: the tracked feet sink a little with distance; the bodies' axis is
    // the reference for the vertical).
    let (mut up, mut feet) = ([0.0f64; 3], Vec::new());
    for s in &all {
        let i = &s.interaction;
        for p in [&i.leader, &i.follower] {
            for t in 0..i.frames() {
                let d: Vec<f64> = (0..3)
                    .map(|c| f64::from(p[[t, 0, c]] - (p[[t, 11, c]] + p[[t, 14, c]]) / 2.0))
                    .collect();
                let norm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
                (0..3).for_each(|c| up[c] += d[c] / norm);
                feet.extend([11, 14].map(|j| (f64::from(p[[t, j, 1]]), f64::from(p[[t, j, 2]]))));
            }
        }
    }
    let tilt = up[1].atan2(up[2]).to_degrees();
    assert!(tilt.abs() < 1.0, "the bodies lean {tilt}° about X");
    let n = feet.len() as f64;
    let (my, mz) = feet
        .iter()
        .fold((0.0, 0.0), |(a, b), (y, z)| (a + y / n, b + z / n));
    let slope = feet.iter().map(|(y, z)| (y - my) * (z - mz)).sum::<f64>()
        / feet.iter().map(|(y, _)| (y - my).powi(2)).sum::<f64>();
    assert!(
        slope.abs() < 0.05,
        "foot height changes with depth: {slope}"
    );
    assert!(mz.abs() < 0.1, "mean foot height {mz}");
    // Plausible size: head joint to foot joint 1.2–1.9 m on average.
    let mean_height: f64 = all
        .iter()
        .map(|s| {
            let a = &s.interaction.leader;
            f64::from(a[[0, 0, 2]] - a[[0, 11, 2]].min(a[[0, 14, 2]]))
        })
        .sum::<f64>()
        / all.len() as f64;
    assert!(
        (1.2..1.9).contains(&mean_height),
        "mean height {mean_height}"
    );
}

/// The figure `sbu::leader_note` gives users: how often the travel rule, all a take read
/// outside its dataset folder has, casts the other person than the annotated actor.
#[test]
fn sbu_real_data_travel_rule_misses_about_one_take_in_five() {
    let Some(root) = sbu_root() else { return };
    let annotations = sbu::read_annotations(&root.join("annotations.csv")).unwrap();
    let (mut annotated, mut missed) = (0, 0);
    for (id, row) in &annotations {
        let Some(actor) = row.actor else { continue };
        let path = root.join(id).join("skeleton_pos.txt");
        let (by_actor, _) = sbu::read_with_actor(&path, Some(actor), "", "t").unwrap();
        let (by_travel, _) = sbu::read_with_actor(&path, None, "", "t").unwrap();
        annotated += 1;
        missed += usize::from(by_actor.leader != by_travel.leader);
    }
    assert_eq!((missed, annotated), (48, 225));
}

#[test]
fn sbu_real_data_protocols() {
    let Some(root) = sbu_root() else { return };
    let split = datasets::load_split(&root, Protocol::SbuInterformer).unwrap();
    assert_eq!((split.train.len(), split.test.len()), (195, 30));
    let mut tested = std::collections::BTreeSet::new();
    for k in 1..=5 {
        let split = datasets::load_split(&root, Protocol::SbuFold(k)).unwrap();
        assert_eq!(split.train.len() + split.test.len(), 261);
        for s in &split.test {
            assert!(tested.insert(s.id.clone()), "{} tested twice", s.id);
            assert!(!split.train.iter().any(|t| t.id == s.id));
        }
    }
    assert_eq!(tested.len(), 261);
    // `info` lists them, the InterFormer split (the default) first.
    let d = datasets::describe(&root).unwrap();
    let splits: Vec<_> = d
        .protocols
        .iter()
        .map(|p| (p.protocol, p.train, p.test))
        .collect();
    assert_eq!(splits.len(), 6);
    assert_eq!(splits[0], (Protocol::SbuInterformer, 195, 30));
    assert!(d.protocols.iter().all(|p| p.error.is_none()));
    // Annotated actors lead: s01s02/01/001 has actor 2.
    let (i, rule) = sbu::read_with_actor(
        &root.join("s01s02/01/001/skeleton_pos.txt"),
        Some(2),
        "01-approaching",
        "t",
    )
    .unwrap();
    assert_eq!(rule, sbu::LeaderRule::Annotated(2));
    let auto = datasets::read(root.join("s01s02/01/001/skeleton_pos.txt"), None).unwrap();
    assert_eq!(auto.leader, i.leader);
    // The travel rule (used where the actor is blank) agrees with the annotated actor on
    // 177 of the 225 annotated sequences (docs/formats.md).
    let ann = sbu::read_annotations(&root.join("annotations.csv")).unwrap();
    let (mut agree, mut annotated) = (0, 0);
    for (id, a) in &ann {
        let Some(actor) = a.actor else { continue };
        let path = root.join(id).join("skeleton_pos.txt");
        let (by_actor, _) = sbu::read_with_actor(&path, Some(actor), "", "").unwrap();
        let (by_travel, _) = sbu::read_with_actor(&path, None, "", "").unwrap();
        annotated += 1;
        if by_actor.leader == by_travel.leader {
            agree += 1;
        }
    }
    assert_eq!((agree, annotated), (177, 225));
    let d = datasets::describe(&root).unwrap();
    assert_eq!(
        (d.sequences, d.frames, d.min_frames, d.max_frames),
        (261, 6179, 10, 46)
    );
    println!("{d}");
}

// ---------------------------------------------------------------------------------------
// BVH

/// A one-person BVH with every Kinect-15 joint, in centimetres, with hand-checkable
/// offsets. `prefix` is prepended to every name (e.g. `mixamorig:`).
fn bvh_text(prefix: &str, frames: &[&str]) -> String {
    let n = |s: &str| format!("{prefix}{s}");
    format!(
        "HIERARCHY
ROOT {hips}
{{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT {spine}
  {{
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT {neck}
    {{
      OFFSET 0 40 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT {head}
      {{
        OFFSET 0 15 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {{
          OFFSET 0 10 0
        }}
      }}
      JOINT {larm}
      {{
        OFFSET 18 0 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT {lfore}
        {{
          OFFSET 30 0 0
          CHANNELS 3 Zrotation Xrotation Yrotation
          JOINT {lhand}
          {{
            OFFSET 25 0 0
            CHANNELS 3 Zrotation Xrotation Yrotation
            End Site
            {{
              OFFSET 5 0 0
            }}
          }}
        }}
      }}
      JOINT {rarm}
      {{
        OFFSET -18 0 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT {rfore}
        {{
          OFFSET -30 0 0
          CHANNELS 3 Zrotation Xrotation Yrotation
          JOINT {rhand}
          {{
            OFFSET -25 0 0
            CHANNELS 3 Zrotation Xrotation Yrotation
          }}
        }}
      }}
    }}
  }}
  JOINT {lup}
  {{
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT {lleg}
    {{
      OFFSET 0 -45 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT {lfoot}
      {{
        OFFSET 0 -42 0
        CHANNELS 3 Zrotation Xrotation Yrotation
      }}
    }}
  }}
  JOINT {rup}
  {{
    OFFSET -10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT {rleg}
    {{
      OFFSET 0 -45 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT {rfoot}
      {{
        OFFSET 0 -42 0
        CHANNELS 3 Zrotation Xrotation Yrotation
      }}
    }}
  }}
}}
MOTION
Frames: {count}
Frame Time: 0.0333333
{lines}
",
        hips = n("Hips"),
        spine = n("Spine"),
        neck = n("Neck"),
        head = n("Head"),
        larm = n("LeftArm"),
        lfore = n("LeftForeArm"),
        lhand = n("LeftHand"),
        rarm = n("RightArm"),
        rfore = n("RightForeArm"),
        rhand = n("RightHand"),
        lup = n("LeftUpLeg"),
        lleg = n("LeftLeg"),
        lfoot = n("LeftFoot"),
        rup = n("RightUpLeg"),
        rleg = n("RightLeg"),
        rfoot = n("RightFoot"),
        count = frames.len(),
        lines = frames.join("\n"),
    )
}

/// 6 root channels + 15 joints × 3 rotations = 51 values.
fn bvh_frame(root: [f64; 6], overrides: &[(usize, [f64; 3])]) -> String {
    let mut joints = vec![[0.0; 3]; 15];
    for &(k, r) in overrides {
        joints[k] = r;
    }
    let mut v: Vec<String> = root.iter().map(|x| x.to_string()).collect();
    for r in joints {
        v.extend(r.iter().map(|x| x.to_string()));
    }
    v.join(" ")
}

/// BVH (x, y, z) centimetres, Y up → canonical metres, Z up.
fn canon(p: [f64; 3]) -> [f64; 3] {
    [p[0] * 0.01, -p[2] * 0.01, p[1] * 0.01]
}

fn assert_joint(i: &Array3<f32>, t: usize, name: &str, want_bvh: [f64; 3]) {
    let j = KINECT15.joint_index(name).unwrap();
    let want = canon(want_bvh);
    for c in 0..3 {
        assert!(
            close(i[[t, j, c]], want[c], 1e-5),
            "frame {t} {name} axis {c}: {} vs {}",
            i[[t, j, c]],
            want[c]
        );
    }
}

#[test]
fn bvh_forward_kinematics_by_hand() {
    let dir = TempDir::new("bvh");
    // Frame 0: rest pose at root (0, 90, 0). Frame 1: root at (10, 90, 5), turned 90° about
    // Y; left elbow (LeftForeArm) bent 90° about Z. Non-root joints in file order: Spine 0,
    // Neck 1, Head 2, LeftArm 3, LeftForeArm 4, LeftHand 5, RightArm 6, ...
    let frames = [
        bvh_frame([0.0, 90.0, 0.0, 0.0, 0.0, 0.0], &[]),
        bvh_frame([10.0, 90.0, 5.0, 0.0, 0.0, 90.0], &[(4, [90.0, 0.0, 0.0])]),
        // Frame 2: root Zrotation 90 then Xrotation 90 (declared order Z X Y): R = Rz · Rx.
        bvh_frame([0.0, 90.0, 0.0, 90.0, 90.0, 0.0], &[]),
    ];
    let frames: Vec<&str> = frames.iter().map(String::as_str).collect();
    let a = dir.write("take_a.bvh", &bvh_text("", &frames));
    let b = dir.write("take_b.bvh", &bvh_text("mixamorig:", &frames));
    let i = datasets::read_bvh_pair(&a, &b).unwrap();
    assert_eq!(i.layout, LayoutId::Kinect15);
    assert!((i.fps - 30.0).abs() < 1e-3);
    assert_eq!(
        i.leader, i.follower,
        "Mixamo-prefixed names map to the same joints"
    );
    // Rest pose: offsets accumulate.
    assert_joint(&i.leader, 0, "TORSO", [0.0, 100.0, 0.0]);
    assert_joint(&i.leader, 0, "NECK", [0.0, 140.0, 0.0]);
    assert_joint(&i.leader, 0, "HEAD", [0.0, 155.0, 0.0]);
    assert_joint(&i.leader, 0, "LEFT_SHOULDER", [18.0, 140.0, 0.0]);
    assert_joint(&i.leader, 0, "LEFT_HAND", [73.0, 140.0, 0.0]);
    assert_joint(&i.leader, 0, "RIGHT_FOOT", [-10.0, 3.0, 0.0]);
    // Frame 1: Ry(90°) maps an offset (x, y, z) to (z, y, -x).
    // LeftArm offset (18, 0, 0) → (0, 0, -18); LeftForeArm → (0, 0, -48).
    // The hand offset (25, 0, 0) is first rotated by the elbow's Rz(90°) → (0, 25, 0), then
    // by Ry(90°) → (0, 25, 0).
    let root = [10.0, 90.0, 5.0];
    let at = |d: [f64; 3]| [root[0] + d[0], root[1] + d[1], root[2] + d[2]];
    assert_joint(&i.leader, 1, "TORSO", at([0.0, 10.0, 0.0]));
    assert_joint(&i.leader, 1, "LEFT_SHOULDER", at([0.0, 50.0, -18.0]));
    assert_joint(&i.leader, 1, "LEFT_ELBOW", at([0.0, 50.0, -48.0]));
    assert_joint(&i.leader, 1, "LEFT_HAND", at([0.0, 75.0, -48.0]));
    assert_joint(&i.leader, 1, "RIGHT_HIP", at([0.0, 0.0, 10.0]));
    assert_joint(&i.leader, 1, "RIGHT_FOOT", at([0.0, -87.0, 10.0]));
    // Frame 2: Rx(90°) takes (0, 10, 0) to (0, 0, 10), which Rz(90°) leaves; (10, 0, 0) stays
    // under Rx and goes to (0, 10, 0) under Rz. (The reverse order would give (-10, 0, 0).)
    assert_joint(&i.leader, 2, "TORSO", [0.0, 90.0, 10.0]);
    assert_joint(&i.leader, 2, "NECK", [0.0, 90.0, 50.0]);
    assert_joint(&i.leader, 2, "LEFT_HIP", [0.0, 100.0, 0.0]);

    // One two-person file (two ROOTs) reads as leader + follower.
    let one = bvh_text("", &frames);
    let (hier, motion) = one.split_once("MOTION").unwrap();
    let second = bvh_text("B:", &frames);
    let (hier2, _) = second.split_once("MOTION").unwrap();
    let hier2 = hier2.trim_start().strip_prefix("HIERARCHY").unwrap();
    let mut lines: Vec<String> = Vec::new();
    for l in motion.lines().skip(3) {
        if !l.trim().is_empty() {
            lines.push(format!("{l} {l}"));
        }
    }
    let two = format!(
        "{hier}{hier2}MOTION\nFrames: 3\nFrame Time: 0.0333333\n{}\n",
        lines.join("\n")
    );
    let p = dir.write("duo.bvh", &two);
    let d = datasets::read(&p, None).unwrap();
    assert_eq!(d.leader, i.leader);
    assert_eq!(d.follower, i.leader);
    // A one-person file alone is refused with a pointer to the pair reader.
    let err = datasets::read(&a, None).unwrap_err();
    assert!(err.to_string().contains("pair"), "{err}");
}

#[test]
fn bvh_bad_input_names_file_and_line() {
    let dir = TempDir::new("bvh-bad");
    let good = bvh_frame([0.0; 6], &[]);
    let short = "0 0 0";
    let text = bvh_text("", &[&good, short]);
    let p = dir.write("bad.bvh", &text);
    let line = text.lines().position(|l| l == short).unwrap() + 1;
    let (path, loc, msg) = format_error(bvh::read_bvh(&p).unwrap_err());
    assert_eq!(path, p);
    assert_eq!(loc, format!("line {line}"));
    assert!(
        msg.contains("expected 51 values") && msg.contains("got 3"),
        "{msg}"
    );

    let text = bvh_text("", &[&good]).replace("OFFSET 0 -45 0", "OFFSET 0 -4x5 0");
    let p = dir.write("bad2.bvh", &text);
    let line = text.lines().position(|l| l.contains("-4x5")).unwrap() + 1;
    let (_, loc, msg) = format_error(bvh::read_bvh(&p).unwrap_err());
    assert_eq!(loc, format!("line {line}"));
    assert!(msg.contains("'-4x5'"), "{msg}");

    // Names that do not map.
    let text = bvh_text("", &[&good]).replace("LeftForeArm", "LeftElbowThing");
    let p = dir.write("names.bvh", &text);
    let q = dir.write("ok.bvh", &bvh_text("", &[&good]));
    let err = datasets::read_bvh_pair(&p, &q).unwrap_err();
    assert!(err.to_string().contains("LEFT_ELBOW"), "{err}");
    // Frame-count mismatch.
    let r = dir.write("two.bvh", &bvh_text("", &[&good, &good]));
    let err = datasets::read_bvh_pair(&q, &r).unwrap_err();
    assert!(err.to_string().contains("frames"), "{err}");
}

// ---------------------------------------------------------------------------------------
// Interchange

#[test]
fn interchange_round_trip_is_exact_and_atomic() {
    let dir = TempDir::new("interchange");
    let sample = synthetic::handshake().unwrap();
    let path = dir.path().join("sample.json");
    interchange::write(&path, &sample).unwrap();
    let entries: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(entries.len(), 1, "no temporary file left behind");
    let back = datasets::read(&path, None).unwrap();
    assert_eq!(back, sample);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(v["format"], "topoformer-interaction");
    assert_eq!(v["version"], 1);
    assert_eq!(v["layout"], "kinect15");
    assert_eq!(v["action"], "05-shaking-hands");
    // Overwriting works.
    interchange::write(&path, &back).unwrap();
    assert_eq!(interchange::read(&path).unwrap(), sample);
}

#[test]
fn interchange_rejects_unknown_versions_and_bad_shapes() {
    let dir = TempDir::new("interchange-bad");
    let sample = synthetic::handshake().unwrap();
    let text = interchange::to_string(&sample).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["version"] = serde_json::json!(2);
    let p = dir.write("v2.json", &v.to_string());
    let (path, loc, msg) = format_error(datasets::read(&p, None).unwrap_err());
    assert_eq!((path, loc.as_str()), (p, "key version"));
    assert!(msg.contains("unsupported version 2"), "{msg}");

    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["leader"][3].as_array_mut().unwrap().pop();
    let p = dir.write("short.json", &v.to_string());
    let (_, loc, msg) = format_error(interchange::read(&p).unwrap_err());
    assert_eq!(loc, "key leader[3]");
    assert!(
        msg.contains("15 joints") && msg.contains("14 entries"),
        "{msg}"
    );

    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["follower"].as_array_mut().unwrap().pop();
    let p = dir.write("frames.json", &v.to_string());
    let (_, loc, _) = format_error(interchange::read(&p).unwrap_err());
    assert_eq!(loc, "key follower");

    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["layout"] = serde_json::json!("smpl");
    let p = dir.write("layout.json", &v.to_string());
    let (_, loc, _) = format_error(interchange::read(&p).unwrap_err());
    assert_eq!(loc, "key layout");

    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["format"] = serde_json::json!("something-else");
    let p = dir.write("fmt.json", &v.to_string());
    let (_, loc, _) = format_error(interchange::read(&p).unwrap_err());
    assert_eq!(loc, "key format");
}

/// Frame rates beyond `MAX_FPS` or below `MIN_FPS` are refused where the file states them;
/// the lowest ones are read (resampling them is bounded, see `features::resample`);
/// coordinates beyond `MAX_COORDINATE_M` are refused on read and on write.
#[test]
fn interchange_frame_rates_and_coordinates_are_bounded() {
    let dir = TempDir::new("interchange-bounds");
    let sample = synthetic::handshake().unwrap();
    let text = interchange::to_string(&sample).unwrap();
    let with = |key: &str, value: serde_json::Value, name: &str| {
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        v[key] = value;
        dir.write(name, &v.to_string())
    };
    let p = with("fps", serde_json::json!(20000.0), "fast.json");
    let (_, loc, msg) = format_error(interchange::read(&p).unwrap_err());
    assert_eq!(loc, "key fps");
    assert!(msg.contains("at most 10000 fps, got 20000"), "{msg}");
    // QA s25 review #11: 1e-9 fps was read and written as a rate.
    for tiny in [1e-9, 1e-7, 0.0099] {
        let p = with("fps", serde_json::json!(tiny), "tiny.json");
        let (_, loc, msg) = format_error(interchange::read(&p).unwrap_err());
        assert_eq!(loc, "key fps");
        assert!(msg.contains("at least 0.01 and at most 10000 fps"), "{msg}");
        let mut take = sample.clone();
        take.fps = tiny as f32;
        let err = interchange::to_string(&take).unwrap_err().to_string();
        assert!(err.contains("at least 0.01 and at most 10000 fps"), "{err}");
    }
    let p = with("fps", serde_json::json!(0.01), "slow.json");
    let slow = interchange::read(&p).unwrap();
    let err = topoformer_core::features::resample_interaction(&slow, 15.0).unwrap_err();
    assert!(matches!(err, Error::Resample { .. }), "{err:?}");

    let mut far = sample.clone();
    far.leader[[3, 4, 2]] = 1e30;
    let err = interchange::write(&dir.path().join("far.json"), &far)
        .unwrap_err()
        .to_string();
    assert!(err.contains("leader at frame 3, joint 4"), "{err}");
    assert!(!dir.path().join("far.json").exists());
    let mut fast = sample.clone();
    fast.fps = 1e9;
    assert!(interchange::to_string(&fast).is_err());

    // A coordinate beyond the bound found when the file is read names the file as well.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["follower"][2][5][0] = serde_json::json!(5e6);
    let p = dir.write("far away.json", &v.to_string());
    let err = topoformer_core::datasets::read(&p, None).unwrap_err();
    assert!(matches!(err, Error::InFile { .. }), "{err:?}");
    let err = err.to_string();
    assert!(
        err.starts_with(&format!("{}: follower at frame 2, joint 5", p.display())),
        "{err}"
    );
}

#[test]
fn every_layout_round_trips_through_interchange() {
    let dir = TempDir::new("interchange-layouts");
    for layout in LayoutId::ALL {
        let j = layout.layout().joint_count();
        let a = Array3::from_shape_fn((3, j, 3), |(t, k, c)| {
            (t * 100 + k * 3 + c) as f32 * 0.01 - 0.3
        });
        let b = a.mapv(|v| v + 0.123_456_7);
        let i = Interaction::new(layout, 25.0, "a-frame", "test", a, b).unwrap();
        let p = dir.path().join(format!("{layout} seq.json"));
        interchange::write(&p, &i).unwrap();
        assert_eq!(interchange::read(&p).unwrap(), i);
    }
}

// ---------------------------------------------------------------------------------------
// Formats, labels, synthetic

#[test]
fn formats_and_protocols_parse() {
    for f in Format::ALL {
        assert_eq!(Format::parse(f.as_str()).unwrap(), f);
    }
    assert!(Format::parse("fbx").is_err());
    for p in Protocol::all() {
        assert_eq!(Protocol::parse(&p.to_string()).unwrap(), p);
        let json = serde_json::to_string(&p).unwrap();
        assert_eq!(serde_json::from_str::<Protocol>(&json).unwrap(), p);
    }
    assert_eq!(
        serde_json::to_string(&Protocol::SbuFold(3)).unwrap(),
        "{\"sbu_fold\":3}"
    );
    assert!(Protocol::parse("sbu-fold6").is_err());
    assert_eq!(datasets::labels(Dataset::Expi).len(), 16);
    assert_eq!(
        datasets::labels(Dataset::Expi)[..7],
        expi::COMMON_ACTIONS.map(String::from)
    );
    assert_eq!(datasets::labels(Dataset::Chi3d).len(), 8);
    assert_eq!(
        datasets::labels(Dataset::Sbu),
        [
            "01-approaching",
            "02-departing",
            "03-kicking",
            "04-pushing",
            "05-shaking-hands",
            "06-hugging",
            "07-exchanging",
            "08-punching"
        ]
    );
    let dir = TempDir::new("detect");
    let p = dir.write("x.dat", "HIERARCHY\n");
    assert_eq!(Format::detect(&p).unwrap(), Format::Bvh);
    let p = dir.write("y.dat", "1,2,3\n");
    let err = Format::detect(&p).unwrap_err();
    assert!(err.to_string().contains("cannot tell"), "{err}");
    assert!(Format::detect(dir.path()).is_err());
}

fn dist(a: &Array3<f32>, t: usize, i: usize, b: &Array3<f32>, s: usize, j: usize) -> f32 {
    (0..3)
        .map(|c| (a[[t, i, c]] - b[[s, j, c]]).powi(2))
        .sum::<f32>()
        .sqrt()
}

#[test]
fn synthetic_handshake_is_plausible_and_deterministic() {
    let i = synthetic::handshake().unwrap();
    assert_eq!(i, synthetic::handshake().unwrap());
    assert_eq!(i.layout, LayoutId::Kinect15);
    assert_eq!(i.fps, 15.0);
    assert_eq!(i.source, "synthetic");
    assert!(datasets::labels(Dataset::Sbu).contains(&i.action));
    let t_end = i.frames() - 1;
    assert!((3.0..=4.0).contains(&(i.frames() as f32 / i.fps)));
    // Constant bone lengths.
    for person in [&i.leader, &i.follower] {
        for &(p, c) in KINECT15.bones {
            let l0 = dist(person, 0, p, person, 0, c);
            assert!(l0 > 0.05 && l0 < 0.6, "bone {p}-{c} length {l0}");
            for t in 0..i.frames() {
                let l = dist(person, t, p, person, t, c);
                assert!((l - l0).abs() < 1e-4, "bone {p}-{c} at {t}: {l} vs {l0}");
            }
        }
    }
    let rh = KINECT15.joint_index("RIGHT_HAND").unwrap();
    let torso = KINECT15.joint_index("TORSO").unwrap();
    // Far apart at the start, right hands together during the shake, apart again at the end.
    assert!(dist(&i.leader, 0, torso, &i.follower, 0, torso) > 2.5);
    let shake = (2.5 * i.fps) as usize;
    assert!(dist(&i.leader, shake, rh, &i.follower, shake, rh) < 0.08);
    assert!(dist(&i.leader, t_end, rh, &i.follower, t_end, rh) > 0.2);
    // The hand moves up and down while shaking.
    let zs: Vec<f32> = (33..45).map(|t| i.leader[[t, rh, 2]]).collect();
    let span =
        zs.iter().cloned().fold(f32::MIN, f32::max) - zs.iter().cloned().fold(f32::MAX, f32::min);
    assert!(span > 0.04, "shake amplitude {span}");
    // Left is on the left: the leader faces +X, so LEFT_ joints have larger Y.
    let (ls, rs) = (3, 6);
    assert!(i.leader[[0, ls, 1]] > i.leader[[0, rs, 1]]);
    assert!(i.follower[[0, ls, 1]] < i.follower[[0, rs, 1]]);
    // Feet near the ground, head on top.
    for t in 0..i.frames() {
        for person in [&i.leader, &i.follower] {
            assert!(person[[t, 11, 2]] > 0.0 && person[[t, 11, 2]] < 0.2);
            assert!(person[[t, 0, 2]] > 1.5);
        }
    }
    let _ = CHI3D.joint_count() + EXPI.joint_count();
}

#[test]
fn chains_cover_every_bone_once() {
    // docs/chains.md: every bone is in exactly one chain, except ExPI's two lateral
    // head-marker bones fhead → lhead / rhead, which are in none.
    for layout in LayoutId::ALL {
        let l = layout.layout();
        for &(p, c) in l.bones {
            let uses = l
                .chains
                .iter()
                .flat_map(|ch| ch.windows(2))
                .filter(|w| (w[0], w[1]) == (p, c) || (w[1], w[0]) == (p, c))
                .count();
            let marker = layout == LayoutId::Expi
                && l.joints[p] == "fhead"
                && (l.joints[c] == "lhead" || l.joints[c] == "rhead");
            let want = if marker { 0 } else { 1 };
            assert_eq!(
                uses, want,
                "{layout}: bone {}–{} is in {uses} chains",
                l.joints[p], l.joints[c]
            );
        }
    }
}

#[test]
fn every_limb_is_drawn_with_its_chain_and_the_head_markers_with_the_torso() {
    for layout in LayoutId::ALL {
        let l = layout.layout();
        let limb_chains = l.limb_chains();
        assert_eq!(limb_chains.len(), l.bones.len(), "{layout}");
        for (&(p, c), &chain) in l.bones.iter().zip(&limb_chains) {
            let in_chain = l.chains[chain]
                .windows(2)
                .any(|w| (w[0], w[1]) == (p, c) || (w[1], w[0]) == (p, c));
            let marker = layout == LayoutId::Expi
                && l.joints[p] == "fhead"
                && (l.joints[c] == "lhead" || l.joints[c] == "rhead");
            if marker {
                assert_eq!(CHAIN_NAMES[chain], "torso", "{layout}: {}", l.joints[c]);
            } else {
                assert!(
                    in_chain,
                    "{layout}: bone {}–{} drawn with {}",
                    l.joints[p], l.joints[c], CHAIN_NAMES[chain]
                );
            }
        }
    }
}

#[test]
fn describe_one_file() {
    let dir = TempDir::new("describe");
    let path = dir.path().join("hand shake.json");
    interchange::write(&path, &synthetic::handshake().unwrap()).unwrap();
    let d = datasets::describe(&path).unwrap();
    assert_eq!(d.format, Some(Format::Interchange));
    assert_eq!((d.layout, d.joints, d.persons), (LayoutId::Kinect15, 15, 2));
    assert_eq!((d.sequences, d.frames, d.fps), (1, 54, 15.0));
    assert_eq!(d.actions.keys().collect::<Vec<_>>(), ["05-shaking-hands"]);
    let text = d.to_string();
    assert!(
        text.contains("kinect15 (15 joints)") && text.contains("3.60 s"),
        "{text}"
    );
    // A folder holding it is a takes folder of one take; a folder of no take is refused.
    let folder = datasets::describe(dir.path()).unwrap();
    assert_eq!(
        (folder.dataset, folder.sequences),
        (Some(Dataset::Takes), 1)
    );
    let empty = TempDir::new("describe-empty");
    empty.write("notes.txt", "no takes here");
    let err = datasets::describe(empty.path()).unwrap_err();
    assert!(err.to_string().contains("not a dataset folder"), "{err}");
    let err = Protocol::default_for(empty.path()).unwrap_err();
    assert!(err.to_string().contains("not a dataset folder"), "{err}");
    let err = Protocol::default_for(&empty.path().join("gone")).unwrap_err();
    assert!(err.to_string().ends_with("gone does not exist"), "{err}");
}

/// A takes folder: two groups × two classes × three takes of the synthetic handshake, in
/// the interchange format, plus a file at the top (group `.`).
fn takes_folder() -> TempDir {
    let dir = TempDir::new("takes");
    let base = synthetic::handshake().unwrap();
    for group in ["pairA", "pairB"] {
        for (class, name) in [("greet", "hello"), ("shove", "push")] {
            for n in 1..=3 {
                let mut take = base.clone();
                take.action = class.to_string();
                let path = dir.path().join(format!("{group}/{name} {n}.json"));
                std::fs::create_dir_all(path.parent().unwrap()).unwrap();
                interchange::write(&path, &take).unwrap();
            }
        }
    }
    let mut top = base.clone();
    top.action = "greet".into();
    interchange::write(&dir.path().join("extra.json"), &top).unwrap();
    dir
}

#[test]
fn takes_folder_is_enumerated_and_split_seven_to_three_per_class() {
    let dir = takes_folder();
    // Not a take: other files are ignored, hidden folders skipped.
    dir.write("notes.txt", "not a take");
    dir.write(".cache/junk.json", "{");
    assert_eq!(datasets::detect_dataset(dir.path()), Some(Dataset::Takes));
    let refs = datasets::enumerate(dir.path(), Dataset::Takes).unwrap();
    assert_eq!(refs.len(), 13);
    let extra = refs.iter().find(|r| r.id == "extra").unwrap();
    assert_eq!(
        (extra.group.as_str(), extra.action.as_str(), extra.trial),
        (".", "greet", 1)
    );
    let push2 = refs.iter().find(|r| r.id == "pairB/push 2").unwrap();
    assert_eq!(
        (push2.group.as_str(), push2.action.as_str(), push2.trial),
        ("pairB", "shove", 2)
    );

    let split = datasets::load_split(dir.path(), Protocol::TakesCrossTrial).unwrap();
    let ids = |v: &[datasets::Sequence]| v.iter().map(|s| s.id.clone()).collect::<Vec<_>>();
    // greet: 7 takes → 5 train; shove: 6 → 4 train. Later trials are tested, both groups in
    // both parts.
    assert_eq!(
        ids(&split.test),
        [
            "pairA/hello 3",
            "pairA/push 3",
            "pairB/hello 3",
            "pairB/push 3"
        ]
    );
    assert_eq!(split.train.len(), 9);
    assert_eq!(
        datasets::labels_of(Dataset::Takes, split.train.iter().chain(&split.test)),
        ["greet", "shove"]
    );
    assert!(datasets::labels(Dataset::Takes).is_empty());
    assert_eq!(Dataset::Takes.layout(), None);
    let d = datasets::describe(dir.path()).unwrap();
    assert_eq!((d.dataset, d.sequences), (Some(Dataset::Takes), 13));
    assert_eq!(d.actions.get("shove"), Some(&6));
    // Its protocols: the cross-trial rule (the default), not takes-split (no split.csv).
    let splits: Vec<_> = d
        .protocols
        .iter()
        .map(|p| (p.protocol, p.train, p.test, p.error.clone()))
        .collect();
    assert_eq!(splits, [(Protocol::TakesCrossTrial, 9, 4, None)]);
    assert!(
        d.to_string().contains("takes-ct         9 train, 4 test"),
        "{d}"
    );
}

#[test]
fn takes_split_file_assigns_the_takes_and_names_bad_lines() {
    let dir = takes_folder();
    let err = |text: &str| {
        dir.write(datasets::protocol::TAKES_SPLIT_FILE, text);
        datasets::load_split(dir.path(), Protocol::TakesSplit)
            .unwrap_err()
            .to_string()
    };
    let missing = datasets::load_split(dir.path(), Protocol::TakesSplit).unwrap_err();
    assert!(
        missing.to_string().contains("split.csv is missing"),
        "{missing}"
    );
    // Unnamed, a takes folder's protocol is its split.csv's where it has one.
    assert_eq!(
        Protocol::default_for(dir.path()).unwrap(),
        Protocol::TakesCrossTrial
    );

    dir.write(
        "split.csv",
        "take,split\npairA/push 1.json,train\npairA/hello 1,train\n\nextra,test\n",
    );
    let split = datasets::load_split(dir.path(), Protocol::TakesSplit).unwrap();
    assert_eq!(
        Protocol::default_for(dir.path()).unwrap(),
        Protocol::TakesSplit
    );
    let ids = |v: &[datasets::Sequence]| v.iter().map(|s| s.id.clone()).collect::<Vec<_>>();
    assert_eq!(ids(&split.train), ["pairA/hello 1", "pairA/push 1"]);
    assert_eq!(ids(&split.test), ["extra"]);

    let d = datasets::describe(dir.path()).unwrap();
    let splits: Vec<_> = d
        .protocols
        .iter()
        .map(|p| (p.protocol, p.train, p.test))
        .collect();
    assert_eq!(
        splits,
        [
            (Protocol::TakesSplit, 2, 1),
            (Protocol::TakesCrossTrial, 9, 4)
        ]
    );

    let e = err("id,part\n");
    assert!(
        e.contains("split.csv:1: expected the header 'take,split'"),
        "{e}"
    );
    let e = err("take,split\npairA/hello 1,train\npairA/hello 9,test\n");
    assert!(e.contains("split.csv:3: no take 'pairA/hello 9'"), "{e}");
    let e = err("take,split\npairA/hello 1,train\nextra,test\npairA/hello 1,test\n");
    assert!(
        e.contains("split.csv:4: take 'pairA/hello 1' is listed again (first on line 2)"),
        "{e}"
    );
    let e = err("take,split\npairA/hello 1,validation\n");
    assert!(
        e.contains("split.csv:2: split must be 'train' or 'test'"),
        "{e}"
    );
    let e = err("take,split\npairA/hello 1,train\n");
    assert!(
        e.contains("needs takes in both parts (1 train, 0 test)"),
        "{e}"
    );
    // `info` says why the default cannot split, rather than leaving it out.
    let d = datasets::describe(dir.path()).unwrap();
    assert_eq!(d.protocols[0].protocol, Protocol::TakesSplit);
    let why = d.protocols[0].error.clone().unwrap_or_default();
    assert!(why.contains("needs takes in both parts"), "{why}");
}

#[test]
fn takes_folder_refuses_takes_without_a_class_or_at_another_frame_rate() {
    let dir = takes_folder();
    let mut unlabelled = synthetic::handshake().unwrap();
    unlabelled.action = String::new();
    let path = dir.path().join("pairA/unlabelled.json");
    interchange::write(&path, &unlabelled).unwrap();
    let e = datasets::enumerate(dir.path(), Dataset::Takes)
        .unwrap_err()
        .to_string();
    assert!(
        e.ends_with(
            "unlabelled.json: the take has no class: set its \"action\" (topoformer convert \
             --action LABEL)"
        ),
        "{e}"
    );
    std::fs::remove_file(&path).unwrap();

    let mut faster = synthetic::handshake().unwrap();
    faster.action = "greet".into();
    faster.fps = 30.0;
    interchange::write(&dir.path().join("pairB/fast.json"), &faster).unwrap();
    let e = datasets::load_split(dir.path(), Protocol::TakesCrossTrial)
        .unwrap_err()
        .to_string();
    let fast = dir.path().join("pairB/fast.json");
    assert!(
        e.contains(&format!("{} is at 30 fps", fast.display()))
            && e.contains("must share one layout and frame rate")
            && e.contains("the folder's is kinect15 at 15 fps (13 of 14 takes")
            && e.contains("topoformer convert FILE --fps 15 -o FILE"),
        "{e}"
    );
    // `info` summarises the usable takes and lists the bad one with its fix.
    let d = datasets::describe(dir.path()).unwrap();
    assert_eq!(d.sequences, 13);
    assert_eq!(d.bad_takes.len(), 1, "{:?}", d.bad_takes);
    assert!(
        d.bad_takes[0].contains(&format!(
            "topoformer convert {0} --fps 15 -o {0}",
            fast.display()
        )),
        "{:?}",
        d.bad_takes
    );
}

/// Review M5: 15.0001 fps (a BVH frame time of 0.066666 s) is the folder's 15 fps, and the
/// take is given exactly that rate; 15.1 fps is refused by file with the fix.
#[test]
fn takes_frame_rates_within_a_tolerance_are_one_and_others_are_named_by_file() {
    let dir = takes_folder();
    let mut nearly = synthetic::handshake().unwrap();
    nearly.action = "greet".into();
    nearly.fps = 15.0001;
    // First in id order: the folder's rate is still the common one, not the first take's.
    interchange::write(&dir.path().join("a-nearly.json"), &nearly).unwrap();
    let split = datasets::load_split(dir.path(), Protocol::TakesCrossTrial).unwrap();
    assert!(
        split
            .train
            .iter()
            .chain(&split.test)
            .all(|s| s.interaction.fps == 15.0),
        "every take at the folder's rate"
    );
    let d = datasets::describe(dir.path()).unwrap();
    assert_eq!((d.sequences, d.fps), (14, 15.0));
    assert!(d.bad_takes.is_empty(), "{:?}", d.bad_takes);

    nearly.fps = 15.1;
    interchange::write(&dir.path().join("a-nearly.json"), &nearly).unwrap();
    let e = datasets::load_split(dir.path(), Protocol::TakesCrossTrial)
        .unwrap_err()
        .to_string();
    let file = dir.path().join("a-nearly.json");
    assert!(
        e.contains(&format!("{} is at 15.1 fps", file.display())) && e.contains("--fps 15 -o FILE"),
        "{e}"
    );
}

/// NTSC 29.97 fps (30000/1001 = 29.97003, 0.0999 % below 30) is not the 30
/// fps of a folder, and is refused naming its file; 30.0003 fps still is 30.
#[test]
fn takes_at_ntsc_and_whole_rates_are_not_one_rate() {
    let dir = TempDir::new("takes-ntsc");
    let mut base = synthetic::handshake().unwrap();
    base.fps = 30.0;
    for group in ["pairA", "pairB"] {
        for n in 1..=3 {
            let mut take = base.clone();
            take.action = "greet".into();
            interchange::write(&dir.path().join(format!("{group}/hello {n}.json")), &take).unwrap();
        }
    }
    let mut odd = base.clone();
    odd.action = "greet".into();
    odd.fps = 30.0003;
    let file = dir.path().join("pairA/hello 9.json");
    interchange::write(&file, &odd).unwrap();
    let split = datasets::load_split(dir.path(), Protocol::TakesCrossTrial).unwrap();
    assert!(split
        .train
        .iter()
        .chain(&split.test)
        .all(|s| s.interaction.fps == 30.0));

    odd.fps = 29.97003;
    interchange::write(&file, &odd).unwrap();
    let e = datasets::load_split(dir.path(), Protocol::TakesCrossTrial)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(&format!("{} is at 29.97003 fps", file.display()))
            && e.contains(&format!(
                "the folder's is kinect15 at 30 fps (6 of 7 takes, e.g. {}",
                dir.path().join("pairA/hello 1.json").display()
            ))
            && e.contains("(within 0.05 %)")
            && e.contains("--fps 30 -o FILE"),
        "{e}"
    );
    let d = datasets::describe(dir.path()).unwrap();
    assert_eq!(d.bad_takes.len(), 1, "{:?}", d.bad_takes);
    assert!(
        d.bad_takes[0].contains(&format!(
            "{}: is at 29.97003 fps, not the folder's kinect15 at 30 fps",
            file.display()
        )),
        "{:?}",
        d.bad_takes
    );
}

/// Review M3: "handover " is the class "handover"; "Greet" beside "greet" is kept (they
/// may be meant as two) but noted by name and number of takes. Review M4: a class of one
/// take is noted, since the cross-trial rule tests none of it.
#[test]
fn takes_labels_are_trimmed_and_labels_differing_in_case_are_noted() {
    let dir = takes_folder();
    let mut take = synthetic::handshake().unwrap();
    take.action = "shove ".into();
    interchange::write(&dir.path().join("pairA/push 9.json"), &take).unwrap();
    take.action = "Greet".into();
    interchange::write(&dir.path().join("pairA/hello 9.json"), &take).unwrap();
    let refs = datasets::enumerate(dir.path(), Dataset::Takes).unwrap();
    let push9 = refs.iter().find(|r| r.id == "pairA/push 9").unwrap();
    assert_eq!((push9.action.as_str(), push9.trial), ("shove", 4));
    let split = datasets::load_split(dir.path(), Protocol::TakesCrossTrial).unwrap();
    assert_eq!(
        datasets::labels_of(Dataset::Takes, split.train.iter().chain(&split.test)),
        ["Greet", "greet", "shove"]
    );
    let d = datasets::describe(dir.path()).unwrap();
    assert_eq!(d.actions.get("shove"), Some(&7));
    assert_eq!(d.notes.len(), 2, "{:?}", d.notes);
    assert!(
        d.notes[0].contains("'Greet' (1 take) and 'greet' (7 takes) differ only in case"),
        "{:?}",
        d.notes
    );
    assert!(
        d.notes[1].contains("class 'Greet' has 1 take: takes-ct trains on it and tests nothing"),
        "{:?}",
        d.notes
    );
}

/// Review L5: a folder with several bad takes is still summarised, every bad take listed.
#[test]
fn describe_lists_every_bad_take_and_summarises_the_rest() {
    let dir = takes_folder();
    let mut unlabelled = synthetic::handshake().unwrap();
    unlabelled.action = " ".into();
    interchange::write(&dir.path().join("pairA/unlabelled.json"), &unlabelled).unwrap();
    dir.write("pairB/broken.json", "{ not json");
    let d = datasets::describe(dir.path()).unwrap();
    assert_eq!(d.sequences, 13);
    assert_eq!(d.bad_takes.len(), 2, "{:?}", d.bad_takes);
    let text = d.to_string();
    assert!(
        text.contains("bad takes: 2, left out of the figures above")
            && text.contains("unlabelled.json: the take has no class")
            && text.contains("broken.json"),
        "{text}"
    );
    assert!(text.contains("takes-ct         9 train, 4 test"), "{text}");
}

/// The real SBU split written out as a takes folder — every sequence as an interchange
/// file under its own id, and InterFormer's split as `split.csv` — loads back as the very
/// same sequences: your own data goes through the path the shipped model was trained on.
#[test]
fn sbu_as_a_takes_folder_loads_as_the_sbu_protocol() {
    let Some(root) = sbu_root() else { return };
    let sbu_split = datasets::load_split(&root, Protocol::SbuInterformer).unwrap();
    let dir = TempDir::new("sbu-takes");
    let mut csv = String::from("take,split\n");
    for (part, sequences) in [("train", &sbu_split.train), ("test", &sbu_split.test)] {
        for s in sequences.iter() {
            let path = dir.path().join(format!("{}.json", s.id));
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            interchange::write(&path, &s.interaction).unwrap();
            csv.push_str(&format!("{},{part}\n", s.id));
        }
    }
    dir.write("split.csv", &csv);
    assert_eq!(
        Protocol::default_for(dir.path()).unwrap(),
        Protocol::TakesSplit
    );
    let takes_split = datasets::load_split(dir.path(), Protocol::TakesSplit).unwrap();
    assert_eq!(takes_split, sbu_split);
    let all: Vec<_> = takes_split.train.iter().chain(&takes_split.test).collect();
    assert_eq!(
        datasets::labels_of(Dataset::Takes, all.iter().copied()),
        datasets::labels_of(Dataset::Sbu, all)
    );
}

/// A tab-separated `mocap_cleaned.tsv` (re-saved by a spreadsheet, true to its name) is
/// refused with a short message that says the fields are tab-separated, not with the whole
/// line echoed as one field.
#[test]
fn expi_tab_separated_rows_are_named_as_such() {
    let dir = TempDir::new("expi-tabs");
    let text = expi_text(2).replace(',', "\t");
    let path = dir.write("acro1/a-frame1/mocap_cleaned.tsv", &text);
    let (p, loc, msg) = format_error(expi::read(&path).unwrap_err());
    assert_eq!(p, path);
    assert_eq!(loc, "line 2, field 1");
    assert!(msg.contains("tab"), "{msg}");
    assert!(msg.contains("comma-separated"), "{msg}");
    assert!(msg.len() < 300, "the message echoes the whole line: {msg}");
}

/// JSON written by Python's `json.dump` spells a missing value `NaN` (or `Infinity`), which
/// JSON has not: the error says so rather than only "expected value".
#[test]
fn json_nan_and_infinity_are_named() {
    let dir = TempDir::new("json-nan");
    let mut v: serde_json::Value =
        serde_json::from_str(&chi3d_json(2, false, to_native_minus_y)).unwrap();
    v["joints3d_25"][0][1][7][2] = serde_json::json!(123456.5);
    for word in ["NaN", "Infinity", "-Infinity"] {
        let text = v.to_string().replace("123456.5", word);
        let path = dir.write(
            &format!("train/s04/joints3d_25/Push {}.json", word.len()),
            &text,
        );
        let (p, loc, msg) = format_error(datasets::read(&path, None).unwrap_err());
        assert_eq!(p, path);
        assert!(loc.starts_with("line 1, column"), "{loc}");
        assert!(
            msg.contains(word) && msg.contains("not a JSON number"),
            "{word}: {msg}"
        );
    }
}

/// A CHI3D file met as a take (the folder named is above the dataset, or a subject folder)
/// is named as a CHI3D file, with the folder to read instead, not as a stray document to
/// move out.
#[test]
fn a_chi3d_file_in_a_takes_folder_names_the_chi3d_folder() {
    let dir = TempDir::new("chi3d-above");
    dir.write(
        "data/chi3d/train/s02/joints3d_25/Grab 1.json",
        &chi3d_json(3, false, to_native_minus_y),
    );
    let above = dir.path().join("data");
    assert_eq!(datasets::detect_dataset(&above), Some(Dataset::Takes));
    let err = datasets::describe(&above).unwrap_err().to_string();
    let chi3d_dir = dir.path().join("data/chi3d/train");
    assert!(
        err.contains("is a CHI3D joints3d_25 file")
            && err.contains(&chi3d_dir.display().to_string()),
        "{err}"
    );
    assert!(!err.contains("move it out"), "{err}");
    let err = datasets::enumerate(&above, Dataset::Takes)
        .unwrap_err()
        .to_string();
    assert!(err.contains("is a CHI3D joints3d_25 file"), "{err}");
}

/// An SBU folder without `annotations.csv` (the dataset as downloaded from its authors) or
/// with blank actors loads with the travel rule's leaders; `info`, `train` and `eval` say so
/// rather than cast about one take in five silently.
#[test]
fn sbu_folder_notes_the_takes_whose_leader_is_guessed() {
    let dir = TempDir::new("sbu-guessed");
    let take = |t: usize| sbu_line(t, &sbu_values(t, 0.01)) + "\n";
    let text: String = (0..3).map(take).collect();
    dir.write("s01s02/05/001/skeleton_pos.txt", &text);
    dir.write("s03s04/08/002/skeleton_pos.txt", &text);
    let notes_of = |protocol: Protocol| {
        let split = datasets::load_split(dir.path(), protocol).unwrap();
        datasets::protocol::split_notes(dir.path(), protocol, &split.train, &split.test).unwrap()
    };
    let notes = notes_of(Protocol::SbuFold(1));
    assert!(
        notes.len() == 1
            && notes[0].contains("no annotations.csv")
            && notes[0].contains("all 2 takes")
            && notes[0].contains("travels farther"),
        "{notes:?}"
    );
    let d = datasets::describe(dir.path()).unwrap();
    assert!(
        d.notes.iter().any(|n| n.contains("no annotations.csv")),
        "{:?}",
        d.notes
    );
    // With the file: only the takes without an actor are named.
    dir.write(
        "annotations.csv",
        "sequence,actor,interformer_split\ns01s02/05/001,2,train\ns03s04/08/002,,test\n",
    );
    let notes = notes_of(Protocol::SbuFold(1));
    assert!(
        notes.len() == 1 && notes[0].contains("1 of 2 takes") && notes[0].contains("s03s04/08/002"),
        "{notes:?}"
    );
    let notes = notes_of(Protocol::SbuInterformer);
    assert_eq!(notes.len(), 1, "{notes:?}");
    dir.write(
        "annotations.csv",
        "sequence,actor,interformer_split\ns01s02/05/001,2,train\ns03s04/08/002,1,test\n",
    );
    let split = datasets::load_split(dir.path(), Protocol::SbuFold(1)).unwrap();
    let all: Vec<_> = split.train.iter().chain(&split.test).cloned().collect();
    assert!(
        datasets::protocol::split_notes(dir.path(), Protocol::SbuFold(1), &all, &[])
            .unwrap()
            .is_empty()
    );
}

/// A full SBU download has the hugging class (06), which the copy on this machine lacks:
/// its folder loads (it used to be refused as a whole), a single hugging file reads with its
/// class, and the protocol's labels are the classes present, in code order — 8 here, the
/// shipped model's 7 without hugging.
#[test]
fn sbu_hugging_takes_load_and_join_the_labels_when_present() {
    let dir = TempDir::new("sbu-hugging");
    let take = |t: usize| sbu_line(t, &sbu_values(t, 0.01)) + "\n";
    let text: String = (0..3).map(take).collect();
    dir.write("s01s02/05/001/skeleton_pos.txt", &text);
    let hug = dir.write("s01s02/06/001/skeleton_pos.txt", &text);
    dir.write("s03s04/08/001/skeleton_pos.txt", &text);
    assert_eq!(datasets::read(&hug, None).unwrap().action, "06-hugging");
    let split = datasets::load_split(dir.path(), Protocol::SbuFold(2)).unwrap();
    let all: Vec<_> = split.train.iter().chain(&split.test).collect();
    assert_eq!(all.len(), 3);
    assert_eq!(
        datasets::labels_of(Dataset::Sbu, all.iter().copied()),
        ["05-shaking-hands", "06-hugging", "08-punching"]
    );
    let without: Vec<_> = all
        .into_iter()
        .filter(|s| s.interaction.action != "06-hugging")
        .collect();
    assert_eq!(
        datasets::labels_of(Dataset::Sbu, without),
        ["05-shaking-hands", "08-punching"]
    );
}

/// QA F8: a dataset folder (ExPI, CHI3D, SBU) with several unreadable sequences is still
/// summarised, as a takes folder is: every bad sequence listed, one line each naming its
/// file and the place, the rest in the figures. Sequences the enumeration cannot place (an
/// SBU take folder without its file, a CHI3D file not named `<Action> <N>.json`) are listed
/// too.
#[test]
fn describe_of_a_dataset_folder_lists_every_bad_sequence() {
    // SBU: two good takes, a short row, a bad number and a take folder without its file.
    let dir = TempDir::new("describe-sbu-bad");
    let take = |t: usize| sbu_line(t, &sbu_values(t, 0.01)) + "\n";
    let good: String = (0..3).map(take).collect();
    dir.write("s01s02/05/001/skeleton_pos.txt", &good);
    dir.write("s03s04/05/001/skeleton_pos.txt", &good);
    let short = dir.write(
        "s01s02/05/002/skeleton_pos.txt",
        &format!("{}1,2,3\n", take(0)),
    );
    let nan = dir.write(
        "s03s04/08/002/skeleton_pos.txt",
        &format!("{}{}", take(0), take(1).replacen(",0.", ",nan", 1)),
    );
    std::fs::create_dir_all(dir.path().join("s01s02/08/003")).unwrap();
    let d = datasets::describe(dir.path()).unwrap();
    assert_eq!(d.sequences, 2, "{:?}", d.bad_takes);
    assert_eq!(d.bad_takes.len(), 3, "{:?}", d.bad_takes);
    let listed = d.bad_takes.join("\n");
    assert!(
        listed.contains(&format!("{}: line 2: expected 91", short.display()))
            && listed.contains(&format!("{}: line 2, field ", nan.display()))
            && listed.contains("s01s02/08/003 has no skeleton_pos.txt"),
        "{listed}"
    );
    assert!(
        d.to_string()
            .contains("bad takes: 3, left out of the figures above"),
        "{d}"
    );

    // CHI3D: one good file, three persons, 24 joints, a misnamed file.
    let dir = TempDir::new("describe-chi3d-bad");
    let good = chi3d_json(3, false, to_native_minus_y);
    dir.write("train/s02/joints3d_25/Grab 1.json", &good);
    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    let person = v["joints3d_25"][0].clone();
    v["joints3d_25"].as_array_mut().unwrap().push(person);
    let three = dir.write("train/s02/joints3d_25/Grab 2.json", &v.to_string());
    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    for p in v["joints3d_25"].as_array_mut().unwrap() {
        for frame in p.as_array_mut().unwrap() {
            frame.as_array_mut().unwrap().pop();
        }
    }
    let joints = dir.write("train/s02/joints3d_25/Grab 3.json", &v.to_string());
    dir.write("train/s02/joints3d_25/grab.json", &good);
    let d = datasets::describe(dir.path()).unwrap();
    assert_eq!(d.sequences, 1, "{:?}", d.bad_takes);
    assert_eq!(d.bad_takes.len(), 3, "{:?}", d.bad_takes);
    let listed = d.bad_takes.join("\n");
    assert!(
        listed.contains(&format!("{}: key joints3d_25", three.display()))
            && listed.contains(&format!("{}: key joints3d_25", joints.display()))
            && listed.contains("grab.json is not named '<Action> <N>.json'"),
        "{listed}"
    );

    // ExPI: one good take and one with a bad number.
    let dir = TempDir::new("describe-expi-bad");
    write_expi_sequence(&dir, "acro1", "a-frame", 1);
    let bad = dir.write(
        "acro1/a-frame2/mocap_cleaned.tsv",
        &expi_text(2).replacen("\n-3.5,", "\nx,", 1),
    );
    let d = datasets::describe(dir.path()).unwrap();
    assert_eq!(
        (d.sequences, d.bad_takes.len()),
        (1, 1),
        "{:?}",
        d.bad_takes
    );
    assert!(
        d.bad_takes[0].starts_with(&format!("{}: line 2, field 1", bad.display())),
        "{:?}",
        d.bad_takes
    );
    // Nothing usable at all: an error naming the bad ones, as for a takes folder.
    std::fs::remove_dir_all(dir.path().join("acro1/a-frame1")).unwrap();
    let err = datasets::describe(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("no usable take") && err.contains(&bad.display().to_string()),
        "{err}"
    );
}

/// QA C3: a tab-separated SBU `skeleton_pos.txt` is named as such, as an ExPI one is
/// (docs/formats.md), not counted as one comma-separated field.
#[test]
fn sbu_tab_separated_rows_are_named_as_such() {
    let dir = TempDir::new("sbu-tabs");
    let line = sbu_line(1, &sbu_values(0, 0.0)).replace(',', "\t");
    let path = dir.write(
        "s01s02/05/001/skeleton_pos.txt",
        &format!("{line}\n{line}\n"),
    );
    let (p, loc, msg) = format_error(datasets::read(&path, None).unwrap_err());
    assert_eq!((p, loc.as_str()), (path, "line 1"));
    assert!(
        msg.contains("tab-separated") && msg.contains("comma-separated"),
        "{msg}"
    );
    assert!(msg.len() < 300, "the message echoes the whole line: {msg}");
    // Under a name that is sniffed, the tabs are named too.
    let sniffed = dir.write("take.txt", &format!("{line}\n"));
    let (_, _, msg) = format_error(Format::detect(&sniffed).unwrap_err());
    assert!(msg.contains("tab-separated"), "{msg}");
}

/// A file of the other comma-separated dataset under this one's name (the name decides
/// before the contents are sniffed): the error says which it looks like and how to read it.
#[test]
fn a_row_of_the_other_dataset_is_named_with_its_format() {
    let dir = TempDir::new("other-dataset-rows");
    let sbu = sbu_line(1, &sbu_values(0, 0.0));
    let path = dir.write(
        "acro1/a-frame1/mocap_cleaned.tsv",
        &format!("{sbu}\n{sbu}\n"),
    );
    let (p, loc, msg) = format_error(datasets::read(&path, None).unwrap_err());
    assert_eq!((p, loc.as_str()), (path.clone(), "line 2"));
    assert!(
        msg.contains("SBU Kinect row") && msg.contains("`sbu`"),
        "{msg}"
    );
    assert_eq!(
        datasets::read(&path, Some(Format::Sbu)).unwrap().frames(),
        2
    );

    let expi = expi_text(2);
    let expi_rows: Vec<&str> = expi.lines().skip(1).map(str::trim).collect();
    let path = dir.write(
        "s01s02/05/001/skeleton_pos.txt",
        &format!("{}\n", expi_rows.join("\n")),
    );
    let (_, loc, msg) = format_error(datasets::read(&path, None).unwrap_err());
    assert_eq!(loc, "line 1");
    assert!(msg.contains("ExPI row") && msg.contains("`expi`"), "{msg}");
    // A row of neither width gets no guess.
    let path = dir.write("acro1/a-frame2/mocap_cleaned.tsv", "h\n1,2,3\n");
    let (_, _, msg) = format_error(datasets::read(&path, None).unwrap_err());
    assert!(!msg.contains("row;"), "{msg}");
}

/// Detection reads only a JSON file's top-level keys (the reading builds the tree), with the
/// reader's messages for what is not an object of a known format.
#[test]
fn json_detection_names_what_it_found() {
    let dir = TempDir::new("detect-json");
    let take = dir.write("take.json", "{\"values\": [1, 2], \"format\": \"x\"}");
    assert_eq!(Format::detect(&take).unwrap(), Format::Interchange);
    let chi3d = dir.write("c.json", "{\"joints3d_25\": [[[[1, 2, 3]]]]}");
    assert_eq!(Format::detect(&chi3d).unwrap(), Format::Chi3d);
    for (name, text, location, words) in [
        (
            "array.json",
            "[1, 2]",
            "top level",
            "expected a JSON object",
        ),
        (
            "other.json",
            "{\"joints\": {\"a\": 1}}",
            "top level",
            "neither \"format\"",
        ),
        (
            "nan.json",
            "{\"format\": [NaN]}",
            "line 1, column 13",
            "NaN",
        ),
        (
            "cut.json",
            "{\"format\": [1, ",
            "line 1, column 15",
            "invalid JSON",
        ),
    ] {
        let path = dir.write(name, text);
        let (_, loc, msg) = format_error(Format::detect(&path).unwrap_err());
        assert_eq!(loc, location, "{name}: {msg}");
        assert!(msg.contains(words), "{name}: {msg}");
    }
}

/// A file read as a format it is not: the message names the format its content is.
#[test]
fn a_file_read_as_another_format_is_told_what_it_is() {
    let dir = TempDir::new("other-format");
    let sbu_text: String = (1..=3)
        .map(|t| sbu_line(t, &sbu_values(t, 1.0)) + "\n")
        .collect();
    let sbu = dir.write("take.txt", &sbu_text);
    let chi3d = dir.write("c.json", &chi3d_json(2, false, |p| p));
    for (path, format, found) in [
        (&sbu, Format::Chi3d, "sbu"),
        (&sbu, Format::Interchange, "sbu"),
        (&sbu, Format::Bvh, "sbu"),
        (&chi3d, Format::Interchange, "chi3d"),
        (&chi3d, Format::Sbu, "chi3d"),
    ] {
        let err = datasets::read(path, Some(format)).unwrap_err().to_string();
        let hint = format!("the file's content is {found}: read it as format `{found}`");
        assert!(err.contains(&hint), "{format} of {}: {err}", path.display());
        let people = datasets::read_people(path, Some(format), &Default::default());
        assert!(people.unwrap_err().to_string().contains(&hint), "{format}");
    }
    // One of a BVH pair that is another format's file (Blender's Follower BVH given an
    // SBU take): told the same.
    let bvh = dir.write("b.bvh", "HIERARCHY\nROOT Hips\n{\n");
    let err = datasets::read_bvh_pair(&sbu, &bvh).unwrap_err().to_string();
    assert!(err.contains("the file's content is sbu"), "{err}");
    // An SBU file with another name read as ExPI keeps the reader's own hint, once.
    let err = datasets::read(&sbu, Some(Format::Expi))
        .unwrap_err()
        .to_string();
    assert_eq!(err.matches("read it as format").count(), 1, "{err}");
    // Content of no known format: no hint.
    let junk = dir.write("junk.txt", "hello\n");
    let err = datasets::read(&junk, Some(Format::Sbu))
        .unwrap_err()
        .to_string();
    assert!(!err.contains("content is"), "{err}");
}

/// QA s25 train #3: a take of a takes folder with a coordinate beyond ±1e6 m was listed
/// (`info`), and refused (`train`, `eval`), without its file: `Interaction`'s own error
/// names the array, frame and joint only. Every error of reading a take names the file.
#[test]
fn a_take_with_a_far_coordinate_is_named_by_its_file_in_a_folder() {
    let dir = takes_folder();
    let text = std::fs::read_to_string(dir.path().join("pairB/push 2.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["leader"][2][1][0] = serde_json::json!(1e30);
    let bad = dir.write("pairB/push 2.json", &v.to_string());
    let expected = format!(
        "{}: leader at frame 2, joint 1: coordinate 1e30 m is beyond ±1e6 m",
        bad.display()
    );

    let err = interchange::read(&bad).unwrap_err();
    assert!(matches!(err, Error::InFile { .. }), "{err:?}");
    assert!(err.to_string().starts_with(&expected), "{err}");
    // Listing the folder (`eval`'s "listing"), loading it (`train`'s "loading") and its
    // description (`info`'s bad takes).
    let err = datasets::enumerate(dir.path(), Dataset::Takes).unwrap_err();
    assert!(err.to_string().starts_with(&expected), "{err}");
    let err = datasets::load_all(dir.path(), Dataset::Takes).unwrap_err();
    assert!(err.to_string().starts_with(&expected), "{err}");
    let d = datasets::describe(dir.path()).unwrap();
    assert_eq!(d.bad_takes.len(), 1, "{:?}", d.bad_takes);
    assert!(d.bad_takes[0].starts_with(&expected), "{:?}", d.bad_takes);
}

/// QA s25 review #3: the class-label rule (no comma, no control character) was the CLI's
/// alone, so Python wrote takes labelled `greet,wave` or `push\nhard`, a folder of them
/// trained, and the model had classes its own CLI could not name. The interchange reader
/// and writer apply it; an empty label stays allowed (a single take may have no class).
#[test]
fn interchange_takes_refuse_class_labels_that_lists_cannot_hold() {
    let dir = TempDir::new("labels");
    let sample = synthetic::handshake().unwrap();
    let text = interchange::to_string(&sample).unwrap();
    for (label, why) in [
        ("greet,wave", "holds a comma"),
        ("push\nhard", "holds the control character '\\n'"),
        ("tab\there", "holds the control character '\\t'"),
    ] {
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        v["action"] = serde_json::json!(label);
        let p = dir.write("take.json", &v.to_string());
        let (path, loc, msg) = format_error(interchange::read(&p).unwrap_err());
        assert_eq!((path, loc.as_str()), (p.clone(), "key action"));
        assert!(msg.contains(why), "{msg}");

        let mut take = sample.clone();
        take.action = label.to_string();
        let out = dir.path().join("written.json");
        let err = interchange::write(&out, &take).unwrap_err().to_string();
        assert!(err.contains(why), "{err}");
        assert!(!out.exists());
    }
    let mut unlabelled = sample.clone();
    unlabelled.action = String::new();
    let p = dir.path().join("unlabelled.json");
    interchange::write(&p, &unlabelled).unwrap();
    assert_eq!(interchange::read(&p).unwrap().action, "");

    // In a takes folder the take is listed as bad, by its file, and the rest is read.
    let folder = takes_folder();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["action"] = serde_json::json!("push\nhard");
    let bad = folder.write("pairA/odd.json", &v.to_string());
    let d = datasets::describe(folder.path()).unwrap();
    assert_eq!(d.sequences, 13);
    assert_eq!(d.bad_takes.len(), 1, "{:?}", d.bad_takes);
    assert!(
        d.bad_takes[0].starts_with(&format!("{}: key action: class label", bad.display())),
        "{:?}",
        d.bad_takes
    );
}

/// QA s25 train #4: takes in millimetres (people 1.5 km tall) trained and predicted without
/// a word. A person taller than 3 m gets a note naming the unit that fits; a take in metres
/// none; a folder one note for all its takes, naming the first.
#[test]
fn people_too_tall_for_metres_get_a_note_with_the_unit_that_fits() {
    let base = synthetic::handshake().unwrap();
    let scaled = |k: f32| {
        let mut it = base.clone();
        it.leader.mapv_inplace(|v| v * k);
        it.follower.mapv_inplace(|v| v * k);
        it
    };
    let note =
        |it: &Interaction| datasets::scale_note(it.layout, &[it.leader.view(), it.follower.view()]);
    assert_eq!(note(&base), None);
    for (k, unit, factor) in [
        (1000.0, "millimetres", "0.001"),
        (100.0, "centimetres", "0.01"),
        (1.0 / 0.0254, "inches", "0.0254"),
    ] {
        let got = note(&scaled(k)).unwrap();
        assert!(
            got.starts_with("the leader stands")
                && got.contains(&format!("in {unit} the leader would be 1.54 m tall"))
                && got.ends_with(&format!("multiply the coordinates by {factor}")),
            "{got}"
        );
    }
    // No common unit fits: the height alone. Only the follower too tall: named.
    let odd = note(&scaled(10.0)).unwrap();
    assert!(odd.ends_with("must be in metres"), "{odd}");
    let mut follower_only = base.clone();
    follower_only.follower.mapv_inplace(|v| v * 1000.0);
    assert!(note(&follower_only)
        .unwrap()
        .starts_with("the follower stands"));

    // One file and a takes folder, as `info` describes them.
    let dir = TempDir::new("too-tall");
    let file = dir.path().join("mm.json");
    interchange::write(&file, &scaled(1000.0)).unwrap();
    let notes = datasets::describe(&file).unwrap().notes;
    assert!(
        notes
            .iter()
            .any(|n| n.starts_with(&format!("{}: the leader stands", file.display()))),
        "{notes:?}"
    );
    for name in ["pairA/a.json", "pairA/b.json", "pairB/c.json"] {
        let path = dir.path().join("takes").join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        interchange::write(&path, &scaled(1000.0)).unwrap();
    }
    let notes = datasets::describe(dir.path().join("takes")).unwrap().notes;
    let tall: Vec<_> = notes.iter().filter(|n| n.contains("too tall")).collect();
    assert_eq!(tall.len(), 1, "{notes:?}");
    assert!(
        tall[0].starts_with("pairA/a: the leader stands")
            && tall[0].ends_with("(and 2 more takes too tall for metres)"),
        "{tall:?}"
    );
    let metres = takes_folder();
    let notes = datasets::describe(metres.path()).unwrap().notes;
    assert!(!notes.iter().any(|n| n.contains("stands")), "{notes:?}");
}
