//! Baselines of `topoformer_model::evaluate` on synthetic sequences.

use ndarray::{s, Array2, Array3};
use topoformer_core::datasets::synthetic::swinging_motion;
use topoformer_core::datasets::Sequence;
use topoformer_core::metrics::ame_per_frame;
use topoformer_core::skeleton::KINECT15;
use topoformer_core::{Interaction, LayoutId};
use topoformer_model::evaluate::{ClassPose, ClassPoseBaseline, MeanPoseBaseline};

/// `pose` turned by `angle` about the vertical axis and moved by `shift` along x.
fn turned(pose: &Array2<f32>, angle: f32, shift: f32) -> Array2<f32> {
    let (sin, cos) = angle.sin_cos();
    let mut out = pose.clone();
    for mut p in out.outer_iter_mut() {
        let (x, y) = (p[0], p[1]);
        p[0] = cos * x - sin * y + shift;
        p[1] = sin * x + cos * y;
    }
    out
}

/// A follower holding one pose of its class while turning and stepping about.
fn sequence(id: &str, action: &str, pose: &Array2<f32>, frames: usize) -> Sequence {
    let leader = swinging_motion(&KINECT15, frames, 0.0);
    let mut follower = Array3::zeros((frames, KINECT15.joint_count(), 3));
    for t in 0..frames {
        follower.slice_mut(s![t, .., ..]).assign(&turned(
            pose,
            0.4 * t as f32 + id.len() as f32,
            1.0 + 0.1 * t as f32,
        ));
    }
    Sequence {
        id: id.into(),
        interaction: Interaction::new(LayoutId::Kinect15, 15.0, action, id, leader, follower)
            .unwrap(),
    }
}

#[test]
fn class_mean_and_median_poses_recover_each_class_pose_where_the_plain_mean_blurs() {
    let motion = swinging_motion(&KINECT15, 40, 0.0);
    let (pose_a, pose_b) = (
        motion.slice(s![0, .., ..]).to_owned(),
        motion.slice(s![25, .., ..]).to_owned(),
    );
    let train = vec![
        sequence("a1", "a", &pose_a, 12),
        sequence("a22", "a", &pose_a, 9),
        sequence("b1", "b", &pose_b, 10),
        sequence("b22", "b", &pose_b, 14),
    ];
    let class_mean = ClassPoseBaseline::fit(&KINECT15, &train).unwrap();
    let class_median = ClassPoseBaseline::fit_kind(&KINECT15, &train, ClassPose::Median).unwrap();
    let mean = MeanPoseBaseline::fit(&KINECT15, &train).unwrap();
    for test in [
        sequence("a333", "a", &pose_a, 8),
        sequence("b333", "b", &pose_b, 8),
    ] {
        let it = &test.interaction;
        for class_pose in [&class_mean, &class_median] {
            let predicted = class_pose
                .predict(&KINECT15, it.leader.view(), &it.action)
                .unwrap();
            let ame = ame_per_frame(predicted.view(), it.follower.view()).unwrap();
            assert!(
                ame.iter().all(|&e| e < 1e-4),
                "{:?} of {}: AME {ame:?}",
                class_pose.kind,
                it.action
            );
        }
        let blurred = mean.predict(&KINECT15, it.leader.view()).unwrap();
        let ame = ame_per_frame(blurred.view(), it.follower.view()).unwrap();
        assert!(
            ame.iter().all(|&e| e > 1e-2),
            "{}: the plain mean fits too well",
            it.action
        );
    }
    // A class the training data never had is an error, not a silent fallback.
    let leader = swinging_motion(&KINECT15, 5, 0.0);
    let err = class_mean
        .predict(&KINECT15, leader.view(), "c")
        .unwrap_err();
    assert!(err.to_string().contains("\"c\""), "{err}");
    let err = class_median
        .predict(&KINECT15, leader.view(), "c")
        .unwrap_err();
    assert!(err.to_string().contains("class median pose"), "{err}");
}
