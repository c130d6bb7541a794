//! Motion of one layout expressed in another: each target joint is a fixed weighted mean of
//! source joints. What it is for: the shipped model is for the Kinect-15 layout, and an
//! ExPI or CHI3D capture retargeted to Kinect-15 can be predicted on without training a
//! model of its own (`topoformer convert --layout kinect15`, the Blender importer's
//! *For the checkpoint*, `match_checkpoint=` of its operator).
//!
//! The maps (docs/formats.md, "Retargeting"): Kinect's NECK is the midpoint of the two
//! shoulders and its TORSO the mean of shoulders and hips — exactly, in every SBU frame
//! (measured: the torso sits at 0.500 of the way from the shoulders' midpoint to the hips'
//! midpoint, interquartile range 0.499–0.501; the neck within 0.02 mm of the shoulders'
//! midpoint) — so both are rebuilt that way from any layout's shoulders and hips.
//! Shoulders, elbows, hips and knees map one to one; Kinect's HAND takes the wrist and its
//! FOOT the middle of the foot (ExPI: heel and toes; CHI3D: ankle and heel); HEAD the head's
//! centre (ExPI: between the left and right head markers; CHI3D: between the neck/nose
//! point and the top of the head). Only maps to Kinect-15 exist: the other layouts have
//! joints (toes, head markers, spine points) that Kinect-15 does not measure.

use ndarray::{Array3, ArrayView3, Axis};

use crate::error::{Error, Result};
use crate::interaction::{check_motion, Interaction};
use crate::skeleton::{Layout, LayoutId};

/// For each target joint (in the target layout's order), source joint names and weights.
type JointMap = Vec<Vec<(&'static str, f32)>>;

/// What differs between the layouts mapped to Kinect-15: the two points averaged for the
/// head and for each foot. Shoulders, elbows, wrists, hips and knees share their names
/// (`lshoulder`, …, `rknee`) in ExPI and CHI3D.
struct KinectSources {
    head: [&'static str; 2],
    left_foot: [&'static str; 2],
    right_foot: [&'static str; 2],
}

const FROM_EXPI: KinectSources = KinectSources {
    head: ["lhead", "rhead"],
    left_foot: ["lheel", "ltoes"],
    right_foot: ["rheel", "rtoes"],
};

const FROM_CHI3D: KinectSources = KinectSources {
    head: ["neck", "head"],
    left_foot: ["lankle", "lheel"],
    right_foot: ["rankle", "rheel"],
};

fn to_kinect15(sources: &KinectSources) -> JointMap {
    let one = |name| vec![(name, 1.0)];
    let mean = |[a, b]: [&'static str; 2]| vec![(a, 0.5), (b, 0.5)];
    let torso = ["lshoulder", "rshoulder", "lhip", "rhip"].map(|j| (j, 0.25));
    // In KINECT15's joint order.
    vec![
        mean(sources.head),
        mean(["lshoulder", "rshoulder"]),
        torso.to_vec(),
        one("lshoulder"),
        one("lelbow"),
        one("lwrist"),
        one("rshoulder"),
        one("relbow"),
        one("rwrist"),
        one("lhip"),
        one("lknee"),
        mean(sources.left_foot),
        one("rhip"),
        one("rknee"),
        mean(sources.right_foot),
    ]
}

fn joint_map(from: LayoutId, to: LayoutId) -> Option<JointMap> {
    match (from, to) {
        (LayoutId::Expi, LayoutId::Kinect15) => Some(to_kinect15(&FROM_EXPI)),
        (LayoutId::Chi3d, LayoutId::Kinect15) => Some(to_kinect15(&FROM_CHI3D)),
        _ => None,
    }
}

/// Whether motion of layout `from` can be expressed in layout `to` (always for `from == to`).
pub fn can_retarget(from: LayoutId, to: LayoutId) -> bool {
    from == to || joint_map(from, to).is_some()
}

/// The weights as a `[target joints, source joints]` matrix. The maps are static data
/// whose names the tests check, hence the panic.
fn weights(from: &Layout, map: &JointMap) -> Vec<Vec<f32>> {
    map.iter()
        .map(|sources| {
            let mut row = vec![0.0; from.joint_count()];
            for (name, w) in sources.iter() {
                let j = from.joint_index(name).unwrap_or_else(|| {
                    panic!("retarget map names {name}, not a {} joint", from.id)
                });
                row[j] += *w;
            }
            row
        })
        .collect()
}

/// `motion` (`[T, J_from, 3]`) in layout `to`. Errors when no map exists or the shape does
/// not fit `from`.
pub fn motion(motion: ArrayView3<f32>, from: LayoutId, to: LayoutId) -> Result<Array3<f32>> {
    let (source, target) = (from.layout(), to.layout());
    check_motion(motion, source.joint_count(), "the motion")?;
    if from == to {
        return Ok(motion.to_owned());
    }
    let map = joint_map(from, to).ok_or_else(|| {
        Error::InvalidInput(format!(
            "cannot retarget {from} to {to}: only ExPI and CHI3D to kinect15 are supported \
             ({to} has joints {from} does not measure)"
        ))
    })?;
    let w = weights(source, &map);
    let frames = motion.len_of(Axis(0));
    let mut out = Array3::<f32>::zeros((frames, target.joint_count(), 3));
    for t in 0..frames {
        for (i, row) in w.iter().enumerate() {
            for (j, &wj) in row.iter().enumerate().filter(|(_, w)| **w != 0.0) {
                for k in 0..3 {
                    out[[t, i, k]] += wj * motion[[t, j, k]];
                }
            }
        }
    }
    Ok(out)
}

/// Both people of `interaction` in layout `to`; the source notes the conversion.
pub fn interaction(interaction: &Interaction, to: LayoutId) -> Result<Interaction> {
    if interaction.layout == to {
        return Ok(interaction.clone());
    }
    let from = interaction.layout;
    Interaction::new(
        to,
        interaction.fps,
        interaction.action.clone(),
        format!("{} (retargeted from {from} to {to})", interaction.source),
        motion(interaction.leader.view(), from, to)?,
        motion(interaction.follower.view(), from, to)?,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{CHI3D, EXPI, KINECT15};

    #[test]
    fn every_map_names_real_joints_and_its_weights_sum_to_one() {
        for from in [&EXPI, &CHI3D] {
            let map = joint_map(from.id, LayoutId::Kinect15).unwrap();
            assert_eq!(map.len(), KINECT15.joint_count(), "{}", from.id);
            for row in weights(from, &map) {
                let sum: f32 = row.iter().sum();
                assert!((sum - 1.0).abs() < 1e-6, "{}: {row:?}", from.id);
            }
        }
    }

    #[test]
    fn expi_retargets_joint_by_joint_and_builds_neck_and_torso_as_kinect_does() {
        let frames = 3;
        let motion = Array3::from_shape_fn((frames, EXPI.joint_count(), 3), |(t, j, k)| {
            (t * 100 + j * 3 + k) as f32 * 0.01
        });
        let out = super::motion(motion.view(), LayoutId::Expi, LayoutId::Kinect15).unwrap();
        assert_eq!(out.dim(), (frames, 15, 3));
        let e = |name: &str| EXPI.joint_index(name).unwrap();
        let k = |name: &str| KINECT15.joint_index(name).unwrap();
        for t in 0..frames {
            for kk in 0..3 {
                let at = |name: &str| motion[[t, e(name), kk]];
                assert_eq!(out[[t, k("LEFT_ELBOW"), kk]], at("lelbow"));
                assert_eq!(out[[t, k("RIGHT_HAND"), kk]], at("rwrist"));
                let neck = 0.5 * (at("lshoulder") + at("rshoulder"));
                assert!((out[[t, k("NECK"), kk]] - neck).abs() < 1e-6);
                let hips = 0.5 * (at("lhip") + at("rhip"));
                assert!((out[[t, k("TORSO"), kk]] - 0.5 * (neck + hips)).abs() < 1e-6);
                let foot = 0.5 * (at("rheel") + at("rtoes"));
                assert!((out[[t, k("RIGHT_FOOT"), kk]] - foot).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn unsupported_pairs_and_bad_shapes_are_errors() {
        let kinect = Array3::<f32>::zeros((2, 15, 3));
        let err = motion(kinect.view(), LayoutId::Kinect15, LayoutId::Expi).unwrap_err();
        assert!(
            err.to_string().contains("cannot retarget kinect15 to expi"),
            "{err}"
        );
        let err = motion(kinect.view(), LayoutId::Chi3d, LayoutId::Kinect15).unwrap_err();
        assert!(matches!(err, Error::Shape(_)), "{err}");
        assert!(can_retarget(LayoutId::Chi3d, LayoutId::Kinect15));
        assert!(!can_retarget(LayoutId::Kinect15, LayoutId::Chi3d));
        let same = motion(kinect.view(), LayoutId::Kinect15, LayoutId::Kinect15).unwrap();
        assert_eq!(same, kinect);
    }
}
