//! The TopoFormer network (paper section 3): TST block → 6 SR-MSA blocks → Transformer decoder.
//!
//! All tensors are batch-first. Shapes: `B` batch, `T` frames, `D` frame features
//! (`J × 3 + 15`), `C` classes, `N_d` model width, `H` heads, `N_h = N_d / H`, `K` srRPE
//! buckets (`beta + 1`).

use burn::module::{Module, Param};
use burn::nn::attention::generate_autoregressive_mask;
use burn::nn::transformer::{
    TransformerDecoder, TransformerDecoderConfig, TransformerDecoderInput,
};
use burn::nn::{
    Dropout, DropoutConfig, Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig,
};
use burn::tensor::activation::{relu, softmax};
use burn::tensor::{Bool, Device, Distribution, IndexingUpdateOp, Int, Tensor, TensorData};

use crate::config::{MlpInit, RelativeEncoding, TopoFormerConfig};
use crate::error::ModelError;
use crate::incremental::IncrementalDecoder;
use crate::{decoder, dropout};

/// One batch of network inputs (everything is derived from the leader and the class label).
#[derive(Debug, Clone)]
pub struct ModelInput {
    /// Per-frame features `[B, T, D]`: normalised leader pose then its 15 intra-person GLIs.
    pub features: Tensor<3>,
    /// Class one-hot `[B, C]`.
    pub class: Tensor<2>,
    /// srRPE bucket of every frame pair `[B, T, T]` in `0..K`.
    pub buckets: Tensor<3, Int>,
    /// Padding mask `[B, T]`, `true` where the frame is padding.
    pub padding: Tensor<2, Bool>,
}

/// How the decoder is driven at inference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Decoding {
    /// One frame at a time from the learned start token, each predicted pose becoming the next
    /// query (the way the decoder is trained with teacher forcing).
    Autoregressive,
    /// One pass: every query is the learned start token (plus its positional encoding).
    Parallel,
}

impl Decoding {
    /// Parses `autoregressive` / `parallel`.
    pub fn parse(name: &str) -> Option<Decoding> {
        match name {
            "autoregressive" | "ar" => Some(Decoding::Autoregressive),
            "parallel" => Some(Decoding::Parallel),
            _ => None,
        }
    }

    /// The lowercase name.
    pub fn as_str(self) -> &'static str {
        match self {
            Decoding::Autoregressive => "autoregressive",
            Decoding::Parallel => "parallel",
        }
    }
}

/// NeRF positional encoding γ(p) = (p, sin(2^k π p), cos(2^k π p))_{k<L}, applied elementwise
/// to the last axis: `[.., n] → [.., n (1 + 2L)]`.
pub fn nerf_encoding<const D: usize>(x: Tensor<D>, frequencies: usize) -> Tensor<D> {
    let mut parts = vec![x.clone()];
    for k in 0..frequencies {
        let scaled = x
            .clone()
            .mul_scalar(std::f32::consts::PI * (1u32 << k) as f32);
        parts.push(scaled.clone().sin());
        parts.push(scaled.cos());
    }
    Tensor::cat(parts, D - 1)
}

/// Standard sinusoidal positional encoding `[T, d]` (Vaswani et al.).
pub fn sinusoidal(frames: usize, d: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(
        TensorData::new(sinusoidal_values(frames, d), [frames, d]),
        device,
    )
}

/// The values of [`sinusoidal`], row-major `[T, d]`.
pub fn sinusoidal_values(frames: usize, d: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(frames * d);
    for t in 0..frames {
        for i in 0..d {
            let k = (i / 2) as f32;
            let angle = t as f32 / 10000f32.powf(2.0 * k / d as f32);
            v.push(if i % 2 == 0 { angle.sin() } else { angle.cos() });
        }
    }
    v
}

/// A stack of Linear + ReLU layers.
#[derive(Module, Debug)]
pub struct Mlp {
    pub(crate) layers: Vec<Linear>,
}

impl Mlp {
    /// `widths = [in, h1, ..., out]`; every layer is followed by ReLU when `relu_last`, all
    /// but the last otherwise.
    ///
    /// `init`: see [`MlpInit`] (the default uniform init silenced the TST's input).
    pub fn new(widths: &[usize], init: MlpInit, device: &Device) -> Self {
        let layers = widths
            .windows(2)
            .map(|w| match init {
                MlpInit::Uniform => LinearConfig::new(w[0], w[1]).init(device),
                MlpInit::He => {
                    let mut layer = LinearConfig::new(w[0], w[1])
                        .with_initializer(Initializer::KaimingNormal {
                            gain: std::f64::consts::SQRT_2,
                            fan_out_only: false,
                        })
                        .init(device);
                    layer.bias = layer.bias.map(|b| Param::from_tensor(b.val().zeros_like()));
                    layer
                }
            })
            .collect();
        Self { layers }
    }

    /// Applies the layers; `relu_last` also rectifies the output.
    pub fn forward<const D: usize>(&self, mut x: Tensor<D>, relu_last: bool) -> Tensor<D> {
        let n = self.layers.len();
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(x);
            if i + 1 < n || relu_last {
                x = relu(x);
            }
        }
        x
    }
}

/// The Topology-aware Spatio-Temporal block and the embedding around it (section 3.2 and
/// figure 2): `[TST(TPE ‖ FPE) ‖ class] ‖ sinusoidal PE → Linear → N_d`.
#[derive(Module, Debug)]
pub struct TstEmbedding {
    /// The 8-layer MLP (or, for the "no TST" ablation, one linear layer of the pose).
    pub(crate) mlp: Mlp,
    pub(crate) project: Linear,
    pub(crate) enabled: bool,
    pub(crate) frequencies: usize,
    pub(crate) pose_values: usize,
    pub(crate) max_frames: usize,
    pub(crate) d_model: usize,
}

impl TstEmbedding {
    fn new(c: &TopoFormerConfig, device: &Device) -> Self {
        let l = c.tst.pe_frequencies;
        let mlp = if c.tst.enabled {
            let input = (1 + 2 * l) + c.frame_features() * (1 + 2 * l);
            let mut widths = vec![input];
            widths.extend(std::iter::repeat_n(c.tst.hidden, c.tst.hidden_layers));
            widths.push(c.tst.output);
            Mlp::new(&widths, c.mlp_init, device)
        } else {
            Mlp::new(&[c.joints * 3, c.tst.output], c.mlp_init, device)
        };
        let project =
            LinearConfig::new(c.tst.output + c.classes + c.d_model, c.d_model).init(device);
        Self {
            mlp,
            project,
            enabled: c.tst.enabled,
            frequencies: l,
            pose_values: c.joints * 3,
            max_frames: c.max_frames,
            d_model: c.d_model,
        }
    }

    /// `features [B, T, D]`, `class [B, C]` → `[B, T, N_d]`.
    pub fn forward(&self, features: Tensor<3>, class: Tensor<2>) -> Tensor<3> {
        let [b, t, d] = features.dims();
        let device = features.device();
        let tst = if self.enabled {
            // TPE: the frame index 1..T scaled to (0, 1] by the longest window.
            let index: Vec<f32> = (1..=t).map(|i| i as f32 / self.max_frames as f32).collect();
            let index = Tensor::<1>::from_data(TensorData::new(index, [t]), &device)
                .reshape([1, t, 1])
                .expand([b, t, 1]);
            let tpe = nerf_encoding(index, self.frequencies);
            let fpe = nerf_encoding(features, self.frequencies);
            self.mlp.forward(Tensor::cat(vec![tpe, fpe], 2), true)
        } else {
            let pose = features.narrow(2, 0, self.pose_values.min(d));
            self.mlp.forward(pose, false)
        };
        let [_, c] = class.dims();
        let class = class.reshape([b, 1, c]).expand([b, t, c]);
        let pe = sinusoidal(t, self.d_model, &device)
            .reshape([1, t, self.d_model])
            .expand([b, t, self.d_model]);
        self.project.forward(Tensor::cat(vec![tst, class, pe], 2))
    }
}

/// The srRPE buckets of a batch laid out for the lookups of every SR-MSA block, built once
/// per forward pass.
///
/// Each lookup is a gather or scatter along the bucket axis of a `[B, H, T, ·]` tensor. They
/// run on 2-D views `[B·H·T, ·]` with contiguous index matrices because the CPU backends'
/// 2-D gather/scatter is a row loop, while their N-d path decomposes every element's
/// coordinates and re-materialises the head-expanded indices on every call (a sixth of the
/// parallel forward pass, docs/benchmarks.md).
pub struct BucketIndex {
    /// `[B·H·T, T]`: row `(b, h, i)` holds `b(i, j)` for every key frame `j`.
    by_query: Tensor<2, Int>,
    /// `[B·H·T, T]`: row `(b, h, j)` holds `b(i, j)` for every query frame `i`.
    by_key: Tensor<2, Int>,
    dims: [usize; 3],
}

impl BucketIndex {
    /// `buckets [B, T, T]` expanded over `heads`.
    pub fn new(buckets: &Tensor<3, Int>, heads: usize) -> Self {
        let [b, t, _] = buckets.dims();
        let rows = |x: Tensor<3, Int>| {
            x.unsqueeze_dim::<4>(1)
                .expand([b, heads, t, t])
                .reshape([b * heads * t, t])
        };
        Self {
            by_query: rows(buckets.clone()),
            by_key: rows(buckets.clone().swap_dims(1, 2)),
            dims: [b, heads, t],
        }
    }

    /// `per_bucket [B, H, T, K]`, a value per query frame `i` and bucket → `[B, H, T, T]`
    /// holding `per_bucket[i, b(i, j)]` at `(i, j)`.
    fn by_query(&self, per_bucket: Tensor<4>) -> Tensor<4> {
        self.gather(per_bucket, &self.by_query)
    }

    /// `per_bucket [B, H, T, K]`, a value per key frame `j` and bucket → `[B, H, T, T]`
    /// holding `per_bucket[j, b(i, j)]` at `(i, j)`.
    fn by_key(&self, per_bucket: Tensor<4>) -> Tensor<4> {
        self.gather(per_bucket, &self.by_key).swap_dims(2, 3)
    }

    /// Row `r` of `per_bucket`'s 2-D view picked at the buckets of `index`'s row `r`.
    fn gather(&self, per_bucket: Tensor<4>, index: &Tensor<2, Int>) -> Tensor<4> {
        let [b, h, t] = self.dims;
        let k = per_bucket.dims()[3];
        per_bucket
            .reshape([b * h * t, k])
            .gather(1, index.clone())
            .reshape([b, h, t, t])
    }

    /// `weights [B, H, T, T]` → `[B, H, T, K]`: for every query row, the sum of its weights
    /// per bucket of `b(i, j)`.
    fn sum_per_bucket(&self, weights: Tensor<4>, buckets: usize) -> Tensor<4> {
        let [b, h, t] = self.dims;
        Tensor::<2>::zeros([b * h * t, buckets], &weights.device())
            .scatter(
                1,
                self.by_query.clone(),
                weights.reshape([b * h * t, t]),
                IndexingUpdateOp::Add,
            )
            .reshape([b, h, t, buckets])
    }
}

/// Spatial Relation-aware Multi-head Self-Attention (section 3.4), contextual iRPE form.
#[derive(Module, Debug)]
pub struct SrMsa {
    pub(crate) query: Linear,
    pub(crate) key: Linear,
    pub(crate) value: Linear,
    pub(crate) output: Linear,
    /// srRPE lookup tables `[K, N_h]`, shared by the heads of this block.
    pub(crate) table_q: Option<Param<Tensor<2>>>,
    pub(crate) table_k: Option<Param<Tensor<2>>>,
    pub(crate) table_v: Option<Param<Tensor<2>>>,
    /// MLP positional encoding of the pose (ablation).
    pub(crate) mlp_pe: Option<Mlp>,
    pub(crate) dropout: Dropout,
    pub(crate) heads: usize,
}

impl SrMsa {
    fn new(c: &TopoFormerConfig, device: &Device) -> Self {
        let d = c.d_model;
        let heads = c.encoder.heads;
        let dh = d / heads;
        let k = c.encoder.srrpe.buckets();
        let table = |on: bool| {
            on.then(|| {
                Param::from_tensor(Tensor::random(
                    [k, dh],
                    Distribution::Normal(0.0, 0.02),
                    device,
                ))
            })
        };
        let (tq, tk, tv, mlp_pe) = match c.encoder.relative {
            RelativeEncoding::SrRpe { query, key, value } => {
                (table(query), table(key), table(value), None)
            }
            RelativeEncoding::MlpPe => (
                None,
                None,
                None,
                Some(Mlp::new(
                    &[c.joints * 3, c.encoder.mlp_pe_hidden, dh],
                    c.mlp_init,
                    device,
                )),
            ),
            RelativeEncoding::None => (None, None, None, None),
        };
        Self {
            query: LinearConfig::new(d, d).init(device),
            key: LinearConfig::new(d, d).init(device),
            value: LinearConfig::new(d, d).init(device),
            output: LinearConfig::new(d, d).init(device),
            table_q: tq,
            table_k: tk,
            table_v: tv,
            mlp_pe,
            dropout: DropoutConfig::new(c.dropout).init(),
            heads,
        }
    }

    fn split_heads(&self, x: Tensor<3>) -> Tensor<4> {
        let [b, t, d] = x.dims();
        x.reshape([b, t, self.heads, d / self.heads])
            .swap_dims(1, 2)
    }

    /// `x [B, T, N_d]`; `index`: the srRPE buckets prepared once per forward pass;
    /// `pose [B, T, J·3]`; `key_padding [B, H, T, T]` → `[B, T, N_d]`.
    pub fn forward(
        &self,
        x: Tensor<3>,
        index: &BucketIndex,
        pose: Tensor<3>,
        key_padding: Tensor<4, Bool>,
    ) -> Tensor<3> {
        let [b, t, d] = x.dims();
        let dh = d / self.heads;
        let q = self.split_heads(self.query.forward(x.clone()));
        let k = self.split_heads(self.key.forward(x.clone()));
        let v = self.split_heads(self.value.forward(x));

        // attn_ij = q_i · k_j + proximal bias_ij
        let mut scores = q.clone().matmul(k.clone().swap_dims(2, 3));
        if let Some(table) = &self.table_q {
            // q_i · r^q_{b(i,j)}: project q on every bucket once, then gather per (i, j).
            let qr = q.clone().matmul(table.val().transpose().unsqueeze::<4>());
            scores = scores + index.by_query(qr);
        }
        if let Some(table) = &self.table_k {
            // k_j · r^k_{b(i,j)}: project k on every bucket once, then gather per (i, j).
            let kr = k.clone().matmul(table.val().transpose().unsqueeze::<4>());
            scores = scores + index.by_key(kr);
        }
        if let Some(mlp) = &self.mlp_pe {
            // e_i = MLP(pose_i); bias_ij = q_i · e_j + k_j · e_i
            let e = mlp.forward(pose, false).unsqueeze_dim::<4>(1); // [B, 1, T, N_h]
            let qe = q.matmul(e.clone().swap_dims(2, 3));
            let ek = e.clone().matmul(k.swap_dims(2, 3));
            scores = scores + qe + ek;
        }
        let scores = scores
            .div_scalar((dh as f32).sqrt())
            .mask_fill(key_padding, -1.0e9);
        let attn = dropout::apply(&self.dropout, softmax(scores, 3));

        let mut y = attn.clone().matmul(v);
        if let Some(table) = &self.table_v {
            // Σ_j a_ij r^v_{b(i,j)} = Σ_k (Σ_{j: b(i,j)=k} a_ij) r^v_k
            let per_bucket = index.sum_per_bucket(attn, table.val().dims()[0]);
            y = y + per_bucket.matmul(table.val().unsqueeze::<4>());
        }
        let y = y.swap_dims(1, 2).reshape([b, t, d]);
        self.output.forward(y)
    }
}

/// One TopoFormer block: SR-MSA and a feed-forward layer, each with a residual connection and
/// a LayerNorm after it (post-norm, "LayerNorm after each SR-MSA block").
#[derive(Module, Debug)]
pub struct TopoFormerBlock {
    pub(crate) attention: SrMsa,
    pub(crate) norm_attention: LayerNorm,
    pub(crate) ff_in: Linear,
    pub(crate) ff_out: Linear,
    pub(crate) norm_ff: LayerNorm,
    pub(crate) dropout: Dropout,
}

impl TopoFormerBlock {
    fn new(c: &TopoFormerConfig, device: &Device) -> Self {
        Self {
            attention: SrMsa::new(c, device),
            norm_attention: LayerNormConfig::new(c.d_model).init(device),
            ff_in: LinearConfig::new(c.d_model, c.encoder.d_ff).init(device),
            ff_out: LinearConfig::new(c.encoder.d_ff, c.d_model).init(device),
            norm_ff: LayerNormConfig::new(c.d_model).init(device),
            dropout: DropoutConfig::new(c.dropout).init(),
        }
    }

    fn forward(
        &self,
        x: Tensor<3>,
        index: &BucketIndex,
        pose: Tensor<3>,
        key_padding: Tensor<4, Bool>,
    ) -> Tensor<3> {
        let a = self.attention.forward(x.clone(), index, pose, key_padding);
        let x = self
            .norm_attention
            .forward(x + dropout::apply(&self.dropout, a));
        let f = self.ff_out.forward(relu(self.ff_in.forward(x.clone())));
        self.norm_ff.forward(x + dropout::apply(&self.dropout, f))
    }
}

/// TopoFormer: leader motion + class → follower motion.
#[derive(Module, Debug)]
pub struct TopoFormer {
    pub(crate) embedding: TstEmbedding,
    pub(crate) blocks: Vec<TopoFormerBlock>,
    /// Follower pose (J × 3) → decoder query token.
    pub(crate) query_mlp: Mlp,
    /// The learned start token `[N_d]`.
    pub(crate) start: Param<Tensor<1>>,
    pub(crate) decoder: TransformerDecoder,
    pub(crate) head: Linear,
    /// Per-class pose `[C, J·3]` added to the output (`TopoFormerConfig::class_prior`).
    pub(crate) class_prior: Option<Param<Tensor<2>>>,
    pub(crate) heads: usize,
    pub(crate) d_model: usize,
    pub(crate) pose_values: usize,
}

impl TopoFormer {
    /// Builds a freshly initialised network.
    pub fn new(c: &TopoFormerConfig, device: &Device) -> Self {
        let d = c.d_model;
        let blocks = (0..c.encoder.blocks)
            .map(|_| TopoFormerBlock::new(c, device))
            .collect();
        let decoder =
            TransformerDecoderConfig::new(d, c.decoder.d_ff, c.decoder.heads, c.decoder.layers)
                .with_dropout(c.dropout)
                .init(device);
        Self {
            embedding: TstEmbedding::new(c, device),
            blocks,
            query_mlp: Mlp::new(
                &[c.joints * 3, c.decoder.query_hidden, d],
                c.mlp_init,
                device,
            ),
            start: Param::from_tensor(Tensor::random([d], Distribution::Normal(0.0, 0.02), device)),
            decoder,
            head: LinearConfig::new(d, c.joints * 3).init(device),
            class_prior: c
                .class_prior
                .then(|| Param::from_tensor(Tensor::zeros([c.classes, c.joints * 3], device))),
            heads: c.encoder.heads,
            d_model: d,
            pose_values: c.joints * 3,
        }
    }

    /// The learned start token (also a cheap handle to force pending computation).
    pub fn start_token(&self) -> Tensor<1> {
        self.start.val()
    }

    /// Sets the output layer's bias to `mean` (`J·3` values: the mean normalised follower pose
    /// of the training data), so training starts from the mean pose instead of the origin.
    pub fn with_output_bias(mut self, mean: &[f32]) -> Self {
        let device = self.start.val().device();
        let t = Tensor::<1>::from_data(TensorData::new(mean.to_vec(), [mean.len()]), &device);
        self.head.bias = Some(Param::from_tensor(t));
        self
    }

    /// Starts the class prior at `poses[c]` (`J·3` values per class: the class's mean
    /// normalised follower pose) and the output layer at zero, so the untrained network
    /// predicts exactly the class's mean pose. Without a class prior in the config this is
    /// [`TopoFormer::with_output_bias`] of the poses' average.
    pub fn with_class_poses(mut self, poses: &[Vec<f32>]) -> Result<Self, ModelError> {
        let device = self.start.val().device();
        let (classes, values) = (poses.len(), self.pose_values);
        let expected = match &self.class_prior {
            Some(prior) => prior.val().dims()[0],
            None => classes.max(1),
        };
        if classes != expected || poses.iter().any(|p| p.len() != values) {
            return Err(ModelError::Config(format!(
                "class poses: expected {expected} poses of {values} values, got {classes} of {:?}",
                poses.first().map(Vec::len)
            )));
        }
        if self.class_prior.is_none() {
            let mean: Vec<f32> = (0..values)
                .map(|v| poses.iter().map(|p| p[v]).sum::<f32>() / classes.max(1) as f32)
                .collect();
            return Ok(self.with_output_bias(&mean));
        }
        let flat: Vec<f32> = poses.iter().flatten().copied().collect();
        let prior = Tensor::<2>::from_data(TensorData::new(flat, [classes, values]), &device);
        self.class_prior = Some(Param::from_tensor(prior));
        self.head.weight = Param::from_tensor(self.head.weight.val().zeros_like());
        self.head.bias = self
            .head
            .bias
            .map(|b| Param::from_tensor(b.val().zeros_like()));
        Ok(self)
    }

    /// The decoder output `[B, T, N_d]` → poses `[B, T, J·3]`: the output layer, plus the
    /// class prior of each sequence's class.
    fn poses(&self, decoded: Tensor<3>, class: &Tensor<2>) -> Tensor<3> {
        let out = self.head.forward(decoded);
        match &self.class_prior {
            Some(prior) => {
                let [b, _] = class.dims();
                out + class
                    .clone()
                    .matmul(prior.val())
                    .reshape([b, 1, self.pose_values])
            }
            None => out,
        }
    }

    /// The encoder: TST embedding then the TopoFormer blocks → memory `[B, T, N_d]`.
    pub fn encode(&self, input: &ModelInput) -> Tensor<3> {
        let [b, t, _] = input.features.dims();
        let pose = input.features.clone().narrow(2, 0, self.pose_values);
        let index = BucketIndex::new(&input.buckets, self.heads);
        let key_padding = input
            .padding
            .clone()
            .reshape([b, 1, 1, t])
            .expand([b, self.heads, t, t]);
        let mut x = self
            .embedding
            .forward(input.features.clone(), input.class.clone());
        for block in &self.blocks {
            x = block.forward(x, &index, pose.clone(), key_padding.clone());
        }
        x
    }

    /// Query tokens for the decoder: the start token at frame 0, then the query MLP of the
    /// previous follower frame; plus the sinusoidal positional encoding. `previous [B, T', J·3]`
    /// holds the follower frames 0..T'-1 (T' = T - 1 for a full teacher-forced pass).
    fn queries(&self, previous: Option<Tensor<3>>, frames: usize, batch: usize) -> Tensor<3> {
        let device = self.start.val().device();
        let d = self.d_model;
        let start = self.start.val().reshape([1, 1, d]).expand([batch, 1, d]);
        let tokens = match previous {
            Some(prev) if prev.dims()[1] > 0 => {
                Tensor::cat(vec![start, self.query_mlp.forward(prev, false)], 1)
            }
            _ => start,
        };
        let have = tokens.dims()[1];
        let tokens = if have < frames {
            // Parallel decoding: the start token stands in for every missing frame.
            let fill = self
                .start
                .val()
                .reshape([1, 1, d])
                .expand([batch, frames - have, d]);
            Tensor::cat(vec![tokens, fill], 1)
        } else {
            tokens
        };
        tokens
            + sinusoidal(frames, d, &device)
                .reshape([1, frames, d])
                .expand([batch, frames, d])
    }

    fn memory_padding(&self, input: &ModelInput) -> Tensor<2, Bool> {
        input.padding.clone()
    }

    /// Training forward pass (teacher forcing): `follower [B, T, J·3]` → prediction
    /// `[B, T, J·3]` where frame t sees only follower frames < t. With `parallel` the follower
    /// is ignored and every query is the start token.
    pub fn forward(&self, input: &ModelInput, follower: Tensor<3>, parallel: bool) -> Tensor<3> {
        let memory = self.encode(input);
        let [b, t, _] = memory.dims();
        let previous = (!parallel && t > 1).then(|| follower.narrow(1, 0, t - 1));
        self.decode_full(input, memory, previous, b, t)
    }

    fn decode_full(
        &self,
        input: &ModelInput,
        memory: Tensor<3>,
        previous: Option<Tensor<3>>,
        b: usize,
        t: usize,
    ) -> Tensor<3> {
        let device = memory.device();
        let queries = self.queries(previous, t, b);
        let mask = generate_autoregressive_mask(b, t, &device);
        let decoded = decoder::forward(
            &self.decoder,
            queries,
            memory,
            mask,
            self.memory_padding(input),
        );
        self.poses(decoded, &input.class)
    }

    /// Inference from the leader and the class only: `[B, T, J·3]`.
    pub fn infer(&self, input: &ModelInput, decoding: Decoding) -> Tensor<3> {
        let memory = self.encode(input);
        let [b, t, _] = memory.dims();
        match decoding {
            Decoding::Parallel => self.decode_full(input, memory, None, b, t),
            Decoding::Autoregressive => {
                let positions = sinusoidal(t, self.d_model, &memory.device());
                let mut decoder =
                    IncrementalDecoder::new(&self.decoder, memory, self.memory_padding(input));
                let mut token =
                    self.start
                        .val()
                        .reshape([1, 1, self.d_model])
                        .expand([b, 1, self.d_model]);
                let mut outputs: Vec<Tensor<3>> = Vec::with_capacity(t);
                for i in 0..t {
                    let position = positions
                        .clone()
                        .narrow(0, i, 1)
                        .reshape([1, 1, self.d_model])
                        .expand([b, 1, self.d_model]);
                    let pose = self.poses(decoder.step(token + position), &input.class);
                    token = self.query_mlp.forward(pose.clone(), false);
                    outputs.push(pose);
                }
                Tensor::cat(outputs, 1)
            }
        }
    }

    /// Autoregressive decoding through Burn's own decoder cache, which re-attends with every
    /// query row at each step (`O(T³)`). Kept as the reference that [`IncrementalDecoder`]
    /// is tested and benchmarked against; [`TopoFormer::infer`] does not use it.
    pub fn infer_autoregressive_burn_cache(&self, input: &ModelInput) -> Tensor<3> {
        let memory = self.encode(input);
        let [b, t, _] = memory.dims();
        let device = memory.device();
        let mut cache = self.decoder.new_autoregressive_cache();
        let mut outputs: Vec<Tensor<3>> = Vec::with_capacity(t);
        for i in 1..=t {
            let previous = (i > 1).then(|| Tensor::cat(outputs.clone(), 1));
            let queries = self.queries(previous, i, b);
            let mask = generate_autoregressive_mask(b, i, &device);
            let decoded = self.decoder.forward_autoregressive_inference(
                TransformerDecoderInput::new(queries, memory.clone())
                    .target_mask_attn(mask)
                    .memory_mask_pad(self.memory_padding(input)),
                &mut cache,
            );
            outputs.push(self.poses(decoded.narrow(1, i - 1, 1), &input.class));
        }
        Tensor::cat(outputs, 1)
    }
}

/// MPJPE (eq. 3, with the Euclidean norm rather than its square: the loss is then the metric,
/// in metres): `prediction`, `target [B, T, J·3]`, `valid [B, T]` (1 for real frames).
pub fn mpjpe_loss(prediction: Tensor<3>, target: Tensor<3>, valid: Tensor<2>) -> Tensor<1> {
    let [b, t, v] = prediction.dims();
    let j = v / 3;
    let diff = (prediction - target).reshape([b, t, j, 3]);
    let dist = diff.powf_scalar(2.0).sum_dim(3).add_scalar(1e-9).sqrt(); // [B, T, J, 1]
    let dist = dist.reshape([b, t, j]).mean_dim(2).reshape([b, t]); // per frame
    let total = (dist * valid.clone()).sum();
    total / valid.sum().clamp_min(1.0)
}

/// The training loss: a rigid-motion-invariant pose term plus `mpjpe_weight` × MPJPE (eq. 3,
/// Euclidean norm). The pose term is the mean absolute difference of the J × J joint–joint
/// distance matrices of prediction and target, per frame: it measures the pose itself
/// (which AME measures) and not where the follower stands or which way it faces — on SBU
/// the placement is largely unpredictable from the leader and, under plain MPJPE, dominates
/// the gradient. `mpjpe_weight` keeps placement and heading trained. Returns metres.
pub fn pose_loss(
    prediction: Tensor<3>,
    target: Tensor<3>,
    valid: Tensor<2>,
    mpjpe_weight: f32,
) -> Tensor<1> {
    let [b, t, v] = prediction.dims();
    let j = v / 3;
    let distances = |x: Tensor<3>| -> Tensor<4> {
        let x = x.reshape([b, t, j, 3]);
        let d = x.clone().unsqueeze_dim::<5>(3) - x.unsqueeze_dim::<5>(2); // [B, T, J, J, 3]
        d.powf_scalar(2.0)
            .sum_dim(4)
            .add_scalar(1e-9)
            .sqrt()
            .reshape([b, t, j, j])
    };
    let dp = distances(prediction.clone());
    let dg = distances(target.clone());
    let pairs = (j * j - j).max(1) as f32;
    let shape = (dp - dg)
        .abs()
        .sum_dim(3)
        .sum_dim(2)
        .reshape([b, t])
        .div_scalar(pairs);
    let shape = (shape * valid.clone()).sum() / valid.clone().sum().clamp_min(1.0);
    plus_mpjpe(shape, prediction, target, valid, mpjpe_weight)
}

/// Root-relative MPJPE plus `root_weight` × the root joint's position error (metres): the
/// follower's pose relative to its root, and where the root is.
pub fn root_relative_loss(
    prediction: Tensor<3>,
    target: Tensor<3>,
    valid: Tensor<2>,
    root: usize,
    root_weight: f32,
) -> Tensor<1> {
    let [b, t, v] = prediction.dims();
    let j = v / 3;
    let p = prediction.reshape([b, t, j, 3]);
    let g = target.reshape([b, t, j, 3]);
    let p_root = p.clone().narrow(2, root, 1);
    let g_root = g.clone().narrow(2, root, 1);
    let rel = (p - p_root.clone()) - (g - g_root.clone());
    let rel = rel.powf_scalar(2.0).sum_dim(3).add_scalar(1e-9).sqrt(); // [B, T, J, 1]
    let rel = rel
        .reshape([b, t, j])
        .sum_dim(2)
        .div_scalar((j - 1).max(1) as f32)
        .reshape([b, t]);
    let rootd = (p_root - g_root)
        .powf_scalar(2.0)
        .sum_dim(3)
        .add_scalar(1e-9)
        .sqrt()
        .reshape([b, t]);
    let per_frame = rel + rootd.mul_scalar(root_weight);
    (per_frame * valid.clone()).sum() / valid.sum().clamp_min(1.0)
}

/// AME as a loss: the MPJPE of each predicted frame after the rigid transform (rotation +
/// translation, no scale) that best maps it onto the ground-truth frame — the paper's
/// evaluation metric — plus `mpjpe_weight` × MPJPE, which keeps the follower's placement and
/// heading trained. The transforms come from the core's closed-form alignment on the current
/// prediction and are held fixed in the backward pass: they minimise the squared error, so
/// by the envelope theorem their own derivative would add nothing to that error's gradient
/// (for the mean distance measured here it is a close approximation). Returns metres.
pub fn aligned_loss(
    prediction: Tensor<3>,
    target: Tensor<3>,
    valid: Tensor<2>,
    mpjpe_weight: f32,
) -> Tensor<1> {
    let [b, t, v] = prediction.dims();
    let j = v / 3;
    let device = prediction.device();
    let host = |x: &Tensor<3>| -> ndarray::Array3<f32> {
        let values = x
            .clone()
            .detach()
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .expect("f32 tensor data after convert");
        ndarray::Array3::from_shape_vec((b * t, j, 3), values).expect("[B, T, J·3] tensor")
    };
    let (p, g) = (host(&prediction), host(&target));
    let mut rotations = Vec::with_capacity(b * t * 9);
    let mut translations = Vec::with_capacity(b * t * 3);
    for (pf, gf) in p.outer_iter().zip(g.outer_iter()) {
        // A non-finite frame keeps the identity: its loss is non-finite anyway, and training
        // stops on it with its own error. Padding frames are masked out below.
        let transform = topoformer_core::metrics::best_rigid_transform(pf, gf)
            .unwrap_or(topoformer_core::features::RigidTransform::IDENTITY);
        // Row vectors: aligned = p · Rᵀ + t.
        for row in 0..3 {
            for col in 0..3 {
                rotations.push(transform.rotation[col][row] as f32);
            }
        }
        translations.extend(transform.translation.map(|x| x as f32));
    }
    let rotations = Tensor::<4>::from_data(TensorData::new(rotations, [b, t, 3, 3]), &device);
    let translations = Tensor::<4>::from_data(TensorData::new(translations, [b, t, 1, 3]), &device);
    let aligned = prediction.clone().reshape([b, t, j, 3]).matmul(rotations)
        + translations.expand([b, t, j, 3]);
    let pose = mpjpe_loss(aligned.reshape([b, t, v]), target.clone(), valid.clone());
    plus_mpjpe(pose, prediction, target, valid, mpjpe_weight)
}

/// `loss + weight × MPJPE` (the MPJPE term skipped at weight 0).
fn plus_mpjpe(
    loss: Tensor<1>,
    prediction: Tensor<3>,
    target: Tensor<3>,
    valid: Tensor<2>,
    weight: f32,
) -> Tensor<1> {
    if weight > 0.0 {
        loss + mpjpe_loss(prediction, target, valid).mul_scalar(weight)
    } else {
        loss
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::CpuBackend;

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap()
    }

    /// How much of the embedding changes when the leader's features do (same class, same
    /// frames), relative to the embedding's own size, for the paper's TST at initialisation.
    fn leader_share_of_embedding(init: MlpInit) -> f32 {
        let device = CpuBackend::default_backend().unwrap().device().unwrap();
        device.seed(11);
        let c = TopoFormerConfig {
            mlp_init: init,
            ..TopoFormerConfig::paper(15, 3)
        };
        let embedding = TstEmbedding::new(&c, &device);
        let (b, t, d) = (1usize, 20usize, c.frame_features());
        // Two leaders: normalised poses (tenths of a metre) and GLIs of unit scale.
        let features = |seed: u64| {
            device.seed(seed);
            Tensor::<3>::random([b, t, d], Distribution::Normal(0.0, 0.3), &device)
        };
        let class = Tensor::<2>::from_data(TensorData::new(vec![1f32, 0.0, 0.0], [b, 3]), &device);
        let one = values(embedding.forward(features(1), class.clone()));
        let other = values(embedding.forward(features(2), class));
        let norm = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>().sqrt();
        let difference: Vec<f32> = one.iter().zip(&other).map(|(a, b)| a - b).collect();
        norm(&difference) / norm(&one)
    }

    /// The regression of session 11: under the Linear default init the TST's eight Linear +
    /// ReLU layers shrank the input's part of the activations to nothing, and the trained
    /// network ignored the leader. He init (zero biases) keeps the leader in the embedding.
    #[test]
    fn the_tst_passes_the_leader_through_at_initialisation() {
        let he = leader_share_of_embedding(MlpInit::He);
        let uniform = leader_share_of_embedding(MlpInit::Uniform);
        assert!(
            he > 0.05,
            "He init: the leader is {he:.2e} of the embedding"
        );
        assert!(
            he > 100.0 * uniform,
            "He init {he:.2e} against the uniform init's {uniform:.2e}"
        );
    }

    /// SR-MSA through the bucket index equals the contextual iRPE formula written out per
    /// (i, j): a_ij = softmax_j((q_i·k_j + q_i·r^q_b + k_j·r^k_b) / √N_h), y_i = Σ_j a_ij
    /// (v_j + r^v_b) with b = b(i, j) — with asymmetric buckets, so that the key table's row
    /// (the key frame's) and the orientation of every lookup are checked.
    #[test]
    fn sr_msa_matches_the_per_pair_formula() {
        let device = CpuBackend::default_backend().unwrap().device().unwrap();
        let c = TopoFormerConfig::tiny(15, 3);
        let msa = SrMsa::new(&c, &device);
        let (b, t, d, h) = (2usize, 6usize, c.d_model, c.encoder.heads);
        let dh = d / h;
        let k = c.encoder.srrpe.buckets();
        let x = Tensor::<3>::random([b, t, d], Distribution::Normal(0.0, 1.0), &device);
        let raw: Vec<i64> = (0..b * t * t)
            .map(|n| ((n * 7 + n / 5) % k) as i64)
            .collect();
        let buckets = Tensor::<3, Int>::from_data(TensorData::new(raw.clone(), [b, t, t]), &device);
        let index = BucketIndex::new(&buckets, h);
        let no_padding = Tensor::<4, Bool>::from_data(
            TensorData::new(vec![false; b * h * t * t], [b, h, t, t]),
            &device,
        );
        let pose = x.clone().narrow(2, 0, 3);
        let got = values(msa.forward(x.clone(), &index, pose, no_padding));

        let q = values(msa.query.forward(x.clone()));
        let kk = values(msa.key.forward(x.clone()));
        let v = values(msa.value.forward(x.clone()));
        let table = |p: &Option<Param<Tensor<2>>>| values(p.as_ref().unwrap().val());
        let (rq, rk, rv) = (
            table(&msa.table_q),
            table(&msa.table_k),
            table(&msa.table_v),
        );
        let at = |m: &[f32], n: usize, i: usize, head: usize, e: usize| {
            m[(n * t + i) * d + head * dh + e]
        };
        let mut context = vec![0f32; b * t * d];
        for n in 0..b {
            for head in 0..h {
                for i in 0..t {
                    let bucket = |j: usize| raw[(n * t + i) * t + j] as usize;
                    let score: Vec<f32> = (0..t)
                        .map(|j| {
                            (0..dh)
                                .map(|e| {
                                    let qi = at(&q, n, i, head, e);
                                    let kj = at(&kk, n, j, head, e);
                                    qi * kj
                                        + qi * rq[bucket(j) * dh + e]
                                        + kj * rk[bucket(j) * dh + e]
                                })
                                .sum::<f32>()
                                / (dh as f32).sqrt()
                        })
                        .collect();
                    let max = score.iter().cloned().fold(f32::MIN, f32::max);
                    let exp: Vec<f32> = score.iter().map(|s| (s - max).exp()).collect();
                    let total: f32 = exp.iter().sum();
                    for j in 0..t {
                        for e in 0..dh {
                            context[(n * t + i) * d + head * dh + e] +=
                                exp[j] / total * (at(&v, n, j, head, e) + rv[bucket(j) * dh + e]);
                        }
                    }
                }
            }
        }
        let context = Tensor::<3>::from_data(TensorData::new(context, [b, t, d]), &device);
        let expected = values(msa.output.forward(context));
        let worst = got
            .iter()
            .zip(&expected)
            .map(|(a, e)| (a - e).abs())
            .fold(0f32, f32::max);
        assert!(
            worst < 1e-4,
            "SR-MSA differs from the per-pair formula by {worst}"
        );
    }
}
