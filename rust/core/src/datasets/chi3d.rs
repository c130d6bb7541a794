//! CHI3D (Fieraru et al. 2020): `chi3d/train/<sXX>/joints3d_25/<Action N>.json`.
//!
//! Each file is a JSON object whose key `joints3d_25` holds `[2, T, 25, 3]` positions in
//! metres at 50 frames per second. Joints 0–16 are Human3.6M-17; 17–24 are two extra points
//! per foot (on the ankles 3 and 6) and per wrist (on 13 and 16). The reader keeps 19 joints
//! (the paper drops fingers, thumbs and toes), and decides from the geometry, robustly over
//! all frames of both persons (see `docs/chains.md`):
//!
//! - **up axis**: the native axis (with sign) along which the head lies above the ankles;
//! - **which foot point to keep**: per foot, the point whose median distance to its ankle is
//!   the smaller (the heel; the toe is farther along the foot);
//! - **which side is left**: the sign of `(forward × (left − right)) · up` with forward from
//!   the feet (heel → toe) and the face (nose ahead of the head–thorax line), assuming the
//!   native frame is right-handed; if the Human3.6M sides come out mirrored they are swapped.
//!
//! Person 0 of the file is the leader, person 1 the follower. Readers stay raw (50 fps,
//! native size); the paper's 25 fps resampling and 1.70 m scaling are protocol options.

use std::path::Path;

use ndarray::Array3;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::interaction::Interaction;
use crate::skeleton::{LayoutId, CHI3D};

use super::{apply, median, parse_json, read_text, to_f32, up_to_z};

/// The JSON key holding the joints.
pub const KEY: &str = "joints3d_25";
/// Joints in the file.
pub const NATIVE_JOINTS: usize = 25;
/// Joints kept.
pub const JOINTS: usize = 19;
/// The eight CHI3D actions, as spelled in the file names.
pub const ACTIONS: [&str; 8] = [
    "Grab",
    "Handshake",
    "Hit",
    "HoldingHands",
    "Hug",
    "Kick",
    "Posing",
    "Push",
];

// Human3.6M-17 indices used by the geometry checks.
const H36_RANKLE: usize = 3;
const H36_LANKLE: usize = 6;
const H36_RHIP: usize = 1;
const H36_LHIP: usize = 4;
const H36_THORAX: usize = 8;
const H36_NOSE: usize = 9;
const H36_HEAD: usize = 10;
const H36_LSHOULDER: usize = 11;
const H36_RSHOULDER: usize = 14;
/// The two extra points on each ankle: `[ankle 3 → 17, 18]`, `[ankle 6 → 19, 20]`.
const FOOT_POINTS: [[usize; 2]; 2] = [[17, 18], [19, 20]];

/// What the reader decided from the geometry of one file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Chi3dGeometry {
    /// Native up axis (0 = X, 1 = Y, 2 = Z) and whether up is its positive direction.
    pub up_axis: usize,
    pub up_positive: bool,
    /// The native indices kept as heels, for the foot of ankle 3 and of ankle 6.
    pub heel_points: [usize; 2],
    /// Whether the Human3.6M left/right labels were mirrored and had to be swapped.
    pub sides_swapped: bool,
}

/// Splits a file stem like `Grab 1` or `HoldingHands 12` into action and trial number.
pub fn parse_file_stem(stem: &str) -> Option<(String, u32)> {
    let (action, trial) = stem.trim().rsplit_once(' ')?;
    let trial = trial.parse().ok()?;
    let action = action.trim();
    (!action.is_empty()).then(|| (action.to_string(), trial))
}

/// Reads one CHI3D `joints3d_25` JSON file.
pub fn read(path: &Path) -> Result<Interaction> {
    read_with_geometry(path).map(|(i, _)| i)
}

/// Reads one file and also reports the geometric decisions (up axis, heels, sides).
pub fn read_with_geometry(path: &Path) -> Result<(Interaction, Chi3dGeometry)> {
    let text = read_text(path)?;
    parse(path, &text, &action_of(path), &path.display().to_string())
}

/// The action of a `<Action N>.json` path (empty when the name has another form).
pub fn action_of(path: &Path) -> String {
    path.file_stem()
        .and_then(|s| parse_file_stem(&s.to_string_lossy()))
        .map(|(a, _)| a)
        .unwrap_or_default()
}

/// Parses the text of a CHI3D JSON file (`path` is used in error messages only).
pub fn parse(
    path: &Path,
    text: &str,
    action: &str,
    source: &str,
) -> Result<(Interaction, Chi3dGeometry)> {
    from_value(path, &parse_json(path, text)?, action, source)
}

/// [`parse`] from already parsed JSON.
pub fn from_value(
    path: &Path,
    value: &serde_json::Value,
    action: &str,
    source: &str,
) -> Result<(Interaction, Chi3dGeometry)> {
    let raw = extract(path, value)?;
    let geometry = analyse(path, &raw)?;
    let (leader, follower) = convert(&raw, &geometry);
    let interaction = Interaction::new(
        LayoutId::Chi3d,
        CHI3D.native_fps,
        action,
        source,
        leader,
        follower,
    )?;
    Ok((interaction, geometry))
}

/// Raw positions `[person][frame][joint] = [x, y, z]` in native metres.
type Raw = Vec<Vec<[[f64; 3]; NATIVE_JOINTS]>>;

fn extract(path: &Path, value: &serde_json::Value) -> Result<Raw> {
    let obj = value
        .as_object()
        .ok_or_else(|| Error::format(path, "top level", "expected a JSON object"))?;
    let joints = obj.get(KEY).ok_or_else(|| {
        Error::format(
            path,
            format!("key {KEY}"),
            "missing (expected [2, T, 25, 3])",
        )
    })?;
    let persons = joints.as_array().ok_or_else(|| {
        Error::format(
            path,
            format!("key {KEY}"),
            "expected an array [2, T, 25, 3]",
        )
    })?;
    if persons.len() != 2 {
        return Err(Error::format(
            path,
            format!("key {KEY}"),
            format!("expected 2 persons, got {}", persons.len()),
        ));
    }
    let mut raw: Raw = Vec::with_capacity(2);
    for (p, person) in persons.iter().enumerate() {
        let at = format!("key {KEY}[{p}]");
        let frames = person
            .as_array()
            .ok_or_else(|| Error::format(path, &at, "expected an array of frames"))?;
        if frames.is_empty() {
            return Err(Error::format(path, &at, "no frames"));
        }
        let mut out = Vec::with_capacity(frames.len());
        for (t, frame) in frames.iter().enumerate() {
            let at = format!("key {KEY}[{p}][{t}]");
            let points = frame
                .as_array()
                .ok_or_else(|| Error::format(path, &at, "expected an array of 25 joints"))?;
            if points.len() != NATIVE_JOINTS {
                return Err(Error::format(
                    path,
                    &at,
                    format!("expected {NATIVE_JOINTS} joints, got {}", points.len()),
                ));
            }
            let mut joints = [[0.0; 3]; NATIVE_JOINTS];
            for (j, point) in points.iter().enumerate() {
                let at = format!("key {KEY}[{p}][{t}][{j}]");
                let xyz = point
                    .as_array()
                    .filter(|a| a.len() == 3)
                    .ok_or_else(|| Error::format(path, &at, "expected [x, y, z]"))?;
                for c in 0..3 {
                    // Within the f32 range, which the converted arrays hold (the axis
                    // change only permutes and negates coordinates, so it stays so).
                    joints[j][c] = xyz[c]
                        .as_f64()
                        .filter(|v| to_f32(*v).is_some())
                        .ok_or_else(|| {
                            Error::format(
                                path,
                                format!("{at}[{c}]"),
                                format!(
                                    "expected a finite number within the f32 range, got {}",
                                    xyz[c]
                                ),
                            )
                        })?;
                }
            }
            out.push(joints);
        }
        raw.push(out);
    }
    if raw[0].len() != raw[1].len() {
        return Err(Error::format(
            path,
            format!("key {KEY}"),
            format!(
                "person 0 has {} frames, person 1 has {}",
                raw[0].len(),
                raw[1].len()
            ),
        ));
    }
    Ok(raw)
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = norm(a);
    if n > 1e-12 {
        scale(a, 1.0 / n)
    } else {
        [0.0; 3]
    }
}

fn analyse(path: &Path, raw: &Raw) -> Result<Chi3dGeometry> {
    let frames = || raw.iter().flat_map(|p| p.iter());
    // Up axis: head above the ankles (gravity), summed over all frames of both persons.
    let mut up_sum = [0.0; 3];
    for f in frames() {
        let feet = scale(add(f[H36_RANKLE], f[H36_LANKLE]), 0.5);
        up_sum = add(up_sum, sub(f[H36_HEAD], feet));
    }
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| up_sum[b].abs().total_cmp(&up_sum[a].abs()));
    let (axis, second) = (order[0], order[1]);
    if up_sum[axis].abs() < 1.5 * up_sum[second].abs() || up_sum[axis] == 0.0 {
        return Err(Error::format(
            path,
            format!("key {KEY}"),
            format!(
                "cannot tell the up axis: the mean head-above-ankles vector {:?} has no \
                 dominant axis",
                scale(up_sum, 1.0 / frames().count() as f64)
            ),
        ));
    }
    let up_positive = up_sum[axis] > 0.0;
    let mut up = [0.0; 3];
    up[axis] = if up_positive { 1.0 } else { -1.0 };
    let horizontal = |v: [f64; 3]| sub(v, scale(up, dot(v, up)));

    // Heel = the foot point nearer its ankle (median over frames).
    let mut heel_points = [0usize; 2];
    let mut toe_points = [0usize; 2];
    for (side, (ankle, points)) in [H36_RANKLE, H36_LANKLE]
        .into_iter()
        .zip(FOOT_POINTS)
        .enumerate()
    {
        let d: Vec<f64> = points
            .iter()
            .map(|&k| median(frames().map(|f| norm(sub(f[k], f[ankle]))).collect()))
            .collect();
        let (heel, toe) = if d[0] <= d[1] {
            (points[0], points[1])
        } else {
            (points[1], points[0])
        };
        heel_points[side] = heel;
        toe_points[side] = toe;
    }

    // Sides: forward from heel → toe and from the face, left from the H36M-left joints.
    let mut votes = Vec::new();
    for f in frames() {
        let feet = add(
            sub(f[toe_points[0]], f[heel_points[0]]),
            sub(f[toe_points[1]], f[heel_points[1]]),
        );
        let face = sub(f[H36_NOSE], scale(add(f[H36_HEAD], f[H36_THORAX]), 0.5));
        let forward = add(unit(horizontal(feet)), unit(horizontal(face)));
        let left = add(
            sub(f[H36_LHIP], f[H36_RHIP]),
            sub(f[H36_LSHOULDER], f[H36_RSHOULDER]),
        );
        let s = dot(cross(forward, horizontal(left)), up);
        if s != 0.0 {
            votes.push(s.signum());
        }
    }
    if votes.is_empty() {
        return Err(Error::format(
            path,
            format!("key {KEY}"),
            "cannot tell left from right: degenerate poses in every frame",
        ));
    }
    let sides_swapped = votes.iter().sum::<f64>() < 0.0;
    Ok(Chi3dGeometry {
        up_axis: axis,
        up_positive,
        heel_points,
        sides_swapped,
    })
}

fn convert(raw: &Raw, g: &Chi3dGeometry) -> (Array3<f32>, Array3<f32>) {
    let rot = up_to_z(g.up_axis, g.up_positive);
    // Native indices of the 19 kept joints in the layout's order (Human3.6M sides).
    let mut keep = [0usize; JOINTS];
    for (j, k) in keep.iter_mut().enumerate().take(17) {
        *k = j;
    }
    keep[17] = g.heel_points[0]; // rheel (foot of ankle 3)
    keep[18] = g.heel_points[1]; // lheel
    let mut persons = raw.iter().map(|person| {
        let mut a = Array3::<f32>::zeros((person.len(), JOINTS, 3));
        for (t, f) in person.iter().enumerate() {
            for j in 0..JOINTS {
                // With mirrored labels, layout joint j takes the data of its mirror joint.
                let src = if g.sides_swapped {
                    keep[CHI3D.mirror[j]]
                } else {
                    keep[j]
                };
                let p = apply(&rot, f[src]);
                for c in 0..3 {
                    a[[t, j, c]] = p[c] as f32;
                }
            }
        }
        a
    });
    let leader = persons.next().expect("two persons checked");
    let follower = persons.next().expect("two persons checked");
    (leader, follower)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_stems() {
        assert_eq!(parse_file_stem("Grab 1"), Some(("Grab".into(), 1)));
        assert_eq!(
            parse_file_stem("HoldingHands 12"),
            Some(("HoldingHands".into(), 12))
        );
        assert_eq!(parse_file_stem("Grab"), None);
    }
}
