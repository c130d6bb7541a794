//! The TopoFormer network in Burn: model, training, evaluation, checkpoints.
//!
//! - [`config`]: hyper-parameters as data ([`TopoFormerConfig::paper`] is the library's
//!   default; `topoformer train` departs from it and from [`train::TrainOptions`]'s defaults
//!   in class prior, normalisation, loss and weight averaging: docs/training.md, "The CLI's
//!   recipe and the library's defaults") and the paper's ablations.
//! - [`network`]: TST block, SR-MSA blocks, Transformer decoder; [`Decoding`] modes.
//! - [`prep`]: normalisation into the leader's body frame, GLI features, srRPE buckets.
//! - [`data`]: a dataset protocol loaded into prepared items; validation hold-outs,
//!   mirrored and role-swapped copies.
//! - [`batch`]: prepared items collated into padded tensor batches.
//! - [`decoder`]: the decoder's full-sequence pass over Burn's decoder weights.
//! - [`dropout`]: inverted dropout with a cheap counter-based mask.
//! - [`incremental`]: autoregressive decoding with a key/value cache.
//! - [`fused`]: parallel decoding of one sequence on plain buffers (the fast path
//!   [`Predictor`] takes; equal to the Burn forward pass).
//! - [`checkpoint`]: `.safetensors` checkpoints with metadata.
//! - [`predictor`]: the public inference API ([`Predictor`]).
//! - [`train`]: the training loop (Adam, JSONL log, atomic checkpoints, resume).
//! - [`soup`]: several checkpoints made into one: a weight soup of forks of one run (and the
//!   running sum training keeps to average its epochs), or an ensemble that averages the
//!   networks' predictions.
//! - [`evaluate`]: AME / JME / AIF tables for models and baselines.
//! - [`backend`]: the Burn backends a build offers ([`CpuBackend`]) and
//!   [`on_compute_thread`], which runs work on the backends' thread pool.
//! - [`error`]: the crate's [`ModelError`] and [`Result`].

pub mod backend;
pub mod batch;
pub mod checkpoint;
pub mod config;
pub mod data;
pub mod decoder;
pub mod dropout;
pub mod error;
pub mod evaluate;
pub mod fused;
pub mod incremental;
pub mod network;
pub mod predictor;
pub mod prep;
pub mod soup;
pub mod train;

pub use backend::{on_compute_thread, CpuBackend};
pub use burn;
pub use config::{Ablation, MlpInit, RelativeEncoding, SrRpeParams, TopoFormerConfig};
pub use error::{ModelError, Result};
pub use network::{Decoding, TopoFormer};
pub use predictor::Predictor;
