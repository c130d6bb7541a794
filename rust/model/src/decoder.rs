//! The Transformer decoder's full-sequence forward pass, over Burn's `TransformerDecoder`
//! weights (so modules, records and checkpoints are Burn's), with the project's dropout.
//!
//! It mirrors `TransformerDecoderLayer::forward` step for step (pre- or post-norm, Burn's
//! scaling, masking value and softmax), with one difference: the dropouts — on the
//! attention weights, after each sublayer and inside the feed-forward layer, where Burn puts
//! them — are [`crate::dropout::apply`], whose masks cost a fraction of Burn's. In eval mode
//! (no dropout) it equals Burn's decoder (`tests::equals_burns_decoder_without_dropout`).
//! [`crate::incremental`] runs the same layers one query row at a time.

use burn::nn::attention::MultiHeadAttention;
use burn::nn::transformer::{TransformerDecoder, TransformerDecoderLayer};
use burn::nn::{LayerNorm, Linear};
use burn::tensor::activation::{quiet_softmax, softmax};
use burn::tensor::{Bool, Tensor};

use crate::dropout;

/// Decodes `queries [B, T, N_d]` (positional encodings included) against the encoder
/// `memory [B, S, N_d]`: frame t attends to queries `0..=t` (causal) and to every memory
/// frame that is not padding (`memory_padding [B, S]`, `true` on padding).
pub fn forward(
    decoder: &TransformerDecoder,
    queries: Tensor<3>,
    memory: Tensor<3>,
    causal: Tensor<3, Bool>,
    memory_padding: Tensor<2, Bool>,
) -> Tensor<3> {
    decoder.layers.iter().fold(queries, |x, layer| {
        layer_forward(layer, x, memory.clone(), &causal, &memory_padding)
    })
}

fn layer_forward(
    layer: &TransformerDecoderLayer,
    x: Tensor<3>,
    memory: Tensor<3>,
    causal: &Tensor<3, Bool>,
    memory_padding: &Tensor<2, Bool>,
) -> Tensor<3> {
    let norm_first = layer.norm_first;
    let residual = |x: Tensor<3>| dropout::apply(&layer.dropout, x);

    // Causal self-attention.
    let input = if norm_first {
        layer.norm_3.forward(x.clone())
    } else {
        x.clone()
    };
    let sa = &layer.self_attn;
    let context = attend(
        sa,
        split_heads(sa, &sa.query, input.clone()),
        split_heads(sa, &sa.key, input.clone()),
        split_heads(sa, &sa.value, input),
        Masks {
            key_padding: None,
            causal: Some(causal.clone()),
        },
    );
    let mut x = x + residual(context);

    // Cross-attention to the encoder memory.
    let input = sublayer_input(norm_first, &layer.norm_1, &mut x);
    let ca = &layer.cross_attn;
    let context = attend(
        ca,
        split_heads(ca, &ca.query, input),
        split_heads(ca, &ca.key, memory.clone()),
        split_heads(ca, &ca.value, memory),
        Masks::padding(memory_padding.clone()),
    );
    let mut x = x + residual(context);

    // Position-wise feed-forward.
    let input = sublayer_input(norm_first, &layer.norm_2, &mut x);
    let ff = &layer.pwff;
    let hidden = dropout::apply(
        &ff.dropout,
        ff.activation.forward(ff.linear_inner.forward(input)),
    );
    let mut x = x + residual(ff.linear_outer.forward(hidden));
    if !norm_first {
        x = layer.norm_3.forward(x);
    }
    x
}

/// The input of the cross-attention or feed-forward sublayer whose LayerNorm is `norm`:
/// pre-norm normalises a copy of the residual stream `x`; post-norm normalises the stream
/// itself (closing the previous sublayer), which is then also the input.
pub(crate) fn sublayer_input(norm_first: bool, norm: &LayerNorm, x: &mut Tensor<3>) -> Tensor<3> {
    if norm_first {
        norm.forward(x.clone())
    } else {
        *x = norm.forward(x.clone());
        x.clone()
    }
}

/// `x [B, S, N_d]` through `linear`, split into heads: `[B, H, S, d_k]`.
pub(crate) fn split_heads(mha: &MultiHeadAttention, linear: &Linear, x: Tensor<3>) -> Tensor<4> {
    let [batch, frames, _] = x.dims();
    linear
        .forward(x)
        .reshape([batch, frames, mha.n_heads, mha.d_k])
        .swap_dims(1, 2)
}

/// What a query may not attend to.
pub(crate) struct Masks {
    /// `[B, S]`, `true` on key frames nobody attends to.
    pub key_padding: Option<Tensor<2, Bool>>,
    /// `[B, S_q, S]`, `true` where query row i may not see key j.
    pub causal: Option<Tensor<3, Bool>>,
}

impl Masks {
    pub(crate) fn none() -> Self {
        Self {
            key_padding: None,
            causal: None,
        }
    }

    pub(crate) fn padding(key_padding: Tensor<2, Bool>) -> Self {
        Self {
            key_padding: Some(key_padding),
            causal: None,
        }
    }
}

/// Scaled dot-product attention with `mha`'s scaling, masking value, softmax and attention
/// dropout: `query [B, H, S_q, d_k]`, `keys`/`values [B, H, S, d_k]` → `[B, S_q, N_d]` after
/// the output projection.
pub(crate) fn attend(
    mha: &MultiHeadAttention,
    query: Tensor<4>,
    keys: Tensor<4>,
    values: Tensor<4>,
    masks: Masks,
) -> Tensor<3> {
    let [batch, _, rows, _] = query.dims();
    let mut scores = query
        .matmul(keys.transpose())
        .div_scalar((mha.d_k as f32).sqrt());
    if let Some(padding) = masks.key_padding {
        let [b, s] = padding.dims();
        scores = scores.mask_fill(padding.reshape([b, 1, 1, s]), mha.min_float);
    }
    if let Some(causal) = masks.causal {
        let [b, r, s] = causal.dims();
        scores = scores.mask_fill(causal.reshape([b, 1, r, s]), mha.min_float);
    }
    let weights = if mha.quiet_softmax {
        quiet_softmax(scores, 3)
    } else {
        softmax(scores, 3)
    };
    let weights = dropout::apply(&mha.dropout, weights);
    let context = weights
        .matmul(values)
        .swap_dims(1, 2)
        .reshape([batch, rows, mha.d_model]);
    mha.output.forward(context)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::attention::generate_autoregressive_mask;
    use burn::nn::transformer::{TransformerDecoderConfig, TransformerDecoderInput};
    use burn::tensor::{Distribution, TensorData};

    use crate::backend::CpuBackend;

    /// Outside training (no dropout) the pass equals Burn's own decoder, post- and pre-norm,
    /// with a causal mask and memory padding.
    #[test]
    fn equals_burns_decoder_without_dropout() {
        let device = CpuBackend::default_backend().unwrap().device().unwrap();
        let (b, t, s, d) = (2usize, 5usize, 7usize, 16usize);
        for norm_first in [false, true] {
            let decoder = TransformerDecoderConfig::new(d, 32, 4, 2)
                .with_norm_first(norm_first)
                .init(&device);
            let queries = Tensor::<3>::random([b, t, d], Distribution::Normal(0.0, 1.0), &device);
            let memory = Tensor::<3>::random([b, s, d], Distribution::Normal(0.0, 1.0), &device);
            let padding = Tensor::<2, Bool>::from_data(
                TensorData::new(
                    (0..b * s)
                        .map(|n| n == 2 * s - 1 || n == 2 * s - 2)
                        .collect(),
                    [b, s],
                ),
                &device,
            );
            let causal = generate_autoregressive_mask(b, t, &device);
            let ours = forward(
                &decoder,
                queries.clone(),
                memory.clone(),
                causal.clone(),
                padding.clone(),
            );
            let burns = decoder.forward(
                TransformerDecoderInput::new(queries, memory)
                    .target_mask_attn(causal)
                    .memory_mask_pad(padding),
            );
            let gap = (ours - burns)
                .abs()
                .max()
                .into_data()
                .convert::<f32>()
                .as_slice::<f32>()
                .unwrap()[0];
            assert!(gap < 1e-5, "norm_first {norm_first}: gap {gap}");
        }
    }
}
