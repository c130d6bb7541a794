//! Collating prepared sequences into padded tensor batches.

use burn::tensor::{Bool, Device, Int, Tensor, TensorData};

use crate::network::ModelInput;
use crate::prep::Prepared;

/// A padded batch: inputs, and (for training) the normalised follower and the validity mask.
#[derive(Debug, Clone)]
pub struct Batch {
    /// Network inputs.
    pub input: ModelInput,
    /// Normalised follower `[B, T, J·3]` (zeros where absent or padded).
    pub follower: Tensor<3>,
    /// `[B, T]`: 1 for real frames, 0 for padding.
    pub valid: Tensor<2>,
    /// Real frame count per item.
    pub lengths: Vec<usize>,
}

/// Collates `items` (each with a class index) into a batch padded to the longest item.
///
/// `window` = `(start, len)` per item selects frames `start..start + len` of it.
pub fn collate(
    items: &[(&Prepared, usize, (usize, usize))],
    classes: usize,
    device: &Device,
) -> Batch {
    let b = items.len();
    let t = items
        .iter()
        .map(|(_, _, (_, l))| *l)
        .max()
        .unwrap_or(1)
        .max(1);
    let d = items[0].0.features.ncols();
    let jv = d - topoformer_core::skeleton::INTRA_PAIRS;
    let mut features = vec![0f32; b * t * d];
    let mut follower = vec![0f32; b * t * jv];
    let mut valid = vec![0f32; b * t];
    let mut padding = vec![true; b * t];
    let mut buckets = vec![0i64; b * t * t];
    let mut class = vec![0f32; b * classes];
    let mut lengths = Vec::with_capacity(b);
    for (n, (p, c, (start, len))) in items.iter().enumerate() {
        class[n * classes + c] = 1.0;
        lengths.push(*len);
        for f in 0..*len {
            let src = start + f;
            for x in 0..d {
                features[(n * t + f) * d + x] = p.features[[src, x]];
            }
            if let Some(fol) = &p.follower {
                for x in 0..jv {
                    follower[(n * t + f) * jv + x] = fol[[src, x]];
                }
            }
            valid[n * t + f] = 1.0;
            padding[n * t + f] = false;
            for g in 0..*len {
                buckets[(n * t + f) * t + g] = p.buckets[[src, start + g]];
            }
        }
    }
    Batch {
        input: ModelInput {
            features: Tensor::from_data(TensorData::new(features, [b, t, d]), device),
            class: Tensor::from_data(TensorData::new(class, [b, classes]), device),
            buckets: Tensor::<3, Int>::from_data(TensorData::new(buckets, [b, t, t]), device),
            padding: Tensor::<2, Bool>::from_data(TensorData::new(padding, [b, t]), device),
        },
        follower: Tensor::from_data(TensorData::new(follower, [b, t, jv]), device),
        valid: Tensor::from_data(TensorData::new(valid, [b, t]), device),
        lengths,
    }
}
