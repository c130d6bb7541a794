//! The fused parallel-decoding path equals the Burn forward pass.

use burn::tensor::Device;
use topoformer_core::skeleton::KINECT15;
use topoformer_model::batch::collate;
use topoformer_model::checkpoint;
use topoformer_model::config::{Ablation, TopoFormerConfig};
use topoformer_model::fused::FusedParallel;
use topoformer_model::network::{Decoding, TopoFormer};
use topoformer_model::prep::prepare;
use topoformer_model::{on_compute_thread, CpuBackend};

fn device() -> Device {
    CpuBackend::default_backend().unwrap().device().unwrap()
}

/// Largest difference (metres, normalised frame) between the two paths on a swaying leader
/// of `frames` frames; `None` where the fused path does not cover the network. Measured
/// gaps are below 1e-6 (float rounding); the tolerance, 1e-5, is below the effect of any
/// single term — leaving out the srRPE key-table term moves the output by 1.8e-4 on the
/// tiny network and 2.9e-5 on the shipped one.
fn gap(model: &TopoFormer, config: &TopoFormerConfig, frames: usize, class: usize) -> Option<f32> {
    let dev = device();
    let lead = topoformer_core::datasets::synthetic::swinging_motion(&KINECT15, frames, 0.2);
    let prepared = prepare(&KINECT15, lead.view(), None, config).unwrap();
    let batch = collate(&[(&prepared, class, (0, frames))], config.classes, &dev);
    let burn = model
        .infer(&batch.input, Decoding::Parallel)
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .unwrap();
    let fused = FusedParallel::new(model)?;
    let (features, _) = prepared
        .features
        .as_standard_layout()
        .to_owned()
        .into_raw_vec_and_offset();
    let (buckets, _) = prepared
        .buckets
        .as_standard_layout()
        .to_owned()
        .into_raw_vec_and_offset();
    let out = on_compute_thread(|| fused.predict(&features, frames, &buckets, class));
    assert_eq!(out.len(), burn.len());
    let scale = burn.iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(
        scale > 1e-3,
        "a degenerate (constant zero) output proves nothing"
    );
    Some(
        out.iter()
            .zip(&burn)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max),
    )
}

#[test]
fn fused_parallel_decoding_equals_burn_for_every_ablation() {
    let dev = device();
    for ablation in Ablation::ALL {
        for class_prior in [false, true] {
            let config = ablation.apply(TopoFormerConfig {
                class_prior,
                ..TopoFormerConfig::tiny(15, 3)
            });
            dev.seed(3);
            // Freshly initialised: random output layer, class prior (if any) at zero.
            let model = TopoFormer::new(&config, &dev);
            match gap(&model, &config, 11, 2) {
                Some(g) => assert!(g < 1e-5, "{ablation:?}, prior {class_prior}: gap {g}"),
                None => assert_eq!(ablation, Ablation::MlpPe, "{ablation:?} should be covered"),
            }
        }
    }
}

#[test]
fn fused_parallel_decoding_equals_burn_on_the_shipped_checkpoint() {
    // The trained paper-size network with its class prior, at two lengths.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../models/topoformer-sbu.safetensors");
    let (model, meta) = checkpoint::load(&path, &device()).unwrap();
    assert!(meta.config.class_prior);
    for (frames, class) in [(40, 4), (7, 0)] {
        let g = gap(&model, &meta.config, frames, class).expect("the shipped network is covered");
        assert!(g < 1e-5, "{frames} frames: gap {g} m");
    }
}
