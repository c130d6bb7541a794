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
//!
//! A person's height, too, is defined here, once: per frame, the head's height above the
//! lowest of some joints ([`head_above_lowest`]). Two measures reduce it over the frames,
//! for two purposes, and must not be confused:
//! - [`upright_height`] — the maximum over frames, down to the feet (the joints of the two
//!   leg chains): how tall the person is, for scaling a take to a subject height
//!   (`features::scale_interaction`) and for the note that a take's coordinates are not
//!   metres (`datasets::scale_note`).
//! - [`median_height`] — the median over frames, down to the lowest joint of the whole
//!   body: whether a reading of a file stands like a person at all (the BVH unit and
//!   up-axis check, `datasets::bvh::standing_height`).

use ndarray::{Array3, ArrayView3, Axis};
use num_traits::Float;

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

/// A person's height in one frame: the head joint's coordinate along the up axis minus the
/// lowest coordinate of the `ground` joints (`up(j)` is joint `j`'s coordinate along that
/// axis, in whatever unit and precision the caller holds). The head, not the highest joint,
/// so that raised hands do not count. Every height in the project is a reduction of this
/// over frames ([`upright_height`], [`median_height`], and the BVH check, which applies it
/// to a file's own axes and units before it is read).
pub fn head_above_lowest<T: Float>(
    head: usize,
    ground: impl IntoIterator<Item = usize>,
    up: impl Fn(usize) -> T,
) -> T {
    let lowest = ground.into_iter().map(&up).fold(T::infinity(), T::min);
    up(head) - lowest
}

/// How tall a person is (metres): [`head_above_lowest`] down to the feet (the joints of the
/// two leg chains), the maximum over frames (`motion` `[T, J, 3]`, Z up).
///
/// Why the maximum: it picks the most upright moment, so bending into a hug, crouching or
/// kicking in part of a take does not shrink the person (and a jump does not raise them:
/// the feet rise too). Why the feet: that is what "head to toe" means for a subject height
/// (CHI3D's 1.70 m). The model's training data is scaled with this value: a change here
/// changes what the network is fed.
pub fn upright_height(layout: &Layout, motion: ArrayView3<f32>) -> Result<f32> {
    check_motion(motion, layout.joint_count(), "motion")?;
    let head = layout.head();
    let mut best = f32::NEG_INFINITY;
    for frame in motion.outer_iter() {
        best = best.max(head_above_lowest(head, layout.leg_joints(), |j| {
            frame[[j, 2]]
        }));
    }
    Ok(best)
}

/// How tall a person typically reads (in the unit of `motion`, `[T, J, 3]`, Z up):
/// [`head_above_lowest`] down to the lowest joint of the whole body, the median over
/// frames (computed in f64). `None` when `motion` is not `[T ≥ 1, J, 3]` of the layout.
///
/// Why not [`upright_height`]: this is a plausibility test of a reading whose unit or up
/// axis may be wrong. Along a wrong axis the feet are not the lowest joints, while the
/// extent of the whole body along it is what tells the axes apart (an upright body is
/// longest along its up axis). And a test must not be swung by a few broken frames (a
/// sensor glitch throwing the head metres up would make a maximum refuse a good file).
pub fn median_height(layout: &Layout, motion: ArrayView3<f32>) -> Option<f64> {
    let shape = motion.shape();
    if shape[0] == 0 || shape[1] != layout.joint_count() || shape[2] != 3 {
        return None;
    }
    let head = layout.head();
    let heights = motion
        .outer_iter()
        .map(|frame| head_above_lowest(head, 0..shape[1], |j| f64::from(frame[[j, 2]])))
        .collect();
    Some(crate::datasets::median(heights))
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

    #[test]
    fn a_frame_height_is_the_head_above_the_lowest_ground_joint() {
        // Binary fractions, so that the differences are exact.
        let z = [1.75f32, 0.875, 0.0625, -0.125];
        assert_eq!(head_above_lowest(0, [1, 2], |j| z[j]), 1.6875);
        assert_eq!(head_above_lowest(0, 0..4, |j| z[j]), 1.875);
        // The head below the ground joints: negative, and any float type.
        assert_eq!(head_above_lowest(3, [0, 1], |j| f64::from(z[j])), -1.0);
    }

    /// The two measures are the one frame height reduced two ways, and their documented
    /// differences show: a glitch frame lifts the maximum but not the median; a hand below
    /// the feet deepens the lowest point of the whole body (the median) but not the feet (the
    /// maximum).
    #[test]
    fn upright_and_median_heights_differ_only_as_documented() {
        let pair = synthetic::handshake().unwrap();
        let motion = pair.leader.clone();
        let head = KINECT15.head();
        let per_frame: Vec<f32> = motion
            .outer_iter()
            .map(|f| head_above_lowest(head, KINECT15.leg_joints(), |j| f[[j, 2]]))
            .collect();
        let upright = upright_height(&KINECT15, motion.view()).unwrap();
        assert_eq!(upright, per_frame.iter().copied().fold(f32::MIN, f32::max));
        assert_eq!(
            upright,
            crate::features::measured_height(&KINECT15, motion.view()).unwrap()
        );
        let median = median_height(&KINECT15, motion.view()).unwrap();
        assert_eq!(
            Some(median),
            crate::datasets::bvh::standing_height(crate::LayoutId::Kinect15, motion.view())
        );
        // A standing person: both about the same, person-sized.
        assert!((1.3..2.0).contains(&upright) && (1.3..2.0).contains(&median));

        let mut glitch = motion.clone();
        glitch[[3, head, 2]] += 3.0;
        assert!(upright_height(&KINECT15, glitch.view()).unwrap() >= per_frame[3] + 2.999);
        let moved = median_height(&KINECT15, glitch.view()).unwrap() - median;
        assert!(moved.abs() < 0.02, "the median moved by {moved}");

        let mut reach = motion.clone();
        let hand = KINECT15.joint_index("LEFT_HAND").unwrap();
        for mut frame in reach.outer_iter_mut() {
            let lowest_foot = KINECT15
                .leg_joints()
                .map(|j| frame[[j, 2]])
                .fold(f32::INFINITY, f32::min);
            frame[[hand, 2]] = lowest_foot - 0.3;
        }
        assert_eq!(upright_height(&KINECT15, reach.view()).unwrap(), upright);
        let deeper = median_height(&KINECT15, reach.view()).unwrap() - median;
        assert!((deeper - 0.3).abs() < 0.02, "{deeper}");
    }

    /// The BVH check's height is defined for every layout now that the head is the torso
    /// chain's first joint (it looked for a joint named `HEAD`, Kinect-15's only), and a
    /// motion of another shape has none (it indexed out of bounds).
    #[test]
    fn the_median_height_is_defined_for_every_layout_and_only_for_its_shape() {
        use crate::datasets::bvh::standing_height;
        use crate::LayoutId;
        let mut m = Array3::<f32>::zeros((3, EXPI.joint_count(), 3));
        m.slice_mut(ndarray::s![.., EXPI.head(), 2]).fill(1.6);
        assert_eq!(median_height(&EXPI, m.view()), Some(1.6f32 as f64));
        assert_eq!(
            standing_height(LayoutId::Expi, m.view()),
            Some(1.6f32 as f64)
        );
        assert_eq!(standing_height(LayoutId::Kinect15, m.view()), None);
        let empty = Array3::<f32>::zeros((0, EXPI.joint_count(), 3));
        assert_eq!(standing_height(LayoutId::Expi, empty.view()), None);
    }
}
