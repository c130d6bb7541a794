//! The public inference API and the shipped default checkpoint.

use std::path::PathBuf;

use ndarray::Array3;
use topoformer_core::floor::floor_height;
use topoformer_core::LayoutId;
use topoformer_model::checkpoint::{self, normalisation_description, CheckpointMeta, Precision};
use topoformer_model::config::TopoFormerConfig;
use topoformer_model::{CpuBackend, Decoding, ModelError, Predictor, TopoFormer};

fn leader(frames: usize) -> Array3<f32> {
    let mut m = Array3::zeros((frames, 15, 3));
    for t in 0..frames {
        for j in 0..15 {
            m[[t, j, 0]] = 3.0 + 0.1 * (j % 5) as f32 + 0.01 * t as f32;
            m[[t, j, 1]] = -1.0 + 0.05 * (j / 5) as f32;
            m[[t, j, 2]] = 0.1 * j as f32 + 0.02 * (t as f32 * 0.3).sin();
        }
    }
    m
}

/// The metadata of a tiny two-class Kinect model decoding `decoding` by default.
fn tiny_meta(config: &TopoFormerConfig, decoding: Decoding) -> CheckpointMeta {
    CheckpointMeta {
        config: config.clone(),
        layout: LayoutId::Kinect15,
        labels: vec!["wave".into(), "push".into()],
        fps: 15.0,
        normalisation: normalisation_description(config.normalisation).into(),
        decoding,
        data: serde_json::json!({}),
        training: serde_json::json!({}),
        eval: serde_json::json!({}),
    }
}

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn predictor_predicts_long_sequences_in_the_world_frame() {
    let device = CpuBackend::default_backend().unwrap().device().unwrap();
    device.seed(2);
    let config = TopoFormerConfig::tiny(15, 2);
    let model = TopoFormer::new(&config, &device);
    let meta = tiny_meta(&config, Decoding::Autoregressive);
    let dir = std::env::temp_dir().join(format!("topoformer-predictor-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tiny.safetensors");
    checkpoint::save(&path, &model, &meta, Precision::F16).unwrap();
    let p = Predictor::load(&path).unwrap();
    assert_eq!(p.layout(), LayoutId::Kinect15);
    assert_eq!(p.labels(), ["wave", "push"]);
    assert_eq!(p.fps(), 15.0);
    // Longer than max_frames (64): predicted window by window.
    let l = leader(70);
    for mode in [Decoding::Parallel, Decoding::Autoregressive] {
        let f = p.predict_with(l.view(), "push", mode).unwrap();
        assert_eq!(f.shape(), &[70, 15, 3]);
        assert!(f.iter().all(|v| v.is_finite()));
    }
    // The prediction lives near the leader in world coordinates (normalisation undone):
    // the untrained model outputs small offsets in the leader's body frame.
    let f = p.predict(l.view(), "wave").unwrap();
    let mean_x = f.iter().step_by(3).sum::<f32>() / (70.0 * 15.0);
    assert!((mean_x - 3.0).abs() < 2.0, "mean x {mean_x}");
    match p.predict(l.view(), "dance") {
        Err(ModelError::UnknownAction { action, known }) => {
            assert_eq!(action, "dance");
            assert_eq!(known.len(), 2);
        }
        other => panic!("expected UnknownAction, got {other:?}"),
    }
    let wrong = Array3::<f32>::zeros((5, 18, 3));
    assert!(p.predict(wrong.view(), "wave").is_err());
    let mut nan = leader(5);
    nan[[2, 3, 1]] = f32::NAN;
    assert!(p.predict(nan.view(), "wave").is_err());
}

#[test]
fn default_checkpoint_loads_and_predicts() {
    let path = repo_root().join("models/topoformer-sbu.safetensors");
    let p = Predictor::load(&path)
        .unwrap_or_else(|e| panic!("the shipped checkpoint {} must load: {e}", path.display()));
    assert_eq!(p.layout(), LayoutId::Kinect15);
    assert_eq!(p.labels().len(), 7);
    let sbu = std::env::var_os("TOPOFORMER_SBU_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared/data/sbu-kinect"));
    let (l, action) = if sbu.join("s01s02/05/001/skeleton_pos.txt").exists() {
        let it = topoformer_core::datasets::read(sbu.join("s01s02/05/001/skeleton_pos.txt"), None)
            .unwrap();
        (it.leader, p.labels()[4].clone())
    } else {
        eprintln!(
            "SBU data not found at {}: predicting a synthetic leader",
            sbu.display()
        );
        (leader(30), p.labels()[0].clone())
    };
    for mode in [Decoding::Parallel, Decoding::Autoregressive] {
        let f = p.predict_with(l.view(), &action, mode).unwrap();
        assert_eq!(f.shape(), l.shape());
        assert!(f.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn the_shipped_checkpoints_metadata_is_checked() {
    // The labels, normalisation and config in the metadata change every prediction; the
    // weights' checksum does not cover them. The shipped file carries the metadata checksum
    // too (added in session 23, weights and metadata otherwise byte for byte session 16's),
    // so one changed byte of a label is refused rather than mislabelling the classes.
    let path = repo_root().join("models/topoformer-sbu.safetensors");
    let mut bytes = std::fs::read(&path).unwrap();
    let label = b"05-shaking-hands";
    let at = bytes
        .windows(label.len())
        .position(|w| w == label)
        .expect("the shaking-hands label in the metadata");
    bytes[at] = b'6';
    let edited = std::env::temp_dir().join(format!(
        "topoformer-shipped-edited-{}.safetensors",
        std::process::id()
    ));
    std::fs::write(&edited, &bytes).unwrap();
    let e = Predictor::load(&edited)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    let _ = std::fs::remove_file(&edited);
    assert!(e.contains("metadata checksum mismatch"), "{e}");
}

#[test]
fn shipped_model_stands_the_follower_on_the_leaders_floor() {
    // The demo's leader stands on z = 0, as every reader's people do: the predicted follower
    // must stand there too, upright, not under the floor (the SBU captures' sensor frame
    // once put it 1.3 m lower; docs/formats.md, "Levelling"). The floor step makes its
    // floor the leader's exactly; the network alone must already be near it (its feet
    // within 15 cm of the floor: the step corrects a bias, not a network that is lost).
    // The demo's joints sit 8 cm above z = 0 (ankles), so its floor is at 0.08 m.
    let path = repo_root().join("models/topoformer-sbu.safetensors");
    let p = Predictor::load(&path).unwrap();
    let sample = topoformer_core::datasets::synthetic::handshake().unwrap();
    let leaders_floor = floor_height(sample.leader.view()).unwrap();
    for mode in [Decoding::Parallel, Decoding::Autoregressive] {
        let f = p
            .predict_with(sample.leader.view(), &sample.action, mode)
            .unwrap();
        let floor = floor_height(f.view()).unwrap();
        assert!(
            (floor - leaders_floor).abs() < 1e-3,
            "{mode:?}: the follower's floor at {floor} m, the leader's at {leaders_floor} m"
        );
        // The network alone, as before the step: its lower foot within 15 cm of z = 0.
        let network = p
            .predict_network(sample.leader.view(), &sample.action, mode)
            .unwrap();
        for t in 0..network.shape()[0] {
            let foot = network[[t, 11, 2]].min(network[[t, 14, 2]]);
            assert!(
                foot.abs() < 0.15,
                "{mode:?}, frame {t}: the network's lower foot at z = {foot} m"
            );
        }
        for t in 0..f.shape()[0] {
            let foot = f[[t, 11, 2]].min(f[[t, 14, 2]]);
            let head = f[[t, 0, 2]];
            assert!(
                (foot - leaders_floor).abs() < FOOT_OFF_THE_FLOOR,
                "{mode:?}, frame {t}: the lower foot at z = {foot} m"
            );
            assert!(
                (1.3..2.0).contains(&(head - foot)),
                "{mode:?}, frame {t}: head {head} m, foot {foot} m"
            );
        }
    }
}

/// How far the lower foot of the shipped model's follower strays from its floor on any frame
/// of the demo (the floor is a median over frames: a step or a Kinect-like jitter moves the
/// lower foot of single frames).
const FOOT_OFF_THE_FLOOR: f32 = 0.05;

/// `a` and `b` differ only by one vertical shift (returned), to `tol`.
fn vertical_shift(a: &Array3<f32>, b: &Array3<f32>, tol: f32) -> f32 {
    assert_eq!(a.shape(), b.shape());
    let shift = a[[0, 0, 2]] - b[[0, 0, 2]];
    for ((idx, x), y) in a.indexed_iter().zip(b.iter()) {
        let d = x - y - if idx.2 == 2 { shift } else { 0.0 };
        assert!(d.abs() <= tol, "{idx:?}: {x} against {y} (shift {shift})");
    }
    shift
}

#[test]
fn a_raised_leader_raises_the_followers_floor_with_it() {
    // The floor step: the follower's floor (median over frames of its lowest joint) is the
    // leader's, on any floor — a scene whose floor is not at z = 0 (the network alone keeps
    // an absolute height: the reviewer's follower stayed at z = -0.07 under a leader lifted
    // by 1 m). Keeping the network's height gives its output untouched.
    let path = repo_root().join("models/topoformer-sbu.safetensors");
    let p = Predictor::load(&path).unwrap();
    assert!(p.floor_contact(), "the floor step is on by default");
    let sample = topoformer_core::datasets::synthetic::handshake().unwrap();
    let mut raised = sample.leader.clone();
    raised
        .slice_mut(ndarray::s![.., .., 2])
        .mapv_inplace(|z| z + 1.0);
    let keep = Predictor::load(&path).unwrap().with_floor_contact(false);
    for mode in [Decoding::Parallel, Decoding::Autoregressive] {
        let on_ground = p
            .predict_with(sample.leader.view(), &sample.action, mode)
            .unwrap();
        let lifted = p.predict_with(raised.view(), &sample.action, mode).unwrap();
        let (ground, up) = (
            floor_height(on_ground.view()).unwrap(),
            floor_height(lifted.view()).unwrap(),
        );
        assert!(
            (up - ground - 1.0).abs() < 1e-3,
            "{mode:?}: the leader lifted by 1 m, the follower's floor by {} m",
            up - ground
        );
        let leaders = floor_height(raised.view()).unwrap();
        assert!(
            (up - leaders).abs() < 1e-3,
            "{mode:?}: the follower's floor {up} m, the leader's {leaders} m"
        );
        // Keeping the network's height: the network's output, which the step only shifts.
        for leader in [&sample.leader, &raised] {
            let network = p
                .predict_network(leader.view(), &sample.action, mode)
                .unwrap();
            let kept = keep
                .predict_with(leader.view(), &sample.action, mode)
                .unwrap();
            assert_eq!(kept, network);
            let stepped = p.predict_with(leader.view(), &sample.action, mode).unwrap();
            vertical_shift(&stepped, &network, 1e-5);
        }
        let own_lifted = floor_height(
            keep.predict_with(raised.view(), &sample.action, mode)
                .unwrap()
                .view(),
        )
        .unwrap();
        assert!(
            (own_lifted - leaders).abs() > 0.3,
            "{mode:?}: the network alone followed the lifted leader ({own_lifted} m)"
        );
    }
    // At another frame rate too: the step is taken after resampling back,
    // against the leader as given, so the floors agree exactly (taken at the model's rate,
    // resampling moved the floor by a fraction of a millimetre); and it only shifts what the
    // network predicts at that rate.
    for fps in [24.0, 30.0] {
        let at_rate = topoformer_core::features::resample(raised.view(), 15.0, fps).unwrap();
        let f = p
            .predict_at_rate(at_rate.view(), fps, &sample.action, Decoding::Parallel)
            .unwrap();
        assert_eq!(f.shape()[0], at_rate.shape()[0]);
        let floor = floor_height(f.view()).unwrap();
        let leaders = floor_height(at_rate.view()).unwrap();
        assert!(
            (floor - leaders).abs() < 1e-5,
            "at {fps} fps: the follower's floor {floor} m, the leader's {leaders} m"
        );
        let network = keep
            .predict_at_rate(at_rate.view(), fps, &sample.action, Decoding::Parallel)
            .unwrap();
        vertical_shift(&f, &network, 1e-5);
    }
}

/// A rate that is the model's by the core's rule (`same_frame_rate`: a rounded BVH frame
/// time's 15.0001 fps) is predicted as is; a real difference (15.1 here; NTSC's 29.97
/// against 30 elsewhere) is resampled. The CLI's note and the add-on's report ask the same.
#[test]
fn only_a_rate_other_than_the_models_is_resampled() {
    let p = Predictor::load(repo_root().join("models/topoformer-sbu.safetensors")).unwrap();
    let sample = topoformer_core::datasets::synthetic::handshake().unwrap();
    assert!(!p.resamples(15.0).unwrap() && !p.resamples(15.0001).unwrap());
    assert!(p.resamples(15.1).unwrap() && p.resamples(30.0).unwrap());
    // Not a rate: refused, also where the tolerance rule would call it the model's (inf).
    for bad in [f32::INFINITY, f32::NAN, 0.0, -15.0, 1e6] {
        assert!(p.resamples(bad).is_err(), "{bad}");
        let leader = ndarray::Array3::<f32>::zeros((4, 15, 3));
        assert!(
            p.predict_at_rate(leader.view(), bad, "05-shaking-hands", Decoding::Parallel)
                .is_err(),
            "{bad}"
        );
    }
    let predict = |fps: f32| {
        p.predict_at_rate(
            sample.leader.view(),
            fps,
            &sample.action,
            Decoding::Parallel,
        )
        .unwrap()
    };
    let as_is = p
        .predict_with(sample.leader.view(), &sample.action, Decoding::Parallel)
        .unwrap();
    assert_eq!(predict(15.0001), as_is);
    assert_ne!(predict(15.1), as_is);
}

/// An ensemble checkpoint predicts the mean of its networks' predictions, in both decodings;
/// it loads whole only where predicting, and a checkpoint of ensembles flattens them.
#[test]
fn an_ensemble_predicts_the_mean_of_its_networks() {
    let device = CpuBackend::default_backend().unwrap().device().unwrap();
    let config = TopoFormerConfig::tiny(15, 2);
    let meta = CheckpointMeta {
        data: serde_json::json!({"dataset": "synthetic", "train_ids": ["s0"]}),
        training: serde_json::json!({"seed": 0}),
        ..tiny_meta(&config, Decoding::Parallel)
    };
    let dir = std::env::temp_dir().join(format!("topoformer-ensemble-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let single = |seed: u64| {
        device.seed(seed);
        let path = dir.join(format!("net{seed}.safetensors"));
        checkpoint::save(
            &path,
            &TopoFormer::new(&config, &device),
            &meta,
            Precision::F32,
        )
        .unwrap();
        path
    };
    let (a, b, c) = (single(11), single(12), single(13));
    let (networks, ens_meta) =
        topoformer_model::soup::ensemble(&[a.clone(), b.clone()], &device).unwrap();
    assert_eq!(networks.len(), 2);
    assert_eq!(
        ens_meta.training["ensemble_of"].as_array().map(Vec::len),
        Some(2)
    );
    let ens = dir.join("ens.safetensors");
    let refs: Vec<_> = networks.iter().collect();
    checkpoint::save_ensemble(&ens, &refs, &ens_meta, Precision::F32).unwrap();
    assert_eq!(checkpoint::read_meta_and_networks(&ens).unwrap().1, 2);
    assert_eq!(checkpoint::read_meta_and_networks(&a).unwrap().1, 1);

    let l = leader(20);
    let predict = |path: &PathBuf, mode| {
        Predictor::load(path)
            .unwrap()
            .predict_network(l.view(), "push", mode)
            .unwrap()
    };
    for mode in [Decoding::Parallel, Decoding::Autoregressive] {
        let (pa, pb) = (predict(&a, mode), predict(&b, mode));
        let apart = (&pa - &pb).mapv(f32::abs).fold(0.0f32, |m, v| m.max(*v));
        assert!(apart > 1e-3, "{mode:?}: the two networks agree ({apart})");
        let mean = (&pa + &pb) / 2.0;
        let got = predict(&ens, mode);
        let off = (&got - &mean).mapv(f32::abs).fold(0.0f32, |m, v| m.max(*v));
        assert!(
            off < 1e-4,
            "{mode:?}: {off} m from the mean of its networks"
        );
    }

    // Averaging and --init-from take one network: the ensemble is refused, named.
    let err = checkpoint::load(&ens, &device).unwrap_err().to_string();
    assert!(
        err.contains("ens.safetensors") && err.contains("an ensemble of 2 networks"),
        "{err}"
    );
    let err = topoformer_model::soup::average(&[ens.clone(), c.clone()], &device)
        .unwrap_err()
        .to_string();
    assert!(err.contains("an ensemble of 2 networks"), "{err}");

    // An ensemble of an ensemble and a network holds all three, in f16 too.
    let (three, three_meta) = topoformer_model::soup::ensemble(&[ens, c.clone()], &device).unwrap();
    assert_eq!(three.len(), 3);
    let p16 = dir.join("three16.safetensors");
    let refs: Vec<_> = three.iter().collect();
    checkpoint::save_ensemble(&p16, &refs, &three_meta, Precision::F16).unwrap();
    let loaded = Predictor::load(&p16).unwrap();
    assert_eq!(loaded.networks().len(), 3);
    let mean3 = (predict(&a, Decoding::Parallel)
        + predict(&b, Decoding::Parallel)
        + predict(&c, Decoding::Parallel))
        / 3.0;
    let got = loaded
        .predict_network(l.view(), "push", Decoding::Parallel)
        .unwrap();
    let off = (&got - &mean3)
        .mapv(f32::abs)
        .fold(0.0f32, |m, v| m.max(*v));
    assert!(off < 5e-3, "f16 ensemble of three: {off} m from the mean");

    // A network of another config cannot join.
    let mut other = meta.clone();
    other.config.dropout = 0.3;
    let d = dir.join("other.safetensors");
    checkpoint::save(
        &d,
        &TopoFormer::new(&other.config, &device),
        &other,
        Precision::F32,
    )
    .unwrap();
    let err = topoformer_model::soup::ensemble(&[a, d], &device)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("cannot be put in an ensemble with") && err.contains("model config"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Windows overlap by half and the last one is full: every frame is covered, and no
/// window is shorter than the model's.
#[test]
fn long_sequences_are_cut_into_overlapping_full_windows() {
    use topoformer_model::predictor::window_starts;
    assert_eq!(window_starts(50, 128), [0]);
    assert_eq!(window_starts(128, 128), [0]);
    assert_eq!(window_starts(129, 128), [0, 1]);
    assert_eq!(window_starts(300, 128), [0, 64, 128, 172]);
    for frames in [129, 150, 255, 256, 257, 1000] {
        let starts = window_starts(frames, 128);
        assert_eq!(starts[0], 0);
        assert_eq!(starts.last().map(|s| s + 128), Some(frames));
        assert!(starts.windows(2).all(|w| w[0] < w[1] && w[1] - w[0] <= 64));
    }
}

/// A continuous leader longer than the model's window gets a continuous follower: the
/// largest step between two frames stays near the largest within one window (cut back to
/// back, the shipped model's follower jumped 82 mm at frame 128 of a 200-frame leader, and
/// 318 mm before a one-frame last window).
#[test]
fn the_follower_does_not_jump_between_windows() {
    let p = Predictor::load(repo_root().join("models/topoformer-sbu.safetensors")).unwrap();
    let take = topoformer_core::datasets::synthetic::handshake().unwrap();
    let t = take.leader.shape()[0];
    // Played forwards and backwards: a continuous motion of 2.5 windows, then 129 frames.
    let frames: Vec<usize> = (0..320)
        .map(|k| {
            let phase = k % (2 * (t - 1));
            phase.min(2 * (t - 1) - phase)
        })
        .collect();
    let long = take.leader.select(ndarray::Axis(0), &frames);
    let largest_step = |f: &Array3<f32>| -> (f32, usize) {
        (1..f.shape()[0])
            .map(|k| {
                let step = (0..f.shape()[1])
                    .map(|j| {
                        (0..3)
                            .map(|x| (f[[k, j, x]] - f[[k - 1, j, x]]).powi(2))
                            .sum::<f32>()
                            .sqrt()
                    })
                    .sum::<f32>()
                    / f.shape()[1] as f32;
                (step, k)
            })
            .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a })
    };
    for mode in [Decoding::Parallel, Decoding::Autoregressive] {
        let within = p
            .predict_network(
                long.slice(ndarray::s![..128, .., ..]),
                "05-shaking-hands",
                mode,
            )
            .unwrap();
        let (bound, _) = largest_step(&within);
        for len in [320, 129] {
            let f = p
                .predict_network(
                    long.slice(ndarray::s![..len, .., ..]),
                    "05-shaking-hands",
                    mode,
                )
                .unwrap();
            let (step, at) = largest_step(&f);
            assert!(
                step < 2.0 * bound + 0.005,
                "{mode:?}, {len} frames: {:.1} mm at frame {at} (within one window {:.1} mm)",
                step * 1e3,
                bound * 1e3
            );
        }
    }
}

/// A leader of another layout is refused with its own shape, also where it would be
/// resampled first (the message used to give the resampled frame count), and the layout
/// its joint count is named.
#[test]
fn a_leader_of_another_layout_is_refused_with_its_own_shape() {
    let p = Predictor::load(repo_root().join("models/topoformer-sbu.safetensors")).unwrap();
    let expi = Array3::<f32>::zeros((54, 18, 3));
    for fps in [15.0, 25.0] {
        let err = p
            .predict_at_rate(expi.view(), fps, &p.labels()[0], Decoding::Parallel)
            .unwrap_err()
            .to_string();
        assert!(err.contains("got [54, 18, 3]"), "{fps}: {err}");
        assert!(
            err.contains("expi layout") && err.contains("kinect15"),
            "{err}"
        );
    }
}

#[test]
fn a_prediction_reports_each_window_and_stops_when_told() {
    let device = CpuBackend::default_backend().unwrap().device().unwrap();
    device.seed(5);
    let config = TopoFormerConfig::tiny(15, 2);
    let meta = tiny_meta(&config, Decoding::Parallel);
    let dir = std::env::temp_dir().join(format!("topoformer-progress-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tiny.safetensors");
    checkpoint::save(
        &path,
        &TopoFormer::new(&config, &device),
        &meta,
        Precision::F32,
    )
    .unwrap();
    let p = Predictor::load(&path).unwrap();
    // 160 frames in windows of 64 every 32: starts 0, 32, 64, 96.
    let l = leader(160);
    let windows = topoformer_model::predictor::window_starts(160, config.max_frames).len();
    assert_eq!(windows, 4);
    for (fps, mode) in [(15.0, Decoding::Parallel), (30.0, Decoding::Autoregressive)] {
        let mut told = Vec::new();
        let reported = p
            .predict_at_rate_reporting(l.view(), fps, "push", mode, &mut |done, total| {
                told.push((done, total));
                true
            })
            .unwrap();
        let plain = p.predict_at_rate(l.view(), fps, "push", mode).unwrap();
        assert_eq!(reported, plain, "{mode:?} at {fps} fps");
        // At 30 fps the leader is resampled to the model's 15 first: half the windows.
        let total = if fps == 15.0 { windows } else { 2 };
        let want: Vec<_> = (1..=total).map(|d| (d, total)).collect();
        assert_eq!(told, want, "{mode:?} at {fps} fps");
    }
    // Told to stop after the second window: no prediction, and the error says where.
    let err = p
        .predict_at_rate_reporting(
            l.view(),
            15.0,
            "push",
            Decoding::Parallel,
            &mut |done, _| done < 2,
        )
        .unwrap_err();
    assert!(
        matches!(err, ModelError::Stopped { done: 2, total: 4 }),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
