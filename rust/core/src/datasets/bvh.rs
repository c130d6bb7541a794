//! BVH motion capture: parse `HIERARCHY` / `MOTION`, forward kinematics to joint positions,
//! and map the skeleton onto a built-in layout by joint names.
//!
//! Conventions (see `docs/formats.md`):
//! - rotation channels are Euler angles in degrees, composed in the declared channel order
//!   (`Zrotation Xrotation Yrotation` → `R = Rz · Rx · Ry`, intrinsic);
//! - a joint's translation is its `OFFSET`; position channels, where present (usually only
//!   on the root), replace the corresponding offset components (as Blender's importer does);
//! - child position = parent position + parent global rotation · translation;
//! - lengths are multiplied by [`BvhOptions::unit_to_metres`], then the native up axis
//!   (BVH: Y) is rotated to the canonical Z up with a proper rotation (`(x, y, z) → (x, −z, y)`).
//!
//! A file may hold several `ROOT` skeletons: a two-person capture in one file is read by
//! [`read`]; two one-person files of one capture by [`read_pair`]; one or two people, for what
//! needs no follower (`predict`, `info`), by [`read_people`].
//!
//! Every person read is checked to stand like a person: its standing height (the median over
//! frames of head minus lowest joint along the up axis) must be within
//! [`MIN_STANDING_HEIGHT_M`]–[`MAX_STANDING_HEIGHT_M`], else the error names the unit and up
//! axis that would give one ([`BvhOptions::check_height`] turns this off).

use std::path::Path;

use ndarray::Array3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::interaction::Interaction;
use crate::skeleton::{Axis, LayoutId};

use super::{apply, fps_f32, median, parse_number, read_text, to_f32, up_to_z, People};

/// Options of the BVH reader.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BvhOptions {
    /// Target layout (must have a name table, see [`name_table`]).
    pub layout: LayoutId,
    /// Metres per BVH length unit (0.01 for centimetres, 1 for metres as Blender's BVH
    /// exporter writes, 0.0254 for inches, [`CMU_UNIT_M`] for CMU files, …).
    pub unit_to_metres: f64,
    /// The up axis of the file (BVH convention: Y; Blender's BVH exporter: Z).
    pub up: Axis,
    /// Refuse a person whose standing height is outside [`MIN_STANDING_HEIGHT_M`]–
    /// [`MAX_STANDING_HEIGHT_M`] (a unit or up-axis mistake); on by default.
    pub check_height: bool,
}

impl Default for BvhOptions {
    fn default() -> Self {
        BvhOptions {
            layout: LayoutId::Kinect15,
            unit_to_metres: 0.01,
            up: Axis::Y,
            check_height: true,
        }
    }
}

/// Metres per length unit of the CMU motion-capture database's BVH files (1 unit ≈ 5.64 cm).
pub const CMU_UNIT_M: f64 = 0.056444;

/// The shortest standing height (median over frames of head minus lowest joint along the
/// up axis) a person read from BVH may have: a small child, or an adult sitting or kneeling;
/// less is a unit or axis mistake (an adult in inches read as centimetres is 0.6–0.75 m, one
/// lying along the wrong up axis a few centimetres).
pub const MIN_STANDING_HEIGHT_M: f64 = 0.8;

/// The tallest standing height a person read from BVH may have.
pub const MAX_STANDING_HEIGHT_M: f64 = 2.6;

/// A length unit BVH files come in: what the readers take (`metres`, metres per file unit),
/// how messages name it and which files use it. The one list of the product: the CLI's
/// messages, the Python module's `BVH_UNITS` and the Blender import dialog come from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BvhUnit {
    pub metres: f64,
    pub name: &'static str,
    pub used_by: &'static str,
}

/// The common BVH units, the default first; the height check tries them, in this order,
/// when a reading gives no person-sized height.
pub const BVH_UNITS: [BvhUnit; 5] = [
    BvhUnit {
        metres: 0.01,
        name: "centimetres",
        used_by: "Mixamo and most BVH files",
    },
    BvhUnit {
        metres: 1.0,
        name: "metres",
        used_by: "Blender's own BVH exporter",
    },
    BvhUnit {
        metres: 0.0254,
        name: "inches",
        used_by: "some older motion-capture libraries",
    },
    BvhUnit {
        metres: CMU_UNIT_M,
        name: "CMU units",
        used_by: "the CMU motion-capture database",
    },
    BvhUnit {
        metres: 0.001,
        name: "millimetres",
        used_by: "some motion-capture exports",
    },
];

/// The units as a message lists them: "0.01 centimetres, 1 metres, …".
pub fn bvh_units_listed() -> String {
    BVH_UNITS
        .iter()
        .map(|u| format!("{} {}", u.metres, u.name))
        .collect::<Vec<_>>()
        .join(", ")
}

/// One channel of a BVH joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    fn parse(name: &str) -> Option<Channel> {
        Some(match name.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }
}

/// A joint of a parsed BVH hierarchy (End Sites are not joints).
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    pub name: String,
    pub parent: Option<usize>,
    pub offset: [f64; 3],
    pub channels: Vec<Channel>,
    /// Index of this joint's first channel in a frame's values.
    pub channel_start: usize,
    /// Which `ROOT` skeleton (0-based) the joint belongs to.
    pub skeleton: usize,
}

/// A parsed BVH file: joints (parents before children) and the motion values.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    pub joints: Vec<BvhJoint>,
    pub skeletons: usize,
    /// `Frame Time` in seconds, as written.
    pub frame_time: f64,
    /// Frames per second: 1 / `frame_time`, snapped to the whole or NTSC rate the file's
    /// rounded `Frame Time` stands for ([`frame_rate`]).
    pub fps: f64,
    /// `[frames][channels]`.
    pub motion: Vec<Vec<f64>>,
}

impl Bvh {
    pub fn channel_count(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    pub fn frames(&self) -> usize {
        self.motion.len()
    }

    /// Global joint positions `[frame][joint]` in file units and axes.
    pub fn forward_kinematics(&self) -> Vec<Vec<[f64; 3]>> {
        let n = self.joints.len();
        self.motion
            .iter()
            .map(|values| {
                let mut pos = vec![[0.0; 3]; n];
                let mut rot = vec![IDENTITY; n];
                for (k, joint) in self.joints.iter().enumerate() {
                    let mut t = joint.offset;
                    let mut r = IDENTITY;
                    for (c, ch) in joint.channels.iter().enumerate() {
                        let v = values[joint.channel_start + c];
                        match ch {
                            Channel::Xposition => t[0] = v,
                            Channel::Yposition => t[1] = v,
                            Channel::Zposition => t[2] = v,
                            Channel::Xrotation => r = mul(&r, &rotation(0, v)),
                            Channel::Yrotation => r = mul(&r, &rotation(1, v)),
                            Channel::Zrotation => r = mul(&r, &rotation(2, v)),
                        }
                    }
                    match joint.parent {
                        None => {
                            pos[k] = t;
                            rot[k] = r;
                        }
                        Some(p) => {
                            let d = apply(&rot[p], t);
                            pos[k] = [pos[p][0] + d[0], pos[p][1] + d[1], pos[p][2] + d[2]];
                            rot[k] = mul(&rot[p], &r);
                        }
                    }
                }
                pos
            })
            .collect()
    }
}

const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn rotation(axis: usize, degrees: f64) -> [[f64; 3]; 3] {
    let (s, c) = degrees.to_radians().sin_cos();
    match axis {
        0 => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
        1 => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
        _ => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
    }
}

fn mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

struct Tokens<'a> {
    path: &'a Path,
    items: Vec<(usize, &'a str)>,
    pos: usize,
    last_line: usize,
}

impl<'a> Tokens<'a> {
    fn peek(&self) -> Option<(usize, &'a str)> {
        self.items.get(self.pos).copied()
    }

    fn next(&mut self, expected: &str) -> Result<(usize, &'a str)> {
        match self.items.get(self.pos) {
            Some(&t) => {
                self.pos += 1;
                Ok(t)
            }
            None => Err(Error::format(
                self.path,
                format!("line {}", self.last_line),
                format!("unexpected end of HIERARCHY, expected {expected}"),
            )),
        }
    }

    fn expect(&mut self, word: &str) -> Result<usize> {
        let (line, t) = self.next(&format!("'{word}'"))?;
        if t.eq_ignore_ascii_case(word) {
            Ok(line)
        } else {
            Err(Error::format(
                self.path,
                format!("line {line}"),
                format!("expected '{word}', got '{t}'"),
            ))
        }
    }

    fn number(&mut self, what: &str) -> Result<f64> {
        let (line, t) = self.next(what)?;
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(Error::format(
                self.path,
                format!("line {line}"),
                format!("expected {what} (a number), got '{t}'"),
            )),
        }
    }
}

/// Parses BVH text (`path` is used in error messages only).
pub fn parse(path: &Path, text: &str) -> Result<Bvh> {
    let lines: Vec<&str> = text.lines().collect();
    let motion_line = lines
        .iter()
        .position(|l| l.trim().eq_ignore_ascii_case("MOTION"))
        .ok_or_else(|| {
            Error::format(
                path,
                format!("line {}", lines.len().max(1)),
                "no MOTION section",
            )
        })?;
    let items: Vec<(usize, &str)> = lines[..motion_line]
        .iter()
        .enumerate()
        .flat_map(|(i, l)| l.split_whitespace().map(move |t| (i + 1, t)))
        .collect();
    let mut tok = Tokens {
        path,
        items,
        pos: 0,
        last_line: motion_line,
    };
    tok.expect("HIERARCHY")?;
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut channels = 0usize;
    let mut skeletons = 0usize;
    while tok.pos < tok.items.len() {
        let (line, t) = tok.next("ROOT")?;
        if !t.eq_ignore_ascii_case("ROOT") {
            return Err(Error::format(
                path,
                format!("line {line}"),
                format!("expected 'ROOT' or 'MOTION', got '{t}'"),
            ));
        }
        parse_joint(&mut tok, &mut joints, &mut channels, None, skeletons)?;
        skeletons += 1;
    }
    if skeletons == 0 {
        return Err(Error::format(path, "line 1", "HIERARCHY has no ROOT"));
    }

    // MOTION: "Frames: N", "Frame Time: dt", then one line of values per frame.
    let mut rest = lines
        .iter()
        .enumerate()
        .skip(motion_line + 1)
        .filter(|(_, l)| !l.trim().is_empty());
    let (fi, frames_line) = rest.next().ok_or_else(|| {
        Error::format(
            path,
            format!("line {}", motion_line + 1),
            "missing 'Frames:'",
        )
    })?;
    let frames = after_label(frames_line, "Frames:")
        .and_then(|v| v.parse::<usize>().ok())
        .ok_or_else(|| {
            Error::format(
                path,
                format!("line {}", fi + 1),
                format!("expected 'Frames: <count>', got '{}'", frames_line.trim()),
            )
        })?;
    let (ti, time_line) = rest
        .next()
        .ok_or_else(|| Error::format(path, format!("line {}", fi + 1), "missing 'Frame Time:'"))?;
    let time_token = after_label(time_line, "Frame Time:").unwrap_or("");
    let frame_time = Some(time_token)
        .and_then(|v| v.parse::<f64>().ok())
        // The frame rate 1 / dt must also be a positive f32: 1e-300 s would overflow it.
        .filter(|v| v.is_finite() && *v > 0.0 && fps_f32(1.0 / v).is_some())
        .ok_or_else(|| {
            Error::format(
                path,
                format!("line {}", ti + 1),
                format!(
                    "expected 'Frame Time: <seconds>' with a positive value giving a usable \
                     frame rate (at most {} fps), got '{}'",
                    crate::interaction::MAX_FPS,
                    time_line.trim()
                ),
            )
        })?;
    // The count comes from the file: never reserve more frames than there are lines left,
    // or "Frames: 9999999999999" aborts on allocation instead of failing below.
    let mut motion = Vec::with_capacity(frames.min(lines.len().saturating_sub(ti + 1)));
    for (i, line) in rest {
        let lineno = i + 1;
        if motion.len() == frames {
            return Err(Error::format(
                path,
                format!("line {lineno}"),
                format!("more frames than the {frames} declared"),
            ));
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != channels {
            return Err(Error::format(
                path,
                format!("line {lineno}"),
                format!(
                    "expected {channels} values (one per declared channel), got {}",
                    fields.len()
                ),
            ));
        }
        let values = fields
            .iter()
            .enumerate()
            .map(|(k, f)| parse_number(path, lineno, k + 1, f))
            .collect::<Result<Vec<f64>>>()?;
        motion.push(values);
    }
    if frames == 0 {
        return Err(Error::format(
            path,
            format!("line {}", fi + 1),
            format!(
                "'{}': the file has no frames (a motion needs at least one)",
                frames_line.trim()
            ),
        ));
    }
    if motion.len() != frames {
        return Err(Error::format(
            path,
            format!("line {}", fi + 1),
            format!(
                "'Frames: {frames}' declares {frames} frames, the file has {}",
                motion.len()
            ),
        ));
    }
    Ok(Bvh {
        joints,
        skeletons,
        frame_time,
        fps: frame_rate(time_token, frame_time),
        motion,
    })
}

/// `line` after its leading `label`, trimmed; the label is compared ignoring ASCII case, as
/// everything else in BVH (and Blender's importer) is: `Frame time: 0.04`.
fn after_label<'a>(line: &'a str, label: &str) -> Option<&'a str> {
    let line = line.trim();
    let head = line.get(..label.len())?;
    head.eq_ignore_ascii_case(label)
        .then(|| line[label.len()..].trim())
}

/// Half a unit of the last digit `token` prints (`0.033333` → 5e-7, `3.3333e-02` → 5e-7).
fn half_last_digit(token: &str) -> Option<f64> {
    let t = token.trim().trim_start_matches(['+', '-']);
    let (mantissa, exponent) = match t.find(['e', 'E']) {
        Some(i) => (&t[..i], t[i + 1..].parse::<i32>().ok()?),
        None => (t, 0),
    };
    let decimals = mantissa
        .find('.')
        .map_or(0, |i| (mantissa.len() - i - 1) as i32);
    Some(0.5 * 10f64.powi(exponent - decimals))
}

/// The frame rate of a BVH `Frame Time` written as `token` (`seconds` its value): 1 /
/// `seconds`, unless exactly one whole rate `n` or NTSC rate `n · 1000 / 1001` has a frame
/// time that, printed with the token's own number of decimals, is the token — i.e. lies
/// within half a unit of its last digit. Then that rate: writers round the frame time
/// (Blender's exporter prints `%.6f`, so 30 fps becomes `0.033333`, 30.0003 fps), and the
/// capture ran at the rate, not at its rounding. A token too coarse to single out one rate
/// (`0.04` fits 24, 25 and 26 fps) keeps 1 / `seconds`.
pub fn frame_rate(token: &str, seconds: f64) -> f64 {
    let raw = 1.0 / seconds;
    let Some(half) = half_last_digit(token) else {
        return raw;
    };
    // A little slack for the binary representation of the token and of 1 / n.
    let half = half * (1.0 + 1e-9);
    if half.is_nan() || half >= seconds {
        return raw;
    }
    let (lo, hi) = (1.0 / (seconds + half), 1.0 / (seconds - half));
    // Whole rates n >= 1 in [lo, hi]; NTSC rates n·1000/1001 in it have n in 1.001·[lo, hi].
    let count = |lo: f64, hi: f64| (hi.floor() - lo.ceil().max(1.0) + 1.0).max(0.0);
    let (whole, ntsc) = (count(lo, hi), count(lo * 1.001, hi * 1.001));
    if whole + ntsc != 1.0 {
        return raw;
    }
    if whole == 1.0 {
        lo.ceil().max(1.0)
    } else {
        (lo * 1.001).ceil().max(1.0) * 1000.0 / 1001.0
    }
}

fn parse_joint(
    tok: &mut Tokens,
    joints: &mut Vec<BvhJoint>,
    channels: &mut usize,
    parent: Option<usize>,
    skeleton: usize,
) -> Result<()> {
    let (name_line, first) = tok.next("a joint name")?;
    if first == "{" {
        return Err(Error::format(
            tok.path,
            format!("line {name_line}"),
            "a joint without a name (expected 'ROOT <name>' or 'JOINT <name>')",
        ));
    }
    // A name with spaces ("Bip01 L Thigh", "Left Hand") is one name, its words joined by '_'
    // as Blender's importer does: every word on the keyword's line up to '{'.
    let mut words = vec![first];
    while let Some((line, t)) = tok.peek() {
        if line != name_line || t == "{" {
            break;
        }
        words.push(t);
        tok.pos += 1;
    }
    let name = words.join("_");
    tok.expect("{")?;
    tok.expect("OFFSET")?;
    let offset = [
        tok.number("OFFSET x")?,
        tok.number("OFFSET y")?,
        tok.number("OFFSET z")?,
    ];
    let index = joints.len();
    let mut joint = BvhJoint {
        name: name.to_string(),
        parent,
        offset,
        channels: Vec::new(),
        channel_start: *channels,
        skeleton,
    };
    let (line, t) = tok.next("CHANNELS")?;
    if !t.eq_ignore_ascii_case("CHANNELS") {
        return Err(Error::format(
            tok.path,
            format!("line {line}"),
            format!("expected 'CHANNELS' for joint '{name}', got '{t}'"),
        ));
    }
    let count = tok.number("the channel count")?;
    if count.fract() != 0.0 || !(0.0..=6.0).contains(&count) {
        return Err(Error::format(
            tok.path,
            format!("line {line}"),
            format!("channel count must be 0 to 6, got {count}"),
        ));
    }
    for _ in 0..count as usize {
        let (line, c) = tok.next("a channel name")?;
        let ch = Channel::parse(c).ok_or_else(|| {
            Error::format(
                tok.path,
                format!("line {line}"),
                format!("unknown channel '{c}' (expected X/Y/Z position or rotation)"),
            )
        })?;
        joint.channels.push(ch);
    }
    *channels += joint.channels.len();
    joints.push(joint);
    loop {
        if tok.peek().is_none() {
            // The hierarchy ends inside this joint: name it and the joints around it.
            let mut open = vec![joints[index].name.as_str()];
            let mut p = joints[index].parent;
            while let Some(k) = p {
                open.push(joints[k].name.as_str());
                p = joints[k].parent;
            }
            open.reverse();
            let around = if open.len() > 1 {
                format!(" (open joints: {})", open.join(" > "))
            } else {
                String::new()
            };
            return Err(Error::format(
                tok.path,
                format!("line {}", tok.last_line + 1),
                format!(
                    "MOTION starts while joint '{name}' (line {name_line}) is still open: a \
                     closing '}}' is missing{around}"
                ),
            ));
        }
        let (line, t) = tok.next("'JOINT', 'End Site' or '}'")?;
        if t == "}" {
            return Ok(());
        } else if t.eq_ignore_ascii_case("JOINT") {
            parse_joint(tok, joints, channels, Some(index), skeleton)?;
        } else if t.eq_ignore_ascii_case("End") {
            tok.expect("Site")?;
            tok.expect("{")?;
            tok.expect("OFFSET")?;
            for axis in ["x", "y", "z"] {
                tok.number(&format!("End Site OFFSET {axis}"))?;
            }
            tok.expect("}")?;
        } else {
            let hint = if t.eq_ignore_ascii_case("ROOT") {
                format!(" (joint '{name}' of line {name_line} is not closed: a '}}' is missing)")
            } else {
                String::new()
            };
            return Err(Error::format(
                tok.path,
                format!("line {line}"),
                format!("expected 'JOINT', 'End Site' or '}}' in joint '{name}', got '{t}'{hint}"),
            ));
        }
    }
}

/// Reads and parses a BVH file.
pub fn read_bvh(path: &Path) -> Result<Bvh> {
    let text = read_text(path)?;
    parse(path, &text)
}

/// The BVH joint names that can stand for each joint of a layout, in priority order
/// (CMU / Mixamo names first, then Kinect SDK and OpenNI names). Names are compared after
/// [`normalise_name`]. Only layouts whose every joint has a motion-capture analogue have a
/// table: Kinect-15. (ExPI's head markers and CHI3D's heels have no standard BVH joint.)
pub fn name_table(layout: LayoutId) -> Option<&'static [(&'static str, &'static [&'static str])]> {
    match layout {
        LayoutId::Kinect15 => Some(KINECT15_NAMES),
        _ => None,
    }
}

static KINECT15_NAMES: &[(&str, &[&str])] = &[
    ("HEAD", &["Head", "HEAD"]),
    ("NECK", &["Neck", "ShoulderCenter", "SpineShoulder", "NECK"]),
    ("TORSO", &["Spine", "SpineMid", "TORSO", "Spine1", "Chest"]),
    (
        "LEFT_SHOULDER",
        &["LeftArm", "LeftUpperArm", "ShoulderLeft", "LEFT_SHOULDER"],
    ),
    (
        "LEFT_ELBOW",
        &["LeftForeArm", "LeftLowerArm", "ElbowLeft", "LEFT_ELBOW"],
    ),
    (
        "LEFT_HAND",
        &["LeftHand", "HandLeft", "LEFT_HAND", "WristLeft"],
    ),
    (
        "RIGHT_SHOULDER",
        &[
            "RightArm",
            "RightUpperArm",
            "ShoulderRight",
            "RIGHT_SHOULDER",
        ],
    ),
    (
        "RIGHT_ELBOW",
        &["RightForeArm", "RightLowerArm", "ElbowRight", "RIGHT_ELBOW"],
    ),
    (
        "RIGHT_HAND",
        &["RightHand", "HandRight", "RIGHT_HAND", "WristRight"],
    ),
    (
        "LEFT_HIP",
        &[
            "LeftUpLeg",
            "LeftUpperLeg",
            "LeftThigh",
            "HipLeft",
            "LEFT_HIP",
        ],
    ),
    (
        "LEFT_KNEE",
        &[
            "LeftLeg",
            "LeftLowerLeg",
            "LeftShin",
            "KneeLeft",
            "LEFT_KNEE",
        ],
    ),
    (
        "LEFT_FOOT",
        &["LeftFoot", "LEFT_FOOT", "AnkleLeft", "FootLeft"],
    ),
    (
        "RIGHT_HIP",
        &[
            "RightUpLeg",
            "RightUpperLeg",
            "RightThigh",
            "HipRight",
            "RIGHT_HIP",
        ],
    ),
    (
        "RIGHT_KNEE",
        &[
            "RightLeg",
            "RightLowerLeg",
            "RightShin",
            "KneeRight",
            "RIGHT_KNEE",
        ],
    ),
    (
        "RIGHT_FOOT",
        &["RightFoot", "RIGHT_FOOT", "AnkleRight", "FootRight"],
    ),
];

/// Normalises a joint name for matching: drops a namespace prefix up to the last `:`
/// (`mixamorig:LeftArm`), a leading `mixamorig` without colon, and every non-alphanumeric
/// character, then lowercases (`LEFT_SHOULDER` → `leftshoulder`).
pub fn normalise_name(name: &str) -> String {
    let base = name.rsplit(':').next().unwrap_or(name);
    let lower: String = base
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .map(|c| c.to_ascii_lowercase())
        .collect();
    lower
        .strip_prefix("mixamorig")
        .map(|s| {
            s.trim_start_matches(|c: char| c.is_ascii_digit())
                .to_string()
        })
        .filter(|s| !s.is_empty())
        .unwrap_or(lower)
}

/// For each joint of `layout`, the index in `names` of the name that stands for it (the
/// first candidate of [`name_table`] that some name equals after [`normalise_name`]), or
/// `None`. What the BVH reader maps by, for other skeletons too (the add-on's bone mapping).
pub fn match_names<S: AsRef<str>>(layout: LayoutId, names: &[S]) -> Result<Vec<Option<usize>>> {
    let table = name_table(layout).ok_or_else(|| {
        Error::InvalidInput(format!(
            "no BVH joint-name table for layout {layout} (BVH can be mapped onto kinect15)"
        ))
    })?;
    let normalised: Vec<String> = names.iter().map(|n| normalise_name(n.as_ref())).collect();
    Ok(table
        .iter()
        .map(|(_, candidates)| {
            candidates.iter().find_map(|c| {
                let c = normalise_name(c);
                normalised.iter().position(|n| *n == c)
            })
        })
        .collect())
}

/// For skeleton `skeleton` of `bvh`, the BVH joint index of each layout joint.
pub fn map_joints(path: &Path, bvh: &Bvh, skeleton: usize, layout: LayoutId) -> Result<Vec<usize>> {
    let own: Vec<(usize, &str)> = bvh
        .joints
        .iter()
        .enumerate()
        .filter(|(_, j)| j.skeleton == skeleton)
        .map(|(k, j)| (k, j.name.as_str()))
        .collect();
    let names: Vec<&str> = own.iter().map(|(_, n)| *n).collect();
    let found = match_names(layout, &names)?;
    let table = name_table(layout).unwrap_or_default();
    let mut out = Vec::with_capacity(found.len());
    let mut missing = Vec::new();
    for ((joint, candidates), f) in table.iter().zip(&found) {
        match f {
            Some(i) => out.push(own[*i].0),
            None => missing.push(format!("{joint} (one of {})", candidates.join("/"))),
        }
    }
    if !missing.is_empty() {
        return Err(Error::format(
            path,
            format!("skeleton {}", skeleton + 1),
            format!(
                "no joint for {}; the file has {}",
                missing.join(", "),
                names.join(", ")
            ),
        ));
    }
    Ok(out)
}

/// The index of an axis in a point (`Axis::Y` → 1).
fn axis_index(axis: Axis) -> usize {
    match axis {
        Axis::X => 0,
        Axis::Y => 1,
        Axis::Z => 2,
    }
}

fn axis_name(axis: Axis) -> &'static str {
    match axis {
        Axis::X => "x",
        Axis::Y => "y",
        Axis::Z => "z",
    }
}

/// A person's standing height: the median over frames of head minus lowest joint along Z,
/// in metres (`motion` `[T, J, 3]` in `layout`, canonical Z up). `None` for a layout
/// without a `HEAD` joint.
pub fn standing_height(layout: LayoutId, motion: ndarray::ArrayView3<f32>) -> Option<f64> {
    let head = layout.layout().joint_index("HEAD")?;
    let heights = motion
        .outer_iter()
        .map(|frame| {
            let lowest = frame
                .outer_iter()
                .map(|p| f64::from(p[2]))
                .fold(f64::INFINITY, f64::min);
            f64::from(frame[[head, 2]]) - lowest
        })
        .collect();
    Some(median(heights))
}

/// A length in metres for a message: two decimals, more when it is small.
fn metres(h: f64) -> String {
    if h.abs() >= 0.1 {
        format!("{h:.2}")
    } else if h.abs() >= 0.001 || h == 0.0 {
        format!("{h:.3}")
    } else {
        format!("{h:.1e}")
    }
}

fn unit_words(unit: f64) -> String {
    BVH_UNITS
        .iter()
        .find(|u| (u.metres - unit).abs() <= 1e-9 * u.metres)
        .map_or_else(
            || format!("units of {unit} m"),
            // "CMU units" alone does not say how long one is.
            |u| match u.metres == CMU_UNIT_M {
                true => format!("{} ({} m)", u.name, u.metres),
                false => u.name.to_string(),
            },
        )
}

/// Refuses a person who does not stand like one as read (a unit or up-axis mistake), naming
/// the reading that would give a person-sized, upright body. `fk` is the file's forward
/// kinematics (file units and axes), `map` the person's BVH joint of each layout joint.
fn check_height(
    path: &Path,
    bvh: &Bvh,
    skeleton: usize,
    options: &BvhOptions,
    fk: &[Vec<[f64; 3]>],
    map: &[usize],
) -> Result<()> {
    let Some(head) = options.layout.layout().joint_index("HEAD") else {
        return Ok(());
    };
    if !options.check_height {
        return Ok(());
    }
    // Head minus lowest joint along a file axis, median over frames, in file units.
    let extent = |axis: usize| {
        median(
            fk.iter()
                .map(|frame| {
                    let lowest = map
                        .iter()
                        .map(|&k| frame[k][axis])
                        .fold(f64::INFINITY, f64::min);
                    frame[map[head]][axis] - lowest
                })
                .collect(),
        )
    };
    let range = MIN_STANDING_HEIGHT_M..=MAX_STANDING_HEIGHT_M;
    let height = options.unit_to_metres * extent(axis_index(options.up));
    if range.contains(&height) {
        return Ok(());
    }
    // An upright body is longest along its up axis: try that axis first, and the unit that
    // gives the height nearest an adult's.
    let mut axes = [(Axis::Y, extent(1)), (Axis::Z, extent(2))];
    axes.sort_by(|a, b| b.1.total_cmp(&a.1));
    let suggestion = axes.iter().find_map(|&(axis, ext)| {
        BVH_UNITS
            .iter()
            .map(|u| (axis, u.metres, u.metres * ext))
            .filter(|(_, _, h)| range.contains(h))
            .min_by(|a, b| (a.2 / 1.7).ln().abs().total_cmp(&(b.2 / 1.7).ln().abs()))
    });
    let root = bvh
        .joints
        .iter()
        .find(|j| j.skeleton == skeleton)
        .map_or("", |j| j.name.as_str());
    let found = format!(
        "the person (ROOT {root}) is {} m tall (median head to lowest joint) read as {} up \
         in {}, outside a person's {MIN_STANDING_HEIGHT_M}–{MAX_STANDING_HEIGHT_M} m",
        metres(height),
        axis_name(options.up).to_uppercase(),
        unit_words(options.unit_to_metres)
    );
    let escape = "if the take is right as read (a small child, lying down throughout), pass \
                  --bvh-any-height (Python: check_height=False)";
    let message = match suggestion {
        Some((axis, unit, h)) => format!(
            "{found}; read as {} up in {} it is {} m tall: pass --bvh-up {} --bvh-unit {unit} \
             (Python: up='{}', unit_to_metres={unit:?}){}; {escape}",
            axis_name(axis).to_uppercase(),
            unit_words(unit),
            metres(h),
            axis_name(axis),
            axis_name(axis),
            if axis == Axis::Z && unit == 1.0 {
                ", as Blender's own BVH exporter writes"
            } else {
                ""
            }
        ),
        None => {
            let (axis, ext) = axes[0];
            format!(
                "{found}, and no common unit (centimetres, metres, inches, CMU units, \
                 millimetres) with Y or Z up gives a person's height; along {} it is {ext:.4} \
                 file units tall: pass --bvh-up {} and --bvh-unit <metres per file unit> \
                 (Python: up=, unit_to_metres=); {escape}",
                axis_name(axis).to_uppercase(),
                axis_name(axis)
            )
        }
    };
    Err(Error::format(
        path,
        format!("skeleton {}", skeleton + 1),
        message,
    ))
}

/// Positions of skeleton `skeleton` on the target layout, metres, canonical Z-up frame.
/// `fk` is [`Bvh::forward_kinematics`] of `bvh`.
fn person(
    path: &Path,
    bvh: &Bvh,
    skeleton: usize,
    options: &BvhOptions,
    fk: &[Vec<[f64; 3]>],
) -> Result<Array3<f32>> {
    if !(options.unit_to_metres.is_finite() && options.unit_to_metres > 0.0) {
        return Err(Error::InvalidInput(format!(
            "unit_to_metres must be positive, got {}",
            options.unit_to_metres
        )));
    }
    let map = map_joints(path, bvh, skeleton, options.layout)?;
    let rot = up_to_z(axis_index(options.up), true);
    let mut a = Array3::<f32>::zeros((fk.len(), map.len(), 3));
    for (t, frame) in fk.iter().enumerate() {
        for (j, &k) in map.iter().enumerate() {
            let p = apply(&rot, frame[k]);
            for c in 0..3 {
                // Finite values can still overflow f32 (offsets or positions of 1e300).
                a[[t, j, c]] = to_f32(p[c] * options.unit_to_metres).ok_or_else(|| {
                    Error::format(
                        path,
                        format!("MOTION frame {}", t + 1),
                        format!(
                            "joint {} of skeleton {} is out of range ({} m)",
                            bvh.joints[k].name,
                            skeleton + 1,
                            p[c] * options.unit_to_metres
                        ),
                    )
                })?;
            }
        }
    }
    check_height(path, bvh, skeleton, options, fk, &map)?;
    Ok(a)
}

/// Where to go with a file of the wrong number of skeletons (the add-on shows this too, so it
/// names every route; the CLI's is a command, which works whatever command read the file).
const PAIR_ROUTES: &str = "for one person per file, read both files together (CLI: topoformer \
                           convert A.bvh --second B.bvh -o pair.json; Python: read_bvh_pair; \
                           Blender: select both files or set Follower BVH)";

/// How the message of [`read`] given a one-person file begins. The message is the same
/// whoever reads the file: each front end adds its own way to pair two files (which CLI
/// command has `--second` is the CLI's business), and the add-on's scripts match on "one
/// person". See [`is_one_person`].
pub const ONE_PERSON: &str = "holds 1 skeleton, one person, where a pair is needed";

/// Whether `err` is [`read`]'s error for a one-person BVH file (to add how to pair it).
pub fn is_one_person(err: &Error) -> bool {
    matches!(err, Error::Format { location, message, .. }
        if location == "HIERARCHY" && message.starts_with(ONE_PERSON))
}

fn skeletons_word(n: usize) -> String {
    format!("{n} skeleton{}", if n == 1 { "" } else { "s" })
}

/// Reads one BVH file holding two skeletons (two `ROOT`s): the first leads.
pub fn read(path: &Path, options: &BvhOptions) -> Result<Interaction> {
    let bvh = read_bvh(path)?;
    if bvh.skeletons == 1 {
        return Err(Error::format(
            path,
            "HIERARCHY",
            format!(
                "{ONE_PERSON} (a two-person BVH has 2 ROOTs, the first the leader): read it \
                 together with the follower's own file (Python: read_bvh_pair; Blender: \
                 select both files or set Follower BVH); `topoformer predict` and `info` take \
                 a one-person file as it is"
            ),
        ));
    }
    if bvh.skeletons != 2 {
        return Err(Error::format(
            path,
            "HIERARCHY",
            format!(
                "holds {}; a two-person BVH needs 2 ROOTs, the first the leader — \
                 {PAIR_ROUTES}",
                skeletons_word(bvh.skeletons),
            ),
        ));
    }
    let fk = bvh.forward_kinematics();
    let leader = person(path, &bvh, 0, options, &fk)?;
    let follower = person(path, &bvh, 1, options, &fk)?;
    Interaction::new(
        options.layout,
        fps_of(path, &bvh)?,
        "",
        path.display().to_string(),
        leader,
        follower,
    )
}

/// `bvh.fps` as the `f32` of an interaction (the parser checked that 1 / frame time fits).
fn fps_of(path: &Path, bvh: &Bvh) -> Result<f32> {
    fps_f32(bvh.fps).ok_or_else(|| {
        Error::format(
            path,
            "MOTION",
            format!("frame rate {} fps is out of range", bvh.fps),
        )
    })
}

/// Reads the people of one BVH file holding one or two skeletons, for what needs no
/// follower (`topoformer predict` takes a one-person file as the leader; `info`).
pub fn read_people(path: &Path, options: &BvhOptions) -> Result<People> {
    let bvh = read_bvh(path)?;
    if !(1..=2).contains(&bvh.skeletons) {
        return Err(Error::format(
            path,
            "HIERARCHY",
            format!(
                "holds {}; a BVH file holds one person or two (2 ROOTs, the first the leader)",
                skeletons_word(bvh.skeletons)
            ),
        ));
    }
    let fk = bvh.forward_kinematics();
    let people = (0..bvh.skeletons)
        .map(|k| person(path, &bvh, k, options, &fk))
        .collect::<Result<Vec<_>>>()?;
    People::new(
        options.layout,
        fps_of(path, &bvh)?,
        "",
        path.display().to_string(),
        people,
    )
}

/// Two frame rates as short texts (`30`, `29.97`), with more digits where three decimals
/// would print them alike.
fn rate_texts(a: f64, b: f64) -> (String, String) {
    let short = |x: f64| {
        let t = format!("{x:.3}");
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    let (sa, sb) = (short(a), short(b));
    if sa == sb {
        (a.to_string(), b.to_string())
    } else {
        (sa, sb)
    }
}

/// Reads two one-person BVH files of one capture: `leader` and `follower`. Both must have
/// the same frame count and frame rate ([`Bvh::fps`], the `Frame Time` snapped by
/// [`frame_rate`], equal within [`crate::features::RATE_TOLERANCE`]).
pub fn read_pair(leader: &Path, follower: &Path, options: &BvhOptions) -> Result<Interaction> {
    let a = read_bvh(leader)?;
    let b = read_bvh(follower)?;
    for (path, bvh) in [(leader, &a), (follower, &b)] {
        if bvh.skeletons != 1 {
            return Err(Error::format(
                path,
                "HIERARCHY",
                format!(
                    "holds {}; a pair needs one person per file (a two-person BVH is read \
                     alone: CLI without --second, Python read, Blender: select that file only)",
                    skeletons_word(bvh.skeletons)
                ),
            ));
        }
    }
    if a.frames() != b.frames() {
        let (longer, d) = if a.frames() > b.frames() {
            (leader, a.frames() - b.frames())
        } else {
            (follower, b.frames() - a.frames())
        };
        return Err(Error::format(
            follower,
            "MOTION",
            format!(
                "has {} frames but {} has {}: {} is {d} frame{} longer. The two files must be \
                 one capture (the same take, one file per person) with the same frame count: \
                 export both over the same frame range, or delete the last {d} frame line{} \
                 of {} and set its 'Frames:' to {}",
                b.frames(),
                leader.display(),
                a.frames(),
                longer.display(),
                if d == 1 { "" } else { "s" },
                if d == 1 { "" } else { "s" },
                longer.display(),
                a.frames().min(b.frames())
            ),
        ));
    }
    // The rates the frame times stand for, not the tokens: two writers of one capture may
    // print 30 fps as `0.033333` and `0.0333333`, and both are 30 fps.
    if (a.fps - b.fps).abs() > crate::features::RATE_TOLERANCE * a.fps.max(b.fps) {
        let (fa, fb) = rate_texts(a.fps, b.fps);
        return Err(Error::format(
            follower,
            "MOTION",
            format!(
                "the frame rate differs from that of {}: {fa} fps vs {fb} fps (Frame Time {} s \
                 vs {} s); the two files must be one capture at one frame rate",
                leader.display(),
                a.frame_time,
                b.frame_time,
            ),
        ));
    }
    let la = person(leader, &a, 0, options, &a.forward_kinematics())?;
    let fb = person(follower, &b, 0, options, &b.forward_kinematics())?;
    Interaction::new(
        options.layout,
        fps_of(leader, &a)?,
        "",
        format!("{} + {}", leader.display(), follower.display()),
        la,
        fb,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_normalise() {
        assert_eq!(normalise_name("mixamorig:LeftArm"), "leftarm");
        assert_eq!(normalise_name("mixamorig1:Hips"), "hips");
        assert_eq!(normalise_name("LEFT_SHOULDER"), "leftshoulder");
        assert_eq!(normalise_name("Subject1:Head"), "head");
    }

    fn skeleton_with(names: &[&str]) -> Bvh {
        Bvh {
            joints: names
                .iter()
                .enumerate()
                .map(|(k, n)| BvhJoint {
                    name: n.to_string(),
                    parent: k.checked_sub(1),
                    offset: [0.0; 3],
                    channels: Vec::new(),
                    channel_start: 0,
                    skeleton: 0,
                })
                .collect(),
            skeletons: 1,
            frame_time: 0.04,
            fps: 25.0,
            motion: vec![Vec::new()],
        }
    }

    fn mapped(bvh: &Bvh) -> Vec<&str> {
        map_joints(Path::new("t.bvh"), bvh, 0, LayoutId::Kinect15)
            .unwrap()
            .into_iter()
            .map(|k| bvh.joints[k].name.as_str())
            .collect()
    }

    #[test]
    fn cmu_clavicles_are_not_shoulders() {
        let cmu = skeleton_with(&[
            "Hips",
            "LHipJoint",
            "LeftUpLeg",
            "LeftLeg",
            "LeftFoot",
            "LeftToeBase",
            "RHipJoint",
            "RightUpLeg",
            "RightLeg",
            "RightFoot",
            "LowerBack",
            "Spine",
            "Spine1",
            "Neck",
            "Neck1",
            "Head",
            "LeftShoulder",
            "LeftArm",
            "LeftForeArm",
            "LeftHand",
            "RightShoulder",
            "RightArm",
            "RightForeArm",
            "RightHand",
        ]);
        assert_eq!(
            mapped(&cmu),
            [
                "Head",
                "Neck",
                "Spine",
                "LeftArm",
                "LeftForeArm",
                "LeftHand",
                "RightArm",
                "RightForeArm",
                "RightHand",
                "LeftUpLeg",
                "LeftLeg",
                "LeftFoot",
                "RightUpLeg",
                "RightLeg",
                "RightFoot"
            ]
        );
    }

    #[test]
    fn kinect_sdk_and_openni_names_map() {
        let sdk = skeleton_with(&[
            "HipCenter",
            "Spine",
            "ShoulderCenter",
            "Head",
            "ShoulderLeft",
            "ElbowLeft",
            "WristLeft",
            "HandLeft",
            "ShoulderRight",
            "ElbowRight",
            "WristRight",
            "HandRight",
            "HipLeft",
            "KneeLeft",
            "AnkleLeft",
            "FootLeft",
            "HipRight",
            "KneeRight",
            "AnkleRight",
            "FootRight",
        ]);
        let m = mapped(&sdk);
        assert_eq!(m[1], "ShoulderCenter");
        assert_eq!(m[5], "HandLeft");
        assert_eq!(m[11], "AnkleLeft");
        let openni: Vec<&str> = crate::skeleton::KINECT15.joints.to_vec();
        let bvh = skeleton_with(&openni);
        assert_eq!(mapped(&bvh), openni);
    }

    /// A one-joint BVH with the given `Frames:` count, frame time and motion lines.
    fn one_joint(frames: &str, frame_time: &str, motion: &str) -> String {
        format!(
            "HIERARCHY\nROOT Hips\n{{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition \
             Zposition\n  End Site\n  {{\n    OFFSET 0 1 0\n  }}\n}}\nMOTION\n\
             Frames: {frames}\nFrame Time: {frame_time}\n{motion}"
        )
    }

    #[test]
    fn a_huge_declared_frame_count_is_an_error_not_an_allocation() {
        let path = Path::new("huge.bvh");
        let text = one_joint("9999999999999", "0.04", "0 0 0\n1 1 1\n");
        let err = parse(path, &text).unwrap_err().to_string();
        assert_eq!(
            err,
            "huge.bvh: line 12: 'Frames: 9999999999999' declares 9999999999999 frames, \
             the file has 2"
        );
        assert!(parse(path, &one_joint("2", "0.04", "0 0 0\n1 1 1\n")).is_ok());
    }

    #[test]
    fn a_frame_time_whose_rate_overflows_f32_names_the_line() {
        let path = Path::new("tiny.bvh");
        let err = parse(path, &one_joint("2", "1e-300", "0 0 0\n1 1 1\n"))
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("tiny.bvh: line 13: "), "{err}");
        assert!(err.contains("1e-300"), "{err}");
    }

    #[test]
    fn rotations_compose_in_declared_order() {
        // Rz(90) · Rx(90) applied to +Y: Rx takes Y to Z, Rz leaves Z.
        let r = mul(&rotation(2, 90.0), &rotation(0, 90.0));
        let p = apply(&r, [0.0, 1.0, 0.0]);
        assert!((p[0]).abs() < 1e-12 && (p[1]).abs() < 1e-12 && (p[2] - 1.0).abs() < 1e-12);
    }
}
