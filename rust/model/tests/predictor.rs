//! The public inference API and the shipped default checkpoint.

use std::path::PathBuf;

use ndarray::Array3;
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

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn predictor_predicts_long_sequences_in_the_world_frame() {
    let device = CpuBackend::default_backend().unwrap().device().unwrap();
    device.seed(2);
    let config = TopoFormerConfig::tiny(15, 2);
    let model = TopoFormer::new(&config, &device);
    let meta = CheckpointMeta {
        config: config.clone(),
        layout: LayoutId::Kinect15,
        labels: vec!["wave".into(), "push".into()],
        fps: 15.0,
        normalisation: normalisation_description(config.normalisation).into(),
        decoding: Decoding::Autoregressive,
        data: serde_json::json!({}),
        training: serde_json::json!({}),
        eval: serde_json::json!({}),
    };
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
fn shipped_model_stands_the_follower_on_the_leaders_floor() {
    // The demo's leader stands on z = 0, as every reader's people do: the predicted follower
    // must stand there too, upright, not under the floor (the SBU captures' sensor frame
    // once put it 1.3 m lower; docs/formats.md, "Levelling").
    let path = repo_root().join("models/topoformer-sbu.safetensors");
    let p = Predictor::load(&path).unwrap();
    let sample = topoformer_core::datasets::synthetic::handshake().unwrap();
    for mode in [Decoding::Parallel, Decoding::Autoregressive] {
        let f = p
            .predict_with(sample.leader.view(), &sample.action, mode)
            .unwrap();
        for t in 0..f.shape()[0] {
            let foot = f[[t, 11, 2]].min(f[[t, 14, 2]]);
            let head = f[[t, 0, 2]];
            assert!(
                foot.abs() < 0.15,
                "{mode:?}, frame {t}: the lower foot at z = {foot} m"
            );
            assert!(
                (1.3..2.0).contains(&(head - foot)),
                "{mode:?}, frame {t}: head {head} m, foot {foot} m"
            );
        }
    }
}
