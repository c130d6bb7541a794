//! Parsing BVH text into a joint hierarchy and frames, and forward kinematics of it.

use std::path::Path;

use crate::datasets::{apply, fps_f32, parse_number, read_text};
use crate::error::{Error, Result};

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
        parse_joint(&mut tok, &mut joints, &mut channels, None, skeletons, 1)?;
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
        // The frame rate 1 / dt must also be a usable f32: 1e-300 s would overflow it, and
        // 1e9 s is no capture's.
        .filter(|v| v.is_finite() && *v > 0.0 && fps_f32(1.0 / v).is_some())
        .ok_or_else(|| {
            Error::format(
                path,
                format!("line {}", ti + 1),
                format!(
                    "expected 'Frame Time: <seconds>' with a positive value giving a usable \
                     frame rate (at least {} and at most {} fps), got '{}'",
                    crate::interaction::MIN_FPS,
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

/// Deepest nesting of joints (the ROOT is level 1) that a BVH file may have. Real skeletons
/// are a few dozen levels deep at most (a finger tip is about 15 below the hips); the limit
/// exists because the parser (`parse_joint`) recurses once per level, and a file nested
/// thousands deep would overflow the stack, which aborts the CLI and kills Python or
/// Blender outright.
pub const MAX_JOINT_DEPTH: usize = 256;

/// Parses the joint whose `ROOT` / `JOINT` keyword was just read, `depth` levels deep
/// (the ROOT is 1), and its descendants.
fn parse_joint(
    tok: &mut Tokens,
    joints: &mut Vec<BvhJoint>,
    channels: &mut usize,
    parent: Option<usize>,
    skeleton: usize,
    depth: usize,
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
            if depth >= MAX_JOINT_DEPTH {
                return Err(Error::format(
                    tok.path,
                    format!("line {line}"),
                    format!(
                        "joints nested more than {MAX_JOINT_DEPTH} levels deep (this JOINT is \
                         inside joint '{name}' of line {name_line}); no skeleton is that deep"
                    ),
                ));
            }
            parse_joint(tok, joints, channels, Some(index), skeleton, depth + 1)?;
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

#[cfg(test)]
mod tests {
    use super::*;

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

    /// QA s25 review #11: `Frame Time: 1000000028.28` (what writing 1e-9 fps gave) read back
    /// as 1e-9 fps. One frame in more than 100 s is refused at its line; 100 s is read.
    #[test]
    fn a_frame_time_beyond_100_seconds_names_the_line() {
        let path = Path::new("slow.bvh");
        let err = parse(path, &one_joint("2", "1000000028.28", "0 0 0\n1 1 1\n"))
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("slow.bvh: line 13: "), "{err}");
        assert!(err.contains("at least 0.01 and at most 10000 fps"), "{err}");
        let slowest = parse(path, &one_joint("2", "100", "0 0 0\n1 1 1\n")).unwrap();
        assert!((slowest.fps - 0.01).abs() < 1e-12, "{}", slowest.fps);
    }

    #[test]
    fn rotations_compose_in_declared_order() {
        // Rz(90) · Rx(90) applied to +Y: Rx takes Y to Z, Rz leaves Z.
        let r = mul(&rotation(2, 90.0), &rotation(0, 90.0));
        let p = apply(&r, [0.0, 1.0, 0.0]);
        assert!((p[0]).abs() < 1e-12 && (p[1]).abs() < 1e-12 && (p[2] - 1.0).abs() < 1e-12);
    }
}
