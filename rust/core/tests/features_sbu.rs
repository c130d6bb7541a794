//! Features and metrics on the real SBU Kinect Interaction data (261 sequences), when it is
//! present at `TOPOFORMER_SBU_DIR` or `<repo>/../shared/data/sbu-kinect`; skipped otherwise.

mod common;

use common::sbu_root;
use ndarray::Axis;
use topoformer_core::datasets::{self, Dataset};
use topoformer_core::features::*;
use topoformer_core::metrics::interpenetration_flags;

#[test]
fn features_and_metrics_on_real_sbu_sequences() {
    let Some(root) = sbu_root() else { return };
    let all = datasets::load_all(&root, Dataset::Sbu).unwrap();
    assert_eq!(all.len(), 261);
    let params = SrRpeParams::default();
    let (mut heights, mut flagged, mut transitions) = (Vec::new(), 0u64, 0usize);
    for seq in &all {
        let i = &seq.interaction;
        let layout = i.layout();
        for mode in [
            Normalisation::FirstPersonFacing,
            Normalisation::ExpiPerFrame,
        ] {
            let (n, tr) = normalise_interaction(i, mode)
                .unwrap_or_else(|e| panic!("{} ({mode}): {e}", seq.id));
            // The leader's hips lie on the x axis at frame 0 (y = 0), left at -x.
            let (l, r) = (layout.chains[1][0], *layout.chains[1].last().unwrap());
            let f0 = n.leader.index_axis(Axis(0), 0);
            assert!(
                f0[[l, 1]].abs() < 1e-4 && f0[[r, 1]].abs() < 1e-4,
                "{}",
                seq.id
            );
            assert!(f0[[l, 0]] < 0.0 && f0[[r, 0]] > 0.0, "{}", seq.id);
            // Mapping back recovers the world motion.
            let back = tr.to_world(n.follower.view()).unwrap();
            let err = back
                .iter()
                .zip(i.follower.iter())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(err < 1e-4, "{} ({mode}): round trip error {err}", seq.id);
            // Distances between the people are unchanged.
            let d0 = cross_min_distances(layout, i.leader.view(), i.follower.view()).unwrap();
            let d1 = cross_min_distances(layout, n.leader.view(), n.follower.view()).unwrap();
            let derr = d0
                .iter()
                .zip(d1.iter())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(derr < 1e-4, "{}: distance changed by {derr}", seq.id);
        }
        let b = srrpe_buckets(layout, i.leader.view(), &params).unwrap();
        assert!(b.iter().all(|&v| (0..=90).contains(&v)), "{}", seq.id);
        heights.push(measured_height(layout, i.leader.view()).unwrap());
        if i.frames() >= 2 {
            let f =
                interpenetration_flags(layout, i.leader.view(), i.follower.view(), 0.5).unwrap();
            flagged += f.total();
            transitions += f.transitions();
        }
    }
    heights.sort_by(f32::total_cmp);
    let median = heights[heights.len() / 2];
    eprintln!(
        "SBU: leader head-above-feet height min {:.3} / median {:.3} / max {:.3} m; \
         ground-truth |dGLI| > 0.5 events: {flagged} in {transitions} transitions",
        heights[0],
        median,
        heights[heights.len() - 1]
    );
    // Kinect HEAD is the head centre and the feet are ankle-level: somewhat under stature.
    assert!((1.0..2.0).contains(&median), "median height {median}");
}
