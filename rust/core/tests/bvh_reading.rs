//! BVH reading as users meet it: unit and up axis everywhere and the height check, rounded
//! frame times, one-person files, the name matcher for the add-on, the rates of a pair, and
//! the messages.

use std::path::PathBuf;

use topoformer_core::datasets::bvh::{self, BvhOptions};
use topoformer_core::datasets::{self, Format, ReadOptions};
use topoformer_core::skeleton::{Axis, KINECT15};
use topoformer_core::{Error, LayoutId};

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!(
            "topoformer-core-bvh-reading-{}-{name}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// How a fixture file is written.
struct Style {
    /// Metres per file unit.
    unit: f64,
    /// The file's up axis (Y or Z).
    up: Axis,
    frame_time: &'static str,
    frames: usize,
    /// Joint names: the Mixamo-style name is replaced where listed.
    rename: &'static [(&'static str, &'static str)],
}

impl Default for Style {
    fn default() -> Self {
        Style {
            unit: 0.01,
            up: Axis::Y,
            frame_time: "0.0333333",
            frames: 4,
            rename: &[],
        }
    }
}

/// (name, parent, offset in metres, Y up). Head 1.65 m, feet 0.11 m: 1.54 m tall.
const BONES: &[(&str, Option<&str>, [f64; 3])] = &[
    ("Hips", None, [0.0, 0.0, 0.0]),
    ("Spine", Some("Hips"), [0.0, 0.1, 0.0]),
    ("Neck", Some("Spine"), [0.0, 0.4, 0.0]),
    ("Head", Some("Neck"), [0.0, 0.15, 0.0]),
    ("LeftShoulder", Some("Neck"), [0.05, 0.0, 0.0]),
    ("LeftArm", Some("LeftShoulder"), [0.13, 0.0, 0.0]),
    ("LeftForeArm", Some("LeftArm"), [0.28, 0.0, 0.0]),
    ("LeftHand", Some("LeftForeArm"), [0.25, 0.0, 0.0]),
    ("RightShoulder", Some("Neck"), [-0.05, 0.0, 0.0]),
    ("RightArm", Some("RightShoulder"), [-0.13, 0.0, 0.0]),
    ("RightForeArm", Some("RightArm"), [-0.28, 0.0, 0.0]),
    ("RightHand", Some("RightForeArm"), [-0.25, 0.0, 0.0]),
    ("LeftUpLeg", Some("Hips"), [0.1, -0.05, 0.0]),
    ("LeftLeg", Some("LeftUpLeg"), [0.0, -0.42, 0.0]),
    ("LeftFoot", Some("LeftLeg"), [0.0, -0.42, 0.0]),
    ("RightUpLeg", Some("Hips"), [-0.1, -0.05, 0.0]),
    ("RightLeg", Some("RightUpLeg"), [0.0, -0.42, 0.0]),
    ("RightFoot", Some("RightLeg"), [0.0, -0.42, 0.0]),
];

/// A point given in metres, Y up, in the file's unit and axes.
fn native(p: [f64; 3], style: &Style) -> [f64; 3] {
    let q = match style.up {
        Axis::Z => [p[0], -p[2], p[1]],
        _ => p,
    };
    q.map(|v| v / style.unit)
}

/// The HIERARCHY of one person whose names are `prefix` + the bone's name.
fn hierarchy(style: &Style, prefix: &str) -> String {
    fn emit(i: usize, depth: usize, style: &Style, prefix: &str, out: &mut String) {
        let (name, parent, off) = BONES[i];
        let name = style
            .rename
            .iter()
            .find(|(from, _)| *from == name)
            .map_or(name, |(_, to)| *to);
        let pad = "  ".repeat(depth);
        let o = native(off, style);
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
            emit(*k, depth + 1, style, prefix, out);
        }
        if kids.is_empty() {
            out.push_str(&format!(
                "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 0 0\n{pad}  }}\n"
            ));
        }
        out.push_str(&format!("{pad}}}\n"));
    }
    let mut out = String::new();
    emit(0, 0, style, prefix, &mut out);
    out
}

/// One frame of one person: the root walks along x at hip height 1 m; a little knee bend.
fn frame(style: &Style, t: usize, x0: f64) -> String {
    let root = native([x0 + 0.02 * t as f64, 1.0, 0.0], style);
    let mut v: Vec<String> = root.iter().map(|x| format!("{x:.6}")).collect();
    v.extend(["0", "0", "0"].map(String::from));
    for (name, _, _) in &BONES[1..] {
        let bend = if name.ends_with("Leg") && !name.ends_with("UpLeg") {
            5.0 * t as f64
        } else {
            0.0
        };
        v.extend(["0".to_string(), format!("{bend}"), "0".to_string()]);
    }
    v.join(" ")
}

/// A BVH file of `people` (1 or 2) persons written in `style`.
fn bvh_text(style: &Style, people: usize) -> String {
    let mut text = String::from("HIERARCHY\n");
    for p in 0..people {
        text.push_str(&hierarchy(style, if p == 0 { "" } else { "B:" }));
    }
    text.push_str(&format!(
        "MOTION\nFrames: {}\nFrame Time: {}\n",
        style.frames, style.frame_time
    ));
    for t in 0..style.frames {
        let lines: Vec<String> = (0..people)
            .map(|p| frame(style, t, if p == 0 { -0.6 } else { 0.6 }))
            .collect();
        text.push_str(&lines.join(" "));
        text.push('\n');
    }
    text
}

fn options(unit: f64, up: Axis) -> ReadOptions {
    ReadOptions {
        bvh: BvhOptions {
            unit_to_metres: unit,
            up,
            ..BvhOptions::default()
        },
    }
}

fn height(motion: &ndarray::Array3<f32>) -> f64 {
    bvh::standing_height(LayoutId::Kinect15, motion.view()).unwrap()
}

fn message(err: Error) -> String {
    err.to_string()
}

/// The message of a height refusal and the reading it names as values (what the front ends
/// turn into their own flags, keywords or dialog settings).
fn refusal(err: Error) -> (String, Axis, Option<f64>) {
    let fit = err
        .bvh_fit()
        .unwrap_or_else(|| panic!("not a height refusal: {err}"));
    (err.to_string(), fit.up, fit.unit_to_metres)
}

/// Blender's exporter writes Z up in metres. Read as the default Y-up centimetres the
/// person was 100× too small and lying down, and nothing said so.
#[test]
fn a_blender_exported_file_is_refused_with_the_reading_that_fits_and_reads_with_it() {
    let dir = TempDir::new("blender");
    let style = Style {
        unit: 1.0,
        up: Axis::Z,
        frame_time: "0.033333",
        ..Style::default()
    };
    let two = dir.write("duo.bvh", &bvh_text(&style, 2));
    let (err, up, unit) = refusal(datasets::read(&two, None).unwrap_err());
    assert!(
        err.starts_with(&format!("{}: skeleton 1: ", two.display())),
        "{err}"
    );
    assert_eq!((up, unit), (Axis::Z, Some(1.0)));
    for part in [
        "read as Y up in centimetres",
        "read as Z up in metres it is 1.54 m tall",
        "set the up axis to Z and the unit to metres",
        "Blender's own BVH exporter",
        "turn the height check off",
    ] {
        assert!(err.contains(part), "{part:?} in {err}");
    }
    // The words are the core's; the flags and keywords are each front end's.
    assert!(
        !err.contains("--bvh") && !err.contains("unit_to_metres"),
        "{err}"
    );
    // With the reading it names: an upright 1.54 m person, and the rate 30 fps exactly.
    let it = datasets::read_with(&two, None, &options(1.0, Axis::Z)).unwrap();
    // (The knees bend a little: the median frame is 1.536 m.)
    assert!(
        (height(&it.leader) - 1.54).abs() < 0.01,
        "{}",
        height(&it.leader)
    );
    assert!((height(&it.follower) - 1.54).abs() < 0.01);
    assert_eq!(it.fps, 30.0);
    let torso = KINECT15.joint_index("TORSO").unwrap();
    assert!((it.leader[[0, torso, 2]] - 1.1).abs() < 1e-5);
    assert!((it.leader[[0, torso, 0]] + 0.6).abs() < 1e-5);
    // Given the format explicitly too; and the same for a pair.
    let again = datasets::read_with(&two, Some(Format::Bvh), &options(1.0, Axis::Z)).unwrap();
    assert_eq!(again, it);
    let a = dir.write("a.bvh", &bvh_text(&style, 1));
    let b = dir.write("b.bvh", &bvh_text(&style, 1));
    let (_, up, unit) = refusal(datasets::read_bvh_pair(&a, &b).unwrap_err());
    assert_eq!((up, unit), (Axis::Z, Some(1.0)));
    let pair = bvh::read_pair(&a, &b, &options(1.0, Axis::Z).bvh).unwrap();
    assert_eq!(pair.leader, it.leader);
    // The check can be turned off for a take that is right as read.
    let off = ReadOptions {
        bvh: BvhOptions {
            check_height: false,
            ..BvhOptions::default()
        },
    };
    let flat = datasets::read_with(&two, None, &off).unwrap();
    assert!(height(&flat.leader) < 0.05);
}

#[test]
fn other_units_get_their_own_suggestion() {
    let dir = TempDir::new("units");
    // CMU-scale (Y up, 1 unit = 5.6444 cm) read as centimetres: a 0.27 m person.
    let cmu = Style {
        unit: bvh::CMU_UNIT_M,
        ..Style::default()
    };
    let p = dir.write("cmu.bvh", &bvh_text(&cmu, 2));
    let (err, up, unit) = refusal(datasets::read(&p, None).unwrap_err());
    assert!(
        err.contains("read as Y up in CMU units (0.056444 m) it is 1.54 m tall"),
        "{err}"
    );
    assert_eq!((up, unit), (Axis::Y, Some(bvh::CMU_UNIT_M)));
    let it = datasets::read_with(&p, None, &options(bvh::CMU_UNIT_M, Axis::Y)).unwrap();
    assert!((height(&it.leader) - 1.54).abs() < 0.01);
    // Metres read as centimetres (Y up): 0.0154 m.
    let m = Style {
        unit: 1.0,
        ..Style::default()
    };
    let p = dir.write("metres.bvh", &bvh_text(&m, 2));
    let (_, up, unit) = refusal(datasets::read(&p, None).unwrap_err());
    assert_eq!((up, unit), (Axis::Y, Some(1.0)));
    // Z-up centimetres (what Blender's importer + exporter make of a Mixamo file).
    let zcm = Style {
        up: Axis::Z,
        ..Style::default()
    };
    let p = dir.write("zcm.bvh", &bvh_text(&zcm, 2));
    let (_, up, unit) = refusal(datasets::read(&p, None).unwrap_err());
    assert_eq!((up, unit), (Axis::Z, Some(0.01)));
    // Centimetres read as metres: 154 m tall, and so on.
    let cm = dir.write("cm.bvh", &bvh_text(&Style::default(), 2));
    let (err, up, unit) =
        refusal(datasets::read_with(&cm, None, &options(1.0, Axis::Y)).unwrap_err());
    assert!(err.contains("153.60 m tall"), "{err}");
    assert_eq!((up, unit), (Axis::Y, Some(0.01)));
    assert!(datasets::read(&cm, None).is_ok());
    // Inches read as centimetres: 0.61 m, which a 0.5 m floor would let through.
    let inches = Style {
        unit: 0.0254,
        ..Style::default()
    };
    let p = dir.write("inches.bvh", &bvh_text(&inches, 2));
    let (_, up, unit) = refusal(datasets::read(&p, None).unwrap_err());
    assert_eq!((up, unit), (Axis::Y, Some(0.0254)));
}

/// `Frame Time` rounded by the writer gives the rate it stands for.
#[test]
fn rounded_frame_times_snap_to_the_rate_they_stand_for() {
    let rate = |t: &str| bvh::frame_rate(t, t.parse().unwrap());
    assert_eq!(rate("0.033333"), 30.0); // Blender's %.6f of 30 fps
    assert_eq!(rate("0.0333333"), 30.0);
    assert_eq!(rate("3.3333e-02"), 30.0);
    assert_eq!(rate("0.041667"), 24.0);
    assert_eq!(rate("0.016667"), 60.0);
    assert_eq!(rate("0.008333"), 120.0);
    assert_eq!(rate("0.04"), 25.0);
    assert_eq!(rate("0.0333667"), 30000.0 / 1001.0);
    assert_eq!(rate("0.041708"), 24000.0 / 1001.0);
    // Too coarse to tell one rate (32, 33 and 34 fps all print as 0.03): as written.
    assert_eq!(rate("0.03"), 1.0 / 0.03);
    // Not a rounding of any whole or NTSC rate: as written.
    assert_eq!(rate("0.0347"), 1.0 / 0.0347);
    assert_eq!(rate("0.5"), 2.0);

    let dir = TempDir::new("rates");
    let style = Style {
        frame_time: "0.033333",
        frames: 20,
        ..Style::default()
    };
    let p = dir.write("r.bvh", &bvh_text(&style, 2));
    let it = datasets::read(&p, None).unwrap();
    assert_eq!(it.fps, 30.0);
    let back = topoformer_core::features::resample_interaction(&it, 30.0).unwrap();
    assert_eq!(back.frames(), 20);
}

/// The small parsing gaps.
#[test]
fn parsing_accepts_what_blender_does_and_says_what_is_wrong() {
    let dir = TempDir::new("parsing");
    let text = bvh_text(&Style::default(), 2);
    // Case of `Frames:` / `Frame Time:`.
    let lower = text
        .replace("Frames:", "FRAMES:")
        .replace("Frame Time:", "Frame time:");
    let p = dir.write("lower.bvh", &lower);
    assert_eq!(datasets::read(&p, None).unwrap().frames(), 4);

    // Names with spaces are joined with '_'.
    let spaced = Style {
        rename: &[("LeftHand", "Left Hand"), ("RightUpLeg", "Right Up Leg")],
        ..Style::default()
    };
    let p = dir.write("spaced.bvh", &bvh_text(&spaced, 2));
    let parsed = bvh::read_bvh(&p).unwrap();
    assert!(parsed.joints.iter().any(|j| j.name == "Left_Hand"));
    assert!(parsed.joints.iter().any(|j| j.name == "B:Right_Up_Leg"));
    let it = datasets::read(&p, None).unwrap();
    let plain = datasets::read(dir.write("plain.bvh", &text), None).unwrap();
    assert_eq!(it.leader, plain.leader);

    // No frames.
    let head = text.split("Frames:").next().unwrap();
    let p = dir.write("zero.bvh", &format!("{head}Frames: 0\nFrame Time: 0.04\n"));
    let err = message(bvh::read_bvh(&p).unwrap_err());
    assert!(err.contains("the file has no frames"), "{err}");
    assert!(!err.contains("declares"), "{err}");

    // A missing '}' names the joint left open.
    let lines: Vec<&str> = text.lines().collect();
    let motion = lines.iter().position(|l| *l == "MOTION").unwrap();
    // The last '}' before MOTION closes the second ROOT.
    let mut broken: Vec<&str> = lines.clone();
    broken.remove(motion - 1);
    let p = dir.write("brace.bvh", &(broken.join("\n") + "\n"));
    let err = message(bvh::read_bvh(&p).unwrap_err());
    assert!(
        err.contains("joint 'B:Hips'") && err.contains("closing '}' is missing"),
        "{err}"
    );
    // Two braces missing at the end of a one-person file: the inner joint still open is named,
    // with the joints around it.
    let one = bvh_text(&Style::default(), 1);
    let mut lines: Vec<&str> = one.lines().collect();
    let motion = lines.iter().position(|l| *l == "MOTION").unwrap();
    lines.drain(motion - 2..motion);
    let p = dir.write("brace2.bvh", &(lines.join("\n") + "\n"));
    let err = message(bvh::read_bvh(&p).unwrap_err());
    assert!(
        err.contains("joint 'RightUpLeg'") && err.contains("open joints: Hips > RightUpLeg"),
        "{err}"
    );
    // The first person's ROOT left open before the second's.
    let hips_end = text.lines().position(|l| l == "ROOT B:Hips").unwrap() - 1;
    let mut lines: Vec<&str> = text.lines().collect();
    lines.remove(hips_end);
    let p = dir.write("brace3.bvh", &(lines.join("\n") + "\n"));
    let err = message(bvh::read_bvh(&p).unwrap_err());
    assert!(
        err.contains("joint 'Hips' of line 2 is not closed"),
        "{err}"
    );
}

/// A one-person file. `read` says where to go in every front end; `read_people`
/// gives its person (what `predict` and `info` use).
#[test]
fn a_one_person_file_is_a_leader_and_the_message_names_every_route() {
    let dir = TempDir::new("one");
    let one = dir.write("leader.bvh", &bvh_text(&Style::default(), 1));
    let error = datasets::read(&one, None).unwrap_err();
    assert!(datasets::bvh::is_one_person(&error), "{error}");
    let err = message(error);
    for part in [
        "holds 1 skeleton, one person",
        "2 ROOTs",
        "read_bvh_pair",
        "Follower BVH",
    ] {
        assert!(err.contains(part), "{part:?} in {err}");
    }
    // Command-neutral: only `convert` has --second, and the CLI says so itself.
    assert!(!err.contains("--second"), "{err}");
    let three = dir.write("trio.bvh", &bvh_text(&Style::default(), 3));
    let error = datasets::read(&three, None).unwrap_err();
    assert!(!datasets::bvh::is_one_person(&error), "{error}");
    let people = datasets::read_people(&one, None, &ReadOptions::default()).unwrap();
    assert_eq!(people.people.len(), 1);
    assert_eq!(people.fps, 30.0);
    let two = dir.write("duo.bvh", &bvh_text(&Style::default(), 2));
    let both = datasets::read_people(&two, None, &ReadOptions::default()).unwrap();
    assert_eq!(both.people.len(), 2);
    assert_eq!(both.people[0], people.people[0]);
    // Another format: its two people.
    let json = dir.0.join("take.json");
    datasets::interchange::write(&json, &datasets::synthetic::handshake().unwrap()).unwrap();
    let take = datasets::read_people(&json, None, &ReadOptions::default()).unwrap();
    assert_eq!(
        (take.people.len(), take.action.as_str()),
        (2, "05-shaking-hands")
    );
    // The height check applies to the one person too.
    let style = Style {
        unit: 1.0,
        up: Axis::Z,
        ..Style::default()
    };
    let z = dir.write("z.bvh", &bvh_text(&style, 1));
    let (_, up, unit) =
        refusal(datasets::read_people(&z, None, &ReadOptions::default()).unwrap_err());
    assert_eq!((up, unit), (Axis::Z, Some(1.0)));
    // A pair given a two-person file says how to read that.
    let err = message(datasets::read_bvh_pair(&two, &one).unwrap_err());
    assert!(
        err.contains("holds 2 skeletons") && err.contains("without --second"),
        "{err}"
    );
}

/// Frame counts that differ say which file is longer, by how much, and what to do.
#[test]
fn a_pair_of_different_lengths_says_which_is_longer() {
    let dir = TempDir::new("lengths");
    let a = dir.write(
        "a.bvh",
        &bvh_text(
            &Style {
                frames: 21,
                ..Style::default()
            },
            1,
        ),
    );
    let b = dir.write(
        "b.bvh",
        &bvh_text(
            &Style {
                frames: 20,
                ..Style::default()
            },
            1,
        ),
    );
    let err = message(datasets::read_bvh_pair(&a, &b).unwrap_err());
    assert!(
        err.contains(&format!("{} is 1 frame longer", a.display()))
            && err.contains("one capture")
            && err.contains("set its 'Frames:' to 20"),
        "{err}"
    );
}

/// A pair is compared by the rates its frame times stand for, not by the
/// tokens: `0.033333` (Blender's `%.6f`) and `0.0333333` are both 30 fps; 30 against 24 fps
/// is refused in fps.
#[test]
fn a_pair_is_compared_by_its_snapped_frame_rates() {
    let dir = TempDir::new("pair-rates");
    let file = |name: &str, frame_time: &'static str| {
        dir.write(
            name,
            &bvh_text(
                &Style {
                    frame_time,
                    frames: 20,
                    ..Style::default()
                },
                1,
            ),
        )
    };
    let a = file("a.bvh", "0.033333");
    let b = file("b.bvh", "0.0333333");
    let pair = datasets::read_bvh_pair(&a, &b).unwrap();
    assert_eq!((pair.fps, pair.frames()), (30.0, 20));

    let c = file("c.bvh", "0.041667");
    let err = message(datasets::read_bvh_pair(&a, &c).unwrap_err());
    assert!(
        err.starts_with(&format!("{}: MOTION: ", c.display()))
            && err.contains(&format!("differs from that of {}", a.display()))
            && err.contains("30 fps vs 24 fps"),
        "{err}"
    );
    // NTSC against the whole rate: 29.97 fps is not 30.
    let d = file("d.bvh", "0.0333667");
    let err = message(datasets::read_bvh_pair(&a, &d).unwrap_err());
    assert!(err.contains("30 fps vs 29.97 fps"), "{err}");
}

/// The matcher the add-on's Auto-fill gets: CMU's `LeftShoulder` is the clavicle, and
/// `mixamorig:` prefixes go.
fn matched(names: &[&str]) -> Vec<Option<String>> {
    bvh::match_names(LayoutId::Kinect15, names)
        .unwrap()
        .into_iter()
        .map(|k| k.map(|k| names[k].to_string()))
        .collect()
}

#[test]
fn joint_names_match_as_the_reader_maps_them() {
    let cmu: Vec<&str> = BONES.iter().map(|b| b.0).collect();
    let got = matched(&cmu);
    let at = |j: &str| got[KINECT15.joint_index(j).unwrap()].clone();
    assert_eq!(at("LEFT_SHOULDER").as_deref(), Some("LeftArm"));
    assert_eq!(at("RIGHT_SHOULDER").as_deref(), Some("RightArm"));
    assert_eq!(at("TORSO").as_deref(), Some("Spine"));
    let mixamo: Vec<String> = cmu.iter().map(|n| format!("mixamorig:{n}")).collect();
    let mixamo: Vec<&str> = mixamo.iter().map(String::as_str).collect();
    let got = matched(&mixamo);
    assert!(got.iter().all(Option::is_some), "{got:?}");
    assert_eq!(
        got[KINECT15.joint_index("HEAD").unwrap()].as_deref(),
        Some("mixamorig:Head")
    );
    // Missing joints are None; a layout without a table is an error.
    let got = matched(&["Hips", "Head"]);
    assert_eq!(got.iter().filter(|g| g.is_some()).count(), 1);
    assert!(bvh::match_names(LayoutId::Expi, &["Head"]).is_err());
}

/// The second character of a two-person file told apart by a suffix on every joint
/// (`Hips_B`, as DCC tools number duplicates) reads as one with a namespace (`B:Hips`) does:
/// the same motion.
#[test]
fn a_second_skeleton_named_with_a_suffix_reads_as_with_a_namespace() {
    let dir = TempDir::new("suffix");
    let style = Style::default();
    let namespaced = bvh_text(&style, 2);
    let suffixed: String = namespaced
        .lines()
        .map(|line| {
            let trimmed = line.trim_start();
            for kw in ["ROOT B:", "JOINT B:"] {
                if let Some(name) = trimmed.strip_prefix(kw) {
                    let pad = &line[..line.len() - trimmed.len()];
                    return format!("{pad}{} {name}_B\n", &kw[..kw.len() - 3]);
                }
            }
            format!("{line}\n")
        })
        .collect();
    assert!(suffixed.contains("JOINT Spine_B") && !suffixed.contains("B:"));
    let a = datasets::read(dir.write("ns.bvh", &namespaced), None).unwrap();
    let b = datasets::read(dir.write("suffix.bvh", &suffixed), None).unwrap();
    assert_eq!(a.leader, b.leader);
    assert_eq!(a.follower, b.follower);
}

/// A one-person BVH whose joints nest `depth` levels (the ROOT is level 1), each one unit
/// above its parent, as the QA's generator wrote it: `JOINT j0` on line 6, the next every
/// 4 lines.
fn nested_bvh(depth: usize) -> String {
    let mut text = String::from(
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition \
         Zrotation Xrotation Yrotation\n",
    );
    for i in 0..depth - 1 {
        text.push_str(&format!("JOINT j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 0\n"));
    }
    text.push_str(&"}\n".repeat(depth));
    text.push_str("MOTION\nFrames: 1\nFrame Time: 0.0333333\n0 0 0 0 0 0\n");
    text
}

/// QA s25 review #1: joints nested 20,000 deep (an 830 KB file) overflowed the parser's
/// stack, which aborted the CLI and killed Python and Blender. Nesting beyond
/// `MAX_JOINT_DEPTH` is refused, naming the file and the line of the first JOINT too deep.
#[test]
fn joints_nested_deeper_than_any_skeleton_are_refused_not_a_crash() {
    let dir = TempDir::new("deep");
    let deep = dir.write("deep.bvh", &nested_bvh(20_000));
    let err = message(datasets::read(&deep, None).unwrap_err());
    // Level MAX + 1 is joint j(MAX - 1), on line 6 + 4 (MAX - 1), inside j(MAX - 2).
    let depth = bvh::MAX_JOINT_DEPTH;
    let line = 6 + 4 * (depth - 1);
    assert!(
        err.starts_with(&format!(
            "{}: line {line}: joints nested more than {depth} levels deep (this JOINT is \
             inside joint 'j{}' of line {})",
            deep.display(),
            depth - 2,
            line - 4
        )),
        "{err}"
    );
    // The people reader (`info`, `predict`, the add-on's one-person import) too.
    let err = message(datasets::read_people(&deep, None, &ReadOptions::default()).unwrap_err());
    assert!(err.contains("joints nested more than"), "{err}");
    // The deepest nesting allowed is parsed.
    let deepest = dir.write("deepest.bvh", &nested_bvh(depth));
    let parsed = bvh::read_bvh(&deepest).unwrap();
    assert_eq!(parsed.joints.len(), depth);
    assert_eq!(parsed.joints[depth - 1].parent, Some(depth - 2));
}

/// QA s25 review #4: one file as both people of a pair was refused by `convert --second`
/// only; Python's `read_bvh_pair` and the scripts made a "pair" of one person standing
/// inside itself. The core's pair reader refuses it, also under another spelling or a link.
#[test]
fn one_file_as_both_people_of_a_pair_is_refused() {
    let dir = TempDir::new("same-pair");
    let a = dir.write("a.bvh", &bvh_text(&Style::default(), 1));
    let expected = format!(
        "the follower's file {} is the same file as the leader's, {}: a pair needs the two \
         people's files",
        a.display(),
        a.display()
    );
    assert_eq!(
        message(datasets::read_bvh_pair(&a, &a).unwrap_err()),
        expected
    );
    let options = BvhOptions::default();
    let dotted = dir.0.join(".").join("a.bvh");
    let err = message(bvh::read_pair(&a, &dotted, &options).unwrap_err());
    assert!(err.contains("is the same file as the leader's"), "{err}");
    #[cfg(unix)]
    {
        let link = dir.0.join("link.bvh");
        std::os::unix::fs::symlink(&a, &link).unwrap();
        let err = message(bvh::read_pair(&link, &a, &options).unwrap_err());
        assert!(err.contains("is the same file as the leader's"), "{err}");
    }
    // Two files with the same content are two people (a copy is a user's own choice).
    let b = dir.write("b.bvh", &bvh_text(&Style::default(), 1));
    assert!(bvh::read_pair(&a, &b, &options).is_ok());
}

/// QA s25 review #5: "no joint for …" listed every joint of the file (70 KB for 10,000
/// joints, in one line and in Blender's report popup). It lists the first 30 and counts the
/// rest.
#[test]
fn a_file_without_the_layouts_joints_lists_only_the_first_of_its_own() {
    let dir = TempDir::new("many-joints");
    let mut text = String::from(
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n",
    );
    for i in 0..9_999 {
        text.push_str(&format!("JOINT j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 0\n}}\n"));
    }
    text.push_str("}\nMOTION\nFrames: 1\nFrame Time: 0.0333333\n0 0 0\n");
    let path = dir.write("many.bvh", &text);
    let err = message(datasets::read_people(&path, None, &ReadOptions::default()).unwrap_err());
    assert!(err.contains("no joint for HEAD"), "{err}");
    assert!(
        err.ends_with(
            "; the file has Hips, j0, j1, j2, j3, j4, j5, j6, j7, j8, j9, j10, j11, \
             j12, j13, j14, j15, j16, j17, j18, j19, j20, j21, j22, j23, j24, j25, j26, j27, \
             j28, … and 9970 more"
        ),
        "{err}"
    );
    assert!(err.len() < 2_000, "{} bytes", err.len());
}
