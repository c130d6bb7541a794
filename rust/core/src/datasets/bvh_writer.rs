//! BVH writer: one person's motion as a BVH file that the BVH reader, Blender's importer and
//! other motion-capture tools read back to the same joint positions.
//!
//! The skeleton is the rig's ([`crate::rig`]): one BVH joint per layout joint, named as in
//! the layout, with the rig's rest pose as `OFFSET`s (the root's is zero) and an `End Site`
//! along the parent bone for each leaf. Every joint carries six channels,
//! `Xposition Yposition Zposition Zrotation Xrotation Yrotation`: the rig's local translation
//! and rotation (glTF's node TRS, [`crate::rig::local_trs`]). Position channels on every
//! joint, not only the root, are what make the file exact: the rig carries each frame's
//! actual bone offset in the translation, because captured and predicted bone lengths vary
//! from frame to frame, and rotations alone cannot move a joint that is not its parent's
//! first child (a shoulder beside the head) where it was. Readers that honour position
//! channels on any joint (this crate's, Blender's) reproduce the joints to the printed
//! precision; docs/formats.md, "BVH output".
//!
//! Rotations are Euler angles in degrees in the channel order, `R = Rz · Rx · Ry`
//! (intrinsic), chosen from frame to frame so that the curves stay continuous (no jump by a
//! whole turn where an angle passes ±180°, none by half a turn where the tilt passes ±90°).

use std::fmt::Write as _;
use std::path::Path;

use glam::{DMat3, DQuat, DVec3};
use ndarray::ArrayView3;

use crate::error::{Error, Result};
use crate::interaction::check_motion;
use crate::rig;
use crate::skeleton::{Axis, LayoutId};

use super::up_to_z;

/// Options of the BVH writer: the file's length unit and up axis (the reader's
/// [`super::bvh::BvhOptions`] with the same values reads the file back).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BvhWriteOptions {
    /// Metres per file unit (0.01: centimetres, the BVH convention and the reader's default).
    pub unit_to_metres: f64,
    /// The file's up axis (Y: the BVH convention and the reader's default).
    pub up: Axis,
}

impl Default for BvhWriteOptions {
    fn default() -> Self {
        BvhWriteOptions {
            unit_to_metres: 0.01,
            up: Axis::Y,
        }
    }
}

/// The file units the writer takes, metres per unit: six decimals are written, so a unit
/// above 10 m loses millimetres, and one below 0.1 mm is no unit anyone uses (and at
/// 1e-310 overflows the text to `inf`).
pub const UNIT_RANGE_M: std::ops::RangeInclusive<f64> = 1e-4..=10.0;

/// The channels every joint carries, in this order.
const CHANNELS: &str = "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation";

/// One person's motion (`[T, J, 3]`, metres, canonical Z up) as the text of a BVH file.
pub fn to_text(
    layout: LayoutId,
    motion: ArrayView3<f32>,
    fps: f32,
    options: &BvhWriteOptions,
) -> Result<String> {
    let skeleton = layout.layout();
    check_motion(motion, skeleton.joint_count(), "BVH output motion")?;
    if !(fps.is_finite() && fps > 0.0) {
        return Err(Error::InvalidInput(format!(
            "BVH output needs a positive frame rate, got {fps}"
        )));
    }
    let unit = options.unit_to_metres;
    if !(unit.is_finite() && UNIT_RANGE_M.contains(&unit)) {
        return Err(Error::InvalidInput(format!(
            "the BVH output unit is metres per file unit, from {} to {} (0.01: centimetres, \
             1: metres), got {unit}",
            UNIT_RANGE_M.start(),
            UNIT_RANGE_M.end()
        )));
    }
    let rest = rig::rest_pose(skeleton, motion)?;
    let trs = rig::local_trs(skeleton, &rest, motion, fps)?;
    let axes = FileAxes::new(options.up, unit);

    let mut children = vec![Vec::new(); rest.joint_count()];
    for &j in &rest.order {
        if let Some(p) = rest.parents[j] {
            children[p].push(j);
        }
    }
    let root = rest.order[0];
    let mut text = String::from("HIERARCHY\n");
    // Joints in the order of the hierarchy text: the order of the motion's channels.
    let mut file_order = Vec::with_capacity(rest.joint_count());
    write_joint(&mut text, &rest, &children, &axes, root, 0, &mut file_order);

    let frames = motion.shape()[0];
    let _ = writeln!(
        text,
        "MOTION\nFrames: {frames}\nFrame Time: {:.8}",
        1.0 / fps as f64
    );
    let mut previous: Vec<Option<[f64; 3]>> = vec![None; rest.joint_count()];
    for t in 0..frames {
        let mut line = String::new();
        for &j in &file_order {
            let tr = trs.translation.slice(ndarray::s![t, j, ..]);
            let q = trs.rotation.slice(ndarray::s![t, j, ..]);
            let position = axes.position(DVec3::new(tr[0].into(), tr[1].into(), tr[2].into()));
            let rotation = axes.rotation(DQuat::from_xyzw(
                q[0].into(),
                q[1].into(),
                q[2].into(),
                q[3].into(),
            ));
            let angles = match previous[j] {
                None => zxy_degrees(&rotation),
                Some(before) => continuous_zxy(&rotation, before),
            };
            previous[j] = Some(angles);
            for v in position.to_array().into_iter().chain(angles) {
                if !line.is_empty() {
                    line.push(' ');
                }
                // "-0.000000" and "0.000000" read the same; keep the text stable.
                let v = if v.abs() < 5e-7 { 0.0 } else { v };
                let _ = write!(line, "{v:.6}");
            }
        }
        text.push_str(&line);
        text.push('\n');
    }
    Ok(text)
}

/// Writes [`to_text`] to `path` atomically (a temporary file, then a rename). A name not
/// ending in `.bvh` is refused (BVH readers, this project's too, go by the extension), a
/// pipe or device excepted.
pub fn write(
    path: &Path,
    layout: LayoutId,
    motion: ArrayView3<f32>,
    fps: f32,
    options: &BvhWriteOptions,
) -> Result<()> {
    let is_bvh = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("bvh"));
    if !is_bvh && !crate::files::is_stream(path) {
        return Err(Error::InvalidInput(format!(
            "{}: a BVH file's name ends in .bvh (readers, this project's among them, go by \
             the extension): name the file .bvh",
            path.display()
        )));
    }
    let text = to_text(layout, motion, fps, options)?;
    crate::files::write_atomic(path, text.as_bytes())
}

fn write_joint(
    text: &mut String,
    rest: &rig::RestPose,
    children: &[Vec<usize>],
    axes: &FileAxes,
    joint: usize,
    depth: usize,
    file_order: &mut Vec<usize>,
) {
    let pad = "\t".repeat(depth);
    let (keyword, offset) = match rest.parents[joint] {
        None => ("ROOT", DVec3::ZERO),
        Some(p) => ("JOINT", (rest.heads[joint] - rest.heads[p]).as_dvec3()),
    };
    let offset = axes.position(offset);
    let _ = writeln!(text, "{pad}{keyword} {}", rest.names[joint]);
    let _ = writeln!(text, "{pad}{{");
    let _ = writeln!(text, "{pad}\tOFFSET {}", triple(offset));
    let _ = writeln!(text, "{pad}\t{CHANNELS}");
    file_order.push(joint);
    if children[joint].is_empty() {
        let tip = axes.position((rest.tails[joint] - rest.heads[joint]).as_dvec3());
        let _ = writeln!(text, "{pad}\tEnd Site\n{pad}\t{{");
        let _ = writeln!(text, "{pad}\t\tOFFSET {}", triple(tip));
        let _ = writeln!(text, "{pad}\t}}");
    }
    for &child in &children[joint] {
        write_joint(text, rest, children, axes, child, depth + 1, file_order);
    }
    let _ = writeln!(text, "{pad}}}");
}

fn triple(v: DVec3) -> String {
    let clean = |x: f64| if x.abs() < 5e-7 { 0.0 } else { x };
    format!("{:.6} {:.6} {:.6}", clean(v.x), clean(v.y), clean(v.z))
}

/// The change from the canonical frame (metres, Z up) to the file's axes and unit: the
/// inverse of the reader's [`up_to_z`], so that one table defines both directions.
struct FileAxes {
    /// Canonical → file rotation (the transpose of the reader's file → canonical one).
    to_file: DMat3,
    /// File units per metre.
    scale: f64,
}

impl FileAxes {
    fn new(up: Axis, unit_to_metres: f64) -> FileAxes {
        let axis = match up {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        };
        // `up_to_z` gives the file → canonical rotation by rows; read as columns it is the
        // transpose, the inverse rotation.
        FileAxes {
            to_file: DMat3::from_cols_array_2d(&up_to_z(axis, true)),
            scale: 1.0 / unit_to_metres,
        }
    }

    fn position(&self, v: DVec3) -> DVec3 {
        self.to_file * v * self.scale
    }

    fn rotation(&self, q: DQuat) -> DMat3 {
        self.to_file * DMat3::from_quat(q.normalize()) * self.to_file.transpose()
    }
}

/// The angles (degrees) `[z, x, y]` with `R = Rz(z) · Rx(x) · Ry(y)`.
fn zxy_degrees(r: &DMat3) -> [f64; 3] {
    // R[row][col] with glam's column-major storage: r.col(c)[row].
    let at = |row: usize, col: usize| r.col(col)[row];
    let sx = at(2, 1).clamp(-1.0, 1.0);
    let x = sx.asin();
    let (z, y) = if sx.abs() < 1.0 - 1e-12 {
        ((-at(0, 1)).atan2(at(1, 1)), (-at(2, 0)).atan2(at(2, 2)))
    } else {
        // Gimbal lock (x = ±90°): only z ± y is defined; put it all in z.
        (at(1, 0).atan2(at(0, 0)), 0.0)
    };
    [z.to_degrees(), x.to_degrees(), y.to_degrees()]
}

/// The angles of `r` nearest to the previous frame's: of the two Euler triples of a
/// rotation, `(z, x, y)` and `(z + 180°, 180° - x, y + 180°)`, each unwrapped by whole
/// turns, the one that moves least. Without it a curve jumps by 360° where an angle passes
/// ±180°, and by 180° on two curves where the tilt passes ±90°.
fn continuous_zxy(r: &DMat3, previous: [f64; 3]) -> [f64; 3] {
    let [z, x, y] = zxy_degrees(r);
    let near = |angles: [f64; 3]| {
        let mut out = angles;
        for (a, b) in out.iter_mut().zip(previous) {
            *a = unwrap_degrees(*a, b);
        }
        let moved: f64 = out.iter().zip(previous).map(|(a, b)| (a - b).abs()).sum();
        (out, moved)
    };
    let (first, moved_first) = near([z, x, y]);
    let (second, moved_second) = near([z + 180.0, 180.0 - x, y + 180.0]);
    if moved_second < moved_first {
        second
    } else {
        first
    }
}

/// `angle` plus the multiple of 360° that brings it nearest to `previous`.
fn unwrap_degrees(angle: f64, previous: f64) -> f64 {
    angle + 360.0 * ((previous - angle) / 360.0).round()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zxy_angles_rebuild_the_rotation() {
        let rz = |d: f64| DMat3::from_rotation_z(d.to_radians());
        let rx = |d: f64| DMat3::from_rotation_x(d.to_radians());
        let ry = |d: f64| DMat3::from_rotation_y(d.to_radians());
        for (z, x, y) in [
            (10.0, 20.0, 30.0),
            (-170.0, 80.0, 95.0),
            (45.0, -60.0, -120.0),
            (0.0, 90.0, 0.0),
        ] {
            let r = rz(z) * rx(x) * ry(y);
            let [a, b, c] = zxy_degrees(&r);
            let back = rz(a) * rx(b) * ry(c);
            assert!(back.abs_diff_eq(r, 1e-9), "{z} {x} {y} -> {a} {b} {c}");
        }
    }

    #[test]
    fn the_other_euler_triple_is_the_same_rotation_and_is_taken_when_nearer() {
        let rz = |d: f64| DMat3::from_rotation_z(d.to_radians());
        let rx = |d: f64| DMat3::from_rotation_x(d.to_radians());
        let ry = |d: f64| DMat3::from_rotation_y(d.to_radians());
        // Tilted past 90°: the principal triple is (180, 80, 180), the previous frame's
        // curve was at (0, 99, 0).
        let r = rz(0.5) * rx(100.0) * ry(-0.5);
        let [z, x, y] = continuous_zxy(&r, [0.0, 99.0, 0.0]);
        assert!((z - 0.5).abs() < 1e-9 && (x - 100.0).abs() < 1e-9 && (y + 0.5).abs() < 1e-9);
        let back = rz(z) * rx(x) * ry(y);
        assert!(back.abs_diff_eq(r, 1e-9));
    }

    #[test]
    fn unwrapping_keeps_curves_continuous() {
        assert_eq!(unwrap_degrees(-179.0, 179.0), 181.0);
        assert_eq!(unwrap_degrees(179.0, -179.0), -181.0);
        assert_eq!(unwrap_degrees(10.0, 20.0), 10.0);
        assert_eq!(unwrap_degrees(5.0, 725.0), 725.0);
    }
}
