//! Baselines of `topoformer_model::evaluate` on synthetic sequences.

use ndarray::{s, Array2, Array3};
use topoformer_core::datasets::synthetic::swinging_motion;
use topoformer_core::datasets::Sequence;
use topoformer_core::metrics::{ame_per_frame, HORIZONS_S};
use topoformer_core::skeleton::KINECT15;
use topoformer_core::{Interaction, LayoutId};
use topoformer_model::evaluate::{markdown, score, ClassPose, ClassPoseBaseline, MeanPoseBaseline};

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

/// Every row of the tables says over how many sequences it averages: a row scored on fewer
/// test sequences than the others (the class-pose baselines, without the takes of a class
/// that has no training take) gets a counts row of its own under it, since the header's
/// counts are not its. (It used to show the first row's counts only.)
#[test]
fn a_row_scored_on_other_sequences_shows_its_own_counts() {
    let motion = swinging_motion(&KINECT15, 40, 0.0);
    let pose = motion.slice(s![0, .., ..]).to_owned();
    let all = vec![
        sequence("a1", "a", &pose, 40),
        sequence("b1", "b", &pose, 12),
        sequence("b22", "b", &pose, 20),
    ];
    let truth = |tests: &[Sequence]| -> Vec<Array3<f32>> {
        tests
            .iter()
            .map(|s| s.interaction.follower.clone())
            .collect()
    };
    let whole = score("whole", &KINECT15, &all, &truth(&all), 0.0, &HORIZONS_S).unwrap();
    let part = score(
        "part",
        &KINECT15,
        &all[1..],
        &truth(&all[1..]),
        0.0,
        &HORIZONS_S,
    )
    .unwrap();
    let same = score("same", &KINECT15, &all, &truth(&all), 0.0, &HORIZONS_S).unwrap();
    let md = markdown("t", &[whole, part, same]);
    let lines: Vec<&str> = md.lines().collect();
    let at = |name: &str| lines.iter().position(|l| l.starts_with(name)).unwrap();
    // 15 fps: 0.2 s is 3 frames, 1.0 s 15 frames, 1.4 s 21 frames, 2.8 s 42 frames.
    assert!(
        lines[at("| *sequences* |")].starts_with("| *sequences* | *3* | *3* | *2* | *1* | *1* |"),
        "{md}"
    );
    let own = lines[at("| part |") + 1];
    assert!(
        own.starts_with("| *sequences of the row above* | *2* | *2* | *1* | *0* | *0* |")
            && own.contains("| *2* | | |"),
        "{md}"
    );
    assert!(!lines[at("| same |") + 1].contains("sequences"), "{md}");
    // The second table, read alone, has the same counts: its own header row, and the row
    // under the one scored on other sequences.
    let second = at("AME (mm) averaged over the first h seconds:");
    let below = |name: &str| {
        second
            + lines[second..]
                .iter()
                .position(|l| l.starts_with(name))
                .unwrap()
    };
    assert!(
        lines[below("| *sequences* |")]
            .starts_with("| *sequences* | *3* | *3* | *2* | *1* | *1* |"),
        "{md}"
    );
    assert!(
        lines[below("| part |") + 1]
            .starts_with("| *sequences of the row above* | *2* | *2* | *1* | *0* | *0* |"),
        "{md}"
    );
    let after_same = lines.get(below("| same |") + 1).copied().unwrap_or("");
    assert!(!after_same.contains("sequences"), "{md}");
}

/// Each follower predicted exactly, but moved by a known offset: its JME is the offset at
/// every frame (its AME 0). A score then reports, beside the mean over sequences, each
/// class's report, their mean (per horizon over the classes that reach it), the spread
/// and every sequence's figures, the AIF's counts; and the markdown has the JME table and
/// the table averaged across classes, with its class counts.
#[test]
fn a_score_reports_every_class_and_their_mean() {
    let motion = swinging_motion(&KINECT15, 40, 0.0);
    let pose = motion.slice(s![0, .., ..]).to_owned();
    let tests = vec![
        sequence("a1", "a", &pose, 40),
        sequence("b1", "b", &pose, 12),
        sequence("b22", "b", &pose, 20),
    ];
    let offsets = [0.1f32, 0.2, 0.4];
    let moved: Vec<Array3<f32>> = tests
        .iter()
        .zip(offsets)
        .map(|(s, d)| {
            let mut p = s.interaction.follower.clone();
            p.slice_mut(s![.., .., 0]).mapv_inplace(|x| x + d);
            p
        })
        .collect();
    let r = score("offsets", &KINECT15, &tests, &moved, 0.0, &HORIZONS_S).unwrap();
    let close = |a: Option<f32>, b: f32| (a.unwrap() - b).abs() < 1e-5;
    // Over sequences (0.1 + 0.2 + 0.4) / 3; over classes (0.1 + 0.3) / 2.
    assert!(close(r.report.jme_mean, 0.7 / 3.0), "{:?}", r.report);
    assert_eq!(r.per_class.keys().collect::<Vec<_>>(), ["a", "b"]);
    assert_eq!(r.per_class["b"].sequences, 2);
    assert!(close(r.per_class["b"].jme_mean, 0.3));
    assert_eq!(r.class_mean.classes, 2);
    assert!(close(r.class_mean.jme_mean, 0.2));
    // 15 fps: 1.0 s is 15 frames, which a1 and b22 reach; 1.4 s (21) only a1.
    let at = |h: f32| {
        r.class_mean
            .horizons
            .iter()
            .find(|x| x.horizon_s == h)
            .unwrap()
    };
    assert_eq!(at(1.0).classes, 2);
    assert!(close(at(1.0).jme_at, 0.25));
    assert_eq!(at(1.4).classes, 1);
    assert!(close(at(1.4).jme_at, 0.1));
    assert_eq!((at(2.8).classes, at(2.8).jme_at), (0, None));
    // The sample standard deviation of 0.1, 0.2, 0.4.
    assert_eq!(r.spread.sequences, 3);
    let std = ((0.1f32 - 0.7 / 3.0).powi(2)
        + (0.2f32 - 0.7 / 3.0).powi(2)
        + (0.4f32 - 0.7 / 3.0).powi(2))
        / 2.0;
    assert!(close(r.spread.jme_std, std.sqrt()));
    assert!(r.spread.ame_std.unwrap() < 1e-5);
    let ids: Vec<(&str, &str, usize)> = r
        .per_sequence
        .iter()
        .map(|p| (p.id.as_str(), p.class.as_str(), p.frames))
        .collect();
    assert_eq!(ids, [("a1", "a", 40), ("b1", "b", 12), ("b22", "b", 20)]);
    assert!(close(r.per_sequence[2].jme_mean, 0.4));
    assert_eq!(r.aif_transitions, 39 + 11 + 19);
    let pooled = r.aif_flagged as f64 / r.aif_transitions as f64;
    assert!((r.aif.unwrap() as f64 - pooled).abs() < 1e-6);

    let md = markdown("t", &[r]);
    let lines: Vec<&str> = md.lines().collect();
    let after = |heading: &str, row: &str| {
        let from = lines.iter().position(|l| l.starts_with(heading)).unwrap();
        lines[from..]
            .iter()
            .find(|l| l.starts_with(row))
            .copied()
            .unwrap_or_else(|| panic!("no {row:?} under {heading:?} in {md}"))
    };
    assert_eq!(
        after("JME (mm) at the prediction horizon", "| offsets |"),
        "| offsets | 233.3 | 233.3 | 250.0 | 100.0 | 100.0 | 100.0 | – | – | – | – | 233.3 |"
    );
    let across = "AME (mm) averaged across actions (the paper's tables)";
    assert_eq!(
        after(across, "| *classes* |"),
        "| *classes* | *2* | *2* | *2* | *1* | *1* | *1* | *0* | *0* | *0* | *0* | *2* |"
    );
    assert!(after(across, "| method |").ends_with("| 4.0 s | whole seq. AME |"));
    assert!(
        after(across, "| offsets |").starts_with("| offsets | 0.0 |"),
        "{md}"
    );
}

/// Horizons of another list than the default are the columns, each labelled as given.
#[test]
fn the_tables_have_the_horizons_asked_for() {
    let motion = swinging_motion(&KINECT15, 40, 0.0);
    let pose = motion.slice(s![0, .., ..]).to_owned();
    let tests = vec![sequence("a1", "a", &pose, 40)];
    let truth = vec![tests[0].interaction.follower.clone()];
    let r = score("m", &KINECT15, &tests, &truth, 0.0, &[0.2, 0.25, 3.0]).unwrap();
    let hs: Vec<f32> = r.report.horizons.iter().map(|h| h.horizon_s).collect();
    assert_eq!(hs, [0.2, 0.25, 3.0]);
    let md = markdown("t", &[r]);
    assert!(
        md.contains("| method | 0.2 s | 0.25 s | 3.0 s | whole seq. AME | JME | AIF |"),
        "{md}"
    );
}
