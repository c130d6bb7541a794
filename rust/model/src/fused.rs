//! Parallel decoding of one sequence on plain `f32` buffers: the CPU fast path of
//! [`TopoFormer::infer`] with [`Decoding::Parallel`] at batch 1 (what `Predictor` runs).
//!
//! Burn's CPU backends run every element-wise operation as its own pass with its own
//! allocation, too small to split over threads; on the parallel forward pass those passes
//! cost more than the matrix products (docs/benchmarks.md, "Session 3 figures", "Why Burn
//! alone stopped at 1.6×"). Here every product is one `gemm` call (the kernels `burn-flex`
//! uses, on strided views, so heads are never copied out; split over the pool's threads when
//! large), the heads of an attention run in parallel, and bias, activation, residual, layer
//! norm, softmax and the srRPE lookups are plain loops over buffers that are allocated once
//! per step. The weights are copied out of the Burn modules once, so checkpoints and training are unchanged;
//! `tests/fused.rs` checks the result against the Burn forward pass for every ablation and
//! on the shipped checkpoint.
//!
//! Covered: the TST embedding (or the no-TST linear embedding), SR-MSA with any subset of
//! the three srRPE tables or none, post- and pre-norm decoder layers with GELU, the class
//! prior. Not covered (the Burn path runs instead): the MLP positional-encoding ablation,
//! decoders with other activations.
//!
//! [`TopoFormer::infer`]: crate::network::TopoFormer::infer
//! [`Decoding::Parallel`]: crate::network::Decoding::Parallel

use burn::module::Param;
use burn::nn::attention::MultiHeadAttention;
use burn::nn::{LayerNorm, Linear};
use burn::tensor::Tensor;
use rayon::prelude::*;

use crate::network::{sinusoidal_values, SrMsa, TopoFormer};

/// Epsilon of every layer norm of the network (Burn's default, which the model keeps).
const LAYER_NORM_EPS: f32 = 1e-5;

/// Products with at least this many multiply-adds are split by rows over the pool's
/// threads; below it a split costs more than it saves.
const SPLIT_MACS: usize = 1 << 22;

/// Rows per task of the element-wise loops split over the pool (layer norm, GELU).
const ROWS_PER_TASK: usize = 25;

/// Row blocks smaller than this are not split further (the `gemm` micro-kernels work on
/// blocks of up to 64 rows).
const MIN_SPLIT_ROWS: usize = 16;

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("data converted to f32 reads as f32")
}

/// `y = x W + b` with `W [in, out]` row-major (Burn's `Linear` layout).
struct Dense {
    weight: Vec<f32>,
    bias: Option<Vec<f32>>,
    inputs: usize,
    outputs: usize,
}

impl Dense {
    fn from(linear: &Linear) -> Self {
        let [inputs, outputs] = linear.weight.val().dims();
        Self {
            weight: values(linear.weight.val()),
            bias: linear.bias.as_ref().map(|b| values(b.val())),
            inputs,
            outputs,
        }
    }

    /// `x [rows, inputs]` → `[rows, outputs]`.
    fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut y = match &self.bias {
            Some(b) => b.repeat(rows),
            None => vec![0.0; rows * self.outputs],
        };
        matmul_add(x, &self.weight, &mut y, rows, self.inputs, self.outputs);
        y
    }
}

/// `out [m, n] += a [m, k] · b [k, n]`, all row-major.
fn matmul_add(a: &[f32], b: &[f32], out: &mut [f32], m: usize, k: usize, n: usize) {
    matmul_strided(
        Strided::rows(a, k),
        Strided::rows(b, n),
        out,
        n,
        m,
        k,
        n,
        true,
    );
}

/// A matrix inside a buffer: element `(r, c)` at `data[r · row + c · col]`.
#[derive(Clone, Copy)]
struct Strided<'a> {
    data: &'a [f32],
    row: usize,
    col: usize,
}

impl<'a> Strided<'a> {
    /// Row-major rows `stride` apart.
    fn rows(data: &'a [f32], stride: usize) -> Self {
        Self {
            data,
            row: stride,
            col: 1,
        }
    }

    /// The transpose of [`Strided::rows`]: row-major data `stride` apart read as columns.
    fn columns(data: &'a [f32], stride: usize) -> Self {
        Self {
            data,
            row: 1,
            col: stride,
        }
    }

    fn last_index(&self, rows: usize, cols: usize) -> usize {
        (rows - 1) * self.row + (cols - 1) * self.col
    }
}

/// `out [m, n]` (row stride `out_row`) `= a [m, k] · b [k, n]`, plus the old `out` when
/// `accumulate`.
#[allow(clippy::too_many_arguments)]
fn matmul_strided(
    a: Strided,
    b: Strided,
    out: &mut [f32],
    out_row: usize,
    m: usize,
    k: usize,
    n: usize,
    accumulate: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            for r in 0..m {
                out[r * out_row..r * out_row + n].fill(0.0);
            }
        }
        return;
    }
    assert!(
        a.last_index(m, k) < a.data.len()
            && b.last_index(k, n) < b.data.len()
            && (m - 1) * out_row + n <= out.len(),
        "matrix product out of bounds"
    );
    split_rows(
        a,
        b,
        out,
        out_row,
        m,
        k,
        n,
        accumulate,
        rayon::current_num_threads(),
    );
}

/// [`matmul_strided`] over `parts` row blocks at once: halves of the rows go to the two
/// sides of a `rayon::join` until each block has its own thread. One coarse split per
/// product keeps both cores busy on this network's 100-row products, where `gemm`'s own
/// split of a single call gains little (docs/benchmarks.md).
#[allow(clippy::too_many_arguments)]
fn split_rows(
    a: Strided,
    b: Strided,
    out: &mut [f32],
    out_row: usize,
    m: usize,
    k: usize,
    n: usize,
    accumulate: bool,
    parts: usize,
) {
    if parts >= 2 && m >= 2 * MIN_SPLIT_ROWS && m * k * n >= SPLIT_MACS {
        let top = m / 2;
        let (out_top, out_bottom) = out.split_at_mut(top * out_row);
        let bottom = Strided {
            data: &a.data[top * a.row..],
            ..a
        };
        rayon::join(
            || split_rows(a, b, out_top, out_row, top, k, n, accumulate, parts / 2),
            || {
                split_rows(
                    bottom,
                    b,
                    out_bottom,
                    out_row,
                    m - top,
                    k,
                    n,
                    accumulate,
                    parts - parts / 2,
                )
            },
        );
        return;
    }
    // SAFETY: every element the product reads or writes lies inside its buffer —
    // `matmul_strided` asserts it for the whole product (last row and column; strides are
    // non-negative) before the first call here, and a row block is a part of it — and
    // `out` is `&mut`, so it aliases neither input.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            out_row as isize,
            accumulate,
            a.data.as_ptr(),
            a.col as isize,
            a.row as isize,
            b.data.as_ptr(),
            b.col as isize,
            b.row as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

struct Norm {
    gamma: Vec<f32>,
    beta: Option<Vec<f32>>,
}

impl Norm {
    fn from(norm: &LayerNorm) -> Self {
        Self {
            gamma: values(norm.gamma.val()),
            beta: norm.beta.as_ref().map(|b| values(b.val())),
        }
    }

    /// In place over every row of `x [rows, d]`.
    fn apply(&self, x: &mut [f32]) {
        let d = self.gamma.len();
        x.par_chunks_mut(d)
            .with_min_len(ROWS_PER_TASK)
            .for_each(|row| {
                let mean = row.iter().sum::<f32>() / d as f32;
                let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / d as f32;
                let inv = 1.0 / (var + LAYER_NORM_EPS).sqrt();
                for (i, v) in row.iter_mut().enumerate() {
                    let n = (*v - mean) * inv * self.gamma[i];
                    *v = match &self.beta {
                        Some(b) => n + b[i],
                        None => n,
                    };
                }
            });
    }
}

/// `x += y`, element-wise.
fn add_into(x: &mut [f32], y: &[f32]) {
    for (a, b) in x.iter_mut().zip(y) {
        *a += b;
    }
}

/// Softmax of `row` in place.
fn softmax(row: &mut [f32]) {
    let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    for v in row.iter_mut() {
        *v = exp(*v - max);
    }
    let total: f32 = row.iter().sum();
    let inverse = 1.0 / total;
    for v in row.iter_mut() {
        *v *= inverse;
    }
}

/// `e^x` in plain arithmetic, so that loops over it vectorise (the C library's `expf` is a
/// call per value): `x = n ln 2 + r` with `|r| ≤ ln 2 / 2`, a degree-7 polynomial for `e^r`
/// (Cephes' `expf`), `2^n` from the exponent bits. Relative error below 2e-7 on the
/// softmax's range (`exp_matches_the_standard_library`); inputs are clamped to where
/// `e^x` is a normal f32, so `x ≤ -87.3` gives about 1e-38 rather than 0.
#[inline(always)]
fn exp(x: f32) -> f32 {
    const LOG2_E: f32 = std::f32::consts::LOG2_E;
    // ln 2 in two parts, so that n · LN2_HIGH is exact for the n that occur.
    const LN2_HIGH: f32 = 0.693_359_4;
    const LN2_LOW: f32 = -2.121_944_4e-4;
    // Adding and subtracting 1.5 · 2^23 rounds to the nearest integer without a call.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.3, 88.3);
    let n = (x * LOG2_E + ROUND) - ROUND;
    let r = x - n * LN2_HIGH - n * LN2_LOW;
    let p = 1.987_569_1e-4;
    let p = p * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 1.666_666_5e-1;
    let p = p * r + 0.5;
    let e_r = p * r * r + r + 1.0;
    e_r * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// One SR-MSA block's attention: projections and the srRPE tables `[K, N_h]`.
struct SrAttention {
    query: Dense,
    key: Dense,
    value: Dense,
    output: Dense,
    table_q: Option<Vec<f32>>,
    table_k: Option<Vec<f32>>,
    table_v: Option<Vec<f32>>,
    buckets: usize,
    heads: usize,
}

impl SrAttention {
    fn from(msa: &SrMsa) -> Option<Self> {
        if msa.mlp_pe.is_some() {
            return None;
        }
        let table = |t: &Option<Param<Tensor<2>>>| t.as_ref().map(|t| values(t.val()));
        let buckets = [&msa.table_q, &msa.table_k, &msa.table_v]
            .iter()
            .find_map(|t| t.as_ref().map(|t| t.val().dims()[0]))
            .unwrap_or(0);
        Some(Self {
            query: Dense::from(&msa.query),
            key: Dense::from(&msa.key),
            value: Dense::from(&msa.value),
            output: Dense::from(&msa.output),
            table_q: table(&msa.table_q),
            table_k: table(&msa.table_k),
            table_v: table(&msa.table_v),
            buckets,
            heads: msa.heads,
        })
    }

    /// `x [T, N_d]`, `buckets [T, T]` → the block's attention output `[T, N_d]`.
    fn forward(&self, x: &[f32], buckets: &[usize], t: usize) -> Vec<f32> {
        let d = self.query.outputs;
        let dh = d / self.heads;
        let kb = self.buckets;
        let (q, k, v) = (
            self.query.forward(x, t),
            self.key.forward(x, t),
            self.value.forward(x, t),
        );
        let scale = 1.0 / (dh as f32).sqrt();
        let per_head: Vec<Vec<f32>> = (0..self.heads)
            .into_par_iter()
            .map(|h| {
                // attn_ij = q_i · k_j + q_i · r^q_b(i,j) + k_j · r^k_b(i,j), scaled.
                let mut scores = vec![0f32; t * t];
                matmul_strided(
                    Strided::rows(&q[h * dh..], d),
                    Strided::columns(&k[h * dh..], d),
                    &mut scores,
                    t,
                    t,
                    dh,
                    t,
                    false,
                );
                let on_buckets = |m: &[f32], table: &Option<Vec<f32>>| {
                    table.as_ref().map(|table| {
                        let mut out = vec![0f32; t * kb];
                        matmul_strided(
                            Strided::rows(&m[h * dh..], d),
                            Strided::columns(table, dh),
                            &mut out,
                            kb,
                            t,
                            dh,
                            kb,
                            false,
                        );
                        out
                    })
                };
                let (qr, kr) = (on_buckets(&q, &self.table_q), on_buckets(&k, &self.table_k));
                for (i, row) in scores.chunks_mut(t).enumerate() {
                    let b = &buckets[i * t..(i + 1) * t];
                    if let Some(qr) = &qr {
                        let qr = &qr[i * kb..(i + 1) * kb];
                        for (s, &b) in row.iter_mut().zip(b) {
                            *s += qr[b];
                        }
                    }
                    if let Some(kr) = &kr {
                        for (j, (s, &b)) in row.iter_mut().zip(b).enumerate() {
                            *s += kr[j * kb + b];
                        }
                    }
                    row.iter_mut().for_each(|s| *s *= scale);
                    softmax(row);
                }
                // y_i = Σ_j a_ij v_j + Σ_k (Σ_{j: b(i,j)=k} a_ij) r^v_k
                let mut context = vec![0f32; t * dh];
                matmul_strided(
                    Strided::rows(&scores, t),
                    Strided::rows(&v[h * dh..], d),
                    &mut context,
                    dh,
                    t,
                    t,
                    dh,
                    false,
                );
                if let Some(table) = &self.table_v {
                    let mut per_bucket = vec![0f32; t * kb];
                    for (i, row) in scores.chunks(t).enumerate() {
                        let sums = &mut per_bucket[i * kb..(i + 1) * kb];
                        for (&w, &b) in row.iter().zip(&buckets[i * t..(i + 1) * t]) {
                            sums[b] += w;
                        }
                    }
                    matmul_strided(
                        Strided::rows(&per_bucket, kb),
                        Strided::rows(table, dh),
                        &mut context,
                        dh,
                        t,
                        kb,
                        dh,
                        true,
                    );
                }
                context
            })
            .collect();
        self.output.forward(&interleave_heads(&per_head, t, dh), t)
    }
}

/// Per-head contexts `[T, N_h]` → `[T, H · N_h]`.
fn interleave_heads(per_head: &[Vec<f32>], t: usize, dh: usize) -> Vec<f32> {
    let d = per_head.len() * dh;
    let mut out = vec![0f32; t * d];
    for (h, context) in per_head.iter().enumerate() {
        for i in 0..t {
            out[i * d + h * dh..i * d + (h + 1) * dh]
                .copy_from_slice(&context[i * dh..(i + 1) * dh]);
        }
    }
    out
}

/// One TopoFormer block: SR-MSA, residual + norm, ReLU feed-forward, residual + norm.
struct Block {
    attention: SrAttention,
    norm_attention: Norm,
    ff_in: Dense,
    ff_out: Dense,
    norm_ff: Norm,
}

impl Block {
    fn forward(&self, x: &mut [f32], buckets: &[usize], t: usize) {
        let a = self.attention.forward(x, buckets, t);
        add_into(x, &a);
        self.norm_attention.apply(x);
        let mut hidden = self.ff_in.forward(x, t);
        hidden.iter_mut().for_each(|v| *v = v.max(0.0));
        let f = self.ff_out.forward(&hidden, t);
        add_into(x, &f);
        self.norm_ff.apply(x);
    }
}

/// Standard multi-head attention of `query_rows` over `key_rows` (Burn's
/// `MultiHeadAttention` without dropout), optionally causal.
struct Attention {
    query: Dense,
    key: Dense,
    value: Dense,
    output: Dense,
    heads: usize,
}

impl Attention {
    fn from(mha: &MultiHeadAttention) -> Self {
        Self {
            query: Dense::from(&mha.query),
            key: Dense::from(&mha.key),
            value: Dense::from(&mha.value),
            output: Dense::from(&mha.output),
            heads: mha.n_heads,
        }
    }

    /// Keys and values `[S, N_d]` of `source`.
    fn keys_values(&self, source: &[f32], rows: usize) -> (Vec<f32>, Vec<f32>) {
        (
            self.key.forward(source, rows),
            self.value.forward(source, rows),
        )
    }

    /// `x [T, N_d]` attending to `keys`/`values [S, N_d]` → `[T, N_d]`; with `causal`,
    /// row `i` sees keys `0..=i` only.
    fn forward(&self, x: &[f32], t: usize, keys: &[f32], values: &[f32], causal: bool) -> Vec<f32> {
        let d = self.query.outputs;
        let dh = d / self.heads;
        let s = keys.len() / d;
        let q = self.query.forward(x, t);
        let scale = 1.0 / (dh as f32).sqrt();
        let per_head: Vec<Vec<f32>> = (0..self.heads)
            .into_par_iter()
            .map(|h| {
                let mut scores = vec![0f32; t * s];
                let qh = Strided {
                    data: &q[h * dh..],
                    row: d,
                    col: 1,
                };
                let kt = Strided {
                    data: &keys[h * dh..],
                    row: 1,
                    col: d,
                };
                matmul_strided(qh, kt, &mut scores, s, t, dh, s, false);
                for (i, row) in scores.chunks_mut(s).enumerate() {
                    let seen = if causal { (i + 1).min(s) } else { s };
                    row[..seen].iter_mut().for_each(|v| *v *= scale);
                    softmax(&mut row[..seen]);
                    row[seen..].fill(0.0);
                }
                let mut context = vec![0f32; t * dh];
                let weights = Strided {
                    data: &scores,
                    row: s,
                    col: 1,
                };
                let vh = Strided {
                    data: &values[h * dh..],
                    row: d,
                    col: 1,
                };
                matmul_strided(weights, vh, &mut context, dh, t, s, dh, false);
                context
            })
            .collect();
        self.output.forward(&interleave_heads(&per_head, t, dh), t)
    }
}

/// One decoder layer (Burn's `TransformerDecoderLayer`, GELU feed-forward).
struct DecoderLayer {
    self_attn: Attention,
    cross_attn: Attention,
    inner: Dense,
    outer: Dense,
    norm_1: Norm,
    norm_2: Norm,
    norm_3: Norm,
    norm_first: bool,
}

impl DecoderLayer {
    /// Mirrors `TransformerDecoderLayer::forward` (as `incremental::layer_step` does for one
    /// row) with a causal self-attention mask and an unpadded memory.
    fn forward(&self, x: &mut [f32], t: usize, memory_kv: &(Vec<f32>, Vec<f32>)) {
        // Self-attention; post-norm applies `norm_3` at the end instead.
        let input = if self.norm_first {
            normalised(&self.norm_3, x)
        } else {
            x.to_vec()
        };
        let (k, v) = self.self_attn.keys_values(&input, t);
        let a = self.self_attn.forward(&input, t, &k, &v, true);
        add_into(x, &a);

        let input = self.sublayer_input(&self.norm_1, x);
        let c = self
            .cross_attn
            .forward(&input, t, &memory_kv.0, &memory_kv.1, false);
        add_into(x, &c);

        let input = self.sublayer_input(&self.norm_2, x);
        let mut hidden = self.inner.forward(&input, t);
        let width = self.inner.outputs;
        hidden
            .par_chunks_mut(width * ROWS_PER_TASK)
            .for_each(|rows| rows.iter_mut().for_each(|v| *v = gelu(*v)));
        let f = self.outer.forward(&hidden, t);
        add_into(x, &f);
        if !self.norm_first {
            self.norm_3.apply(x);
        }
    }
}

impl DecoderLayer {
    /// The input of a sublayer that `norm` precedes: pre-norm normalises a copy of the
    /// residual stream `x`; post-norm normalises `x` itself (closing the previous sublayer)
    /// and feeds it on.
    fn sublayer_input(&self, norm: &Norm, x: &mut [f32]) -> Vec<f32> {
        if self.norm_first {
            normalised(norm, x)
        } else {
            norm.apply(x);
            x.to_vec()
        }
    }
}

/// A normalised copy of `x`.
fn normalised(norm: &Norm, x: &[f32]) -> Vec<f32> {
    let mut copy = x.to_vec();
    norm.apply(&mut copy);
    copy
}

/// GELU with the error function, as Burn's `Gelu` computes it (to float rounding).
#[inline(always)]
fn gelu(x: f32) -> f32 {
    0.5 * x * (1.0 + erf(x * std::f32::consts::FRAC_1_SQRT_2))
}

/// The error function as a rational function of degree 13 / 8 on `[-4, 4]` (the
/// approximation Eigen and XLA use; beyond ±4, erf is ±1 in f32), in plain arithmetic so
/// that the GELU loop vectorises where `libm::erff` is a call per value. Absolute error
/// below 5e-7 (`erf_matches_libm`).
#[inline(always)]
fn erf(x: f32) -> f32 {
    let x = x.clamp(-4.0, 4.0);
    let x2 = x * x;
    let p = -2.726_142_3e-10;
    let p = p * x2 + 2.770_681_4e-8;
    let p = p * x2 - 2.101_024e-6;
    let p = p * x2 - 5.692_506_4e-5;
    let p = p * x2 - 7.349_906_3e-4;
    let p = p * x2 - 2.954_600_2e-3;
    let p = p * x2 - 1.609_603_3e-2;
    let q = -1.456_607_2e-5;
    let q = q * x2 - 2.133_740_6e-4;
    let q = q * x2 - 1.682_827e-3;
    let q = q * x2 - 7.373_329_2e-3;
    let q = q * x2 - 1.426_473_9e-2;
    x * p / q
}

/// The network's weights laid out for [`FusedParallel::predict`].
pub struct FusedParallel {
    tst: Vec<Dense>,
    tst_enabled: bool,
    frequencies: usize,
    max_frames: usize,
    pose_values: usize,
    project: Dense,
    blocks: Vec<Block>,
    start: Vec<f32>,
    decoder: Vec<DecoderLayer>,
    head: Dense,
    class_prior: Option<Vec<f32>>,
    classes: usize,
    d_model: usize,
    /// The sinusoidal positional encoding of frames `0..max_frames`, `[max_frames, N_d]`
    /// (longer sequences compute their own).
    positions: Vec<f32>,
}

impl FusedParallel {
    /// Copies the weights out of `model`; `None` where the network has a part this path
    /// does not cover (module docs).
    pub fn new(model: &TopoFormer) -> Option<Self> {
        let blocks = model
            .blocks
            .iter()
            .map(|b| {
                Some(Block {
                    attention: SrAttention::from(&b.attention)?,
                    norm_attention: Norm::from(&b.norm_attention),
                    ff_in: Dense::from(&b.ff_in),
                    ff_out: Dense::from(&b.ff_out),
                    norm_ff: Norm::from(&b.norm_ff),
                })
            })
            .collect::<Option<Vec<_>>>()?;
        let decoder = model
            .decoder
            .layers
            .iter()
            .map(|l| {
                matches!(l.pwff.activation, burn::nn::activation::Activation::Gelu(_)).then(|| {
                    DecoderLayer {
                        self_attn: Attention::from(&l.self_attn),
                        cross_attn: Attention::from(&l.cross_attn),
                        inner: Dense::from(&l.pwff.linear_inner),
                        outer: Dense::from(&l.pwff.linear_outer),
                        norm_1: Norm::from(&l.norm_1),
                        norm_2: Norm::from(&l.norm_2),
                        norm_3: Norm::from(&l.norm_3),
                        norm_first: l.norm_first,
                    }
                })
            })
            .collect::<Option<Vec<_>>>()?;
        let e = &model.embedding;
        let project = Dense::from(&e.project);
        let tst = e.mlp.layers.iter().map(Dense::from).collect::<Vec<_>>();
        let tst_out = tst.last()?.outputs;
        let classes = project.inputs.checked_sub(tst_out + model.d_model)?;
        Some(Self {
            tst,
            tst_enabled: e.enabled,
            frequencies: e.frequencies,
            max_frames: e.max_frames,
            pose_values: e.pose_values,
            project,
            blocks,
            start: values(model.start.val()),
            decoder,
            head: Dense::from(&model.head),
            class_prior: model.class_prior.as_ref().map(|p| values(p.val())),
            classes,
            d_model: model.d_model,
            positions: sinusoidal_values(e.max_frames, model.d_model),
        })
    }

    /// The follower `[T, J·3]` (normalised frame) for one sequence: `features [T, D]`
    /// row-major, `buckets [T, T]` (srRPE bucket of every frame pair, `0..K`), `class` its
    /// index — as `prep::prepare` makes them. Panics on inputs of other shapes (a bug in the
    /// caller, not bad user data). Run it on a pool thread (`on_compute_thread`) so the large
    /// products split.
    pub fn predict(&self, features: &[f32], t: usize, buckets: &[i64], class: usize) -> Vec<f32> {
        let d = self.d_model;
        assert!(t > 0 && features.len() % t == 0, "features must be [T, D]");
        assert!(class < self.classes, "class {class} of {}", self.classes);
        let dim = features.len() / t;
        assert_eq!(buckets.len(), t * t, "buckets must be [T, T]");
        let buckets: Vec<usize> = buckets.iter().map(|&b| b as usize).collect();
        for block in &self.blocks {
            let k = block.attention.buckets;
            assert!(
                k == 0 || buckets.iter().all(|&b| b < k),
                "srRPE bucket out of range"
            );
        }

        // Embedding: [TST(TPE ‖ FPE) ‖ class ‖ sinusoidal PE] → N_d.
        let embedded = if self.tst_enabled {
            let l = self.frequencies;
            let width = (1 + 2 * l) * (1 + dim);
            let mut input = vec![0f32; t * width];
            input
                .par_chunks_mut(width)
                .with_min_len(ROWS_PER_TASK)
                .enumerate()
                .for_each(|(i, row)| {
                    let index = [(i + 1) as f32 / self.max_frames as f32];
                    let (tpe, fpe) = row.split_at_mut(1 + 2 * l);
                    nerf_into(&index, l, tpe);
                    nerf_into(&features[i * dim..(i + 1) * dim], l, fpe);
                });
            let mut x = input;
            for layer in &self.tst {
                x = layer.forward(&x, t);
                x.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            x
        } else {
            let mut pose = vec![0f32; t * self.pose_values];
            for i in 0..t {
                pose[i * self.pose_values..(i + 1) * self.pose_values]
                    .copy_from_slice(&features[i * dim..i * dim + self.pose_values]);
            }
            let n = self.tst.len();
            let mut x = pose;
            for (k, layer) in self.tst.iter().enumerate() {
                x = layer.forward(&x, t);
                if k + 1 < n {
                    x.iter_mut().for_each(|v| *v = v.max(0.0));
                }
            }
            x
        };
        let tst_out = embedded.len() / t.max(1);
        let width = tst_out + self.classes + d;
        let longer;
        let pe = if t <= self.max_frames {
            &self.positions[..t * d]
        } else {
            longer = sinusoidal_values(t, d);
            &longer[..]
        };
        let mut joined = vec![0f32; t * width];
        for (i, row) in joined.chunks_mut(width).enumerate() {
            row[..tst_out].copy_from_slice(&embedded[i * tst_out..(i + 1) * tst_out]);
            row[tst_out + class] = 1.0;
            row[tst_out + self.classes..].copy_from_slice(&pe[i * d..(i + 1) * d]);
        }
        let mut x = self.project.forward(&joined, t);

        for block in &self.blocks {
            block.forward(&mut x, &buckets, t);
        }
        let memory = x;

        // Parallel decoding: every query is the start token plus its positional encoding.
        let mut y: Vec<f32> = pe
            .chunks(d)
            .flat_map(|p| p.iter().zip(&self.start).map(|(a, b)| a + b))
            .collect();
        let memory_kv: Vec<(Vec<f32>, Vec<f32>)> = self
            .decoder
            .par_iter()
            .map(|layer| layer.cross_attn.keys_values(&memory, t))
            .collect();
        for (layer, kv) in self.decoder.iter().zip(&memory_kv) {
            layer.forward(&mut y, t, kv);
        }
        let mut out = self.head.forward(&y, t);
        if let Some(prior) = &self.class_prior {
            let v = self.head.outputs;
            for row in out.chunks_mut(v) {
                add_into(row, &prior[class * v..(class + 1) * v]);
            }
        }
        out
    }
}

/// NeRF encoding of `x` (n values) into `out` (n (1 + 2L) values) with the layout of
/// [`crate::network::nerf_encoding`]: `x`, then `sin`, `cos` of `2^k π x` for each `k`.
fn nerf_into(x: &[f32], frequencies: usize, out: &mut [f32]) {
    let n = x.len();
    out[..n].copy_from_slice(x);
    for k in 0..frequencies {
        let scale = std::f32::consts::PI * (1u32 << k) as f32;
        for (i, v) in x.iter().enumerate() {
            let a = v * scale;
            out[(1 + 2 * k) * n + i] = a.sin();
            out[(2 + 2 * k) * n + i] = a.cos();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{erf, exp};

    #[test]
    fn erf_matches_libm() {
        let worst = (-60_000..=60_000)
            .map(|i| i as f32 * 1e-4)
            .map(|x| (erf(x) - libm::erff(x)).abs())
            .fold(0f32, f32::max);
        assert!(worst < 5e-7, "erf off libm by {worst}");
        assert!(
            (erf(f32::INFINITY) - 1.0).abs() < 5e-7
                && erf(f32::NEG_INFINITY) == -erf(f32::INFINITY)
        );
    }

    #[test]
    fn exp_matches_the_standard_library() {
        let worst = (-87_000..=20_000)
            .map(|i| i as f32 * 1e-3)
            .map(|x| ((exp(x) - x.exp()) / x.exp()).abs())
            .fold(0f32, f32::max);
        assert!(
            worst < 2e-7,
            "exp off the standard library by {worst} (relative)"
        );
        assert_eq!(exp(0.0), 1.0);
        assert!(exp(f32::NEG_INFINITY) < 1e-37);
    }
}
