//! Hand-computed tests of `topoformer_core::features`.

use ndarray::{s, Array2, Array3, ArrayView2, Axis};
use topoformer_core::features::*;
use topoformer_core::gli::intra_gli;
use topoformer_core::skeleton::{CHI3D, EXPI, INTRA_PAIR_INDEX, KINECT15};
use topoformer_core::{Error, Interaction, LayoutId};

/// An upright ExPI pose at the origin facing +Y (right = +X), metres.
fn expi_pose() -> Array2<f32> {
    let p: [[f32; 3]; 18] = [
        [0.0, 0.08, 1.65],    // fhead
        [-0.08, 0.0, 1.62],   // lhead
        [0.08, 0.0, 1.62],    // rhead
        [0.0, -0.05, 1.40],   // back
        [-0.2, 0.0, 1.40],    // lshoulder
        [0.2, 0.0, 1.40],     // rshoulder
        [-0.25, 0.0, 1.10],   // lelbow
        [0.25, 0.0, 1.10],    // relbow
        [-0.28, 0.05, 0.85],  // lwrist
        [0.28, 0.05, 0.85],   // rwrist
        [-0.12, 0.0, 0.95],   // lhip
        [0.12, 0.0, 0.95],    // rhip
        [-0.12, 0.02, 0.50],  // lknee
        [0.12, 0.02, 0.50],   // rknee
        [-0.12, -0.03, 0.05], // lheel
        [0.12, -0.03, 0.05],  // rheel
        [-0.12, 0.15, 0.0],   // ltoes
        [0.12, 0.15, 0.0],    // rtoes
    ];
    Array2::from_shape_fn((18, 3), |(j, c)| p[j][c])
}

/// Rotation about Z by `yaw`, then translation.
fn yaw_move(pose: ArrayView2<f32>, yaw: f32, t: [f32; 3]) -> Array2<f32> {
    let (s, c) = yaw.sin_cos();
    let mut out = pose.to_owned();
    for mut p in out.outer_iter_mut() {
        let (x, y) = (p[0], p[1]);
        p[0] = c * x - s * y + t[0];
        p[1] = s * x + c * y + t[1];
        p[2] += t[2];
    }
    out
}

/// A general rotation (Rodrigues, axis normalised) then translation.
fn rotate(pose: ArrayView2<f32>, axis: [f64; 3], angle: f64, t: [f64; 3]) -> Array2<f32> {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let k = [axis[0] / n, axis[1] / n, axis[2] / n];
    let (s, c) = angle.sin_cos();
    let mut out = pose.to_owned();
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

fn stack(frames: &[Array2<f32>]) -> Array3<f32> {
    let views: Vec<_> = frames.iter().map(|f| f.view()).collect();
    ndarray::stack(Axis(0), &views).unwrap()
}

fn max_abs_diff(a: &Array3<f32>, b: &Array3<f32>) -> f32 {
    assert_eq!(a.shape(), b.shape());
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

// ---------------------------------------------------------------- normalisation

#[test]
fn facing_normalisation_undoes_yaw_and_translation() {
    let pose = expi_pose();
    // The follower stands 1 m in front of the leader, facing it.
    let follower_pose = yaw_move(pose.view(), std::f32::consts::PI, [0.0, 1.0, 0.0]);
    let (yaw, shift) = (0.7f32, [3.0f32, -2.0, 0.25]);
    let moved = |p: &Array2<f32>, extra: f32| yaw_move(p.view(), yaw + extra, shift);
    // Frame 1 turns further by 0.3 rad: only frame 0 defines the transform.
    let leader = stack(&[moved(&pose, 0.0), moved(&pose, 0.3)]);
    let follower = stack(&[moved(&follower_pose, 0.0), moved(&follower_pose, 0.0)]);
    let out = normalise_pair(
        &EXPI,
        leader.view(),
        follower.view(),
        Normalisation::FirstPersonFacing,
    )
    .unwrap();
    // Frame 0 of the leader is the canonical pose again, heights kept (raised by 0.25 m).
    let mut expect_leader = pose.clone();
    expect_leader.column_mut(2).mapv_inplace(|z| z + 0.25);
    let mut expect_follower = follower_pose.clone();
    expect_follower.column_mut(2).mapv_inplace(|z| z + 0.25);
    let got0 = out.leader.index_axis(Axis(0), 0).to_owned();
    for (g, e) in got0.iter().zip(expect_leader.iter()) {
        assert!((g - e).abs() < 1e-5, "leader {g} vs {e}");
    }
    // Hips on the x axis (y = 0), left at -x, right at +x.
    let (l, r) = (10, 11);
    assert!(out.leader[[0, l, 1]].abs() < 1e-5 && out.leader[[0, r, 1]].abs() < 1e-5);
    assert!((out.leader[[0, l, 0]] + 0.12).abs() < 1e-5);
    assert!((out.leader[[0, r, 0]] - 0.12).abs() < 1e-5);
    // The follower got the same transform: it is again 1 m in front (+Y), facing back.
    for t in 0..2 {
        let got = out.follower.index_axis(Axis(0), t);
        for (g, e) in got.iter().zip(expect_follower.iter()) {
            assert!((g - e).abs() < 1e-5, "follower frame {t}: {g} vs {e}");
        }
    }
    // Frame 1 of the leader is still turned by 0.3 rad relative to frame 0.
    let expect1 = yaw_move(expect_leader.view(), 0.3, [0.0, 0.0, 0.0]);
    let got1 = out.leader.index_axis(Axis(0), 1);
    for (g, e) in got1.iter().zip(expect1.iter()) {
        assert!((g - e).abs() < 1e-5);
    }
    // Round trip back to world space.
    let back = out.transform.to_world(out.follower.view()).unwrap();
    assert!(max_abs_diff(&back, &follower) < 1e-5);
    assert!(matches!(out.transform, WindowTransform::Global(_)));
}

#[test]
fn leader_mean_facing_uses_the_window_mean_not_one_frame() {
    // The leader turns by −0.3, 0 and +0.3 rad and steps from −0.2 to +0.2 m forward, around a pose yawed by 0.7 rad and shifted: the window's mean pose is the
    // middle one, so that frame comes out canonical — wherever the window starts.
    let pose = expi_pose();
    let (yaw, shift) = (0.7f32, [3.0f32, -2.0, 0.0]);
    let frame = |turn: f32, step: f32| {
        let turned = yaw_move(pose.view(), turn, [0.0, step, 0.0]);
        yaw_move(turned.view(), yaw, shift)
    };
    let leader = stack(&[frame(-0.3, -0.2), frame(0.0, 0.0), frame(0.3, 0.2)]);
    let tr = fit_normalisation(&EXPI, leader.view(), Normalisation::LeaderMeanFacing).unwrap();
    let n = tr.to_normalised(leader.view()).unwrap();
    let middle = n.index_axis(Axis(0), 1);
    for (g, e) in middle.iter().zip(pose.iter()) {
        assert!((g - e).abs() < 1e-4, "{g} vs {e}");
    }
    // The first frame's facing would have put frame 0 there instead.
    let first = fit_normalisation(&EXPI, leader.view(), Normalisation::FirstPersonFacing)
        .unwrap()
        .to_normalised(leader.view())
        .unwrap();
    let off = first
        .index_axis(Axis(0), 1)
        .iter()
        .zip(pose.iter())
        .map(|(g, e)| (g - e).abs())
        .fold(0.0f32, f32::max);
    assert!(off > 0.05, "{off}");
    // A leader whose hips average out to one point has no mean facing: an error.
    let spin = stack(&[frame(0.0, 0.0), frame(std::f32::consts::PI, 0.0)]);
    let err = fit_normalisation(&EXPI, spin.view(), Normalisation::LeaderMeanFacing).unwrap_err();
    assert!(err.to_string().contains("mean pose"), "{err}");
}

#[test]
fn facing_normalisation_uses_the_ground_projection_of_a_tilted_hip_axis() {
    // Left hip raised by 0.1 m: the facing rotation is about Z only, so hips end up with
    // y = 0 and their z values untouched.
    let mut pose = expi_pose();
    pose[[10, 2]] += 0.1;
    let moved = yaw_move(pose.view(), -2.0, [0.5, 0.5, 0.0]);
    let leader = stack(std::slice::from_ref(&moved));
    let tr = fit_normalisation(&EXPI, leader.view(), Normalisation::FirstPersonFacing).unwrap();
    let n = tr.to_normalised(leader.view()).unwrap();
    assert!(n[[0, 10, 1]].abs() < 1e-5 && n[[0, 11, 1]].abs() < 1e-5);
    assert!((n[[0, 10, 2]] - 1.05).abs() < 1e-5);
    assert!((n[[0, 11, 2]] - 0.95).abs() < 1e-5);
    assert!((n[[0, 10, 0]] + 0.12).abs() < 1e-5 && (n[[0, 11, 0]] - 0.12).abs() < 1e-5);
}

#[test]
fn expi_per_frame_puts_hips_on_x_and_back_in_xz_plane() {
    let pose = expi_pose();
    let frames: Vec<Array2<f32>> = (0..5)
        .map(|k| {
            let a = k as f64;
            rotate(
                pose.view(),
                [0.3 + a, -1.0, 0.5 * a - 0.2],
                0.4 + 0.9 * a,
                [a, -2.0 * a, 0.3],
            )
        })
        .collect();
    let leader = stack(&frames);
    let follower = leader.mapv(|v| v + 1.0);
    let out = normalise_pair(
        &EXPI,
        leader.view(),
        follower.view(),
        Normalisation::ExpiPerFrame,
    )
    .unwrap();
    let expect = pose.view();
    for t in 0..5 {
        let f = out.leader.index_axis(Axis(0), t);
        // Right hip at (+0.12, 0, 0), left at (-0.12, 0, 0).
        for (j, x) in [(10, -0.12f32), (11, 0.12)] {
            assert!((f[[j, 0]] - x).abs() < 1e-5, "frame {t} joint {j}");
            assert!(f[[j, 1]].abs() < 1e-5 && f[[j, 2]].abs() < 1e-5);
        }
        // back in the x–z plane, above the hips.
        assert!(f[[3, 1]].abs() < 1e-5 && f[[3, 2]] > 0.0);
        // Distances are preserved.
        let d = |a: usize, b: usize| {
            ((f[[a, 0]] - f[[b, 0]]).powi(2)
                + (f[[a, 1]] - f[[b, 1]]).powi(2)
                + (f[[a, 2]] - f[[b, 2]]).powi(2))
            .sqrt()
        };
        let e = |a: usize, b: usize| {
            ((expect[[a, 0]] - expect[[b, 0]]).powi(2)
                + (expect[[a, 1]] - expect[[b, 1]]).powi(2)
                + (expect[[a, 2]] - expect[[b, 2]]).powi(2))
            .sqrt()
        };
        assert!((d(0, 17) - e(0, 17)).abs() < 1e-5);
    }
    let WindowTransform::PerFrame(v) = &out.transform else {
        panic!("expected per-frame transforms");
    };
    assert_eq!(v.len(), 5);
    let back = out.transform.to_world(out.follower.view()).unwrap();
    assert!(max_abs_diff(&back, &follower) < 1e-5);
    // A per-frame transform cannot map a motion with a different frame count.
    let short = follower.slice(s![..3, .., ..]).to_owned();
    assert!(matches!(
        out.transform.to_world(short.view()),
        Err(Error::Shape(_))
    ));
}

#[test]
fn normalisation_frames_work_for_every_layout() {
    // The generic joints: pelvis chain ends are the hips, chains[2][0] is the spine top.
    for layout in [&EXPI, &CHI3D, &KINECT15] {
        let pelvis = layout.chains[1];
        let l = layout.joints[pelvis[0]].to_ascii_lowercase();
        let r = layout.joints[pelvis[pelvis.len() - 1]].to_ascii_lowercase();
        assert!(l.contains('l') && l.contains("hip"), "{l}");
        assert!(r.starts_with('r') && r.contains("hip"), "{r}");
        assert_eq!(layout.chains[2][0], layout.chains[3][0]);
    }
}

#[test]
fn none_is_identity_and_degenerate_hips_are_errors() {
    let leader = stack(&[expi_pose()]);
    let out = normalise_pair(&EXPI, leader.view(), leader.view(), Normalisation::None).unwrap();
    assert_eq!(out.leader, leader);

    let mut bad = leader.clone();
    let lhip = bad.slice(s![0, 10, ..]).to_owned();
    bad.slice_mut(s![0, 11, ..]).assign(&lhip);
    for mode in [
        Normalisation::FirstPersonFacing,
        Normalisation::LeaderMeanFacing,
        Normalisation::ExpiPerFrame,
    ] {
        let err = fit_normalisation(&EXPI, bad.view(), mode).unwrap_err();
        assert!(matches!(err, Error::InvalidInput(_)), "{mode}: {err}");
        assert!(err.to_string().contains("lhip"), "{err}");
    }
    // Hips stacked vertically: ExPI works, the ground-plane facing direction does not.
    let mut vertical = leader.clone();
    vertical[[0, 11, 0]] = -0.12;
    vertical[[0, 11, 2]] = 1.2;
    assert!(fit_normalisation(&EXPI, vertical.view(), Normalisation::FirstPersonFacing).is_err());
    // Back on the hip axis: ExPI is undefined.
    let mut flat = leader.clone();
    flat.slice_mut(s![0, 3, ..])
        .assign(&ndarray::arr1(&[0.3, 0.0, 0.95]));
    assert!(fit_normalisation(&EXPI, flat.view(), Normalisation::ExpiPerFrame).is_err());
    // Wrong shapes and mismatched frame counts.
    let two = stack(&[expi_pose(), expi_pose()]);
    assert!(matches!(
        normalise_pair(&EXPI, leader.view(), two.view(), Normalisation::None),
        Err(Error::Shape(_))
    ));
    assert!(normalise_pair(&CHI3D, leader.view(), leader.view(), Normalisation::None).is_err());
}

#[test]
fn normalisation_serde_and_parse() {
    assert_eq!(
        serde_json::to_string(&Normalisation::FirstPersonFacing).unwrap(),
        "\"firstpersonfacing\""
    );
    assert_eq!(
        serde_json::to_string(&Normalisation::ExpiPerFrame).unwrap(),
        "\"expiperframe\""
    );
    let n: Normalisation = serde_json::from_str("\"none\"").unwrap();
    assert_eq!(n, Normalisation::None);
    let n: Normalisation = serde_json::from_str("\"expi_per_frame\"").unwrap();
    assert_eq!(n, Normalisation::ExpiPerFrame);
    for m in Normalisation::ALL {
        assert_eq!(Normalisation::parse(m.as_str()).unwrap(), m);
    }
    assert_eq!(
        Normalisation::parse("First-Person-Facing").unwrap(),
        Normalisation::FirstPersonFacing
    );
    assert!(Normalisation::parse("world").is_err());
    // The transform round-trips through JSON (checkpoints / Python store it).
    let leader = stack(&[yaw_move(expi_pose().view(), 1.0, [1.0, 2.0, 0.0])]);
    let tr = fit_normalisation(&EXPI, leader.view(), Normalisation::FirstPersonFacing).unwrap();
    let json = serde_json::to_string(&tr).unwrap();
    let back: WindowTransform = serde_json::from_str(&json).unwrap();
    let (WindowTransform::Global(a), WindowTransform::Global(b)) = (&tr, &back) else {
        panic!("expected global transforms");
    };
    for i in 0..3 {
        assert!((a.translation[i] - b.translation[i]).abs() < 1e-12);
        for j in 0..3 {
            assert!((a.rotation[i][j] - b.rotation[i][j]).abs() < 1e-12);
        }
    }
}

#[test]
fn rigid_transform_inverse() {
    let leader = stack(&[rotate(
        expi_pose().view(),
        [1.0, 2.0, 3.0],
        2.5,
        [4.0, 5.0, 6.0],
    )]);
    let WindowTransform::PerFrame(v) =
        fit_normalisation(&EXPI, leader.view(), Normalisation::ExpiPerFrame).unwrap()
    else {
        panic!()
    };
    let tr = v[0];
    let inv = tr.inverse();
    let p = [0.3, -1.2, 2.2];
    let q = inv.apply_point(tr.apply_point(p));
    let q2 = tr.invert_point(tr.apply_point(p));
    for i in 0..3 {
        assert!((q[i] - p[i]).abs() < 1e-12 && (q2[i] - p[i]).abs() < 1e-12);
    }
    assert_eq!(RigidTransform::IDENTITY.apply_point(p), p);
}

// ---------------------------------------------------------------- srRPE

#[test]
fn piecewise_index_at_known_points() {
    let p = SrRpeParams::default();
    assert_eq!((p.alpha, p.beta, p.gamma), (0.001, 90.0, 16000.0));
    // g(γ) = β exactly; beyond it, clipped at β.
    assert!((piecewise_index(16000.0, &p) - 90.0).abs() < 1e-9);
    assert_eq!(piecewise_index(1e6, &p), 90.0);
    // g(1 mm) = 0.001 + ln(1000)/ln(1.6e7) · 89.999 = 0.001 + 6.907755/16.588099 · 89.999.
    assert!((piecewise_index(1.0, &p) - 37.479_137_6).abs() < 1e-6);
    // g(1000 mm) = 0.001 + 13.815511/16.588099 · 89.999 = 74.957275.
    assert!((piecewise_index(1000.0, &p) - 74.957_275_2).abs() < 1e-6);
    // Linear part and odd symmetry.
    assert_eq!(piecewise_index(0.0005, &p), 0.0005);
    assert_eq!(piecewise_index(0.0, &p), 0.0);
    assert!((piecewise_index(-1.0, &p) + piecewise_index(1.0, &p)).abs() < 1e-12);
}

#[test]
fn buckets_round_and_clip_in_millimetres() {
    let p = SrRpeParams::default();
    assert_eq!(srrpe_bucket(0.0, &p), 0);
    assert_eq!(srrpe_bucket(0.001, &p), 37); // 1 mm → 37.48
    assert_eq!(srrpe_bucket(0.1, &p), 62); // 100 mm → 62.46
    assert_eq!(srrpe_bucket(0.24, &p), 67); // 240 mm → 67.21
    assert_eq!(srrpe_bucket(1.0, &p), 75); // 1000 mm → 74.96
    assert_eq!(srrpe_bucket(16.0, &p), 90);
    assert_eq!(srrpe_bucket(100.0, &p), 90);
    assert_eq!(bucket_count(&p).unwrap(), 91);
    // The bucket is the rounded continuous g(x) at every scale, for other parameters too.
    for q in [
        p,
        SrRpeParams {
            alpha: 1.0,
            beta: 40.0,
            gamma: 5000.0,
        },
    ] {
        for k in 0..400 {
            let d = 1e-5f32 * 1.05f32.powi(k);
            let g = piecewise_index(d as f64 * 1000.0, &q).round() as i64;
            assert_eq!(srrpe_bucket(d, &q), g, "distance {d} m, {q:?}");
        }
    }
    // Invalid parameters.
    for bad in [
        SrRpeParams { alpha: 0.0, ..p },
        SrRpeParams { gamma: 0.0005, ..p },
        SrRpeParams { beta: 90.5, ..p },
        SrRpeParams {
            beta: f64::NAN,
            ..p
        },
    ] {
        assert!(bucket_count(&bad).is_err(), "{bad:?}");
    }
    let parsed: SrRpeParams = serde_json::from_str(r#"{"beta": 40}"#).unwrap();
    assert_eq!(parsed, SrRpeParams { beta: 40.0, ..p });
    assert!(serde_json::from_str::<SrRpeParams>(r#"{"betta": 40}"#).is_err());
}

#[test]
fn min_chain_distances_by_hand() {
    let m = stack(&[expi_pose()]);
    let d = min_chain_distances(&EXPI, m.view()).unwrap();
    assert_eq!(d.shape(), &[1, 15]);
    let col = |a: usize, b: usize| INTRA_PAIR_INDEX.iter().position(|&p| p == (a, b)).unwrap();
    // Both arms start at `back`: distance 0.
    assert_eq!(d[[0, col(2, 3)]], 0.0);
    // Legs: 0.24 m apart in x at every joint.
    assert!((d[[0, col(4, 5)]] - 0.24).abs() < 1e-6);
    // Torso (fhead, back) vs left leg: back to lhip = sqrt(0.12² + 0.05² + 0.45²).
    assert!((d[[0, col(0, 4)]] - 0.468_401_5).abs() < 1e-6);
    let b = srrpe_buckets(&EXPI, m.view(), &SrRpeParams::default()).unwrap();
    assert_eq!(b[[0, col(2, 3)]], 0);
    assert_eq!(b[[0, col(4, 5)]], 67);
    assert!(b.iter().all(|&v| (0..=90).contains(&v)));
}

#[test]
fn cross_min_distances_by_hand() {
    let a = stack(&[expi_pose()]);
    let b = a.clone() + &ndarray::arr1(&[0.0f32, 0.0, 1.0]);
    let d = cross_min_distances(&EXPI, a.view(), b.view()).unwrap();
    assert_eq!(d.shape(), &[1, 6, 6]);
    // Torso (fhead, back) against the torso lifted by 1 m: fhead of a to back of b,
    // sqrt(0.13² + 0.75²).
    assert!((d[[0, 0, 0]] - 0.761_183_3).abs() < 1e-6);
    // Against itself the distance is 0 for every pair that shares no joint too.
    let z = cross_min_distances(&EXPI, a.view(), a.view()).unwrap();
    for i in 0..6 {
        assert_eq!(z[[0, i, i]], 0.0);
    }
    assert!(
        cross_min_distances(&EXPI, a.view(), stack(&[expi_pose(), expi_pose()]).view()).is_err()
    );
}

// ---------------------------------------------------------------- resampling, scaling

fn ramp(frames: usize, joints: usize) -> Array3<f32> {
    Array3::from_shape_fn((frames, joints, 3), |(t, j, c)| {
        t as f32 + 100.0 * j as f32 + 1000.0 * c as f32
    })
}

#[test]
fn resample_decimates_exactly_and_interpolates_linearly() {
    let m = ramp(101, 2).mapv(|v| v.sin()); // non-linear values: decimation must be exact
    let d = resample(m.view(), 50.0, 25.0).unwrap();
    assert_eq!(d.shape(), &[51, 2, 3]);
    for k in 0..51 {
        assert_eq!(d.index_axis(Axis(0), k), m.index_axis(Axis(0), 2 * k));
    }
    assert_eq!(resample(m.view(), 25.0, 25.0).unwrap(), m);
    // 30 → 20 fps on a linear ramp: frames at source positions 0, 1.5, 3, 4.5, 6.
    let r = ramp(7, 1);
    let o = resample(r.view(), 30.0, 20.0).unwrap();
    assert_eq!(o.shape(), &[5, 1, 3]);
    for (k, pos) in [0.0f32, 1.5, 3.0, 4.5, 6.0].iter().enumerate() {
        assert!((o[[k, 0, 0]] - pos).abs() < 1e-5, "frame {k}");
        assert!((o[[k, 0, 2]] - (pos + 2000.0)).abs() < 1e-3);
    }
    // Upsampling 25 → 50: 3 frames become 5.
    let u = resample(ramp(3, 1).view(), 25.0, 50.0).unwrap();
    let xs: Vec<f32> = u.slice(s![.., 0, 0]).to_vec();
    assert_eq!(xs, vec![0.0, 0.5, 1.0, 1.5, 2.0]);
    assert!(resample(r.view(), 0.0, 25.0).is_err());
    assert!(resample(r.view(), 25.0, f32::NAN).is_err());
}

/// Review finding M3: a capture at 30.0003 fps (Blender's `0.033333` s frame time) resampled
/// to 30 lost its last frame (11 of 12, 19 of 20) because the count used an absolute 1e-9.
#[test]
fn rates_that_differ_by_rounding_keep_every_frame() {
    for frames in [12, 20, 1000] {
        let m = ramp(frames, 2);
        let same = resample(m.view(), 30.0003, 30.0).unwrap();
        assert_eq!(
            same, m,
            "{frames} frames at 30.0003 → 30 fps are the motion as it is"
        );
        let back = resample(m.view(), 30.0, 30.0003).unwrap();
        assert_eq!(back.shape()[0], frames);
        // f32 rounding of the other side, and a rounded rate halved: exact decimation.
        assert_eq!(
            resample(m.view(), 29.999_998, 30.0).unwrap().shape()[0],
            frames
        );
        let half = resample(m.view(), 30.0003, 15.0).unwrap();
        assert_eq!(half.shape()[0], (frames - 1) / 2 + 1);
        assert_eq!(half.index_axis(Axis(0), 1), m.index_axis(Axis(0), 2));
        // 23.9998 fps (0.041667 s) to 12: every second frame.
        assert_eq!(
            resample(m.view(), 23.9998, 12.0).unwrap().shape()[0],
            (frames - 1) / 2 + 1
        );
    }
    // Not rounding: 30 → 29 fps still shortens the output by the rate ratio.
    let m = ramp(31, 1);
    assert_eq!(resample(m.view(), 30.0, 29.0).unwrap().shape()[0], 30);
    // A rate a tiny bit off that is not whole: 30.0003 → 25 keeps 21 of 25 frames (0..24 s·25).
    let m = ramp(25, 1);
    assert_eq!(resample(m.view(), 30.0003, 25.0).unwrap().shape()[0], 21);
}

#[test]
fn resample_interaction_sets_fps() {
    let m = ramp(10, 18);
    let i = Interaction::new(LayoutId::Expi, 50.0, "a", "test", m.clone(), m.clone()).unwrap();
    let o = resample_interaction(&i, 25.0).unwrap();
    assert_eq!(o.fps, 25.0);
    assert_eq!(o.frames(), 5);
}

/// The review's abort: 1e9 fps (or a 1e-7 fps file resampled to 15) asked for terabytes and
/// the allocation failure killed the process. Now every absurd resampling is a typed error
/// with the numbers, before anything is allocated.
#[test]
fn resample_refuses_degenerate_and_huge_outputs() {
    let m = ramp(54, 15);
    let expect = |from: f32, to: f32, frames: usize, resulting: f64, reason: &str| {
        let err = resample(m.view(), from, to).unwrap_err();
        match &err {
            Error::Resample {
                frames: f,
                from_fps,
                to_fps,
                resulting: r,
                reason: why,
            } => {
                assert_eq!((*f, *from_fps, *to_fps), (frames, from, to), "{err}");
                assert!((r - resulting).abs() <= 1e-6 * resulting, "{err}");
                assert!(why.contains(reason), "{err}");
            }
            other => panic!("expected Error::Resample, got {other:?}"),
        }
        err.to_string()
    };
    // Down to under 2 frames: 53 / 15 s at 0.1 fps is 0.35 frame intervals.
    let msg = expect(15.0, 0.1, 54, 1.0, "fewer than 2 frames");
    assert!(msg.starts_with("resampling 54 frames from 15 to 0.1 fps would give 1 frame:"));
    // A file at the lowest rate, 0.01 fps, resampled to 15: 53 · 15 / 0.01 + 1 frames.
    let msg = expect(
        0.01,
        15.0,
        54,
        (53.0 * 15.0 / 0.01f32 as f64).floor() + 1.0,
        "100×",
    );
    assert!(msg.contains("79501 frames"), "{msg}");
    // Below it, the source is refused as a rate, before any counting (1e-7 fps asked for
    // 7.95e9 frames).
    let err = resample(m.view(), 1e-7, 15.0).unwrap_err().to_string();
    assert!(err.contains("at least 0.01 and at most 10000 fps"), "{err}");
    // 15 → 5000 fps: 333 times the frames.
    expect(
        15.0,
        5000.0,
        54,
        (53.0f64 * 5000.0 / 15.0 + 1e-9).floor() + 1.0,
        "at most 5400",
    );
    // Within 100×, but over 10 M frame-joints: 100 000 frames × 15 joints, 8 times over.
    let long = Array3::<f32>::zeros((100_000, 15, 3));
    let err = resample(long.view(), 15.0, 120.0).unwrap_err().to_string();
    assert!(err.contains("frame-joints"), "{err}");
    // A target beyond MAX_FPS is refused as a rate, before any counting.
    let err = resample(m.view(), 15.0, 1e9).unwrap_err().to_string();
    assert!(err.contains("at most 10000 fps"), "{err}");
    // Still fine: one frame stays one frame, decimation of a long take, a 2× upsampling
    // (more frame-joints than the limit is allowed when no frames are added: 25 → 25 fps
    // keeps the input as it is), and exactly 2 frames left.
    assert_eq!(
        resample(ramp(1, 15).view(), 15.0, 1.0).unwrap().shape(),
        &[1, 15, 3]
    );
    let huge = Array3::<f32>::zeros((700_000, 15, 3));
    assert_eq!(
        resample(huge.view(), 30.0, 15.0).unwrap().shape()[0],
        350_000
    );
    assert_eq!(resample(m.view(), 15.0, 30.0).unwrap().shape()[0], 107);
    assert_eq!(resample(m.view(), 53.0, 1.0).unwrap().shape()[0], 2);
}

#[test]
fn height_is_head_above_lowest_foot_maximised_over_frames() {
    let pose = expi_pose();
    // Frame 1: crouched (head 0.4 m lower), frame 2: arms raised far above the head.
    let mut crouch = pose.clone();
    crouch[[0, 2]] -= 0.4;
    let mut arms = pose.clone();
    arms[[8, 2]] = 2.3;
    arms[[9, 2]] = 2.3;
    let m = stack(&[crouch, pose.clone(), arms]) + &ndarray::arr1(&[5.0f32, 5.0, 0.3]);
    assert!((measured_height(&EXPI, m.view()).unwrap() - 1.65).abs() < 1e-5);
    let f = height_scale_factor(&EXPI, m.view(), CHI3D_SUBJECT_HEIGHT_M).unwrap();
    assert!((f - 1.70 / 1.65).abs() < 1e-5);
    let i = Interaction::new(LayoutId::Expi, 25.0, "a", "t", m.clone(), m.clone() * 0.5).unwrap();
    let (scaled, factor) = scale_interaction(&i, 1.70).unwrap();
    assert_eq!(factor, f);
    assert!((measured_height(&EXPI, scaled.leader.view()).unwrap() - 1.70).abs() < 1e-5);
    assert!((scaled.follower[[0, 0, 0]] - m[[0, 0, 0]] * 0.5 * f).abs() < 1e-5);
    // Upside down in every frame: an error, not a negative scale.
    let flipped = m.mapv(|v| -v);
    assert!(matches!(
        height_scale_factor(&EXPI, flipped.view(), 1.7),
        Err(Error::InvalidInput(_))
    ));
    assert!(height_scale_factor(&EXPI, m.view(), 0.0).is_err());
}

// ---------------------------------------------------------------- model input

#[test]
fn frame_features_are_pose_then_intra_gli() {
    let frames: Vec<Array2<f32>> = (0..3)
        .map(|k| {
            rotate(
                expi_pose().view(),
                [0.1, 0.2, 1.0],
                0.5 * k as f64,
                [0.0, 0.0, 0.0],
            )
        })
        .collect();
    // Make the arms cross so that some GLIs are non-zero.
    let mut m = stack(&frames);
    m[[1, 8, 0]] = 0.3;
    m[[1, 8, 1]] = 0.3;
    let f = frame_features(&EXPI, m.view()).unwrap();
    assert_eq!(f.shape(), &[3, 69]);
    assert_eq!(frame_feature_dim(&EXPI), 69);
    assert_eq!(frame_feature_dim(&KINECT15), 60);
    assert_eq!(frame_feature_dim(&CHI3D), 72);
    let gli = intra_gli(&EXPI, m.view()).unwrap();
    for t in 0..3 {
        for j in 0..18 {
            for c in 0..3 {
                assert_eq!(f[[t, 3 * j + c]], m[[t, j, c]]);
            }
        }
        for k in 0..15 {
            assert_eq!(f[[t, 54 + k]], gli[[t, k]]);
        }
    }
    assert!(frame_features(&KINECT15, m.view()).is_err());
}
