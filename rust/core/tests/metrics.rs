//! Hand-computed tests of `topoformer_core::metrics`.

use ndarray::{arr1, Array1, Array2, Array3, Axis};
use topoformer_core::metrics::*;
use topoformer_core::skeleton::{Layout, LayoutId};
use topoformer_core::Error;

/// A chiral (non-planar, no mirror symmetry) set of 5 points.
fn chiral() -> Array2<f32> {
    ndarray::arr2(&[
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 2.0, 0.0],
        [0.0, 0.0, 3.0],
        [0.5, 0.7, 0.2],
    ])
}

fn rotate(pose: &Array2<f32>, axis: [f64; 3], angle: f64, t: [f64; 3]) -> Array2<f32> {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let k = [axis[0] / n, axis[1] / n, axis[2] / n];
    let (s, c) = angle.sin_cos();
    let mut out = pose.clone();
    for mut p in out.outer_iter_mut() {
        let v = [p[0] as f64, p[1] as f64, p[2] as f64];
        let kxv = [
            k[1] * v[2] - k[2] * v[1],
            k[2] * v[0] - k[0] * v[2],
            k[0] * v[1] - k[1] * v[0],
        ];
        let kv = k[0] * v[0] + k[1] * v[1] + k[2] * v[2];
        for i in 0..3 {
            p[i] = (v[i] * c + kxv[i] * s + k[i] * kv * (1.0 - c) + t[i]) as f32;
        }
    }
    out
}

fn one_frame(p: &Array2<f32>) -> Array3<f32> {
    p.clone().insert_axis(Axis(0))
}

fn stack(frames: &[Array2<f32>]) -> Array3<f32> {
    let views: Vec<_> = frames.iter().map(|f| f.view()).collect();
    ndarray::stack(Axis(0), &views).unwrap()
}

#[test]
fn known_offset_gives_known_mpjpe_and_zero_ame() {
    let gt = one_frame(&chiral());
    let pred = gt.clone() + &arr1(&[0.03f32, 0.04, 0.0]);
    let jme = mpjpe_per_frame(pred.view(), gt.view()).unwrap();
    assert!((jme[0] - 0.05).abs() < 1e-6, "{}", jme[0]);
    let ame = ame_per_frame(pred.view(), gt.view()).unwrap();
    assert!(ame[0] < 1e-6, "{}", ame[0]);
    // One joint off by 1 m, four exact: MPJPE = 1/5.
    let mut one = gt.clone();
    one[[0, 3, 1]] += 1.0;
    let j = mpjpe_per_frame(one.view(), gt.view()).unwrap();
    assert!((j[0] - 0.2).abs() < 1e-6);
}

#[test]
fn rotated_and_translated_copy_has_zero_ame_but_large_jme() {
    let g = chiral();
    // Including the 180° case, where the quaternion's scalar part is 0.
    let cases = [
        ([0.0, 0.0, 1.0], std::f64::consts::FRAC_PI_2),
        ([1.0, -2.0, 0.5], 2.0),
        ([0.3, 0.4, -1.0], std::f64::consts::PI),
        ([1.0, 0.0, 0.0], 1e-4),
    ];
    for (axis, angle) in cases {
        let p = rotate(&g, axis, angle, [1.0, -2.0, 0.5]);
        let pred = one_frame(&p);
        let gt = one_frame(&g);
        let ame = ame_per_frame(pred.view(), gt.view()).unwrap();
        assert!(ame[0] < 1e-5, "axis {axis:?} angle {angle}: AME {}", ame[0]);
        // JME by hand: the mean joint displacement.
        let expect: f32 = p
            .outer_iter()
            .zip(g.outer_iter())
            .map(|(a, b)| (&a - &b).mapv(|v| v * v).sum().sqrt())
            .sum::<f32>()
            / 5.0;
        let jme = mpjpe_per_frame(pred.view(), gt.view()).unwrap();
        assert!((jme[0] - expect).abs() < 1e-5);
        assert!(jme[0] > 0.5);
        // The transform maps the prediction onto the ground truth.
        let tr = best_rigid_transform(p.view(), g.view()).unwrap();
        for (a, b) in p.outer_iter().zip(g.outer_iter()) {
            let m = tr.apply_point([a[0] as f64, a[1] as f64, a[2] as f64]);
            for c in 0..3 {
                assert!((m[c] - b[c] as f64).abs() < 1e-5);
            }
        }
    }
}

#[test]
fn reflection_does_not_reduce_ame() {
    let g = chiral();
    let mut mirrored = g.clone();
    mirrored.column_mut(0).mapv_inplace(|x| -x);
    let gt = one_frame(&g);
    let pred = one_frame(&mirrored);
    // An aligner that allowed reflections would map the mirror image back exactly (AME 0).
    let ame = ame_per_frame(pred.view(), gt.view()).unwrap();
    assert!(ame[0] > 0.05, "reflection must not be used: AME {}", ame[0]);
    let tr = best_rigid_transform(mirrored.view(), g.view()).unwrap();
    let r = tr.rotation;
    let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    assert!((det - 1.0).abs() < 1e-9, "det {det}");
}

fn sse(tr: &topoformer_core::features::RigidTransform, p: &Array2<f32>, g: &Array2<f32>) -> f64 {
    p.outer_iter()
        .zip(g.outer_iter())
        .map(|(a, b)| {
            let m = tr.apply_point([a[0] as f64, a[1] as f64, a[2] as f64]);
            (0..3).map(|c| (m[c] - b[c] as f64).powi(2)).sum::<f64>()
        })
        .sum()
}

#[test]
fn alignment_is_least_squares_optimal() {
    // Noisy copy: compare against many perturbations of the found rotation and translation.
    let g = chiral();
    let mut p = rotate(&g, [0.2, 1.0, 0.3], 1.1, [0.5, 0.1, -0.3]);
    let noise = [0.05f32, -0.03, 0.02, 0.04, -0.06];
    for (j, n) in noise.iter().enumerate() {
        p[[j, 0]] += n;
        p[[j, 2]] -= 0.5 * n;
    }
    let tr = best_rigid_transform(p.view(), g.view()).unwrap();
    let best = sse(&tr, &p, &g);
    assert!(best > 1e-4, "noise must leave a residual");
    let mut state = 12345u64;
    let mut rnd = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    for _ in 0..500 {
        let aligned = ndarray::Array2::from_shape_fn((5, 3), |(j, c)| {
            tr.apply_point([p[[j, 0]] as f64, p[[j, 1]] as f64, p[[j, 2]] as f64])[c] as f32
        });
        let delta = rotate(
            &aligned,
            [rnd(), rnd(), rnd()],
            0.05 * rnd(),
            [0.02 * rnd(), 0.02 * rnd(), 0.02 * rnd()],
        );
        let e: f64 = delta
            .outer_iter()
            .zip(g.outer_iter())
            .map(|(a, b)| {
                (0..3)
                    .map(|c| (a[c] as f64 - b[c] as f64).powi(2))
                    .sum::<f64>()
            })
            .sum();
        assert!(
            e >= best - 1e-6,
            "perturbation {e} beats the optimum {best}"
        );
    }
}

#[test]
fn metric_inputs_are_checked() {
    let a = one_frame(&chiral());
    let b = stack(&[chiral(), chiral()]);
    assert!(matches!(
        mpjpe_per_frame(a.view(), b.view()),
        Err(Error::Shape(_))
    ));
    let mut nan = a.clone();
    nan[[0, 1, 1]] = f32::NAN;
    assert!(matches!(
        ame_per_frame(nan.view(), a.view()),
        Err(Error::NonFinite(_))
    ));
}

// ---------------------------------------------------------------- horizons

fn seq(frames: usize, fps: f32) -> SequenceErrors {
    // Per-frame error = frame index (AME) and twice that (JME).
    SequenceErrors {
        fps,
        ame: Array1::from_shape_fn(frames, |t| t as f32),
        jme: Array1::from_shape_fn(frames, |t| 2.0 * t as f32),
    }
}

#[test]
fn horizons_average_only_the_sequences_that_reach_them() {
    assert_eq!(horizon_frames(0.2, 25.0).unwrap(), 5);
    assert_eq!(horizon_frames(0.6, 25.0).unwrap(), 15);
    assert_eq!(horizon_frames(4.0, 25.0).unwrap(), 100);
    assert_eq!(horizon_frames(0.2, 15.0).unwrap(), 3);
    assert!(horizon_frames(0.01, 25.0).is_err());

    let seqs = [seq(10, 25.0), seq(30, 25.0), seq(100, 25.0)];
    let r = error_report(&seqs, &HORIZONS_S).unwrap();
    assert_eq!(r.sequences, 3);
    assert_eq!(r.frames, 140);
    // Whole-sequence means 4.5, 14.5, 49.5 → 68.5 / 3.
    assert!((r.ame_mean.unwrap() - 68.5 / 3.0).abs() < 1e-4);
    assert!((r.jme_mean.unwrap() - 137.0 / 3.0).abs() < 1e-4);
    let row = |h: f32| r.horizons.iter().find(|x| x.horizon_s == h).unwrap();
    // 0.2 s = 5 frames: all three; the frame at the horizon is index 4; mean of 0..4 = 2.
    let h = row(0.2);
    assert_eq!(h.sequences, 3);
    assert_eq!(h.ame_at, Some(4.0));
    assert_eq!(h.jme_at, Some(8.0));
    assert_eq!(h.ame_upto, Some(2.0));
    assert_eq!(h.jme_upto, Some(4.0));
    // 0.6 s = 15 frames: the 10-frame sequence drops out.
    let h = row(0.6);
    assert_eq!(h.sequences, 2);
    assert_eq!(h.ame_at, Some(14.0));
    assert_eq!(h.ame_upto, Some(7.0));
    // 1.4 s = 35 frames and 4.0 s = 100 frames: only the longest.
    assert_eq!(row(1.4).sequences, 1);
    assert_eq!(row(4.0).sequences, 1);
    assert_eq!(row(4.0).ame_at, Some(99.0));
    assert_eq!(row(4.0).ame_upto, Some(49.5));
    assert_eq!(r.horizons.len(), 10);
    // A horizon nobody reaches.
    let r = error_report(&seqs, &[10.0]).unwrap();
    assert_eq!(r.horizons[0].sequences, 0);
    assert_eq!(r.horizons[0].ame_at, None);
    // Empty set.
    let r = error_report(&[], &HORIZONS_S).unwrap();
    assert_eq!(r.ame_mean, None);
}

/// Sequence errors with the given per-frame AME (JME ten times it), at 5 fps.
fn errors(ame: &[f32]) -> SequenceErrors {
    SequenceErrors {
        fps: 5.0,
        ame: Array1::from(ame.to_vec()),
        jme: Array1::from(ame.iter().map(|v| 10.0 * v).collect::<Vec<_>>()),
    }
}

/// The class mean averages each class's own mean, so a class with many sequences weighs
/// as much as one with few; per horizon, only the classes with a sequence reaching it.
#[test]
fn the_class_mean_weighs_every_class_the_same() {
    // At 5 fps, 0.2 s is frame 1 (index 0) and 0.6 s frames 1–3 (index 2).
    let seqs = [
        errors(&[1.0, 1.0, 1.0]), // a: whole 1, at 0.6 s 1
        errors(&[2.0, 4.0, 3.0]), // a: whole 3, at 0.6 s 3, up to 0.6 s 3
        errors(&[5.0, 5.0, 8.0]), // a: whole 6, at 0.6 s 8, up to 0.6 s 6
        errors(&[10.0]),          // b: whole 10, ends before 0.6 s
    ];
    let classes = ["a", "a", "a", "b"];
    let horizons = [0.2, 0.6];
    let per_class = error_reports_by_class(&seqs, &classes, &horizons).unwrap();
    assert_eq!(per_class.keys().collect::<Vec<_>>(), ["a", "b"]);
    let a = &per_class["a"];
    assert_eq!((a.sequences, a.frames), (3, 9));
    // (1 + 3 + 6) / 3
    assert!((a.ame_mean.unwrap() - 10.0 / 3.0).abs() < 1e-6);
    assert_eq!(a.horizons[1].ame_at, Some(4.0)); // (1 + 3 + 8) / 3
    assert_eq!(per_class["b"].horizons[1].sequences, 0);
    // Over sequences: (1 + 3 + 6 + 10) / 4 = 5; over classes: (10/3 + 10) / 2 = 20/3.
    let all = error_report(&seqs, &horizons).unwrap();
    assert!((all.ame_mean.unwrap() - 5.0).abs() < 1e-6);
    let mean = class_mean(&per_class).unwrap();
    assert_eq!(mean.classes, 2);
    assert!((mean.ame_mean.unwrap() - 20.0 / 3.0).abs() < 1e-5);
    assert!((mean.jme_mean.unwrap() - 200.0 / 3.0).abs() < 1e-4);
    // 0.2 s: a's (1 + 2 + 5) / 3 = 8/3 and b's 10: (8/3 + 10) / 2 = 19/3.
    let h = &mean.horizons[0];
    assert_eq!((h.horizon_s, h.classes), (0.2, 2));
    assert!((h.ame_at.unwrap() - 19.0 / 3.0).abs() < 1e-5);
    assert!((h.ame_upto.unwrap() - 19.0 / 3.0).abs() < 1e-5);
    // 0.6 s: only a reaches it: its 4 at the frame, (1 + 3 + 6) / 3 up to it.
    let h = &mean.horizons[1];
    assert_eq!(h.classes, 1);
    assert_eq!(h.ame_at, Some(4.0));
    assert_eq!(h.jme_at, Some(40.0));
    assert!((h.ame_upto.unwrap() - 10.0 / 3.0).abs() < 1e-6);
    // A horizon no class reaches: counted 0, no figure.
    let far = class_mean(&error_reports_by_class(&seqs, &classes, &[9.0]).unwrap()).unwrap();
    assert_eq!((far.horizons[0].classes, far.horizons[0].ame_at), (0, None));

    // One class: the class mean is that class's report.
    let only_a = error_reports_by_class(&seqs[..3], &classes[..3], &horizons).unwrap();
    let m = class_mean(&only_a).unwrap();
    assert_eq!((m.classes, m.ame_mean), (1, only_a["a"].ame_mean));
    // Nothing to average, and mismatched inputs.
    assert_eq!(class_mean(&Default::default()).unwrap().classes, 0);
    assert!(matches!(
        error_reports_by_class(&seqs, &classes[..2], &horizons),
        Err(Error::Shape(_))
    ));
    let mut mixed = per_class.clone();
    mixed.insert("c".into(), error_report(&seqs[..1], &[0.2, 1.0]).unwrap());
    assert!(matches!(class_mean(&mixed), Err(Error::Shape(_))));
}

/// The spread is the sample standard deviation (n − 1) of the sequences' whole-sequence
/// means, undefined for one sequence.
#[test]
fn the_spread_across_sequences_is_the_sample_standard_deviation() {
    // Whole-sequence AME 1, 3, 6, 10: mean 5, squares 16 + 4 + 1 + 25 = 46, / 3.
    let seqs = [
        errors(&[1.0, 1.0, 1.0]),
        errors(&[2.0, 4.0, 3.0]),
        errors(&[5.0, 5.0, 8.0]),
        errors(&[10.0]),
    ];
    let spread = sequence_spread(&seqs);
    assert_eq!(spread.sequences, 4);
    assert!((spread.ame_std.unwrap() - (46.0f32 / 3.0).sqrt()).abs() < 1e-5);
    assert!((spread.jme_std.unwrap() - 10.0 * (46.0f32 / 3.0).sqrt()).abs() < 1e-4);
    assert_eq!(seqs[1].ame_mean(), Some(3.0));
    assert_eq!(seqs[1].jme_mean(), Some(30.0));
    let one = sequence_spread(&seqs[..1]);
    assert_eq!((one.sequences, one.ame_std, one.jme_std), (1, None, None));
}

#[test]
fn horizons_must_be_positive_finite_and_increasing() {
    assert!(check_horizons(&HORIZONS_S).is_ok());
    assert!(check_horizons(&[0.2, 0.6, 1.0, 1.4, 2.0, 2.4, 2.8, 3.0]).is_ok());
    let refused = |h: &[f32]| match check_horizons(h) {
        Err(Error::InvalidInput(m)) => m,
        other => panic!("{h:?}: {other:?}"),
    };
    assert!(refused(&[]).contains("no horizon"));
    assert!(refused(&[0.2, 0.0]).contains("horizon 0 is not a positive"));
    assert!(refused(&[-1.0]).contains("positive, finite"));
    assert!(refused(&[f32::NAN]).contains("positive, finite"));
    assert!(refused(&[f32::INFINITY]).contains("positive, finite"));
    assert!(refused(&[0.6, 0.2]).contains("0.6 s is followed by 0.2 s"));
    assert!(refused(&[0.6, 0.6]).contains("must increase"));
    // Column headings: the default horizons as before, others as given.
    assert_eq!(horizon_label(0.2), "0.2");
    assert_eq!(horizon_label(1.0), "1.0");
    assert_eq!(horizon_label(3.0), "3.0");
    assert_eq!(horizon_label(0.25), "0.25");
}

#[test]
fn sequence_errors_from_motions() {
    let g = stack(&[chiral(), chiral(), chiral()]);
    let p = g.clone() + &arr1(&[0.0f32, 0.0, 0.1]);
    let s = SequenceErrors::new(p.view(), g.view(), 25.0).unwrap();
    assert_eq!(s.frames(), 3);
    assert!(s.jme.iter().all(|&v| (v - 0.1).abs() < 1e-6));
    assert!(s.ame.iter().all(|&v| v < 1e-6));
    assert!(SequenceErrors::new(p.view(), g.view(), 0.0).is_err());
    let bad = SequenceErrors {
        fps: 25.0,
        ame: Array1::zeros(3),
        jme: Array1::zeros(2),
    };
    assert!(error_report(&[bad], &HORIZONS_S).is_err());
}

// ---------------------------------------------------------------- AIF

#[test]
fn aif_from_gli_by_hand() {
    // 4 frames → 3 transitions.
    let mut pred = Array3::<f64>::zeros((4, 6, 6));
    let mut gt = Array3::<f64>::zeros((4, 6, 6));
    // Pair (2,3): prediction jumps by 0.9 at 0→1, the ground truth does not: flagged.
    pred[[1, 2, 3]] = 0.9;
    pred[[2, 2, 3]] = 0.9;
    pred[[3, 2, 3]] = 0.9;
    // Pair (0,0): both jump at 1→2: not flagged.
    pred[[2, 0, 0]] = -0.8;
    pred[[3, 0, 0]] = -0.8;
    gt[[2, 0, 0]] = -0.7;
    gt[[3, 0, 0]] = -0.7;
    // Pair (5,1): prediction jumps exactly 0.5 (not > 0.5): not flagged.
    pred[[3, 5, 1]] = 0.5;
    // Pair (4,4): prediction jumps 0.75 at 2→3, ground truth exactly 0.5 (≤ 0.5): flagged.
    pred[[3, 4, 4]] = 0.75;
    gt[[3, 4, 4]] = 0.5;
    let a = aif_from_gli(pred.view(), gt.view(), DEFAULT_AIF_THRESHOLD).unwrap();
    assert_eq!(a.flags.shape(), &[3, 6, 6]);
    assert_eq!(a.counts.to_vec(), vec![1, 0, 1]);
    assert!(a.flags[[0, 2, 3]] && a.flags[[2, 4, 4]]);
    assert_eq!(a.flags.iter().filter(|&&f| f).count(), 2);
    assert!((a.mean - 2.0 / 3.0).abs() < 1e-7);
    assert_eq!(a.transitions(), 3);
    assert_eq!(a.total(), 2);
    // A higher threshold removes both.
    let b = aif_from_gli(pred.view(), gt.view(), 1.0).unwrap();
    assert_eq!(b.total(), 0);
    // Ground-truth-free: every prediction jump above 0.5 (pairs (2,3), (0,0), (4,4)).
    let f = interpenetration_flags_from_gli(pred.view(), 0.5).unwrap();
    assert_eq!(f.counts.to_vec(), vec![1, 1, 1]);
    assert!(f.flags[[1, 0, 0]]);
    // Pooled over two results: (2 + 3) events / (3 + 3) transitions.
    assert!((pooled_aif(&[a, f]).unwrap() - 5.0 / 6.0).abs() < 1e-7);
    assert_eq!(pooled_aif(&[]), None);
    // Bad inputs.
    assert!(aif_from_gli(pred.view(), gt.view(), -1.0).is_err());
    assert!(aif_from_gli(pred.view(), gt.slice(ndarray::s![..3, .., ..]), 0.5).is_err());
    let single = Array3::<f64>::zeros((1, 6, 6));
    assert!(matches!(
        aif_from_gli(single.view(), single.view(), 0.5),
        Err(Error::Shape(_))
    ));
}

/// A test skeleton whose six chains are single segments, so that the geometry of every
/// chain pair is under control.
static SEGMENTS: Layout = Layout {
    id: LayoutId::Expi,
    name: "six segments",
    joints: &[
        "a0", "b0", "a1", "b1", "a2", "b2", "a3", "b3", "a4", "b4", "a5", "b5",
    ],
    bones: &[],
    root: 0,
    chains: [&[0, 1], &[2, 3], &[4, 5], &[6, 7], &[8, 9], &[10, 11]],
    mirror: &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11],
    native_fps: 25.0,
};

/// Person A: chain k is a 2 m segment along Y at x = 100 k. Person B: chain k is a 2 m
/// segment along X at x = 100 k + 50, y = 0, z = 40 (far from everything), except chain 3,
/// which crosses above (z > 0) or below (z < 0) A's chain 2 at (200, 0, 0).
fn people(b3_heights: &[f32]) -> (Array3<f32>, Array3<f32>) {
    let t_n = b3_heights.len();
    let mut a = Array3::zeros((t_n, 12, 3));
    let mut b = Array3::zeros((t_n, 12, 3));
    for t in 0..t_n {
        for k in 0..6 {
            let x = 100.0 * k as f32;
            a[[t, 2 * k, 0]] = x;
            a[[t, 2 * k, 1]] = -1.0;
            a[[t, 2 * k + 1, 0]] = x;
            a[[t, 2 * k + 1, 1]] = 1.0;
            let (cx, z) = if k == 3 {
                (200.0, b3_heights[t])
            } else {
                (x + 50.0, 40.0)
            };
            b[[t, 2 * k, 0]] = cx - 1.0;
            b[[t, 2 * k, 2]] = z;
            b[[t, 2 * k + 1, 0]] = cx + 1.0;
            b[[t, 2 * k + 1, 2]] = z;
        }
    }
    (a, b)
}

#[test]
fn a_chain_passing_through_another_gives_exactly_one_flag() {
    // Prediction: B's chain 3 passes through A's chain 2 between frames 0 and 1.
    let (a, pred) = people(&[0.01, -0.01, -0.01]);
    // Ground truth: it stays above.
    let (_, gt) = people(&[0.01, 0.02, 0.02]);
    // The crossing pair's GLI changes sign (about ±0.49, |ΔG| ≈ 0.98); the others barely move.
    let g = topoformer_core::gli::cross_gli(&SEGMENTS, a.view(), pred.view()).unwrap();
    assert!(g[[0, 2, 3]] * g[[1, 2, 3]] < 0.0);
    assert!((g[[1, 2, 3]] - g[[0, 2, 3]]).abs() > 0.9, "{g:?}");
    let r = aif(&SEGMENTS, a.view(), pred.view(), a.view(), gt.view(), 0.5).unwrap();
    assert_eq!(r.flags.shape(), &[2, 6, 6]);
    assert_eq!(r.counts.to_vec(), vec![1, 0]);
    assert!(r.flags[[0, 2, 3]]);
    assert_eq!(r.total(), 1);
    assert!((r.mean - 0.5).abs() < 1e-7);
    // When the ground truth passes through as well, nothing is flagged.
    let r = aif(&SEGMENTS, a.view(), pred.view(), a.view(), pred.view(), 0.5).unwrap();
    assert_eq!(r.total(), 0);
    // Ground-truth-free: the pass-through is flagged in the prediction, not in the truth.
    let f = interpenetration_flags(&SEGMENTS, a.view(), pred.view(), 0.5).unwrap();
    assert_eq!(f.counts.to_vec(), vec![1, 0]);
    assert!(f.flags[[0, 2, 3]]);
    let f = interpenetration_flags(&SEGMENTS, a.view(), gt.view(), 0.5).unwrap();
    assert_eq!(f.total(), 0);
    // Flags are per ordered pair: swapping the people transposes the matrix.
    let f = interpenetration_flags(&SEGMENTS, pred.view(), a.view(), 0.5).unwrap();
    assert!(f.flags[[0, 3, 2]] && !f.flags[[0, 2, 3]]);
    // One frame is not enough for AIF.
    let one = a.slice(ndarray::s![..1, .., ..]).to_owned();
    assert!(interpenetration_flags(&SEGMENTS, one.view(), one.view(), 0.5).is_err());
}

#[test]
fn mirroring_an_interaction_is_an_involution_that_keeps_the_errors() {
    let original = topoformer_core::datasets::synthetic::handshake().unwrap();
    let mirrored = original.mirrored();
    mirrored.validate().unwrap();
    assert_eq!(mirrored.mirrored().leader, original.leader);
    assert_eq!(mirrored.mirrored().follower, original.follower);
    // The right hand (Kinect-15 joint 8) of the mirror is the reflected left hand (joint 5).
    let (t, right, left) = (3, 8, 5);
    assert_eq!(
        mirrored.leader[[t, right, 0]],
        -original.leader[[t, left, 0]]
    );
    assert_eq!(
        mirrored.leader[[t, right, 2]],
        original.leader[[t, left, 2]]
    );
    assert_ne!(mirrored.leader, original.leader);
    // Distances are kept, so both error measures of the follower against the leader are.
    let before = mpjpe_per_frame(original.follower.view(), original.leader.view()).unwrap();
    let after = mpjpe_per_frame(mirrored.follower.view(), mirrored.leader.view()).unwrap();
    for (a, b) in before.iter().zip(after.iter()) {
        assert!((a - b).abs() < 1e-5, "MPJPE {a} vs {b}");
    }
    let before = ame_per_frame(original.follower.view(), original.leader.view()).unwrap();
    let after = ame_per_frame(mirrored.follower.view(), mirrored.leader.view()).unwrap();
    for (a, b) in before.iter().zip(after.iter()) {
        assert!((a - b).abs() < 1e-4, "AME {a} vs {b}");
    }
}

#[test]
fn procrustes_mean_recovers_a_shape_seen_from_many_angles() {
    // One pose under very different rotations: the plain average is a blur, the Procrustes
    // mean is the pose itself (AME 0 against every copy).
    let pose = chiral();
    let copies: Vec<Array2<f32>> = (0..8)
        .map(|k| {
            rotate(
                &pose,
                [0.2, 0.3 + k as f64, 1.0],
                0.7 * k as f64,
                [k as f64 * 0.1, 0.0, -0.05],
            )
        })
        .collect();
    let views: Vec<_> = copies.iter().map(|c| c.view()).collect();
    let mean = procrustes_mean(&views, 4).unwrap();
    let plain = copies
        .iter()
        .fold(Array2::<f32>::zeros((5, 3)), |a, c| a + c)
        / 8.0;
    let ame_of =
        |p: &Array2<f32>| ame_per_frame(one_frame(p).view(), one_frame(&pose).view()).unwrap()[0];
    assert!(
        ame_of(&mean) < 1e-4,
        "Procrustes mean AME {}",
        ame_of(&mean)
    );
    assert!(
        ame_of(&plain) > 0.1,
        "the plain mean should be a blur, AME {}",
        ame_of(&plain)
    );
    // Placed where the plain mean stands: the centroids agree.
    let centroid = |p: &Array2<f32>| p.mean_axis(Axis(0)).unwrap();
    assert!((centroid(&mean) - centroid(&plain)).mapv(f32::abs).sum() < 1e-4);
    // Bad input is refused.
    assert!(procrustes_mean(&[], 2).is_err());
    let odd = Array2::<f32>::zeros((4, 3));
    assert!(procrustes_mean(&[pose.view(), odd.view()], 2).is_err());
}

#[test]
fn procrustes_median_ignores_a_few_glitched_frames_that_pull_the_mean() {
    // Nine views of one pose, and two where a tracker flung joint 4 five units away: the
    // median is still the pose, the mean is pulled towards the glitch.
    let pose = chiral();
    let view = |k: usize, p: &Array2<f32>| {
        rotate(
            p,
            [0.1 + k as f64, 0.4, 1.0],
            0.5 * k as f64,
            [0.0, k as f64 * 0.2, 0.1],
        )
    };
    let mut glitched = pose.clone();
    glitched[[4, 0]] += 5.0;
    let frames: Vec<Array2<f32>> = (0..11)
        .map(|k| view(k, if k < 9 { &pose } else { &glitched }))
        .collect();
    let views: Vec<_> = frames.iter().map(|c| c.view()).collect();
    let ame_of =
        |p: &Array2<f32>| ame_per_frame(one_frame(p).view(), one_frame(&pose).view()).unwrap()[0];
    let median = procrustes_median(&views, 10).unwrap();
    let mean = procrustes_mean(&views, 10).unwrap();
    assert!(ame_of(&median) < 0.01, "median AME {}", ame_of(&median));
    assert!(ame_of(&mean) > 0.1, "mean AME {}", ame_of(&mean));
    // Of clean views alone it is the pose, like the mean.
    let clean: Vec<_> = views[..9].to_vec();
    let median = procrustes_median(&clean, 4).unwrap();
    assert!(ame_of(&median) < 1e-4, "median AME {}", ame_of(&median));
    assert!(procrustes_median(&[], 2).is_err());
}
