//! SBU Kinect Interaction (Yun et al. 2012): `sXXsYY/<class>/<take>/skeleton_pos.txt`.
//!
//! One line per frame, comma-separated, no header: the frame number, then person 1's 15
//! joints (x, y, z), then person 2's: 91 fields. The values are normalised; the dataset's
//! inverse gives millimetres in the Kinect camera frame, Y up:
//! `X = 1280 − 2560·x`, `Y = 960 − 1920·y`, `Z = 10000·z / 7.8125`.
//! Read as a right-handed frame, (X, Y, Z) puts the LEFT_ joints on the person's left (checked
//! on all 261 real sequences, see `docs/formats.md`), so the conversion to the canonical frame
//! is the proper rotation `(X, Y, Z) → (X, −Z, Y)` and millimetres → metres.
//!
//! The sensor was not level: read that way, the bodies lean 9.5° away from the camera on
//! average and the floor is about 1.3 m below the sensor and falls away with depth. Each take
//! is therefore levelled: rotated about the sensor's X axis by [`SENSOR_TILT_DEGREES`]
//! (`sensor_to_level`) and shifted so the floor is at `z = 0` (`level`), as every other reader's
//! is — otherwise a model trained on SBU places its followers 1.3 m under any other scene's
//! floor. The measurement is in `docs/formats.md`.
//!
//! The leader is the annotated actor (`annotations.csv` next to the subject-pair folders);
//! where the actor is blank or unknown, the person whose joints travel farther in total.
//! About 15 frames per second.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ndarray::Array3;

use crate::error::{Error, Result};
use crate::interaction::Interaction;
use crate::skeleton::{LayoutId, KINECT15};

use super::{apply, parse_number, read_text, to_f32, travel};

/// Joints per person.
pub const JOINTS: usize = 15;
/// Fields per line: frame number + 2 × 15 × 3.
pub const FIELDS: usize = 1 + 2 * JOINTS * 3;
/// The file name inside each take folder.
pub const FILE_NAME: &str = "skeleton_pos.txt";
/// The annotation file at the dataset root.
pub const ANNOTATIONS: &str = "annotations.csv";

/// How far the sensor's up axis is tilted from the vertical, about its X axis (degrees): the
/// mean direction from the feet to the head over all 12,358 person-frames of the dataset,
/// read without levelling, is 9.3° from the vertical toward the far side, from the hips to
/// the shoulders 9.7° (`docs/formats.md`). One value for the whole dataset: per take the
/// estimate scatters by 3–5° with how people lean, more than it varies between subject pairs.
pub const SENSOR_TILT_DEGREES: f64 = 9.5;

/// Class folder codes and the labels used for them (`<code>-<name>`), in code order: the
/// dataset's 8 classes. The copy on this project's machines has no 06 (hugging); a
/// protocol's labels are the classes its folder holds ([`crate::datasets::labels_of`]), so
/// models trained on that copy have 7 and a full download gives 8.
pub const CLASSES: [(&str, &str); 8] = [
    ("01", "01-approaching"),
    ("02", "02-departing"),
    ("03", "03-kicking"),
    ("04", "04-pushing"),
    ("05", "05-shaking-hands"),
    ("06", "06-hugging"),
    ("07", "07-exchanging"),
    ("08", "08-punching"),
];

/// The dataset's own 5-fold protocol, by subject pair.
pub const FOLDS: [&[&str]; 5] = [
    &["s01s02", "s03s04", "s05s02", "s06s04"],
    &["s02s03", "s02s07", "s03s05", "s05s03"],
    &["s01s03", "s01s07", "s07s01", "s07s03"],
    &["s02s01", "s03s02", "s06s03", "s02s06"],
    &["s04s02", "s04s03", "s06s02", "s03s06", "s04s06"],
];

/// The label of a class folder code (`05` → `05-shaking-hands`).
pub fn class_label(code: &str) -> Option<&'static str> {
    CLASSES.iter().find(|(c, _)| *c == code).map(|(_, l)| *l)
}

/// InterFormer's published split membership of a sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InterformerSplit {
    Train,
    Test,
}

/// One row of `annotations.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Annotation {
    /// 1 or 2 (file column order), `None` where blank.
    pub actor: Option<u8>,
    pub split: Option<InterformerSplit>,
}

/// `annotations.csv`: `sequence,actor,interformer_split`, keyed by `sXXsYY/CC/TTT`.
pub fn read_annotations(path: &Path) -> Result<BTreeMap<String, Annotation>> {
    let text = read_text(path)?;
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == "sequence,actor,interformer_split" => {}
        Some((_, h)) => {
            return Err(Error::format(
                path,
                "line 1",
                format!("expected the header 'sequence,actor,interformer_split', got '{h}'"),
            ))
        }
        None => return Err(Error::format(path, "line 1", "empty file")),
    }
    let mut out = BTreeMap::new();
    for (i, line) in lines {
        let lineno = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != 3 {
            return Err(Error::format(
                path,
                format!("line {lineno}"),
                format!("expected 3 fields, got {}", fields.len()),
            ));
        }
        let actor = match fields[1] {
            "" => None,
            "1" => Some(1),
            "2" => Some(2),
            other => {
                return Err(Error::format(
                    path,
                    format!("line {lineno}, field 2"),
                    format!("expected actor 1, 2 or blank, got '{other}'"),
                ))
            }
        };
        let split = match fields[2] {
            "" => None,
            "train" => Some(InterformerSplit::Train),
            "test" => Some(InterformerSplit::Test),
            other => {
                return Err(Error::format(
                    path,
                    format!("line {lineno}, field 3"),
                    format!("expected train, test or blank, got '{other}'"),
                ))
            }
        };
        if out
            .insert(fields[0].to_string(), Annotation { actor, split })
            .is_some()
        {
            return Err(Error::format(
                path,
                format!("line {lineno}, field 1"),
                format!("sequence '{}' listed twice", fields[0]),
            ));
        }
    }
    Ok(out)
}

/// The sequence id `sXXsYY/CC/TTT` and dataset root of a `skeleton_pos.txt` path, when the
/// path has the dataset's folder structure.
pub fn sequence_id(path: &Path) -> Option<(String, PathBuf)> {
    let take_dir = path.parent()?;
    let class_dir = take_dir.parent()?;
    let pair_dir = class_dir.parent()?;
    let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
    let (take, class, pair) = (name(take_dir)?, name(class_dir)?, name(pair_dir)?);
    if !is_pair_name(&pair) || class.len() != 2 || !class.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let root = pair_dir.parent().unwrap_or(Path::new("")).to_path_buf();
    Some((format!("{pair}/{class}/{take}"), root))
}

/// `sXXsYY`.
pub fn is_pair_name(name: &str) -> bool {
    let b = name.as_bytes();
    b.len() == 6
        && b[0] == b's'
        && b[3] == b's'
        && [1, 2, 4, 5].iter().all(|&i| b[i].is_ascii_digit())
}

/// How the leader of a sequence was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LeaderRule {
    /// The annotated actor (1 or 2).
    Annotated(u8),
    /// No annotation: the person whose joints travel farther in total.
    FartherTravel,
}

/// Reads one `skeleton_pos.txt`. The actor is looked up in `annotations.csv` at the dataset
/// root when the path has the dataset's structure and that file exists; otherwise (or where
/// the actor is blank) the farther-travelling person leads.
pub fn read(path: &Path) -> Result<Interaction> {
    let (actor, id) = match sequence_id(path) {
        Some((id, root)) => {
            let ann = root.join(ANNOTATIONS);
            let actor = if ann.is_file() {
                read_annotations(&ann)?.get(&id).and_then(|a| a.actor)
            } else {
                None
            };
            (actor, Some(id))
        }
        None => (None, None),
    };
    let action = id
        .as_deref()
        .and_then(|id| id.split('/').nth(1))
        .and_then(class_label)
        .unwrap_or("");
    read_with_actor(path, actor, action, &path.display().to_string()).map(|(i, _)| i)
}

/// Why [`read`] of `path` cannot take the leader from `annotations.csv` and falls back on
/// the travel rule, or `None` when it finds the annotated actor. The travel rule picks the
/// other person in about one take of five (48 of the 225 takes with an annotated actor), so a
/// take copied out of its dataset folder must say so rather than be silently mis-cast.
pub fn leader_note(path: &Path) -> Option<String> {
    const RULE: &str = "so the person who travels farther leads — the other person than \
                        the annotated actor in about one SBU take of five";
    let Some((id, root)) = sequence_id(path) else {
        return Some(format!(
            "{} is not inside an SBU dataset folder (<root>/sXXsYY/CC/TTT/), so its leader is \
             not looked up in {ANNOTATIONS}: {RULE}",
            path.display()
        ));
    };
    let ann = root.join(ANNOTATIONS);
    if !ann.is_file() {
        return Some(format!(
            "no {ANNOTATIONS} at {} (the dataset's root) for {id}, {RULE}; read the take \
             inside the dataset folder",
            root.display()
        ));
    }
    match read_annotations(&ann) {
        Ok(rows) if rows.get(&id).and_then(|a| a.actor).is_some() => None,
        Ok(_) => Some(format!("{} names no actor for {id}, {RULE}", ann.display())),
        // `read` reports the broken file itself.
        Err(_) => None,
    }
}

/// Reads one `skeleton_pos.txt` with a known actor (1 or 2) or `None` for the travel rule.
pub fn read_with_actor(
    path: &Path,
    actor: Option<u8>,
    action: &str,
    source: &str,
) -> Result<(Interaction, LeaderRule)> {
    let text = read_text(path)?;
    parse(path, &text, actor, action, source)
}

/// Parses the text of a `skeleton_pos.txt` (`path` is used in error messages only).
pub fn parse(
    path: &Path,
    text: &str,
    actor: Option<u8>,
    action: &str,
    source: &str,
) -> Result<(Interaction, LeaderRule)> {
    let rot = sensor_to_level();
    let mut persons: [Vec<f32>; 2] = [Vec::new(), Vec::new()];
    let mut frames = 0usize;
    let lines: Vec<&str> = text.lines().collect();
    let last = lines
        .iter()
        .rposition(|l| !l.trim().is_empty())
        .map_or(0, |i| i + 1);
    for (i, line) in lines[..last].iter().enumerate() {
        let lineno = i + 1;
        let fields: Vec<&str> = line.trim().split(',').collect();
        if fields.len() != FIELDS {
            // A file re-saved as real tab-separated values is named as such (as ExPI's are,
            // docs/formats.md), rather than counted as one comma-separated field.
            let tabs = line.trim().split('\t').count();
            let got = if tabs > fields.len() {
                format!(
                    "got {tabs} tab-separated values: this format is comma-separated \
                     (re-save it with commas)"
                )
            } else if fields.len() == super::expi::COLUMNS {
                // Detection goes by the name first: an ExPI file named skeleton_pos.txt.
                format!(
                    "got {}: that is an ExPI row; if the file is an ExPI take under another \
                     name, read it as format `expi`",
                    fields.len()
                )
            } else {
                format!("got {}", fields.len())
            };
            return Err(Error::format(
                path,
                format!("line {lineno}"),
                format!(
                    "expected {FIELDS} comma-separated fields (frame number + 2 × 15 joints × \
                     x, y, z), {got}"
                ),
            ));
        }
        parse_number(path, lineno, 1, fields[0])?;
        for (p, person) in persons.iter_mut().enumerate() {
            for j in 0..JOINTS {
                let base = 1 + (p * JOINTS + j) * 3;
                let x = parse_number(path, lineno, base + 1, fields[base])?;
                let y = parse_number(path, lineno, base + 2, fields[base + 1])?;
                let z = parse_number(path, lineno, base + 3, fields[base + 2])?;
                let native = [
                    1280.0 - 2560.0 * x,
                    960.0 - 1920.0 * y,
                    10000.0 * z / 7.8125,
                ];
                let q = apply(&rot, native);
                for v in q {
                    // Finite as f64 is not enough: 1e300 overflows the f32 arrays.
                    let v = to_f32(v * 1e-3).ok_or_else(|| {
                        Error::format(
                            path,
                            format!("line {lineno}, fields {}-{}", base + 1, base + 3),
                            format!(
                                "joint {} of person {} is out of range ({}, {}, {})",
                                j + 1,
                                p + 1,
                                fields[base].trim(),
                                fields[base + 1].trim(),
                                fields[base + 2].trim()
                            ),
                        )
                    })?;
                    person.push(v);
                }
            }
        }
        frames += 1;
    }
    if frames == 0 {
        return Err(Error::format(path, "line 1", "no frames"));
    }
    let [a, b] = persons;
    let mut a =
        Array3::from_shape_vec((frames, JOINTS, 3), a).map_err(|e| Error::Shape(e.to_string()))?;
    let mut b =
        Array3::from_shape_vec((frames, JOINTS, 3), b).map_err(|e| Error::Shape(e.to_string()))?;
    level(&mut a, &mut b);
    let rule = match actor {
        Some(n @ (1 | 2)) => LeaderRule::Annotated(n),
        Some(n) => {
            return Err(Error::InvalidInput(format!(
                "{}: actor must be 1 or 2, got {n}",
                path.display()
            )))
        }
        None => LeaderRule::FartherTravel,
    };
    let first_leads = match rule {
        LeaderRule::Annotated(n) => n == 1,
        LeaderRule::FartherTravel => travel(&a) >= travel(&b),
    };
    let (leader, follower) = if first_leads { (a, b) } else { (b, a) };
    let interaction = Interaction::new(
        LayoutId::Kinect15,
        KINECT15.native_fps,
        action,
        source,
        leader,
        follower,
    )?;
    Ok((interaction, rule))
}

/// The one rotation from the sensor's (X, Y, Z) to the levelled Z-up frame: the usual Y-up
/// to Z-up turn `(X, Y, Z) → (X, −Z, Y)`, then the sensor's tilt ([`SENSOR_TILT_DEGREES`])
/// undone about X, which turns the tilted up axis to +Z.
fn sensor_to_level() -> [[f64; 3]; 3] {
    let (sin, cos) = SENSOR_TILT_DEGREES.to_radians().sin_cos();
    [[1.0, 0.0, 0.0], [0.0, sin, -cos], [0.0, cos, sin]]
}

/// Moves a levelled take's floor to `z = 0`, both people by the same shift. The floor is the
/// median over the frames of the lowest of the four foot joints: one foot stays down while
/// the other kicks or steps.
fn level(a: &mut Array3<f32>, b: &mut Array3<f32>) {
    let mut lowest: Vec<f32> = (0..a.shape()[0])
        .map(|t| {
            [&*a, &*b]
                .iter()
                .flat_map(|p| FEET.map(|j| p[[t, j, 2]]))
                .fold(f32::INFINITY, f32::min)
        })
        .collect();
    lowest.sort_by(f32::total_cmp);
    let floor = lowest[lowest.len() / 2];
    for person in [a, b] {
        person
            .slice_mut(ndarray::s![.., .., 2])
            .mapv_inplace(|z| z - floor);
    }
}

/// LEFT_FOOT and RIGHT_FOOT in the Kinect-15 order.
const FEET: [usize; 2] = [11, 14];
