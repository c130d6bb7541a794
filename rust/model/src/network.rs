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
use burn::nn::{Dropout, DropoutConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::activation::{relu, softmax};
use burn::tensor::{Bool, Device, Distribution, IndexingUpdateOp, Int, Tensor, TensorData};

use crate::config::{RelativeEncoding, TopoFormerConfig};
use crate::incremental::IncrementalDecoder;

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
    let mut v = Vec::with_capacity(frames * d);
    for t in 0..frames {
        for i in 0..d {
            let k = (i / 2) as f32;
            let angle = t as f32 / 10000f32.powf(2.0 * k / d as f32);
            v.push(if i % 2 == 0 { angle.sin() } else { angle.cos() });
        }
    }
    Tensor::from_data(TensorData::new(v, [frames, d]), device)
}

/// A stack of Linear + ReLU layers.
#[derive(Module, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
}

impl Mlp {
    /// `widths = [in, h1, ..., out]`; every layer is followed by ReLU when `relu_last`, all
    /// but the last otherwise.
    pub fn new(widths: &[usize], device: &Device) -> Self {
        let layers = widths
            .windows(2)
            .map(|w| LinearConfig::new(w[0], w[1]).init(device))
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
    mlp: Mlp,
    project: Linear,
    enabled: bool,
    frequencies: usize,
    pose_values: usize,
    max_frames: usize,
    d_model: usize,
}

impl TstEmbedding {
    fn new(c: &TopoFormerConfig, device: &Device) -> Self {
        let l = c.tst.pe_frequencies;
        let mlp = if c.tst.enabled {
            let input = (1 + 2 * l) + c.frame_features() * (1 + 2 * l);
            let mut widths = vec![input];
            widths.extend(std::iter::repeat_n(c.tst.hidden, c.tst.hidden_layers));
            widths.push(c.tst.output);
            Mlp::new(&widths, device)
        } else {
            Mlp::new(&[c.joints * 3, c.tst.output], device)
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

/// Spatial Relation-aware Multi-head Self-Attention (section 3.4), contextual iRPE form.
#[derive(Module, Debug)]
pub struct SrMsa {
    query: Linear,
    key: Linear,
    value: Linear,
    output: Linear,
    /// srRPE lookup tables `[K, N_h]`, shared by the heads of this block.
    table_q: Option<Param<Tensor<2>>>,
    table_k: Option<Param<Tensor<2>>>,
    table_v: Option<Param<Tensor<2>>>,
    /// MLP positional encoding of the pose (ablation).
    mlp_pe: Option<Mlp>,
    dropout: Dropout,
    heads: usize,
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

    /// `x [B, T, N_d]`; `buckets [B, H, T, T]` (already expanded over heads); `pose [B, T, J·3]`;
    /// `key_padding [B, 1, 1, T]` → `[B, T, N_d]`.
    pub fn forward(
        &self,
        x: Tensor<3>,
        buckets: Tensor<4, Int>,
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
            scores = scores + qr.gather(3, buckets.clone());
        }
        if let Some(table) = &self.table_k {
            // k_j · r^k_{b(i,j)}: gather row j at b(j, i), then transpose to [i, j].
            let kr = k.clone().matmul(table.val().transpose().unsqueeze::<4>());
            scores = scores
                + kr.gather(3, buckets.clone().swap_dims(2, 3))
                    .swap_dims(2, 3);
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
        let attn = self.dropout.forward(softmax(scores, 3));

        let mut y = attn.clone().matmul(v);
        if let Some(table) = &self.table_v {
            // Σ_j a_ij r^v_{b(i,j)} = Σ_k (Σ_{j: b(i,j)=k} a_ij) r^v_k
            let kb = table.val().dims()[0];
            let per_bucket = Tensor::<4>::zeros([b, self.heads, t, kb], &attn.device()).scatter(
                3,
                buckets,
                attn,
                IndexingUpdateOp::Add,
            );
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
    attention: SrMsa,
    norm_attention: LayerNorm,
    ff_in: Linear,
    ff_out: Linear,
    norm_ff: LayerNorm,
    dropout: Dropout,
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
        buckets: Tensor<4, Int>,
        pose: Tensor<3>,
        key_padding: Tensor<4, Bool>,
    ) -> Tensor<3> {
        let a = self
            .attention
            .forward(x.clone(), buckets, pose, key_padding);
        let x = self.norm_attention.forward(x + self.dropout.forward(a));
        let f = self.ff_out.forward(relu(self.ff_in.forward(x.clone())));
        self.norm_ff.forward(x + self.dropout.forward(f))
    }
}

/// TopoFormer: leader motion + class → follower motion.
#[derive(Module, Debug)]
pub struct TopoFormer {
    embedding: TstEmbedding,
    blocks: Vec<TopoFormerBlock>,
    /// Follower pose (J × 3) → decoder query token.
    query_mlp: Mlp,
    /// The learned start token `[N_d]`.
    start: Param<Tensor<1>>,
    decoder: TransformerDecoder,
    head: Linear,
    heads: usize,
    d_model: usize,
    pose_values: usize,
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
            query_mlp: Mlp::new(&[c.joints * 3, c.decoder.query_hidden, d], device),
            start: Param::from_tensor(Tensor::random([d], Distribution::Normal(0.0, 0.02), device)),
            decoder,
            head: LinearConfig::new(d, c.joints * 3).init(device),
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

    /// The encoder: TST embedding then the TopoFormer blocks → memory `[B, T, N_d]`.
    pub fn encode(&self, input: &ModelInput) -> Tensor<3> {
        let [b, t, _] = input.features.dims();
        let pose = input.features.clone().narrow(2, 0, self.pose_values);
        let buckets = input
            .buckets
            .clone()
            .unsqueeze_dim::<4>(1)
            .expand([b, self.heads, t, t]);
        let key_padding = input
            .padding
            .clone()
            .reshape([b, 1, 1, t])
            .expand([b, self.heads, t, t]);
        let mut x = self
            .embedding
            .forward(input.features.clone(), input.class.clone());
        for block in &self.blocks {
            x = block.forward(x, buckets.clone(), pose.clone(), key_padding.clone());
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
        let decoded = self.decoder.forward(
            TransformerDecoderInput::new(queries, memory)
                .target_mask_attn(mask)
                .memory_mask_pad(self.memory_padding(input)),
        );
        self.head.forward(decoded)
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
                    let pose = self.head.forward(decoder.step(token + position));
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
            outputs.push(self.head.forward(decoded.narrow(1, i - 1, 1)));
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
