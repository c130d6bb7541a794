//! A person's body as bone lengths, and motion carried over to another body.
//!
//! The model predicts a follower with the proportions it learnt (about the average body of
//! its training followers). An animator who already has the follower's character, or a
//! researcher who knows the partner's (or robot's) dimensions, wants the reaction on that
//! body: [`with_bone_lengths`] keeps every bone's direction on every frame and gives it the
//! requested length, rebuilding the skeleton from the root outward (the root stays where it
//! is). [`bone_lengths`] measures a body from any motion of it: each bone's median length
//! over the frames, which shrugs off the few frames where a sensor misplaces a joint.
//!
//! Lengths are in `layout.bones` order (`lengths[b]` is the bone `layout.bones[b]`), metres.

use ndarray::{Array3, ArrayView3, Axis};

use crate::error::{Error, Result};
use crate::interaction::{check_motion, MAX_COORDINATE_M};
use crate::skeleton::Layout;

/// Below this length (metres) a bone has no usable direction on that frame.
const DEGENERATE_BONE: f32 = 1e-6;

fn distance(motion: &ArrayView3<f32>, t: usize, a: usize, b: usize) -> f32 {
    (0..3)
        .map(|k| (motion[[t, a, k]] - motion[[t, b, k]]).powi(2))
        .sum::<f32>()
        .sqrt()
}

/// Each bone's median length over the frames of `motion` (`[T, J, 3]`, metres), in
/// `layout.bones` order.
pub fn bone_lengths(layout: &Layout, motion: ArrayView3<f32>) -> Result<Vec<f32>> {
    check_motion(motion, layout.joint_count(), "the motion")?;
    let frames = motion.len_of(Axis(0));
    Ok(layout
        .bones
        .iter()
        .map(|&(parent, child)| {
            let mut lengths: Vec<f32> = (0..frames)
                .map(|t| distance(&motion, t, parent, child))
                .collect();
            lengths.sort_by(f32::total_cmp);
            let mid = frames / 2;
            if frames % 2 == 1 {
                lengths[mid]
            } else {
                0.5 * (lengths[mid - 1] + lengths[mid])
            }
        })
        .collect())
}

/// `motion` with every bone's direction kept and its length set to `lengths[b]` on every
/// frame; the root joint stays in place. A bone of (almost) zero length on some frame has
/// no direction there, so its child keeps that frame's offset from the parent.
pub fn with_bone_lengths(
    layout: &Layout,
    motion: ArrayView3<f32>,
    lengths: &[f32],
) -> Result<Array3<f32>> {
    check_motion(motion, layout.joint_count(), "the motion")?;
    if lengths.len() != layout.bones.len() {
        return Err(Error::Shape(format!(
            "{} bone lengths given, the {} layout has {} bones",
            lengths.len(),
            layout.id,
            layout.bones.len()
        )));
    }
    if let Some((b, len)) = lengths
        .iter()
        .enumerate()
        .find(|(_, len)| len.is_nan() || **len <= 0.0 || **len > MAX_COORDINATE_M)
    {
        let (parent, child) = layout.bones[b];
        return Err(Error::InvalidInput(format!(
            "bone {} → {} has length {len}: lengths must be positive and at most \
             {MAX_COORDINATE_M:e} m",
            layout.joints[parent], layout.joints[child]
        )));
    }
    let mut out = motion.to_owned();
    for t in 0..motion.len_of(Axis(0)) {
        // Parents come before children in `layout.bones`, so `out[t, parent]` is final.
        for (&(parent, child), &length) in layout.bones.iter().zip(lengths) {
            let current = distance(&motion, t, parent, child);
            let scale = if current > DEGENERATE_BONE {
                length / current
            } else {
                1.0
            };
            for k in 0..3 {
                let offset = motion[[t, child, k]] - motion[[t, parent, k]];
                out[[t, child, k]] = out[[t, parent, k]] + scale * offset;
            }
        }
    }
    // Bones of up to MAX_COORDINATE_M each can still carry a joint beyond the coordinate
    // bound every consumer relies on: refuse that here rather than hand it on.
    check_motion(
        out.view(),
        layout.joint_count(),
        "the motion with these bone lengths",
    )?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::datasets::synthetic;
    use crate::skeleton::{EXPI, KINECT15};

    #[test]
    fn bone_lengths_are_the_median_over_frames() {
        let pair = synthetic::handshake().unwrap();
        let mut motion = pair.leader.clone();
        // One glitched frame must not move a median of 54 frames.
        let (parent, child) = KINECT15.bones[4];
        let before = bone_lengths(&KINECT15, motion.view()).unwrap();
        for k in 0..3 {
            let p = motion[[3, parent, k]];
            motion[[3, child, k]] = p + 3.0 * (motion[[3, child, k]] - p);
        }
        let after = bone_lengths(&KINECT15, motion.view()).unwrap();
        assert_eq!(after.len(), KINECT15.bones.len());
        assert!((after[4] - before[4]).abs() < 0.01 * before[4]);
        assert!(after.iter().all(|l| *l > 0.05 && *l < 1.0), "{after:?}");
    }

    #[test]
    fn with_bone_lengths_gives_the_body_and_keeps_directions_and_root() {
        let pair = synthetic::handshake().unwrap();
        let motion = pair.follower.view();
        let target: Vec<f32> = (0..KINECT15.bones.len())
            .map(|b| 0.1 + 0.03 * b as f32)
            .collect();
        let out = with_bone_lengths(&KINECT15, motion, &target).unwrap();
        let (frames, _, _) = motion.dim();
        let view = out.view();
        for t in 0..frames {
            for k in 0..3 {
                assert_eq!(out[[t, KINECT15.root, k]], motion[[t, KINECT15.root, k]]);
            }
            for (b, &(p, c)) in KINECT15.bones.iter().enumerate() {
                let length = distance(&view, t, p, c);
                assert!((length - target[b]).abs() < 1e-5, "frame {t} bone {b}");
                let old = distance(&motion, t, p, c);
                let cos: f32 = (0..3)
                    .map(|k| {
                        (out[[t, c, k]] - out[[t, p, k]]) * (motion[[t, c, k]] - motion[[t, p, k]])
                    })
                    .sum::<f32>()
                    / (length * old);
                assert!(cos > 1.0 - 1e-5, "frame {t} bone {b}: direction changed");
            }
        }
        // Its own body measured back: the lengths it was given.
        let measured = bone_lengths(&KINECT15, out.view()).unwrap();
        for (m, t) in measured.iter().zip(&target) {
            assert!((m - t).abs() < 1e-5);
        }
    }

    #[test]
    fn a_motion_on_its_own_median_body_moves_by_at_most_its_bone_variation() {
        let pair = synthetic::handshake().unwrap();
        let motion = pair.leader.view();
        let own = bone_lengths(&KINECT15, motion).unwrap();
        let out = with_bone_lengths(&KINECT15, motion, &own).unwrap();
        let largest = (&out - &motion).iter().fold(0.0f32, |m, v| m.max(v.abs()));
        // The synthetic bones have fixed lengths up to rounding.
        assert!(largest < 1e-4, "{largest}");
    }

    #[test]
    fn bad_input_is_refused_with_the_bone_or_shape_named() {
        let pair = synthetic::handshake().unwrap();
        let motion = pair.leader.view();
        let mut lengths = bone_lengths(&KINECT15, motion).unwrap();
        let short = with_bone_lengths(&KINECT15, motion, &lengths[1..]).unwrap_err();
        assert!(short.to_string().contains("14 bones"), "{short}");
        lengths[2] = 0.0;
        let zero = with_bone_lengths(&KINECT15, motion, &lengths).unwrap_err();
        assert!(zero.to_string().contains("NECK → LEFT_SHOULDER"), "{zero}");
        // Lengths beyond the coordinate bound would give inf joints (the review's 1e38).
        let mut huge = bone_lengths(&KINECT15, motion).unwrap();
        huge[0] = 1e38;
        let err = with_bone_lengths(&KINECT15, motion, &huge).unwrap_err();
        assert!(err.to_string().contains("at most 1e6 m"), "{err}");
        // Each within the bound, together beyond it: the result is checked too.
        let long = vec![9e5; KINECT15.bones.len()];
        let err = with_bone_lengths(&KINECT15, motion, &long).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("the motion with these bone lengths at frame 0, joint"),
            "{err}"
        );
        let mut far = pair.leader.clone();
        far[[5, 3, 1]] = 1e30;
        let err = bone_lengths(&KINECT15, far.view()).unwrap_err().to_string();
        assert!(err.contains("frame 5, joint 3"), "{err}");
        let wrong_layout = bone_lengths(&EXPI, motion).unwrap_err();
        assert!(
            wrong_layout.to_string().contains("18, 3]"),
            "{wrong_layout}"
        );
        let mut nan = pair.leader.clone();
        nan[[0, 0, 0]] = f32::NAN;
        assert!(matches!(
            bone_lengths(&KINECT15, nan.view()),
            Err(Error::NonFinite(_))
        ));
        let empty = Array3::<f32>::zeros((0, 15, 3));
        assert!(bone_lengths(&KINECT15, empty.view()).is_err());
    }
}
