//! The training items and their batches: the shuffling RNG, the windows an epoch draws and
//! the frames each is normalised on, the loss, and a batch's shards, gradients and leader
//! noise.

use burn::module::Module;
use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::tensor::Device;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::batch::{collate, Batch};
use crate::dropout;
use crate::network::{aligned_loss, mpjpe_loss, pose_loss, root_relative_loss, TopoFormer};
use crate::prep::Prepared;

/// A small deterministic RNG (SplitMix64) for shuffling and window starts.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct SplitMix(pub u64);

impl SplitMix {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^ (z >> 31)
    }
    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// A standard normal draw (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = 1.0 - self.unit();
        let v = self.unit();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
    /// Fisher–Yates shuffle.
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            let j = self.below(i + 1);
            v.swap(i, j);
        }
    }
}

/// One prepared training item: the sequence and its class index.
#[derive(Debug, Clone)]
pub struct Item {
    /// Sequence id (for logs).
    pub id: String,
    /// Network inputs and the normalised follower.
    pub prepared: Prepared,
    /// Class index.
    pub class: usize,
}

/// The training loss (docs/model.md, "Loss").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    /// Eq. 3: MPJPE (Euclidean norm) of the absolute joints.
    Mpjpe,
    /// Root-relative MPJPE + `root_weight` × root error ([`root_relative_loss`]).
    RootRelative {
        /// Root joint index of the layout.
        root: usize,
        /// Weight of the root term.
        root_weight: f32,
    },
    /// Joint–joint distance-matrix error + `mpjpe_weight` × MPJPE ([`pose_loss`]).
    Distance {
        /// Weight of the MPJPE term.
        mpjpe_weight: f32,
    },
    /// Rigidly aligned MPJPE (AME) + `mpjpe_weight` × MPJPE ([`aligned_loss`]).
    Aligned {
        /// Weight of the MPJPE term.
        mpjpe_weight: f32,
    },
}

impl Loss {
    /// Evaluates the loss (metres).
    pub fn compute(
        &self,
        prediction: burn::tensor::Tensor<3>,
        target: burn::tensor::Tensor<3>,
        valid: burn::tensor::Tensor<2>,
    ) -> burn::tensor::Tensor<1> {
        match *self {
            Loss::Mpjpe => mpjpe_loss(prediction, target, valid),
            Loss::RootRelative { root, root_weight } => {
                root_relative_loss(prediction, target, valid, root, root_weight)
            }
            Loss::Distance { mpjpe_weight } => pose_loss(prediction, target, valid, mpjpe_weight),
            Loss::Aligned { mpjpe_weight } => aligned_loss(prediction, target, valid, mpjpe_weight),
        }
    }
}

/// A batch is cut into this many shards, whose forward and backward passes run
/// concurrently on the compute threads (Burn's operations alone keep the second core mostly
/// idle during training: docs/benchmarks.md). Fixed rather than the thread count, so that a
/// seeded run gives the same weights on any machine.
pub const BATCH_SHARDS: usize = 2;

/// Collates `items` into up to [`BATCH_SHARDS`] batches of consecutive items.
pub fn shard_batches(
    items: &[(&Prepared, usize, (usize, usize))],
    classes: usize,
    device: &Device,
) -> Vec<Batch> {
    items
        .chunks(items.len().div_ceil(BATCH_SHARDS).max(1))
        .map(|shard| collate(shard, classes, device))
        .collect()
}

/// The loss of one batch given as `shards`, and its gradients: each shard's loss weighted
/// by its share of the batch's real frames, so that the sum is the loss (and the summed
/// gradients the gradients) of the whole batch — every loss is a mean over real frames.
/// Shard k draws its dropout masks from the stream `seed + k`.
pub fn batch_gradients(
    model: &TopoFormer,
    shards: &[Batch],
    parallel: bool,
    loss: &Loss,
    seed: u64,
) -> (GradientsParams, f32) {
    let frames_in = |b: &Batch| b.lengths.iter().sum::<usize>();
    let frames = shards.iter().map(frames_in).sum::<usize>().max(1);
    let per_shard: Vec<(GradientsParams, f32)> = shards
        .par_iter()
        .enumerate()
        .map(|(k, shard)| {
            dropout::scoped(seed.wrapping_add(k as u64), || {
                // Fresh autodiff leaves for the parameters (same parameter ids): the shards'
                // graphs then share no node, so Burn keeps them apart instead of merging them
                // into one graph whose backward pass holds its lock against the other shard.
                let replica = model.clone().fork(&shard.valid.device());
                let share = frames_in(shard) as f32 / frames as f32;
                let pred = replica.forward(&shard.input, shard.follower.clone(), parallel);
                let value = loss
                    .compute(pred, shard.follower.clone(), shard.valid.clone())
                    .mul_scalar(share);
                let scalar = value
                    .clone()
                    .into_data()
                    .convert::<f32>()
                    .as_slice::<f32>()
                    .map(|s| s[0])
                    .unwrap_or(f32::NAN);
                (
                    GradientsParams::from_grads(value.backward(), &replica),
                    scalar,
                )
            })
        })
        .collect();
    let mut sum = GradientsAccumulator::new();
    let mut total = 0.0;
    for (grads, value) in per_shard {
        sum.accumulate(model, grads);
        total += value;
    }
    (sum.grads(), total)
}

/// Adds Gaussian noise of standard deviation `sigma` (metres) to the leader's pose
/// coordinates — the first `J·3` feature columns — of the real frames of `batch`.
pub fn jitter_leader(batch: &mut Batch, sigma: f32, rng: &mut SplitMix) {
    let [b, t, d] = batch.input.features.dims();
    let pose = d - topoformer_core::skeleton::INTRA_PAIRS;
    let mut noise = vec![0f32; b * t * d];
    for (n, &len) in batch.lengths.iter().enumerate() {
        for f in 0..len {
            for x in 0..pose {
                noise[(n * t + f) * d + x] = sigma * rng.normal() as f32;
            }
        }
    }
    let device = batch.input.features.device();
    let noise = burn::tensor::Tensor::<3>::from_data(
        burn::tensor::TensorData::new(noise, [b, t, d]),
        &device,
    );
    batch.input.features = batch.input.features.clone() + noise;
}

pub(super) fn windows(
    items: &[Item],
    window: usize,
    rng: &mut SplitMix,
) -> Vec<(usize, (usize, usize))> {
    items
        .iter()
        .enumerate()
        .map(|(i, it)| {
            let t = it.prepared.features.nrows();
            let len = t.min(window);
            let start = if t > len { rng.below(t - len + 1) } else { 0 };
            (i, (start, len))
        })
        .collect()
}

/// The frames a training window `frames` of a sequence of `frames_in_sequence` frames is
/// normalised on: the whole sequence when the model predicts it in one window (`window`,
/// its `max_frames`), else the `window` frames centred on it, within the sequence — a
/// window of the length the predictor normalises and predicts in (a window of a longer
/// sequence used to be a slice of the whole sequence's normalisation, a frame inference
/// never gives).
pub fn prediction_window_around(
    frames: (usize, usize),
    frames_in_sequence: usize,
    window: usize,
) -> (usize, usize) {
    if frames_in_sequence <= window {
        return (0, frames_in_sequence);
    }
    let centre = (frames.0 + frames.1) / 2;
    let start = centre
        .saturating_sub(window / 2)
        .min(frames_in_sequence - window);
    (start, start + window)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A training window of a sequence the model predicts in one window is normalised on
    /// the whole sequence (as before); of a longer one, on a full prediction window that
    /// holds it.
    #[test]
    fn training_windows_are_normalised_on_a_prediction_window_that_holds_them() {
        assert_eq!(prediction_window_around((3, 11), 46, 128), (0, 46));
        assert_eq!(prediction_window_around((0, 128), 128, 128), (0, 128));
        assert_eq!(prediction_window_around((100, 164), 300, 128), (68, 196));
        for t in [129, 200, 1000] {
            for len in [1, 2, 63, 64, 127, 128] {
                for start in 0..=t - len {
                    let (a, b) = prediction_window_around((start, start + len), t, 128);
                    assert!(b - a == 128 && a <= start && start + len <= b && b <= t);
                }
            }
        }
    }
}
