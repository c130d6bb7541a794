//! Per-epoch validation: the MPJPE and AME of the held-out sequences in the predictor's
//! windows.

use burn::tensor::Device;
use topoformer_core::skeleton::Layout;

use super::batches::Item;
use crate::batch::collate;
use crate::config::TopoFormerConfig;
use crate::error::Result;
use crate::network::{aligned_loss, mpjpe_loss, Decoding, TopoFormer};
use crate::predictor::window_starts;

/// Validation figures of one epoch (metres).
#[derive(Debug, Clone, Copy, Default)]
pub struct Validation {
    /// MPJPE with teacher forcing.
    pub teacher_forced: Option<f32>,
    /// MPJPE, parallel decoding.
    pub parallel: Option<f32>,
    /// MPJPE, autoregressive decoding.
    pub autoregressive: Option<f32>,
    /// AME (rigidly aligned MPJPE), autoregressive decoding.
    pub ame_autoregressive: Option<f32>,
    /// AME, parallel decoding.
    pub ame_parallel: Option<f32>,
}

/// Validation MPJPE (metres, normalised frame) with teacher forcing, parallel and
/// autoregressive decoding, and the AME of both decodings, over every frame of the held-out
/// sequences, in the windows the predictor predicts them in ([`window_starts`]: one when
/// the sequence fits the model's `max_frames`, else full windows that overlap by half),
/// each normalised on its own and scored whole — whatever the training window. (The
/// predictor cross-fades overlapping windows in the world frame; validation, in the
/// normalised frame, scores each window's frames as they come out of the network.)
pub fn validate(
    model: &TopoFormer,
    items: &[Item],
    layout: &Layout,
    config: &TopoFormerConfig,
    batch_size: usize,
    device: &Device,
) -> Result<Validation> {
    if items.is_empty() {
        return Ok(Validation::default());
    }
    let (mut tf, mut par, mut ar, mut n) = (0f64, 0f64, 0f64, 0f64);
    let (mut ame_par, mut ame_ar) = (0f64, 0f64);
    let window = config.max_frames.max(1);
    let mut pieces = Vec::new();
    for it in items {
        let t = it.prepared.features.nrows();
        for start in window_starts(t, window) {
            let piece = (start, t.min(start + window));
            let prepared = it.prepared.crop(layout, config, piece, piece)?;
            pieces.push((prepared, it.class, piece.1 - piece.0));
        }
    }
    for chunk in pieces.chunks(batch_size.max(1)) {
        let refs: Vec<_> = chunk
            .iter()
            .map(|(p, class, len)| (p, *class, (0, *len)))
            .collect();
        let b = collate(&refs, config.classes, device);
        // Each loss is a mean over the batch's real frames: weighted by their number, the
        // figures are means over every validation frame, whatever the batch size (weighted
        // by the batch's sequences, they changed with --batch-size for one network).
        let w = refs.iter().map(|(_, _, (_, len))| *len).sum::<usize>() as f64;
        let scalar = |t: burn::tensor::Tensor<1>| -> f64 {
            t.into_data()
                .convert::<f32>()
                .as_slice::<f32>()
                .map(|s| s[0] as f64)
                .unwrap_or(f64::NAN)
        };
        tf += w * scalar(mpjpe_loss(
            model.forward(&b.input, b.follower.clone(), false),
            b.follower.clone(),
            b.valid.clone(),
        ));
        // The aligned loss without its MPJPE term is the AME (frame-weighted in the batch).
        let ame = |prediction| aligned_loss(prediction, b.follower.clone(), b.valid.clone(), 0.0);
        let parallel = model.infer(&b.input, Decoding::Parallel);
        par += w * scalar(mpjpe_loss(
            parallel.clone(),
            b.follower.clone(),
            b.valid.clone(),
        ));
        ame_par += w * scalar(ame(parallel));
        let autoregressive = model.infer(&b.input, Decoding::Autoregressive);
        ar += w * scalar(mpjpe_loss(
            autoregressive.clone(),
            b.follower.clone(),
            b.valid.clone(),
        ));
        ame_ar += w * scalar(ame(autoregressive));
        n += w;
    }
    Ok(Validation {
        teacher_forced: Some((tf / n) as f32),
        parallel: Some((par / n) as f32),
        autoregressive: Some((ar / n) as f32),
        ame_autoregressive: Some((ame_ar / n) as f32),
        ame_parallel: Some((ame_par / n) as f32),
    })
}
