//! Inverted dropout with a counter-based mask.
//!
//! Burn's `Dropout::forward` draws its mask from the backend's ChaCha RNG, one `f64` per
//! element, and applies it in two multiplications (mask, then `1 / keep`); switching it back
//! in makes a training step at batch 6 10–32 % slower (docs/benchmarks.md). Here the mask is
//! SplitMix64 of (call, element index) — two 32-bit draws per 64-bit hash — already holding
//! `0` or `1 / keep`, and it is applied in one multiplication.
//!
//! The masks follow a stream of calls. Training runs each shard of a batch inside
//! [`scoped`] with a seed drawn from the run's RNG, so a seeded run is reproducible even with
//! the shards on different threads, in any order. Outside a scope a process-global stream
//! is used.
//!
//! The network's modules keep Burn's `Dropout` (its probability and train/eval flag, which
//! `Module::valid()` switches off) as their configuration; [`apply`] reads it.

use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use burn::nn::Dropout;
use burn::tensor::{Tensor, TensorData};

use crate::train::SplitMix;

static GLOBAL_STREAM: AtomicU64 = AtomicU64::new(0x5EED_D40B_0075_0001);

thread_local! {
    /// The stream of the innermost [`scoped`] call running on this thread.
    static SCOPED_STREAM: Cell<Option<u64>> = const { Cell::new(None) };
}

/// Runs `f` with its own mask stream started at `seed`: the masks `f` draws depend only on
/// `seed` and the order of its own dropout calls. Scopes nest (the outer stream resumes
/// afterwards), which also covers rayon running another scoped job on this thread while `f`
/// waits.
pub fn scoped<R>(seed: u64, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<u64>);
    impl Drop for Restore {
        fn drop(&mut self) {
            SCOPED_STREAM.with(|s| s.set(self.0));
        }
    }
    let _restore = Restore(SCOPED_STREAM.with(|s| s.replace(Some(mix(seed)))));
    f()
}

/// The next call's key: from the innermost scope on this thread, else the global stream.
fn next_key() -> u64 {
    let scoped = SCOPED_STREAM.with(|s| {
        let current = s.get();
        s.set(current.map(|n| n.wrapping_add(1)));
        current
    });
    mix(scoped.unwrap_or_else(|| GLOBAL_STREAM.fetch_add(1, Ordering::Relaxed)))
}

/// SplitMix64's output for state `z`: a well-mixed 64-bit hash of a counter.
fn mix(z: u64) -> u64 {
    SplitMix(z).next_u64()
}

/// `n` mask values: `1 / keep` with probability `keep`, else `0`, drawn from `key`'s stream.
fn mask_values(n: usize, keep: f64, key: u64) -> Vec<f32> {
    let threshold = (keep * 4_294_967_296.0).round().min(u32::MAX as f64) as u32;
    let scale = (1.0 / keep) as f32;
    let pick = |bits: u32| if bits < threshold { scale } else { 0.0 };
    let mut out = Vec::with_capacity(n);
    for pair in 0..n.div_ceil(2) {
        let bits = mix(key.wrapping_add(pair as u64));
        out.push(pick(bits as u32));
        if out.len() < n {
            out.push(pick((bits >> 32) as u32));
        }
    }
    out
}

/// `config`'s dropout applied to `x`: the identity outside training (module in eval mode,
/// a device without autodiff, or probability 0), else `x` times a fresh mask.
pub fn apply<const D: usize>(config: &Dropout, x: Tensor<D>) -> Tensor<D> {
    if !config.training.is_enabled() || !x.device().is_autodiff() || config.prob == 0.0 {
        return x;
    }
    let keep = 1.0 - config.prob;
    let key = next_key();
    let shape = x.shape();
    let mask = Tensor::<D>::from_data(
        TensorData::new(mask_values(shape.num_elements(), keep, key), shape),
        &x.device(),
    );
    x * mask
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masks_keep_the_right_share_and_scale_it() {
        let values = mask_values(200_001, 0.9, mix(1));
        assert_eq!(values.len(), 200_001);
        let kept = values.iter().filter(|&&v| v != 0.0).count() as f64 / values.len() as f64;
        assert!((kept - 0.9).abs() < 0.003, "kept {kept}");
        assert!(values
            .iter()
            .all(|&v| v == 0.0 || (v - 1.0 / 0.9).abs() < 1e-6));
        // The mean is preserved (inverted dropout).
        let mean = values.iter().map(|&v| v as f64).sum::<f64>() / values.len() as f64;
        assert!((mean - 1.0).abs() < 0.005, "mean {mean}");
    }

    #[test]
    fn keys_give_different_masks_and_the_same_key_the_same_mask() {
        let a = mask_values(64, 0.5, mix(7));
        assert_ne!(a, mask_values(64, 0.5, mix(8)));
        assert_eq!(a, mask_values(64, 0.5, mix(7)));
    }
}
