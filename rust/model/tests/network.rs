//! Network tests on synthetic data with the tiny configuration (issue 3, section 7).

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use ndarray::{s, Array3};
use topoformer_core::skeleton::KINECT15;
use topoformer_model::batch::collate;
use topoformer_model::checkpoint::{self, normalisation_description, CheckpointMeta, Precision};
use topoformer_model::config::{Ablation, TopoFormerConfig};
use topoformer_model::evaluate::ClassPose;
use topoformer_model::network::{aligned_loss, mpjpe_loss, Decoding, TopoFormer};
use topoformer_model::prep::prepare;
use topoformer_model::train::{train, validate, Item, Outputs, TrainOptions, TrainRun};
use topoformer_model::CpuBackend;

/// Burn's device RNG is process-global: tests that seed it or train run one at a time.
static RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    RNG.lock().unwrap_or_else(|e| e.into_inner())
}

fn device() -> Device {
    CpuBackend::default_backend().unwrap().device().unwrap()
}

/// A leader walking and waving, a follower mirroring it a metre away.
fn synthetic(frames: usize, phase: f32) -> (Array3<f32>, Array3<f32>) {
    let rest: [[f32; 3]; 15] = [
        [0.0, 0.0, 1.70],
        [0.0, 0.0, 1.50],
        [0.0, 0.0, 1.15],
        [-0.20, 0.0, 1.45],
        [-0.25, 0.0, 1.20],
        [-0.27, 0.0, 0.95],
        [0.20, 0.0, 1.45],
        [0.25, 0.0, 1.20],
        [0.27, 0.0, 0.95],
        [-0.12, 0.0, 0.95],
        [-0.12, 0.0, 0.50],
        [-0.12, 0.0, 0.05],
        [0.12, 0.0, 0.95],
        [0.12, 0.0, 0.50],
        [0.12, 0.0, 0.05],
    ];
    let mut leader = Array3::zeros((frames, 15, 3));
    let mut follower = Array3::zeros((frames, 15, 3));
    for t in 0..frames {
        let a = phase + t as f32 * 0.3;
        for j in 0..15 {
            let mut p = rest[j];
            p[1] += 0.02 * t as f32;
            if j == 5 || j == 4 {
                p[1] += 0.3 * a.sin();
                p[2] += 0.2 * a.cos();
            }
            for x in 0..3 {
                leader[[t, j, x]] = p[x];
            }
            // follower: faces the leader 1 m ahead, raises the opposite hand later
            let mut q = rest[j];
            q[0] = -q[0];
            q[1] = 1.0 + 0.02 * t as f32;
            if j == 8 || j == 7 {
                q[1] -= 0.3 * (a - 0.6).sin();
                q[2] += 0.2 * (a - 0.6).cos();
            }
            for x in 0..3 {
                follower[[t, j, x]] = q[x];
            }
        }
    }
    (leader, follower)
}

fn items(n: usize, frames: usize) -> Vec<Item> {
    (0..n)
        .map(|k| {
            let (l, f) = synthetic(frames, k as f32 * 0.7);
            Item {
                id: format!("syn{k}"),
                prepared: prepare(
                    &KINECT15,
                    l.view(),
                    Some(f.view()),
                    &TopoFormerConfig::tiny(15, 2),
                )
                .unwrap(),
                class: k % 2,
            }
        })
        .collect()
}

fn meta(config: &TopoFormerConfig) -> CheckpointMeta {
    CheckpointMeta {
        config: config.clone(),
        layout: topoformer_core::LayoutId::Kinect15,
        labels: vec!["a".into(), "b".into()],
        fps: 15.0,
        normalisation: normalisation_description(config.normalisation).into(),
        decoding: Decoding::Parallel,
        data: serde_json::json!({"dataset": "synthetic"}),
        training: serde_json::json!({}),
        eval: serde_json::json!({}),
    }
}

fn scalar(t: Tensor<1>) -> f32 {
    t.into_data().convert::<f32>().as_slice::<f32>().unwrap()[0]
}

#[test]
fn tiny_config_overfits_one_batch() {
    let _serial = serial();
    let config = TopoFormerConfig::tiny(15, 2);
    let data = items(4, 12);
    let dir = tempdir("overfit");
    let options = TrainOptions {
        epochs: 150,
        batch_size: 4,
        learning_rate: 3e-3,
        window: 12,
        seed: 1,
        parallel_prob: 0.0,
        precision: Precision::F32,
        warmup_steps: 0,
        loss: topoformer_model::train::Loss::Distance { mpjpe_weight: 1.0 },
        max_steps: None,
        prior_start: Default::default(),
        ..TrainOptions::default()
    };
    let mut losses = Vec::new();
    let report = train(
        &TrainRun {
            config: &config,
            options: &options,
            train_items: &data,
            val_items: &[],
            meta: &meta(&config),
            outputs: &Outputs::beside(&dir.join("m.safetensors")),
            resume: false,
        },
        &device(),
        |e| {
            if let topoformer_model::train::Event::Step { loss, .. } = e {
                losses.push(*loss)
            }
        },
    )
    .unwrap();
    let first = losses[0];
    let last = *losses.last().unwrap();
    assert!(
        last < 0.1 * first,
        "loss should fall by more than 90 %: {first} -> {last}"
    );
    assert_eq!(report.history.len(), 150);
    // The fall is the whole network's, not the output layer's alone (which could fit the
    // first loss's noise away by itself): every part of the network moved from where the
    // same seed starts it (a run at a learning rate too small to move anything).
    let start = train(
        &TrainRun {
            config: &config,
            options: &TrainOptions {
                epochs: 1,
                learning_rate: 1e-12,
                ..options.clone()
            },
            train_items: &data,
            val_items: &[],
            meta: &meta(&config),
            outputs: &Outputs::beside(&tempdir("overfit-start").join("m.safetensors")),
            resume: false,
        },
        &device(),
        |_| {},
    )
    .unwrap();
    let weights = |m: &TopoFormer| -> std::collections::HashMap<String, Vec<f32>> {
        checkpoint::weights(m)
            .into_iter()
            .map(|(name, _, values)| (name, values))
            .collect()
    };
    let (trained, initial) = (weights(&report.model), weights(&start.model));
    for part in [
        "embedding.mlp.layers.0.weight",
        "embedding.project.weight",
        "blocks.0.attention.query.weight",
        "blocks.0.attention.table_k",
        "decoder.layers.0.self_attn.query.weight",
        "query_mlp.layers.0.weight",
    ] {
        let (a, b) = (&trained[part], &initial[part]);
        let norm = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>().sqrt();
        let moved: Vec<f32> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        let relative = norm(&moved) / norm(b).max(1e-12);
        assert!(relative > 0.01, "{part} moved by {relative} of its norm");
    }
}

/// `train` on `data` with no validation sequences, no resume and no event handler.
fn train_without_validation(
    config: &TopoFormerConfig,
    options: &TrainOptions,
    data: &[Item],
    outputs: &Outputs,
    dev: &Device,
) -> topoformer_model::train::TrainReport {
    train(
        &TrainRun {
            config,
            options,
            train_items: data,
            val_items: &[],
            meta: &meta(config),
            outputs,
            resume: false,
        },
        dev,
        |_| {},
    )
    .unwrap()
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!(
        "topoformer-model-test-{name}-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn causal_mask_holds() {
    let _serial = serial();
    let dev = device();
    dev.seed(3);
    let config = TopoFormerConfig::tiny(15, 2);
    let model = TopoFormer::new(&config, &dev);
    let data = items(1, 10);
    let mut altered = data[0].prepared.clone();
    let b1 = collate(&[(&data[0].prepared, 0, (0, 10))], 2, &dev);
    let fol = altered.follower.as_mut().unwrap();
    fol.slice_mut(s![6.., ..]).mapv_inplace(|v| v + 0.5);
    let b2 = collate(&[(&altered, 0, (0, 10))], 2, &dev);
    let y1 = model
        .forward(&b1.input, b1.follower.clone(), false)
        .into_data();
    let y2 = model
        .forward(&b2.input, b2.follower.clone(), false)
        .into_data();
    let (y1, y2) = (y1.as_slice::<f32>().unwrap(), y2.as_slice::<f32>().unwrap());
    let per_frame = 45;
    // Output at frame t sees follower frames < t: frames 0..=6 unchanged, 7.. changed.
    for t in 0..10 {
        let diff: f32 = (0..per_frame)
            .map(|k| (y1[t * per_frame + k] - y2[t * per_frame + k]).abs())
            .sum();
        if t <= 6 {
            assert!(diff < 1e-5, "frame {t} changed by {diff}");
        } else {
            assert!(
                diff > 1e-4,
                "frame {t} should depend on earlier follower frames"
            );
        }
    }
}

#[test]
fn autoregressive_decoding_matches_teacher_forcing_on_its_own_outputs() {
    let _serial = serial();
    let dev = device();
    dev.seed(5);
    let config = TopoFormerConfig::tiny(15, 2);
    let model = TopoFormer::new(&config, &dev);
    let data = items(1, 8);
    let b = collate(&[(&data[0].prepared, 1, (0, 8))], 2, &dev);
    let ar = model.infer(&b.input, Decoding::Autoregressive);
    // Feeding the autoregressive output back with teacher forcing reproduces it.
    let tf = model.forward(&b.input, ar.clone(), false);
    let d = scalar((ar.clone() - tf).abs().max().reshape([1]));
    assert!(d < 1e-4, "max difference {d}");
    // The key/value-cached decoder equals Burn's own (re-attending) decoder cache.
    let burn = model.infer_autoregressive_burn_cache(&b.input);
    let d = scalar((ar - burn).abs().max().reshape([1]));
    assert!(d < 1e-4, "incremental vs Burn's cache: max difference {d}");
}

#[test]
fn every_ablation_runs_forward_and_backward() {
    let _serial = serial();
    let dev = device().autodiff();
    let data = items(2, 6);
    for ablation in Ablation::ALL {
        let config = ablation.apply(TopoFormerConfig::tiny(15, 2));
        let model = TopoFormer::new(&config, &dev);
        let refs: Vec<_> = data
            .iter()
            .map(|i| (&i.prepared, i.class, (0, 6)))
            .collect();
        let b = collate(&refs, 2, &dev);
        let loss = mpjpe_loss(
            model.forward(&b.input, b.follower.clone(), false),
            b.follower,
            b.valid,
        );
        assert!(scalar(loss.clone()).is_finite(), "{ablation:?}");
        let _ = loss.backward();
    }
}

#[test]
fn padding_does_not_change_the_output_of_real_frames() {
    let _serial = serial();
    let dev = device();
    dev.seed(9);
    let config = TopoFormerConfig::tiny(15, 2);
    let model = TopoFormer::new(&config, &dev);
    let short = items(1, 6);
    let long = items(2, 9);
    let alone = collate(&[(&short[0].prepared, 0, (0, 6))], 2, &dev);
    let padded = collate(
        &[
            (&short[0].prepared, 0, (0, 6)),
            (&long[1].prepared, 1, (0, 9)),
        ],
        2,
        &dev,
    );
    for mode in [Decoding::Parallel, Decoding::Autoregressive] {
        let a = model.infer(&alone.input, mode).into_data();
        let p = model
            .infer(&padded.input, mode)
            .narrow(0, 0, 1)
            .narrow(1, 0, 6)
            .into_data();
        let (a, p) = (a.as_slice::<f32>().unwrap(), p.as_slice::<f32>().unwrap());
        let d = a
            .iter()
            .zip(p)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max);
        assert!(d < 1e-4, "{mode:?}: padding changed real frames by {d}");
    }
}

#[test]
fn save_load_gives_identical_outputs_and_bad_files_are_refused() {
    let _serial = serial();
    let dev = device();
    dev.seed(11);
    let config = TopoFormerConfig::tiny(15, 2);
    let model = TopoFormer::new(&config, &dev);
    let dir = tempdir("saveload");
    let path = dir.join("m.safetensors");
    checkpoint::save(&path, &model, &meta(&config), Precision::F32).unwrap();
    let (loaded, m) = checkpoint::load(&path, &dev).unwrap();
    assert_eq!(m.config, config);
    let data = items(1, 7);
    let b = collate(&[(&data[0].prepared, 0, (0, 7))], 2, &dev);
    for mode in [Decoding::Parallel, Decoding::Autoregressive] {
        let y1 = model.infer(&b.input, mode).into_data();
        let y2 = loaded.infer(&b.input, mode).into_data();
        assert_eq!(y1.as_slice::<f32>().unwrap(), y2.as_slice::<f32>().unwrap());
    }
    // f16 storage: loads, outputs close.
    let p16 = dir.join("m16.safetensors");
    checkpoint::save(&p16, &model, &meta(&config), Precision::F16).unwrap();
    assert!(std::fs::metadata(&p16).unwrap().len() < std::fs::metadata(&path).unwrap().len());
    checkpoint::load(&p16, &dev).unwrap();

    let bytes = std::fs::read(&path).unwrap();
    // Truncated.
    let t = dir.join("truncated.safetensors");
    std::fs::write(&t, &bytes[..bytes.len() / 2]).unwrap();
    let e = checkpoint::load(&t, &dev).unwrap_err().to_string();
    assert!(e.contains("truncated"), "{e}");
    // Corrupt payload (one byte flipped near the end).
    let c = dir.join("corrupt.safetensors");
    let mut bad = bytes.clone();
    let n = bad.len();
    bad[n - 3] ^= 0x5a;
    std::fs::write(&c, &bad).unwrap();
    let e = checkpoint::load(&c, &dev).unwrap_err().to_string();
    assert!(e.contains("corrupt") || e.contains("non-finite"), "{e}");
    // Not a checkpoint at all.
    let g = dir.join("garbage.safetensors");
    std::fs::write(&g, b"hello world, not a checkpoint").unwrap();
    assert!(checkpoint::load(&g, &dev).is_err());
    // Mismatched config: weights of the tiny model under a metadata claiming another config.
    let mut wrong = meta(&config);
    wrong.config.d_model = 64;
    let bytes = checkpoint::to_bytes(&model, &wrong, Precision::F32).unwrap();
    let w = dir.join("mismatch.safetensors");
    std::fs::write(&w, bytes).unwrap();
    let e = checkpoint::load(&w, &dev).unwrap_err().to_string();
    assert!(e.contains("do not match"), "{e}");
    // Every tensor mismatches: the first three are listed, then a count, not all of them.
    assert!(e.contains(" more"), "{e}");
    assert_eq!(e.matches("; ").count(), 3, "{e}");
    assert!(e.len() < 2000, "{} bytes: {e}", e.len());
    // Layout mismatch: 15 joints declared as ExPI.
    let mut wrong = meta(&config);
    wrong.layout = topoformer_core::LayoutId::Expi;
    let w = dir.join("layout.safetensors");
    std::fs::write(
        &w,
        checkpoint::to_bytes(&model, &wrong, Precision::F32).unwrap(),
    )
    .unwrap();
    let e = checkpoint::load(&w, &dev).unwrap_err().to_string();
    assert!(e.contains("joints"), "{e}");
    // Metadata edited in place (the frame rate, 15 → 35 fps: the same length, so the framing
    // holds): refused, though the weights' checksum still matches.
    let bytes = std::fs::read(&path).unwrap();
    let edit = |from: &[u8], to: &[u8], name: &str| {
        let at = bytes
            .windows(from.len())
            .position(|w| w == from)
            .unwrap_or_else(|| panic!("{} not in the header", String::from_utf8_lossy(from)));
        let mut edited = bytes.clone();
        edited[at..at + to.len()].copy_from_slice(to);
        let file = dir.join(name);
        std::fs::write(&file, edited).unwrap();
        file
    };
    let fps = edit(br#"\"fps\":15.0"#, br#"\"fps\":35.0"#, "fps.safetensors");
    let e = checkpoint::load(&fps, &dev).unwrap_err().to_string();
    assert!(e.contains("metadata checksum mismatch"), "{e}");
    // A file without the metadata checksum (written before it was kept) loads as before.
    let legacy = edit(
        b"\"meta_checksum\"",
        b"\"meta_checksuX\"",
        "legacy.safetensors",
    );
    assert_eq!(checkpoint::load(&legacy, &dev).unwrap().1.fps, 15.0);
    let _ = TensorData::new(vec![0f32], [1]);
}

/// `bytes` of a checkpoint with its stored config edited by `edit`, and without the
/// metadata checksum (optional: files written before session 20 lack it), as a forger or a
/// hand edit would leave it; the weights and their checksum stay.
fn with_config_edited(bytes: &[u8], edit: impl Fn(&mut serde_json::Value)) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let metadata = header["__metadata__"].as_object_mut().unwrap();
    let mut meta: serde_json::Value =
        serde_json::from_str(metadata["meta"].as_str().unwrap()).unwrap();
    edit(&mut meta["config"]);
    metadata.insert("meta".into(), meta.to_string().into());
    metadata.remove("meta_checksum");
    let mut text = header.to_string().into_bytes();
    // safetensors aligns the tensor data to 8 bytes by padding the header with spaces.
    text.resize(text.len().div_ceil(8) * 8, b' ');
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + n..]);
    out
}

/// A stored config out of range (review QA s25, finding 2) used to abort the process in a
/// memory allocation while the network was built, before its weights were compared: it is
/// refused as invalid instead, naming the field, and so is a config within range whose
/// tensors do not fit it, before anything of its size is built.
#[test]
fn a_checkpoint_with_an_absurd_config_is_refused_not_built() {
    let dev = device();
    let config = TopoFormerConfig::tiny(15, 2);
    let model = TopoFormer::new(&config, &dev);
    let dir = tempdir("absurd-config");
    let bytes = checkpoint::to_bytes(&model, &meta(&config), Precision::F32).unwrap();
    type Edit = fn(&mut serde_json::Value);
    let cases: [(&str, Edit, &str); 5] = [
        ("d_model", |c| c["d_model"] = (1u64 << 31).into(), "d_model"),
        (
            "blocks",
            |c| c["encoder"]["blocks"] = 1_000_000_000_000u64.into(),
            "encoder.blocks",
        ),
        (
            "max_frames",
            |c| c["max_frames"] = (1u64 << 62).into(),
            "max_frames",
        ),
        (
            "srrpe",
            |c| c["encoder"]["srrpe"]["beta"] = u32::MAX.into(),
            "srrpe.beta",
        ),
        // In range, but 64 blocks of width 4096 with srRPE tables of 10 000 rows: building
        // it first would fill 8 GB of tables that the file does not hold.
        (
            "large",
            |c| {
                c["d_model"] = 4096.into();
                c["encoder"]["blocks"] = 64.into();
                c["encoder"]["srrpe"]["beta"] = 10_000.into();
            },
            "weights do not match the stored config",
        ),
    ];
    for (name, edit, expected) in cases {
        let path = dir.join(format!("{name}.safetensors"));
        std::fs::write(&path, with_config_edited(&bytes, edit)).unwrap();
        for e in [
            checkpoint::load_ensemble(&path, &dev)
                .unwrap_err()
                .to_string(),
            checkpoint::read_meta(&path).unwrap_err().to_string(),
        ] {
            assert!(e.contains(&path.display().to_string()), "{name}: {e}");
            assert!(e.contains(expected), "{name}: {e}");
            if name != "large" {
                assert!(e.contains("stored model config is invalid"), "{name}: {e}");
            }
        }
    }
    // The unedited bytes through the same rewriting load: the edit is what is refused.
    let same = dir.join("same.safetensors");
    std::fs::write(&same, with_config_edited(&bytes, |_| {})).unwrap();
    assert_eq!(checkpoint::load(&same, &dev).unwrap().1.config, config);
}

#[test]
fn resumed_run_matches_an_uninterrupted_one() {
    let _serial = serial();
    let config = TopoFormerConfig {
        dropout: 0.1,
        ..TopoFormerConfig::tiny(15, 2)
    };
    let data = items(5, 9);
    let options = TrainOptions {
        epochs: 3,
        batch_size: 2,
        learning_rate: 1e-3,
        window: 8,
        seed: 7,
        parallel_prob: 0.5,
        precision: Precision::F32,
        warmup_steps: 2,
        loss: topoformer_model::train::Loss::RootRelative {
            root: 2,
            root_weight: 0.1,
        },
        max_steps: None,
        prior_start: Default::default(),
        ..TrainOptions::default()
    };
    let dev = device();
    let run = |dir: &std::path::Path, stop_after: Option<usize>, resume: bool| {
        let mut o = options.clone();
        if let Some(e) = stop_after {
            o.epochs = e;
        }
        train(
            &TrainRun {
                config: &config,
                options: &o,
                train_items: &data,
                val_items: &data[..1],
                meta: &meta(&config),
                outputs: &Outputs::beside(&dir.join("m.safetensors")),
                resume,
            },
            &dev,
            |_| {},
        )
        .unwrap()
    };
    let a = tempdir("straight");
    let straight = run(&a, None, false);
    let b = tempdir("resumed");
    run(&b, Some(1), false); // "killed" after one epoch
    let resumed = run(&b, None, true);
    assert_eq!(resumed.history.len(), 3);
    let probe = collate(&[(&data[2].prepared, 0, (0, 9))], 2, &dev);
    let y1 = straight
        .model
        .infer(&probe.input, Decoding::Parallel)
        .into_data();
    let y2 = resumed
        .model
        .infer(&probe.input, Decoding::Parallel)
        .into_data();
    let (y1, y2) = (y1.as_slice::<f32>().unwrap(), y2.as_slice::<f32>().unwrap());
    let d = y1
        .iter()
        .zip(y2)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    assert!(d < 1e-5, "resumed run differs by {d}");
    // Same seed, fresh run: reproducible.
    let c = tempdir("again");
    let again = run(&c, None, false);
    let y3 = again
        .model
        .infer(&probe.input, Decoding::Parallel)
        .into_data();
    assert_eq!(y1, y3.as_slice::<f32>().unwrap());
    // The checkpoint written after the last epoch loads and matches the returned model.
    let (loaded, _) = checkpoint::load(&a.join("m.safetensors"), &dev).unwrap();
    let y4 = loaded.infer(&probe.input, Decoding::Parallel).into_data();
    assert_eq!(y1, y4.as_slice::<f32>().unwrap());
}

/// A run stopped inside an epoch by `max_steps` (a smoke test, or a budget) keeps where in
/// the epoch it stopped: resumed, it finishes that epoch with the batches it began and ends
/// with the weights, log and running average of an uninterrupted run. (It used to record the
/// stopped epoch as done, so the resumed run skipped the rest of its batches.)
#[test]
fn a_run_stopped_inside_an_epoch_resumes_where_it_stopped() {
    let _serial = serial();
    let config = TopoFormerConfig {
        dropout: 0.1,
        ..TopoFormerConfig::tiny(15, 2)
    };
    let data = items(5, 9);
    // 5 items in batches of 2: 3 steps an epoch; averaging from epoch 2.
    let options = TrainOptions {
        epochs: 3,
        batch_size: 2,
        learning_rate: 1e-3,
        window: 8,
        seed: 11,
        average_from: Some(2),
        ..TrainOptions::default()
    };
    let dev = device();
    let run = |dir: &std::path::Path, max_steps: Option<usize>, resume: bool| {
        let o = TrainOptions {
            max_steps,
            ..options.clone()
        };
        let mut stopped = None;
        let report = train(
            &TrainRun {
                config: &config,
                options: &o,
                train_items: &data,
                val_items: &data[..1],
                meta: &meta(&config),
                outputs: &Outputs::beside(&dir.join("m.safetensors")),
                resume,
            },
            &dev,
            |e| {
                if let topoformer_model::train::Event::Stopped { steps, .. } = e {
                    stopped = Some(*steps);
                }
            },
        )
        .unwrap();
        (report, stopped)
    };
    let a = tempdir("stopped-straight");
    let (straight, _) = run(&a, None, false);
    let b = tempdir("stopped-resumed");
    // Stopped after the second step of epoch 2, inside the averaging window; then again
    // after one more step, and resumed to the end.
    let (first, stopped) = run(&b, Some(5), false);
    assert_eq!(stopped, Some(2));
    assert_eq!((first.steps, first.history.len()), (5, 1));
    let (_, meta_stopped) = checkpoint::load(&b.join("m.safetensors"), &dev).unwrap();
    let stopped_in = &meta_stopped.training["stopped_in_epoch"];
    assert_eq!(
        (
            &stopped_in["epoch"],
            &stopped_in["steps"],
            &stopped_in["of"]
        ),
        (
            &serde_json::json!(2),
            &serde_json::json!(2),
            &serde_json::json!(3)
        )
    );
    assert_eq!(stopped_in["figures"]["epoch"], 2);
    assert!(stopped_in["figures"]["val_ame_parallel"].is_number());
    let (_, stopped) = run(&b, Some(6), true);
    assert_eq!(stopped, None, "step 6 ends epoch 2");
    let (resumed, _) = run(&b, None, true);
    assert_eq!(resumed.steps, straight.steps);
    let losses = |r: &topoformer_model::train::TrainReport| -> Vec<f32> {
        r.history.iter().map(|h| h.train_loss).collect()
    };
    assert_eq!(losses(&resumed), losses(&straight));
    let log = std::fs::read_to_string(b.join("m.log.jsonl")).unwrap();
    let epochs: Vec<u64> = log
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["epoch"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(epochs, [1, 2, 3], "{log}");
    let probe = collate(&[(&data[2].prepared, 0, (0, 9))], 2, &dev);
    let y1 = straight
        .model
        .infer(&probe.input, Decoding::Parallel)
        .into_data();
    let y2 = resumed
        .model
        .infer(&probe.input, Decoding::Parallel)
        .into_data();
    assert_eq!(y1.as_slice::<f32>().unwrap(), y2.as_slice::<f32>().unwrap());
    let (ca, _) = checkpoint::load(&a.join("m.safetensors"), &dev).unwrap();
    let (cb, mb) = checkpoint::load(&b.join("m.safetensors"), &dev).unwrap();
    assert!(mb.training.get("stopped_in_epoch").is_none());
    let (ya, yb) = (
        ca.infer(&probe.input, Decoding::Parallel).into_data(),
        cb.infer(&probe.input, Decoding::Parallel).into_data(),
    );
    assert_eq!(ya.as_slice::<f32>().unwrap(), yb.as_slice::<f32>().unwrap());
}

/// A run killed while writing a file leaves its hidden temporary (`.NAME.tmp-PID-N`, as large
/// as the file: the paper configuration's Adam state is 96 MB); the next run of those
/// outputs removes the ones of its state folder, checkpoint and log, and leaves the other
/// files of the checkpoint's folder, which may be other runs' (they used to stay for good).
#[test]
fn a_run_removes_what_a_killed_run_left_half_written() {
    let _serial = serial();
    let config = TopoFormerConfig::tiny(15, 2);
    let data = items(3, 9);
    let dir = tempdir("half-written");
    let state = dir.join("m.state");
    std::fs::create_dir_all(&state).unwrap();
    // The pid of no live process here (above the kernel's pid_max).
    let stale = [
        state.join(".optim-0003.bpk.tmp-99999999-7"),
        state.join(".state.json.tmp-99999999-8"),
        dir.join(".m.safetensors.tmp-99999999-2"),
        dir.join(".m.log.jsonl.tmp-99999999-3"),
    ];
    let kept = [
        dir.join(".other.safetensors.tmp-99999999-4"),
        dir.join(".m.safetensors.notes"),
    ];
    for f in stale.iter().chain(&kept) {
        std::fs::write(f, b"half").unwrap();
    }
    let options = TrainOptions {
        epochs: 1,
        batch_size: 3,
        window: 8,
        ..TrainOptions::default()
    };
    train_without_validation(
        &config,
        &options,
        &data,
        &Outputs::beside(&dir.join("m.safetensors")),
        &device(),
    );
    for f in &stale {
        assert!(!f.exists(), "{} left", f.display());
    }
    for f in &kept {
        assert!(f.exists(), "{} removed", f.display());
    }
    assert!(state.join("state.json").is_file());
}

/// `average_from`: the network written (and returned) carries the mean of the weights of
/// the epochs averaged — here epochs 2 and 3 of a run that, without averaging, would have
/// ended at epoch 2's or epoch 3's weights; a run killed after averaging began resumes
/// with its running sums.
#[test]
fn weight_averaging_writes_the_mean_of_the_epochs() {
    let _serial = serial();
    let config = TopoFormerConfig::tiny(15, 2);
    let data = items(4, 9);
    let options = TrainOptions {
        epochs: 3,
        batch_size: 2,
        learning_rate: 1e-3,
        window: 8,
        seed: 5,
        parallel_prob: 0.5,
        ..TrainOptions::default()
    };
    let dev = device();
    let run = |dir: &std::path::Path, epochs: usize, average_from: Option<usize>, resume: bool| {
        train(
            &TrainRun {
                config: &config,
                options: &TrainOptions {
                    epochs,
                    average_from,
                    ..options.clone()
                },
                train_items: &data,
                val_items: &data[..1],
                meta: &meta(&config),
                outputs: &Outputs::beside(&dir.join("m.safetensors")),
                resume,
            },
            &dev,
            |_| {},
        )
    };
    let two = run(&tempdir("avg-two"), 2, None, false).unwrap();
    let three = run(&tempdir("avg-three"), 3, None, false).unwrap();
    let dir = tempdir("avg");
    let averaged = run(&dir, 3, Some(2), false).unwrap();
    let (loaded, _) = checkpoint::load(&dir.join("m.safetensors"), &dev).unwrap();
    let (w2, w3) = (
        checkpoint::weights(&two.model),
        checkpoint::weights(&three.model),
    );
    let mut moved = 0f32;
    for model in [&averaged.model, &loaded] {
        for (((name, _, got), (_, _, a)), (_, _, b)) in
            checkpoint::weights(model).iter().zip(&w2).zip(&w3)
        {
            for ((g, x), y) in got.iter().zip(a).zip(b) {
                assert!(
                    (g - (x + y) / 2.0).abs() < 1e-6,
                    "{name}: {g} against {x} and {y}"
                );
                moved = moved.max((x - y).abs());
            }
        }
    }
    assert!(
        moved > 1e-4,
        "epoch 3 must have changed the weights ({moved})"
    );
    // Killed after averaging began and resumed: the running sums are in the resume state,
    // so the result is the uninterrupted run's.
    let killed = tempdir("avg-killed");
    run(&killed, 2, Some(2), false).unwrap();
    let resumed = run(&killed, 3, Some(2), true).unwrap();
    for ((name, _, got), (_, _, want)) in checkpoint::weights(&resumed.model)
        .iter()
        .zip(&checkpoint::weights(&averaged.model))
    {
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-6, "{name}: resumed {g} against {w}");
        }
    }
}

/// `init_from`: a run starts from a checkpoint's weights (with a learning rate too small to
/// move them, it ends where the checkpoint is, where a fresh run does not), and refuses a
/// checkpoint of another config or other classes, naming what differs.
#[test]
fn a_run_started_from_a_checkpoint_begins_with_its_weights() {
    let _serial = serial();
    let config = TopoFormerConfig::tiny(15, 2);
    let data = items(4, 9);
    let dev = device();
    let options = TrainOptions {
        epochs: 1,
        batch_size: 2,
        learning_rate: 1e-3,
        window: 8,
        seed: 5,
        ..TrainOptions::default()
    };
    let run = |dir: &std::path::Path,
               config: &TopoFormerConfig,
               meta: &CheckpointMeta,
               options: &TrainOptions| {
        train(
            &TrainRun {
                config,
                options,
                train_items: &data,
                val_items: &data[..1],
                meta,
                outputs: &Outputs::beside(&dir.join("m.safetensors")),
                resume: false,
            },
            &dev,
            |_| {},
        )
    };
    let start_dir = tempdir("init-start");
    let start = run(&start_dir, &config, &meta(&config), &options).unwrap();
    let start_file = start_dir.join("m.safetensors");
    let still = TrainOptions {
        learning_rate: 1e-12,
        seed: 9,
        ..options.clone()
    };
    let forked = run(
        &tempdir("init-fork"),
        &config,
        &meta(&config),
        &TrainOptions {
            init_from: Some(start_file.clone()),
            ..still.clone()
        },
    )
    .unwrap();
    let fresh = run(&tempdir("init-fresh"), &config, &meta(&config), &still).unwrap();
    let largest_gap = |a: &TopoFormer, b: &TopoFormer| {
        checkpoint::weights(a)
            .iter()
            .zip(&checkpoint::weights(b))
            .flat_map(|((_, _, x), (_, _, y))| x.iter().zip(y).map(|(u, v)| (u - v).abs()))
            .fold(0f32, f32::max)
    };
    assert!(largest_gap(&forked.model, &start.model) < 1e-6);
    assert!(largest_gap(&fresh.model, &start.model) > 1e-2);
    // At a working rate the fork trains on from there: its weights are trainable.
    let trained_on = run(
        &tempdir("init-train"),
        &config,
        &meta(&config),
        &TrainOptions {
            init_from: Some(start_file.clone()),
            seed: 9,
            ..options.clone()
        },
    )
    .unwrap();
    let moved = largest_gap(&trained_on.model, &start.model);
    assert!(moved > 1e-4 && moved < 1e-1, "{moved}");

    let mut wider = config.clone();
    wider.dropout = 0.3;
    let err = run(
        &tempdir("init-other-config"),
        &wider,
        &meta(&wider),
        &TrainOptions {
            init_from: Some(start_file.clone()),
            ..options.clone()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("another model config") && err.contains("dropout"),
        "{err}"
    );
    let mut relabelled = meta(&config);
    relabelled.labels = vec!["b".into(), "a".into()];
    let err = run(
        &tempdir("init-other-labels"),
        &config,
        &relabelled,
        &TrainOptions {
            init_from: Some(start_file),
            ..options
        },
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("its classes [a, b]"), "{err}");
}

/// `leader_noise`: the jitter touches the leader's pose columns of real frames only, with
/// the standard deviation asked for, and leaves the GLI columns and the padding alone.
#[test]
fn leader_noise_jitters_the_pose_of_real_frames_only() {
    use topoformer_model::train::{jitter_leader, SplitMix};
    let dev = device();
    let long = items(1, 12);
    let short = items(1, 7);
    let refs = vec![
        (&long[0].prepared, 0, (0, 12)),
        (&short[0].prepared, 1, (0, 7)),
    ];
    let mut batch = collate(&refs, 2, &dev);
    let before = batch
        .input
        .features
        .clone()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    jitter_leader(&mut batch, 0.05, &mut SplitMix(3));
    let after = batch
        .input
        .features
        .clone()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let [_, t, d] = batch.input.features.dims();
    let pose = d - topoformer_core::skeleton::INTRA_PAIRS;
    let (mut sum_sq, mut n) = (0f64, 0usize);
    for (item, len) in [(0, 12), (1, 7)] {
        for f in 0..t {
            for x in 0..d {
                let k = (item * t + f) * d + x;
                let change = (after[k] - before[k]) as f64;
                if f < len && x < pose {
                    sum_sq += change * change;
                    n += 1;
                } else {
                    assert_eq!(change, 0.0, "item {item} frame {f} column {x}");
                }
            }
        }
    }
    let std = (sum_sq / n as f64).sqrt();
    assert!((std - 0.05).abs() < 0.005, "{std} over {n} values");
}

/// A weight soup is the mean of its checkpoints' weights, takes the union of what they
/// trained on (a validation sequence or group one of them trained on is no longer held
/// out), and refuses one checkpoint alone or checkpoints of different networks.
#[test]
fn a_weight_soup_is_the_mean_of_its_checkpoints() {
    let _serial = serial();
    let config = TopoFormerConfig::tiny(15, 2);
    let data = items(4, 9);
    let dev = device();
    let trained = |name: &str, seed: u64, config: &TopoFormerConfig, train_ids: &[&str]| {
        let dir = tempdir(name);
        let mut meta = meta(config);
        meta.data = serde_json::json!({
            "dataset": "synthetic",
            "train_ids": train_ids,
            "validation_sequences": ["g2/s2", "g3/s3"],
            "validation_groups": ["g2", "g3"],
        });
        let report = train(
            &TrainRun {
                config,
                options: &TrainOptions {
                    epochs: 1,
                    batch_size: 2,
                    learning_rate: 1e-3,
                    window: 8,
                    seed,
                    ..TrainOptions::default()
                },
                train_items: &data,
                val_items: &[],
                meta: &meta,
                outputs: &Outputs::beside(&dir.join("m.safetensors")),
                resume: false,
            },
            &dev,
            |_| {},
        )
        .unwrap();
        (dir.join("m.safetensors"), report.model)
    };
    let (a, model_a) = trained("soup-a", 1, &config, &["g0/s0", "g1/s1"]);
    let (b, model_b) = trained("soup-b", 2, &config, &["g0/s0", "g2/s2"]);
    let (soup, meta) = topoformer_model::soup::average(&[a.clone(), b.clone()], &dev).unwrap();
    let mut compared = 0;
    for (((name, _, got), (_, _, x)), (_, _, y)) in checkpoint::weights(&soup)
        .iter()
        .zip(&checkpoint::weights(&model_a))
        .zip(&checkpoint::weights(&model_b))
    {
        for ((g, x), y) in got.iter().zip(x).zip(y) {
            assert!(
                (g - (x + y) / 2.0).abs() < 1e-6,
                "{name}: {g} against {x}, {y}"
            );
            compared += 1;
        }
    }
    assert!(compared > 1000);
    assert_eq!(
        meta.data["train_ids"],
        serde_json::json!(["g0/s0", "g1/s1", "g2/s2"])
    );
    assert_eq!(
        meta.data["validation_sequences"],
        serde_json::json!(["g3/s3"])
    );
    assert_eq!(meta.data["validation_groups"], serde_json::json!(["g3"]));
    assert_eq!(meta.training["soup_of"].as_array().map(Vec::len), Some(2));

    // A member that does not list what it trained on: the soup does not claim to know.
    let (unlisted, _) = trained("soup-unlisted", 4, &config, &[]);
    let mut unlisted_meta = checkpoint::read_meta(&unlisted).unwrap();
    unlisted_meta.data = serde_json::json!({"dataset": "synthetic"});
    let (model_u, _) = checkpoint::load(&unlisted, &dev).unwrap();
    checkpoint::save(&unlisted, &model_u, &unlisted_meta, Precision::F32).unwrap();
    let (_, meta) = topoformer_model::soup::average(&[a.clone(), unlisted], &dev).unwrap();
    assert!(meta.data.get("train_ids").is_none(), "{}", meta.data);
    assert!(
        meta.data.get("validation_groups").is_none(),
        "{}",
        meta.data
    );

    let err = topoformer_model::soup::average(std::slice::from_ref(&a), &dev)
        .unwrap_err()
        .to_string();
    assert!(err.contains("two or more"), "{err}");
    let mut other = config.clone();
    other.dropout = 0.3;
    let (c, _) = trained("soup-c", 3, &other, &["s0"]);
    let err = topoformer_model::soup::average(&[a, c], &dev)
        .unwrap_err()
        .to_string();
    assert!(err.contains("they differ in model config"), "{err}");
}

/// Review H2 and L1: `--resume` refuses a state written for other class labels, another
/// data folder, protocol or training sequences, or options that change what is learnt
/// (naming what differs), but lets the epochs grow; resuming cuts the log back to the
/// state's epochs, so that an epoch logged before a kill is not logged twice. A state of
/// before this record is refused.
#[test]
fn resume_refuses_other_data_or_options_and_cuts_the_log_back() {
    let _serial = serial();
    let config = TopoFormerConfig::tiny(15, 2);
    let data = items(4, 9);
    let options = TrainOptions {
        epochs: 1,
        batch_size: 2,
        learning_rate: 1e-3,
        window: 8,
        seed: 3,
        parallel_prob: 0.0,
        precision: Precision::F32,
        warmup_steps: 0,
        loss: topoformer_model::train::Loss::Mpjpe,
        max_steps: None,
        prior_start: Default::default(),
        ..TrainOptions::default()
    };
    let mut base = meta(&config);
    base.data = serde_json::json!({"dataset": "takes", "root": "/data/mine", "protocol": "takes_cross_trial"});
    let dev = device();
    let dir = tempdir("resume-refusals");
    let outputs = Outputs::beside(&dir.join("m.safetensors"));
    let _ = std::fs::remove_dir_all(&outputs.state);
    let run = |options: &TrainOptions, meta: &CheckpointMeta, train_items: &[Item]| {
        train(
            &TrainRun {
                config: &config,
                options,
                train_items,
                val_items: &data[3..],
                meta,
                outputs: &outputs,
                resume: true,
            },
            &dev,
            |_| {},
        )
    };
    run(&options, &base, &data[..3]).unwrap();
    let refusal = |options: &TrainOptions, meta: &CheckpointMeta, train_items: &[Item]| {
        run(options, meta, train_items).unwrap_err().to_string()
    };

    let mut renamed = base.clone();
    renamed.labels = vec!["a".into(), "wave".into()];
    let e = refusal(&options, &renamed, &data[..3]);
    assert!(
        e.starts_with("resume state ")
            && e.contains(
                "state.json: was written for other training data (classes: [a, b] → [a, wave])"
            ),
        "{e}"
    );
    let mut elsewhere = base.clone();
    elsewhere.data["root"] = "/data/other".into();
    elsewhere.data["protocol"] = "takes_split".into();
    let e = refusal(&options, &elsewhere, &data[..3]);
    assert!(
        e.contains(r#"data folder: "/data/mine" → "/data/other""#)
            && e.contains("protocol: takes-ct → takes-split"),
        "{e}"
    );
    let e = refusal(&options, &base, &data[..2]);
    assert!(
        e.contains("training sequences: 3 → 2 (only before: syn2)"),
        "{e}"
    );
    let faster = TrainOptions {
        learning_rate: 1e-2,
        seed: 4,
        ..options.clone()
    };
    let e = refusal(&faster, &base, &data[..3]);
    assert!(
        e.contains("with other training options (--lr: 0.001 → 0.01, --seed: 3 → 4)"),
        "{e}"
    );

    // The killed run had logged its next epoch before committing it: resuming drops that
    // line and logs the epoch once.
    let log_line = |epoch: usize| {
        format!("{{\"epoch\":{epoch},\"train_loss\":1.0,\"val_teacher_forced\":null,\"val_parallel\":null,\"val_autoregressive\":null,\"elapsed_s\":0.0}}\n")
    };
    let mut log = std::fs::read_to_string(&outputs.log).unwrap();
    log.push_str(&log_line(2));
    std::fs::write(&outputs.log, log).unwrap();
    let longer = TrainOptions {
        epochs: 2,
        precision: Precision::F16,
        ..options.clone()
    };
    let report = run(&longer, &base, &data[..3]).unwrap();
    assert_eq!(report.history.len(), 2);
    let epochs: Vec<u64> = std::fs::read_to_string(&outputs.log)
        .unwrap()
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["epoch"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(epochs, [1, 2]);

    // A state without the record (written before it existed) is refused, not trusted.
    let state_file = outputs.state.join("state.json");
    let mut state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&state_file).unwrap()).unwrap();
    state.as_object_mut().unwrap().remove("trained_on");
    std::fs::write(&state_file, serde_json::to_vec(&state).unwrap()).unwrap();
    let e = refusal(
        &TrainOptions {
            epochs: 3,
            ..longer
        },
        &base,
        &data[..3],
    );
    assert!(
        e.starts_with("resume state ") && e.contains("state.json: predates the record"),
        "{e}"
    );
}

/// `[1, T, 45]` follower frames: the synthetic leader's motion.
fn poses(frames: usize) -> Tensor<3> {
    let (leader, _) = synthetic(frames, 0.3);
    let values: Vec<f32> = leader.iter().copied().collect();
    Tensor::from_data(TensorData::new(values, [1, frames, 45]), &device())
}

#[test]
fn aligned_loss_is_the_ame_metric_and_ignores_rigid_motion() {
    let frames = 5;
    let target = poses(frames);
    let valid = Tensor::<2>::ones([1, frames], &device());
    // A rigid motion of every frame: rotation about z by 0.7 rad, then a shift.
    let (c, s) = (0.7f32.cos(), 0.7f32.sin());
    let rotation = Tensor::<2>::from_data(
        TensorData::new(vec![c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0], [3, 3]),
        &device(),
    );
    let moved = target
        .clone()
        .reshape([frames, 15, 3])
        .matmul(rotation.unsqueeze_dim::<3>(0).expand([frames, 3, 3]))
        .add_scalar(0.4)
        .reshape([1, frames, 45]);
    let rigid = scalar(aligned_loss(
        moved.clone(),
        target.clone(),
        valid.clone(),
        0.0,
    ));
    assert!(rigid < 1e-4, "a rigid motion costs {rigid} m");
    let plain = scalar(mpjpe_loss(moved.clone(), target.clone(), valid.clone()));
    assert!(
        plain > 0.3,
        "the rigid motion should move the joints ({plain} m)"
    );

    // A deformed pose: the loss is the core's AME.
    let deformed = moved + poses(frames).mul_scalar(0.1).sin();
    let loss = scalar(aligned_loss(
        deformed.clone(),
        target.clone(),
        valid.clone(),
        0.0,
    ));
    let to_array = |x: Tensor<3>| {
        Array3::from_shape_vec(
            (frames, 15, 3),
            x.into_data()
                .convert::<f32>()
                .try_into_vec::<f32>()
                .unwrap(),
        )
        .unwrap()
    };
    let ame =
        topoformer_core::metrics::ame_per_frame(to_array(deformed).view(), to_array(target).view())
            .unwrap()
            .mean()
            .unwrap();
    assert!((loss - ame).abs() < 1e-4, "loss {loss} vs AME {ame}");
}

/// Each validation figure is its own decoding's: the two AMEs are those of the parallel and
/// the autoregressive prediction of the same sequences, and differ where the decodings do.
#[test]
fn validation_reports_the_ame_of_both_decodings() {
    let _serial = serial();
    let dev = device();
    dev.seed(5);
    let config = TopoFormerConfig::tiny(15, 2);
    let model = TopoFormer::new(&config, &dev);
    let data = items(3, 10);
    let val = validate(&model, &data, &KINECT15, &config, 8, &dev).unwrap();
    let refs: Vec<_> = data
        .iter()
        .map(|it| (&it.prepared, it.class, (0, 10)))
        .collect();
    let b = collate(&refs, config.classes, &dev);
    let ame = |decoding| {
        scalar(aligned_loss(
            model.infer(&b.input, decoding),
            b.follower.clone(),
            b.valid.clone(),
            0.0,
        ))
    };
    let (parallel, autoregressive) = (ame(Decoding::Parallel), ame(Decoding::Autoregressive));
    assert!(
        (parallel - autoregressive).abs() > 1e-4,
        "the decodings should differ: {parallel} vs {autoregressive}"
    );
    let close = |a: Option<f32>, b: f32| a.is_some_and(|a| (a - b).abs() < 1e-5);
    assert!(close(val.ame_parallel, parallel), "{val:?} vs {parallel}");
    assert!(
        close(val.ame_autoregressive, autoregressive),
        "{val:?} vs {autoregressive}"
    );
    assert!(validate(&model, &[], &KINECT15, &config, 8, &dev)
        .unwrap()
        .ame_parallel
        .is_none());
}

/// Validation scores a held-out sequence longer than `max_frames` in the windows the
/// predictor predicts it in: full windows of `max_frames` every `max_frames / 2` frames,
/// each normalised on its own (it used to score the first training window only,
/// normalised with the whole sequence).
#[test]
fn validation_scores_long_sequences_in_the_predictors_windows() {
    let _serial = serial();
    let dev = device();
    dev.seed(9);
    let mut config = TopoFormerConfig::tiny(15, 2);
    config.max_frames = 8;
    let model = TopoFormer::new(&config, &dev);
    let (leader, follower) = synthetic(20, 0.3);
    let whole = Item {
        id: "long".into(),
        prepared: prepare(&KINECT15, leader.view(), Some(follower.view()), &config).unwrap(),
        class: 1,
    };
    let pieces: Vec<Item> = [(0, 8), (4, 12), (8, 16), (12, 20)]
        .into_iter()
        .map(|(a, b)| Item {
            id: format!("long {a}..{b}"),
            prepared: prepare(
                &KINECT15,
                leader.slice(s![a..b, .., ..]),
                Some(follower.slice(s![a..b, .., ..])),
                &config,
            )
            .unwrap(),
            class: 1,
        })
        .collect();
    let long = validate(&model, &[whole], &KINECT15, &config, 2, &dev).unwrap();
    let cut = validate(&model, &pieces, &KINECT15, &config, 2, &dev).unwrap();
    let first = validate(&model, &pieces[..1], &KINECT15, &config, 2, &dev).unwrap();
    let close = |a: Option<f32>, b: Option<f32>| (a.unwrap() - b.unwrap()).abs() < 1e-5;
    assert!(
        close(long.ame_parallel, cut.ame_parallel),
        "{long:?} vs {cut:?}"
    );
    assert!(
        close(long.teacher_forced, cut.teacher_forced),
        "{long:?} vs {cut:?}"
    );
    assert!(
        !close(long.ame_parallel, first.ame_parallel),
        "{long:?} vs {first:?}"
    );
}

/// Sequences longer than the model's window train and validate: prepared without their
/// `[T, T]` srRPE buckets, each window gets its own.
#[test]
fn sequences_longer_than_the_model_window_train_and_validate() {
    let _serial = serial();
    let config = TopoFormerConfig::tiny(15, 2);
    let prepared = |frames: usize, phase: f32| {
        let (l, f) = synthetic(frames, phase);
        prepare(&KINECT15, l.view(), Some(f.view()), &config).unwrap()
    };
    let long = |k: usize| Item {
        id: format!("long{k}"),
        prepared: prepared(150, 0.4 * k as f32),
        class: k % 2,
    };
    let (train_items, validation) = ((0..3).map(long).collect::<Vec<_>>(), vec![long(3)]);
    assert_eq!(train_items[0].prepared.buckets.dim(), (0, 0));
    let options = TrainOptions {
        epochs: 2,
        batch_size: 2,
        window: 16,
        ..TrainOptions::default()
    };
    let dir = tempdir("long-sequences");
    let mut validated = Vec::new();
    train(
        &TrainRun {
            config: &config,
            options: &options,
            train_items: &train_items,
            val_items: &validation,
            meta: &meta(&config),
            outputs: &Outputs::beside(&dir.join("m.safetensors")),
            resume: false,
        },
        &device(),
        |e| {
            if let topoformer_model::train::Event::Epoch(r) = e {
                validated.push(r.val_ame_parallel);
            }
        },
    )
    .unwrap();
    assert_eq!(validated.len(), 2);
    assert!(
        validated.iter().all(|v| v.is_some_and(f32::is_finite)),
        "{validated:?}"
    );
}

/// The per-epoch validation figures are means over every validation frame: the same for
/// one network whatever the batch size the run validates with (they used to weight each
/// batch by its number of sequences, so that a batch of short sequences counted as much as
/// one of long ones, and a run's figures moved with --batch-size).
#[test]
fn validation_figures_do_not_depend_on_the_batch_size() {
    let _serial = serial();
    let dev = device();
    dev.seed(8);
    let config = TopoFormerConfig::tiny(15, 2);
    let model = TopoFormer::new(&config, &dev);
    // Three sequences of 4 frames and one of 16.
    let mut data = items(3, 4);
    data.extend(items(1, 16));
    let one = validate(&model, &data, &KINECT15, &config, 1, &dev).unwrap();
    let all = validate(&model, &data, &KINECT15, &config, 4, &dev).unwrap();
    let three = validate(&model, &data, &KINECT15, &config, 3, &dev).unwrap();
    for (name, a, b, c) in [
        (
            "teacher-forced",
            one.teacher_forced,
            all.teacher_forced,
            three.teacher_forced,
        ),
        ("parallel", one.parallel, all.parallel, three.parallel),
        (
            "autoregressive",
            one.autoregressive,
            all.autoregressive,
            three.autoregressive,
        ),
        (
            "AME parallel",
            one.ame_parallel,
            all.ame_parallel,
            three.ame_parallel,
        ),
    ] {
        let (a, b, c) = (a.unwrap(), b.unwrap(), c.unwrap());
        assert!(
            (a - b).abs() < 1e-5 * a.abs().max(1e-3) && (a - c).abs() < 1e-5 * a.abs().max(1e-3),
            "{name}: batch 1 {a}, batch 4 {b}, batch 3 {c}"
        );
    }
}

#[test]
fn aligned_loss_gradient_descends() {
    let frames = 4;
    let target = poses(frames).autodiff();
    let valid = Tensor::<2>::ones([1, frames], &device()).autodiff();
    let mut prediction = poses(frames).mul_scalar(0.5).add_scalar(0.2);
    let mut losses = Vec::new();
    for _ in 0..60 {
        let x = prediction.clone().autodiff().require_grad();
        let loss = aligned_loss(x.clone(), target.clone(), valid.clone(), 0.0);
        losses.push(scalar(loss.clone()));
        let grads = loss.backward();
        let grad = x.grad(&grads).expect("a gradient for the prediction");
        prediction = prediction - grad.mul_scalar(0.5);
    }
    let (first, last) = (losses[0], *losses.last().unwrap());
    assert!(last < 0.2 * first, "aligned loss {first} -> {last}");
}

#[test]
fn every_cpu_backend_predicts_the_same_and_trains() {
    let _serial = serial();
    let backends: Vec<CpuBackend> = CpuBackend::available()
        .into_iter()
        .filter(|b| *b != CpuBackend::Wgpu)
        .collect();
    assert!(
        backends.contains(&CpuBackend::Flex) && backends.contains(&CpuBackend::Ndarray),
        "both CPU backends are built by default: {backends:?}"
    );
    let reference_device = device();
    reference_device.seed(13);
    let config = TopoFormerConfig::tiny(15, 2);
    let model = TopoFormer::new(&config, &reference_device);
    let dir = tempdir("backends");
    let path = dir.join("m.safetensors");
    checkpoint::save(&path, &model, &meta(&config), Precision::F32).unwrap();
    let data = items(2, 9);
    let mut outputs: Vec<(CpuBackend, Vec<f32>)> = Vec::new();
    for &backend in &backends {
        let dev = backend.device().unwrap();
        let (loaded, _) = checkpoint::load(&path, &dev).unwrap();
        let b = collate(&[(&data[0].prepared, 1, (0, 9))], 2, &dev);
        let mut values = Vec::new();
        for mode in [Decoding::Parallel, Decoding::Autoregressive] {
            values.extend(
                loaded
                    .infer(&b.input, mode)
                    .into_data()
                    .convert::<f32>()
                    .try_into_vec::<f32>()
                    .unwrap(),
            );
        }
        outputs.push((backend, values));

        // A few training steps run and lower the loss on this backend too.
        let options = TrainOptions {
            epochs: 20,
            batch_size: 2,
            learning_rate: 3e-3,
            window: 9,
            seed: 3,
            parallel_prob: 0.0,
            precision: Precision::F32,
            warmup_steps: 0,
            loss: topoformer_model::train::Loss::Mpjpe,
            max_steps: None,
            prior_start: Default::default(),
            ..TrainOptions::default()
        };
        let mut losses = Vec::new();
        train(
            &TrainRun {
                config: &config,
                options: &options,
                train_items: &data,
                val_items: &[],
                meta: &meta(&config),
                outputs: &Outputs::beside(&dir.join(format!("{}.safetensors", backend.as_str()))),
                resume: false,
            },
            &dev,
            |e| {
                if let topoformer_model::train::Event::Step { loss, .. } = e {
                    losses.push(*loss)
                }
            },
        )
        .unwrap();
        let (first, last) = (losses[0], *losses.last().unwrap());
        assert!(last < 0.5 * first, "{backend:?}: loss {first} -> {last}");
    }
    let (_, reference) = &outputs[0];
    for (backend, values) in &outputs[1..] {
        let d = reference
            .iter()
            .zip(values)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        assert!(
            d < 1e-4,
            "{backend:?} differs from {:?} by {d}",
            outputs[0].0
        );
    }
}

#[test]
fn class_prior_starts_at_the_class_pose_trains_and_round_trips() {
    let _serial = serial();
    let dev = device();
    dev.seed(5);
    let config = TopoFormerConfig {
        class_prior: true,
        ..TopoFormerConfig::tiny(15, 2)
    };
    let data = items(4, 9);
    let poses = topoformer_model::train::class_followers(&data, 2, 15, ClassPose::Mean).unwrap();
    assert_eq!((poses.len(), poses[0].len()), (2, 45));
    assert_ne!(poses[0], poses[1], "the two synthetic classes differ");
    // Untrained: every frame is exactly the class's pose, in both decodings.
    let model = TopoFormer::new(&config, &dev)
        .with_class_poses(&poses)
        .unwrap();
    // Poses that do not fit the network are refused.
    assert!(TopoFormer::new(&config, &dev)
        .with_class_poses(&poses[..1])
        .is_err());
    for class in 0..2 {
        let b = collate(&[(&data[class].prepared, class, (0, 9))], 2, &dev);
        for mode in [Decoding::Parallel, Decoding::Autoregressive] {
            let y = model.infer(&b.input, mode).into_data();
            for frame in y.as_slice::<f32>().unwrap().chunks(45) {
                let gap = frame
                    .iter()
                    .zip(&poses[class])
                    .map(|(a, b)| (a - b).abs())
                    .fold(0f32, f32::max);
                assert!(
                    gap < 1e-6,
                    "class {class}, {mode:?}: off the class pose by {gap}"
                );
            }
        }
    }
    // Training moves it, and the checkpoint (prior included) reloads to the same outputs.
    let dir = tempdir("classprior");
    let outputs = Outputs::beside(&dir.join("m.safetensors"));
    let options = TrainOptions {
        epochs: 2,
        batch_size: 2,
        learning_rate: 1e-3,
        window: 9,
        ..TrainOptions::default()
    };
    let report = train_without_validation(&config, &options, &data, &outputs, &dev);
    checkpoint::save(
        &outputs.checkpoint,
        &report.model,
        &meta(&config),
        Precision::F32,
    )
    .unwrap();
    let (loaded, m) = checkpoint::load(&outputs.checkpoint, &dev).unwrap();
    assert!(m.config.class_prior);
    let b = collate(&[(&data[0].prepared, 0, (0, 9))], 2, &dev);
    let trained = report.model.infer(&b.input, Decoding::Parallel).into_data();
    let reloaded = loaded.infer(&b.input, Decoding::Parallel).into_data();
    assert_eq!(
        trained.as_slice::<f32>().unwrap(),
        reloaded.as_slice::<f32>().unwrap()
    );
    let moved = trained
        .as_slice::<f32>()
        .unwrap()
        .iter()
        .zip(poses[0].iter().cycle())
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(
        moved > 1e-4,
        "training left the prediction at the class pose"
    );
}

#[test]
fn training_starts_the_class_prior_where_prior_start_says() {
    let _serial = serial();
    let dev = device();
    let config = TopoFormerConfig {
        class_prior: true,
        ..TopoFormerConfig::tiny(15, 2)
    };
    let data = items(4, 9);
    let pose = |kind| topoformer_model::train::class_followers(&data, 2, 15, kind).unwrap();
    let (mean, median) = (pose(ClassPose::Mean), pose(ClassPose::Median));
    let gap = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max)
    };
    assert!(
        gap(&mean[0], &median[0]) > 1e-3,
        "the synthetic class's mean and median poses should differ"
    );
    for (kind, expected) in [(ClassPose::Mean, &mean), (ClassPose::Median, &median)] {
        // One step at learning rate 0 leaves the network where training started it.
        let dir = tempdir("priorstart");
        let options = TrainOptions {
            learning_rate: 0.0,
            batch_size: 2,
            window: 9,
            max_steps: Some(1),
            prior_start: kind,
            ..TrainOptions::default()
        };
        let outputs = Outputs::beside(&dir.join("m.safetensors"));
        let report = train_without_validation(&config, &options, &data, &outputs, &dev);
        let b = collate(&[(&data[0].prepared, 0, (0, 9))], 2, &dev);
        let y = report.model.infer(&b.input, Decoding::Parallel).into_data();
        for frame in y.as_slice::<f32>().unwrap().chunks(45) {
            let off = gap(frame, &expected[0]);
            assert!(off < 1e-5, "{kind:?}: off the class pose by {off}");
        }
    }
}

/// A dropout scope's masks depend only on its seed and its own calls: the same seed gives
/// the same masks (also with another scope nested in between), the next call a new one; the
/// masks keep the expected share, scaled by `1 / keep`; outside autodiff it is the identity.
#[test]
fn dropout_masks_repeat_within_a_seeded_scope() {
    use topoformer_model::burn::nn::DropoutConfig;
    use topoformer_model::dropout::{apply, scoped};
    let values = |t: Tensor<2>| t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap();
    let ad = device().autodiff();
    let config = DropoutConfig::new(0.5).init();
    let ones = Tensor::<2>::ones([16, 64], &ad);
    let (first, second) = scoped(3, || {
        let first = values(apply(&config, ones.clone()));
        (first, values(apply(&config, ones.clone())))
    });
    let (again, after_nested) = scoped(3, || {
        let again = values(apply(&config, ones.clone()));
        let _other = scoped(4, || values(apply(&config, ones.clone())));
        (again, values(apply(&config, ones.clone())))
    });
    assert_eq!(first, again);
    assert_eq!(second, after_nested);
    assert_ne!(first, second);
    assert_ne!(first, scoped(4, || values(apply(&config, ones.clone()))));
    assert!(first.iter().all(|&v| v == 0.0 || v == 2.0));
    let kept = first.iter().filter(|&&v| v == 2.0).count();
    assert!((400..=624).contains(&kept), "kept {kept} of 1024");
    let plain = Tensor::<2>::ones([16, 64], &device());
    assert!(values(apply(&config, plain)).iter().all(|&v| v == 1.0));
}

/// A batch cut into shards (of unequal lengths, so with different padding) gives the loss
/// and, after an optimizer step, the model of the whole batch in one piece — for every loss.
#[test]
fn sharded_batch_gives_the_whole_batch_gradients() {
    use topoformer_model::burn::optim::SgdConfig;
    use topoformer_model::train::{batch_gradients, shard_batches, Loss, BATCH_SHARDS};
    let _serial = serial();
    let config = TopoFormerConfig::tiny(15, 2);
    let data = items(5, 12);
    let windows = [(0, 12), (2, 7), (1, 10), (0, 5), (3, 9)];
    let refs: Vec<_> = data
        .iter()
        .zip(windows)
        .map(|(it, w)| (&it.prepared, it.class, w))
        .collect();
    let ad = device().autodiff();
    ad.seed(21);
    let model = TopoFormer::new(&config, &ad);
    let whole = vec![collate(&refs, config.classes, &ad)];
    let shards = shard_batches(&refs, config.classes, &ad);
    assert_eq!(shards.len(), BATCH_SHARDS);
    let probe = collate(&refs, config.classes, &device());
    let after = |batches: &[topoformer_model::batch::Batch], loss: &Loss| {
        let (grads, value) = batch_gradients(&model, batches, false, loss, 1);
        let stepped = SgdConfig::new().init().step(0.5, model.clone(), grads);
        let out = stepped.valid().infer(&probe.input, Decoding::Parallel);
        (
            value,
            out.into_data()
                .convert::<f32>()
                .try_to_vec::<f32>()
                .unwrap(),
        )
    };
    let before = model
        .valid()
        .infer(&probe.input, Decoding::Parallel)
        .into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .unwrap();
    for loss in [
        Loss::Aligned { mpjpe_weight: 0.1 },
        Loss::RootRelative {
            root: 2,
            root_weight: 0.1,
        },
        Loss::Mpjpe,
    ] {
        let (loss_whole, out_whole) = after(&whole, &loss);
        let (loss_sharded, out_sharded) = after(&shards, &loss);
        assert!(
            (loss_whole - loss_sharded).abs() < 1e-5 * loss_whole.abs().max(1.0),
            "{loss:?}: loss {loss_whole} whole, {loss_sharded} sharded"
        );
        let gap = |a: &[f32], b: &[f32]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0f32, f32::max)
        };
        let moved = gap(&before, &out_whole);
        assert!(
            moved > 1e-3,
            "{loss:?}: the step should move the output ({moved})"
        );
        let differ = gap(&out_whole, &out_sharded);
        assert!(
            differ < 1e-3 * moved,
            "{loss:?}: sharded step differs by {differ} (the step moved {moved})"
        );
    }
}
