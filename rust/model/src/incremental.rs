//! Autoregressive decoding with a key/value cache.
//!
//! Burn's `TransformerDecoder::forward_autoregressive_inference` caches the linear
//! projections but still attends with every query row at every step, so decoding `T` frames
//! costs `O(T³)`: 3 s for a 10-second clip (150 frames) on this project's 2-core reference
//! machine. Here each step feeds only the newest query row through the decoder's own layers
//! (the same `Linear`, `LayerNorm` and feed-forward modules, so the weights and checkpoints are
//! unchanged): self-attention reads the cached keys and values of the earlier frames, and
//! cross-attention reads keys and values of the encoder memory projected once. The result
//! equals the full teacher-forced pass on the same queries (tested in `tests/network.rs`).
//!
//! Inference only: the attention helpers are [`crate::decoder`]'s, whose dropout is off
//! outside training.

use burn::nn::transformer::{TransformerDecoder, TransformerDecoderLayer};
use burn::tensor::{Bool, Tensor};

use crate::decoder::{attend, split_heads, sublayer_input, Masks};

/// The cached keys and values of one decoder layer, `[B, H, S, d_k]` each.
struct LayerCache {
    self_keys: Option<Tensor<4>>,
    self_values: Option<Tensor<4>>,
    memory_keys: Tensor<4>,
    memory_values: Tensor<4>,
}

/// A decoder primed with the encoder memory, fed one query row per frame.
pub struct IncrementalDecoder<'a> {
    decoder: &'a TransformerDecoder,
    caches: Vec<LayerCache>,
    memory_padding: Tensor<2, Bool>,
}

impl<'a> IncrementalDecoder<'a> {
    /// Projects `memory [B, T, N_d]` into every layer's cross-attention keys and values.
    /// `memory_padding [B, T]` is `true` on padding frames (never attended to).
    pub fn new(
        decoder: &'a TransformerDecoder,
        memory: Tensor<3>,
        memory_padding: Tensor<2, Bool>,
    ) -> Self {
        let caches = decoder
            .layers
            .iter()
            .map(|layer| {
                let mha = &layer.cross_attn;
                LayerCache {
                    self_keys: None,
                    self_values: None,
                    memory_keys: split_heads(mha, &mha.key, memory.clone()),
                    memory_values: split_heads(mha, &mha.value, memory.clone()),
                }
            })
            .collect();
        Self {
            decoder,
            caches,
            memory_padding,
        }
    }

    /// Decodes the next frame: `query [B, 1, N_d]` (its positional encoding included) →
    /// the decoder output `[B, 1, N_d]` for that frame, which attends to every earlier query.
    pub fn step(&mut self, query: Tensor<3>) -> Tensor<3> {
        let mut x = query;
        for (layer, cache) in self.decoder.layers.iter().zip(self.caches.iter_mut()) {
            x = layer_step(layer, cache, x, &self.memory_padding);
        }
        x
    }
}

/// One decoder layer on one query row, mirroring `TransformerDecoderLayer::forward`
/// (pre- or post-norm) without dropout.
fn layer_step(
    layer: &TransformerDecoderLayer,
    cache: &mut LayerCache,
    x: Tensor<3>,
    memory_padding: &Tensor<2, Bool>,
) -> Tensor<3> {
    let norm_first = layer.norm_first;

    // Self-attention over this frame and the cached earlier ones (causal by construction).
    let input = if norm_first {
        layer.norm_3.forward(x.clone())
    } else {
        x.clone()
    };
    let sa = &layer.self_attn;
    let query = split_heads(sa, &sa.query, input.clone());
    let keys = append(
        cache.self_keys.take(),
        split_heads(sa, &sa.key, input.clone()),
    );
    let values = append(cache.self_values.take(), split_heads(sa, &sa.value, input));
    let context = attend(sa, query, keys.clone(), values.clone(), Masks::none());
    cache.self_keys = Some(keys);
    cache.self_values = Some(values);
    let mut x = x + context;

    // Cross-attention to the encoder memory.
    let input = sublayer_input(norm_first, &layer.norm_1, &mut x);
    let ca = &layer.cross_attn;
    let query = split_heads(ca, &ca.query, input);
    let context = attend(
        ca,
        query,
        cache.memory_keys.clone(),
        cache.memory_values.clone(),
        Masks::padding(memory_padding.clone()),
    );
    let mut x = x + context;

    // Position-wise feed-forward.
    let input = sublayer_input(norm_first, &layer.norm_2, &mut x);
    let mut x = x + layer.pwff.forward(input);
    if !norm_first {
        x = layer.norm_3.forward(x);
    }
    x
}

fn append(cached: Option<Tensor<4>>, new: Tensor<4>) -> Tensor<4> {
    match cached {
        Some(cached) => Tensor::cat(vec![cached, new], 2),
        None => new,
    }
}
