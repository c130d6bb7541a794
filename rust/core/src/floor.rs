//! The floor a person stands on, and a motion moved onto another person's floor.
//!
//! The SBU reader levels its takes to a floor at `z = 0` (docs/formats.md, "Levelling"; the
//! other readers keep the source's heights), but nothing makes a network's prediction stand
//! on the leader's floor: the shipped model puts its follower's feet about 11 cm
//! under the leader's floor on SBU, and a leader standing on a raised floor keeps the
//! follower at the model's absolute height. [`on_floor_of`] shifts a motion vertically, one
//! shift for the whole motion, so that its floor is another's.
//!
//! The floor ([`floor_height`]) is the median over the frames of the height of the person's
//! lowest joint — of all joints, so it needs no layout and no foot labels (on SBU's 261
//! takes the lowest joint is a foot on every frame, so this is the same as the SBU reader's
//! foot rule). The median shrugs off the frames where both feet leave the ground (a jump, a
//! kick with the standing foot misread by the sensor) or a joint is misplaced.

use ndarray::{Array3, ArrayView3, Axis};

use crate::error::{Error, Result};

/// `[T, J, 3]` with `T, J ≥ 1`, and coordinates as every motion's (finite, within
/// ±`MAX_COORDINATE_M`; a bad one named by frame and joint): any joint count, since the
/// floor needs no layout.
fn check(motion: &ArrayView3<f32>, name: &str) -> Result<()> {
    let shape = motion.shape();
    if shape[0] == 0 || shape[1] == 0 || shape[2] != 3 {
        return Err(Error::Shape(format!(
            "{name} must be [T, J, 3] with T, J ≥ 1, got {shape:?}"
        )));
    }
    crate::interaction::check_motion(motion.view(), shape[1], name)
}

/// The floor under a motion `[T, J, 3]` (metres, Z up): the median over the frames of the
/// lowest joint's height (the mean of the two middle frames for an even count).
pub fn floor_height(motion: ArrayView3<f32>) -> Result<f32> {
    floor_of(motion, "the motion")
}

fn floor_of(motion: ArrayView3<f32>, name: &str) -> Result<f32> {
    check(&motion, name)?;
    let mut lowest: Vec<f32> = motion
        .axis_iter(Axis(0))
        .map(|frame| {
            frame
                .index_axis(Axis(1), 2)
                .iter()
                .copied()
                .fold(f32::INFINITY, f32::min)
        })
        .collect();
    lowest.sort_by(f32::total_cmp);
    let mid = lowest.len() / 2;
    Ok(if lowest.len() % 2 == 1 {
        lowest[mid]
    } else {
        0.5 * (lowest[mid - 1] + lowest[mid])
    })
}

/// `motion` shifted vertically (every joint of every frame by the same amount) so that its
/// [`floor_height`] is `reference`'s: a predicted follower put on its leader's floor. The
/// two may differ in frame count and layout; only heights are compared.
pub fn on_floor_of(motion: ArrayView3<f32>, reference: ArrayView3<f32>) -> Result<Array3<f32>> {
    let shift = floor_of(reference, "the reference")? - floor_of(motion, "the motion")?;
    let mut out = motion.to_owned();
    out.index_axis_mut(Axis(2), 2).mapv_inplace(|z| z + shift);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::datasets::synthetic;

    #[test]
    fn the_floor_is_the_median_of_the_lowest_joint() {
        let pair = synthetic::handshake().unwrap();
        let mut motion = pair.leader.clone();
        let before = floor_height(motion.view()).unwrap();
        // A few frames in the air (a jump) or with a joint far below do not move it much.
        for t in 0..5 {
            motion[[t, 3, 2]] = -2.0;
        }
        let after = floor_height(motion.view()).unwrap();
        assert!((after - before).abs() < 0.02, "{before} → {after}");
        // Odd and even frame counts.
        let m = Array3::from_shape_fn(
            (3, 2, 3),
            |(t, j, k)| {
                if k == 2 {
                    (t * 2 + j) as f32
                } else {
                    0.0
                }
            },
        );
        assert_eq!(floor_height(m.view()).unwrap(), 2.0);
        assert_eq!(
            floor_height(m.slice(ndarray::s![..2, .., ..])).unwrap(),
            1.0
        );
    }

    #[test]
    fn on_floor_of_moves_only_the_height() {
        let pair = synthetic::handshake().unwrap();
        let mut raised = pair.leader.clone();
        raised.index_axis_mut(Axis(2), 2).mapv_inplace(|z| z + 1.0);
        let moved = on_floor_of(pair.follower.view(), raised.view()).unwrap();
        let floor = floor_height(moved.view()).unwrap();
        assert!((floor - floor_height(raised.view()).unwrap()).abs() < 1e-5);
        let shift = moved[[0, 0, 2]] - pair.follower[[0, 0, 2]];
        for ((idx, a), b) in moved.indexed_iter().zip(pair.follower.iter()) {
            let expected = if idx.2 == 2 { b + shift } else { *b };
            assert!((a - expected).abs() < 1e-5, "{idx:?}");
        }
        assert!(on_floor_of(Array3::zeros((0, 15, 3)).view(), raised.view()).is_err());
        let mut nan = raised.clone();
        nan[[1, 1, 2]] = f32::NAN;
        assert!(on_floor_of(pair.follower.view(), nan.view()).is_err());
    }
}
