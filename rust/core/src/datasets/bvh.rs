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
//! [`read`]; two one-person files of one capture by [`read_pair`].

use std::path::Path;

use ndarray::Array3;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::interaction::Interaction;
use crate::skeleton::{Axis, LayoutId};

use super::{apply, fps_f32, parse_number, read_text, to_f32, up_to_z};

/// Options of the BVH reader.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BvhOptions {
    /// Target layout (must have a name table, see [`name_table`]).
    pub layout: LayoutId,
    /// Metres per BVH length unit (0.01 for centimetres, 0.0254 for inches, …).
    pub unit_to_metres: f64,
    /// The up axis of the file (BVH convention: Y).
    pub up: Axis,
}

impl Default for BvhOptions {
    fn default() -> Self {
        BvhOptions {
            layout: LayoutId::Kinect15,
            unit_to_metres: 0.01,
            up: Axis::Y,
        }
    }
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
    pub frame_time: f64,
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
    let frames = frames_line
        .trim()
        .strip_prefix("Frames:")
        .and_then(|v| v.trim().parse::<usize>().ok())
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
    let frame_time = time_line
        .trim()
        .strip_prefix("Frame Time:")
        .and_then(|v| v.trim().parse::<f64>().ok())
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
    if motion.len() != frames || frames == 0 {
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
        motion,
    })
}

fn parse_joint(
    tok: &mut Tokens,
    joints: &mut Vec<BvhJoint>,
    channels: &mut usize,
    parent: Option<usize>,
    skeleton: usize,
) -> Result<()> {
    let (_, name) = tok.next("a joint name")?;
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
            return Err(Error::format(
                tok.path,
                format!("line {line}"),
                format!("expected 'JOINT', 'End Site' or '}}' in joint '{name}', got '{t}'"),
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

/// For skeleton `skeleton` of `bvh`, the BVH joint index of each layout joint.
pub fn map_joints(path: &Path, bvh: &Bvh, skeleton: usize, layout: LayoutId) -> Result<Vec<usize>> {
    let table = name_table(layout).ok_or_else(|| {
        Error::InvalidInput(format!(
            "no BVH joint-name table for layout {layout} (BVH can be mapped onto kinect15)"
        ))
    })?;
    let names: Vec<(usize, String)> = bvh
        .joints
        .iter()
        .enumerate()
        .filter(|(_, j)| j.skeleton == skeleton)
        .map(|(k, j)| (k, normalise_name(&j.name)))
        .collect();
    let mut out = Vec::with_capacity(table.len());
    let mut missing = Vec::new();
    for (joint, candidates) in table {
        let found = candidates.iter().find_map(|c| {
            let c = normalise_name(c);
            names.iter().find(|(_, n)| *n == c).map(|(k, _)| *k)
        });
        match found {
            Some(k) => out.push(k),
            None => missing.push(format!("{joint} (one of {})", candidates.join("/"))),
        }
    }
    if !missing.is_empty() {
        let available: Vec<&str> = bvh
            .joints
            .iter()
            .filter(|j| j.skeleton == skeleton)
            .map(|j| j.name.as_str())
            .collect();
        return Err(Error::format(
            path,
            format!("skeleton {}", skeleton + 1),
            format!(
                "no joint for {}; the file has {}",
                missing.join(", "),
                available.join(", ")
            ),
        ));
    }
    Ok(out)
}

/// Positions of skeleton `skeleton` on the target layout, metres, canonical Z-up frame.
fn person(path: &Path, bvh: &Bvh, skeleton: usize, options: &BvhOptions) -> Result<Array3<f32>> {
    if !(options.unit_to_metres.is_finite() && options.unit_to_metres > 0.0) {
        return Err(Error::InvalidInput(format!(
            "unit_to_metres must be positive, got {}",
            options.unit_to_metres
        )));
    }
    let map = map_joints(path, bvh, skeleton, options.layout)?;
    let axis = match options.up {
        Axis::X => 0,
        Axis::Y => 1,
        Axis::Z => 2,
    };
    let rot = up_to_z(axis, true);
    let fk = bvh.forward_kinematics();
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
    Ok(a)
}

/// Reads one BVH file holding two skeletons (two `ROOT`s): the first leads.
pub fn read(path: &Path, options: &BvhOptions) -> Result<Interaction> {
    let bvh = read_bvh(path)?;
    if bvh.skeletons != 2 {
        return Err(Error::format(
            path,
            "HIERARCHY",
            format!(
                "holds {} skeleton(s); a two-person file needs 2 ROOTs (for one person per \
                 file, read the two files as a pair)",
                bvh.skeletons
            ),
        ));
    }
    let leader = person(path, &bvh, 0, options)?;
    let follower = person(path, &bvh, 1, options)?;
    Interaction::new(
        options.layout,
        (1.0 / bvh.frame_time) as f32,
        "",
        path.display().to_string(),
        leader,
        follower,
    )
}

/// Reads two one-person BVH files of one capture: `leader` and `follower`. Both must have
/// the same frame count and frame time.
pub fn read_pair(leader: &Path, follower: &Path, options: &BvhOptions) -> Result<Interaction> {
    let a = read_bvh(leader)?;
    let b = read_bvh(follower)?;
    for (path, bvh) in [(leader, &a), (follower, &b)] {
        if bvh.skeletons != 1 {
            return Err(Error::format(
                path,
                "HIERARCHY",
                format!(
                    "holds {} skeletons; expected one person per file",
                    bvh.skeletons
                ),
            ));
        }
    }
    if a.frames() != b.frames() {
        return Err(Error::format(
            follower,
            "MOTION",
            format!(
                "has {} frames but {} has {}; the two files must be one capture",
                b.frames(),
                leader.display(),
                a.frames()
            ),
        ));
    }
    if (a.frame_time - b.frame_time).abs() > 1e-6 * a.frame_time {
        return Err(Error::format(
            follower,
            "MOTION",
            format!(
                "frame time {} s differs from {} s in {}",
                b.frame_time,
                a.frame_time,
                leader.display()
            ),
        ));
    }
    let la = person(leader, &a, 0, options)?;
    let fb = person(follower, &b, 0, options)?;
    Interaction::new(
        options.layout,
        (1.0 / a.frame_time) as f32,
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
