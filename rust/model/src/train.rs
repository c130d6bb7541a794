//! The training loop (section 4.2): Adam, learning rate 1e-4, batch 6, 50 epochs, windows of
//! up to `window` frames, MPJPE loss, per-epoch validation, a JSONL log, atomic checkpoints
//! and resumable state.
//!
//! Reproducibility: the shuffling RNG (SplitMix64) and Burn's device RNG (initialisation;
//! reseeded with `seed + epoch` at every epoch) are seeded from `seed`, and every step draws
//! its dropout seed from the shuffling RNG ([`batch_gradients`]), so a CPU run and a resumed
//! run give the same weights.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsAccumulator, GradientsParams};
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device};
use ndarray::Array2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use topoformer_core::skeleton::Layout;

use crate::backend::on_compute_thread;
use crate::batch::{collate, Batch};
use crate::checkpoint::{self, write_atomic, CheckpointMeta, Precision};
use crate::config::TopoFormerConfig;
use crate::dropout;
use crate::error::{ModelError, Result};
use crate::evaluate::ClassPose;
use crate::network::{
    aligned_loss, mpjpe_loss, pose_loss, root_relative_loss, Decoding, TopoFormer,
};
use crate::predictor::window_starts;
use crate::prep::Prepared;
use crate::soup::WeightAverage;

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

/// Training hyper-parameters (not part of the network).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainOptions {
    /// Epochs (50).
    pub epochs: usize,
    /// Batch size (6).
    pub batch_size: usize,
    /// Adam learning rate (1e-4).
    pub learning_rate: f64,
    /// Longest training window (frames); longer sequences give a random window per epoch.
    pub window: usize,
    /// Seed of every RNG.
    pub seed: u64,
    /// Probability that a training step uses parallel decoding (all queries = start token)
    /// instead of teacher forcing, so that both decoding modes are trained.
    pub parallel_prob: f64,
    /// Storage precision of the written checkpoint.
    pub precision: Precision,
    /// Linear learning-rate warm-up over this many steps (0 = constant rate, the paper's).
    pub warmup_steps: usize,
    /// The training loss.
    pub loss: Loss,
    /// Stop after this many optimizer steps in total (tests, benchmarks); `None` = all epochs.
    pub max_steps: Option<usize>,
    /// Where the class prior starts (with `TopoFormerConfig::class_prior`): each class's
    /// Procrustes mean or median follower pose. Absent from the states of runs begun before
    /// it existed, which started at the mean.
    #[serde(default)]
    pub prior_start: ClassPose,
    /// Adam's ε: Burn's default 1e-5 (PyTorch's is 1e-8). The loss is in metres, so the
    /// gradients far from the output are small against 1e-5 and those layers move slowly;
    /// with 1e-8 the network fitted the training takes faster and generalised worse
    /// (docs/model.md, "Initialisation"). Runs begun before the option existed used 1e-5.
    #[serde(default = "burn_adam_epsilon")]
    pub adam_epsilon: f32,
    /// Average the weights of every epoch from this one (1-based) to the last, and write
    /// and validate that average (stochastic weight averaging along one run, docs/model.md,
    /// "Weight averaging"); `None` keeps the last epoch's weights. The running sums are part
    /// of the resume state.
    #[serde(default)]
    pub average_from: Option<usize>,
    /// Start from this checkpoint's weights instead of a fresh initialisation (fine-tuning;
    /// forks of one run for a weight soup, docs/model.md, "Weight soup"). Its config and
    /// classes must be this run's. The optimizer starts afresh.
    #[serde(default)]
    pub init_from: Option<PathBuf>,
    /// Standard deviation (metres) of Gaussian noise added to every coordinate of the
    /// leader's pose in each training step's inputs (after normalisation; the GLI features
    /// are left as they are): 0 adds none. A regulariser: the network learns a function of
    /// the leader that does not hang on a few centimetres of a Kinect joint (docs/model.md,
    /// "Leader noise"). Runs begun before the option existed used none.
    #[serde(default)]
    pub leader_noise: f32,
}

/// Burn's default Adam ε (`AdamConfig`'s), the default of [`TrainOptions::adam_epsilon`].
fn burn_adam_epsilon() -> f32 {
    1e-5
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            epochs: 50,
            batch_size: 6,
            learning_rate: 1e-4,
            window: 64,
            seed: 42,
            parallel_prob: 0.5,
            precision: Precision::F32,
            warmup_steps: 0,
            loss: Loss::RootRelative {
                root: 0,
                root_weight: 0.1,
            },
            max_steps: None,
            prior_start: ClassPose::Mean,
            adam_epsilon: burn_adam_epsilon(),
            average_from: None,
            init_from: None,
            leader_noise: 0.0,
        }
    }
}

/// What the loop reports to its caller (the CLI draws the progress bar from these).
#[derive(Debug, Clone)]
pub enum Event {
    /// Training starts (or resumes) at `epoch` with `steps_per_epoch`.
    Start {
        /// First epoch to run (0-based).
        epoch: usize,
        /// Total epochs.
        epochs: usize,
        /// Optimizer steps per epoch.
        steps_per_epoch: usize,
        /// Optimizer steps done before (a resumed run's; more than `epoch` whole epochs'
        /// when it stopped inside one).
        steps_done: usize,
    },
    /// One optimizer step.
    Step {
        /// Epoch (0-based).
        epoch: usize,
        /// Step within the epoch.
        step: usize,
        /// Loss of this batch (metres).
        loss: f32,
    },
    /// End of an epoch.
    Epoch(EpochRecord),
    /// The run stopped inside an epoch (`max_steps` reached): `record` holds the figures of
    /// the network written (its `train_loss` over the epoch's steps so far). No log line is
    /// written for it, and the resume state continues the epoch where it stopped.
    Stopped {
        /// The figures of the checkpoint written; `record.epoch` is the epoch stopped in.
        record: EpochRecord,
        /// Steps of that epoch done.
        steps: usize,
        /// Steps of a whole epoch.
        steps_per_epoch: usize,
    },
}

/// One line of the JSONL log.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpochRecord {
    /// Epoch (1-based, as completed).
    pub epoch: usize,
    /// Mean training loss (metres, [`Loss`], teacher-forced/parallel mix).
    pub train_loss: f32,
    /// Validation MPJPE in the normalised frame (metres), teacher forcing.
    pub val_teacher_forced: Option<f32>,
    /// Validation MPJPE, parallel decoding (leader + class only).
    pub val_parallel: Option<f32>,
    /// Validation MPJPE, autoregressive decoding (leader + class only).
    pub val_autoregressive: Option<f32>,
    /// Validation AME (per-frame rigidly aligned MPJPE, the paper's metric; metres),
    /// autoregressive decoding. Absent in logs written before it was recorded.
    #[serde(default)]
    pub val_ame_autoregressive: Option<f32>,
    /// Validation AME, parallel decoding (the shipped checkpoints' default decoding).
    /// Absent in logs written before it was recorded.
    #[serde(default)]
    pub val_ame_parallel: Option<f32>,
    /// Wall-clock seconds of training so far.
    pub elapsed_s: f64,
}

/// Where training writes.
#[derive(Debug, Clone)]
pub struct Outputs {
    /// The checkpoint (`.safetensors`), rewritten atomically after every epoch.
    pub checkpoint: PathBuf,
    /// The JSONL log (one [`EpochRecord`] per line, appended).
    pub log: PathBuf,
    /// Resume state folder (model + optimizer burnpacks and `state.json`).
    pub state: PathBuf,
}

impl Outputs {
    /// `checkpoint`, `<checkpoint>.log.jsonl` and `<checkpoint>.state/`.
    pub fn beside(checkpoint: &Path) -> Self {
        let s = checkpoint.to_string_lossy();
        let stem = s.strip_suffix(".safetensors").unwrap_or(&s);
        Self {
            checkpoint: checkpoint.to_path_buf(),
            log: PathBuf::from(format!("{stem}.log.jsonl")),
            state: PathBuf::from(format!("{stem}.state")),
        }
    }
}

/// What a run trains on, kept in its resume state so that `--resume` can refuse other data:
/// class slot k of the weights has learnt `labels[k]`, and the weights have seen the
/// training sequences, so continuing them on other labels would relabel what they learnt,
/// and on another split could train on what is then tested.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainedOn {
    /// The class labels, in slot order.
    pub labels: Vec<String>,
    /// The dataset, data folder and protocol, as the checkpoint's `data` records them
    /// (`dataset`, `root`, `protocol`; null where absent).
    pub dataset: serde_json::Value,
    /// See [`TrainedOn::dataset`].
    pub root: serde_json::Value,
    /// See [`TrainedOn::dataset`].
    pub protocol: serde_json::Value,
    /// The ids of the training items (mirrored copies included), in training order.
    pub train_ids: Vec<String>,
    /// The ids of the validation items.
    pub validation_ids: Vec<String>,
    /// [`content_fingerprint`] of the training items: takes re-converted or edited under
    /// the same ids (another frame rate, other joints) are other data. Absent from states
    /// written before it was kept.
    #[serde(default)]
    pub train_content: Option<String>,
    /// [`content_fingerprint`] of the validation items.
    #[serde(default)]
    pub validation_content: Option<String>,
}

impl TrainedOn {
    /// What a run of `meta` on these items trains on.
    pub fn of(meta: &CheckpointMeta, train_items: &[Item], val_items: &[Item]) -> Self {
        let field = |name: &str| meta.data.get(name).cloned().unwrap_or_default();
        Self {
            labels: meta.labels.clone(),
            dataset: field("dataset"),
            root: field("root"),
            protocol: field("protocol"),
            train_ids: train_items.iter().map(|i| i.id.clone()).collect(),
            validation_ids: val_items.iter().map(|i| i.id.clone()).collect(),
            train_content: Some(content_fingerprint(train_items)),
            validation_content: Some(content_fingerprint(val_items)),
        }
    }
}

/// A 64-bit FNV-1a hash, in hex, of what `items` hold bit for bit: each item's class, its
/// network inputs and its follower, with their shapes. Not cryptographic: it tells a
/// resume that the takes under the same ids are no longer the ones it trained on.
pub fn content_fingerprint(items: &[Item]) -> String {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            hash ^= u64::from(b);
            hash = hash.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for item in items {
        eat(&(item.class as u64).to_le_bytes());
        let arrays = [
            Some(&item.prepared.features),
            item.prepared.follower.as_ref(),
        ];
        for array in arrays.into_iter().flatten() {
            for &d in array.shape() {
                eat(&(d as u64).to_le_bytes());
            }
            for v in array.iter() {
                eat(&v.to_bits().to_le_bytes());
            }
        }
    }
    format!("{hash:016x}")
}

/// The ways in which `now` differs from `was`, as `name: was → now`; lists of ids by their
/// counts and a few of the ids only one side has.
fn trained_on_differences(was: &TrainedOn, now: &TrainedOn) -> Vec<String> {
    let mut out = Vec::new();
    if was.labels != now.labels {
        out.push(format!(
            "classes: [{}] → [{}]",
            was.labels.join(", "),
            now.labels.join(", ")
        ));
    }
    for (name, a, b) in [
        ("dataset", &was.dataset, &now.dataset),
        ("data folder", &was.root, &now.root),
        ("protocol", &was.protocol, &now.protocol),
    ] {
        if a != b {
            out.push(format!("{name}: {a} → {b}"));
        }
    }
    for (name, a, b) in [
        ("training sequences", &was.train_ids, &now.train_ids),
        (
            "validation sequences",
            &was.validation_ids,
            &now.validation_ids,
        ),
    ] {
        if a != b {
            out.push(format!("{name}: {}", id_list_difference(a, b)));
        }
    }
    for (name, ids_same, a, b) in [
        (
            "training sequences",
            was.train_ids == now.train_ids,
            &was.train_content,
            &now.train_content,
        ),
        (
            "validation sequences",
            was.validation_ids == now.validation_ids,
            &was.validation_content,
            &now.validation_content,
        ),
    ] {
        if let (true, Some(a), Some(b)) = (ids_same, a, b) {
            if a != b {
                out.push(format!(
                    "{name}: the same ids with other contents (takes re-converted or edited \
                     since the run began)"
                ));
            }
        }
    }
    out
}

/// `20 → 14 (only before: a, b, c and 3 more; only now: d)`, or `the same ids in another
/// order`.
fn id_list_difference(was: &[String], now: &[String]) -> String {
    let few = |ids: Vec<&String>| -> String {
        const SHOWN: usize = 3;
        let mut s = ids
            .iter()
            .take(SHOWN)
            .map(|i| i.as_str())
            .collect::<Vec<_>>()
            .join(", ");
        if ids.len() > SHOWN {
            s.push_str(&format!(" and {} more", ids.len() - SHOWN));
        }
        s
    };
    let only_before: Vec<&String> = was.iter().filter(|i| !now.contains(i)).collect();
    let only_now: Vec<&String> = now.iter().filter(|i| !was.contains(i)).collect();
    let mut parts = Vec::new();
    if !only_before.is_empty() {
        parts.push(format!("only before: {}", few(only_before)));
    }
    if !only_now.is_empty() {
        parts.push(format!("only now: {}", few(only_now)));
    }
    if parts.is_empty() {
        parts.push("the same ids in another order or number".into());
    }
    format!("{} → {} ({})", was.len(), now.len(), parts.join("; "))
}

/// The options a resumed run may change: how many epochs or steps to run, and how the
/// checkpoint is stored. Every other option changes what the weights learn (the batches,
/// the rate, the loss, the seed of the dropout masks), so a resume refuses a change to it.
const OPTIONS_A_RESUME_MAY_CHANGE: [&str; 3] = ["epochs", "max_steps", "precision"];

#[derive(Debug, Clone, Serialize, Deserialize)]
struct ResumeState {
    config: TopoFormerConfig,
    options: TrainOptions,
    /// Absent from states written before it was recorded: such a state is refused, since
    /// nothing says it was written for the same data.
    #[serde(default)]
    trained_on: Option<TrainedOn>,
    epochs_done: usize,
    steps_done: usize,
    rng: SplitMix,
    elapsed_s: f64,
    model_file: String,
    optim_file: String,
    history: Vec<EpochRecord>,
    /// The running sums of [`TrainOptions::average_from`] once averaging has begun: a file
    /// of the sums (f64, little-endian, in the order and shapes of the model's weights)
    /// and how many epochs they hold.
    #[serde(default)]
    average: Option<AverageFile>,
    /// A run stopped inside an epoch (by `max_steps`): where, so that a resume finishes that
    /// epoch with the batches it began, as an uninterrupted run would. Absent when the
    /// state is at the end of epoch `epochs_done`.
    #[serde(default)]
    partial: Option<PartialEpoch>,
    /// The CPU backend the run computed on (`training.backend` of its checkpoints), when the
    /// caller named one: another backend's arithmetic gives other weights, so a resume on
    /// one is refused like another option. Absent from states written before it was kept.
    #[serde(default)]
    backend: Option<String>,
}

/// The epoch a run stopped in ([`ResumeState::partial`]): its 0-based index, its batches
/// (item and window, in order), how many of them were trained, and their summed loss.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct PartialEpoch {
    epoch: usize,
    order: Vec<(usize, (usize, usize))>,
    steps: usize,
    loss_sum: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct AverageFile {
    file: String,
    epochs: usize,
}

/// The training options of the resume state in `state` (a run's `<stem>.state/` folder).
pub fn saved_options(state: &Path) -> Result<TrainOptions> {
    let file = state.join("state.json");
    let text = std::fs::read_to_string(&file).map_err(|e| ModelError::io(&file, e))?;
    let st: ResumeState = serde_json::from_str(&text)
        .map_err(|e| ModelError::checkpoint(&file, format!("resume state does not parse: {e}")))?;
    Ok(st.options)
}

/// The result of a run.
#[derive(Debug, Clone)]
pub struct TrainReport {
    /// Per-epoch records (including those of a resumed run's earlier part).
    pub history: Vec<EpochRecord>,
    /// Training time in seconds (summed over resumed parts).
    pub elapsed_s: f64,
    /// Total optimizer steps.
    pub steps: usize,
    /// The trained network (inference device).
    pub model: TopoFormer,
}

fn windows(items: &[Item], window: usize, rng: &mut SplitMix) -> Vec<(usize, (usize, usize))> {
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

/// Trains a network. `meta` is written into every checkpoint (its `training` field is
/// completed with the options, epochs and time). With `resume`, continues from
/// `outputs.state` when it exists, refusing a state written for another config, other
/// options that change what is learnt, or other data ([`TrainedOn`]); the log is then cut
/// back to the state's epochs.
#[allow(clippy::too_many_arguments)]
pub fn train(
    config: &TopoFormerConfig,
    options: &TrainOptions,
    train_items: &[Item],
    val_items: &[Item],
    meta: &CheckpointMeta,
    outputs: &Outputs,
    device: &Device,
    resume: bool,
    on_event: impl FnMut(&Event) + Send,
) -> Result<TrainReport> {
    on_compute_thread(|| {
        train_on_this_thread(
            config,
            options,
            train_items,
            val_items,
            meta,
            outputs,
            device,
            resume,
            on_event,
        )
    })
}

#[allow(clippy::too_many_arguments)]
fn train_on_this_thread(
    config: &TopoFormerConfig,
    options: &TrainOptions,
    train_items: &[Item],
    val_items: &[Item],
    meta: &CheckpointMeta,
    outputs: &Outputs,
    device: &Device,
    resume: bool,
    mut on_event: impl FnMut(&Event),
) -> Result<TrainReport> {
    config.validate().map_err(ModelError::Config)?;
    if train_items.is_empty() {
        return Err(ModelError::Input("no training sequences".into()));
    }
    if options.batch_size == 0 || options.window < 2 || options.epochs == 0 {
        return Err(ModelError::Config(
            "batch size and epochs must be > 0 and the window at least 2 frames".into(),
        ));
    }
    if options.window > config.max_frames {
        return Err(ModelError::Config(format!(
            "window {} exceeds the model's max_frames {}",
            options.window, config.max_frames
        )));
    }
    for it in train_items.iter().chain(val_items) {
        if it.class >= config.classes {
            return Err(ModelError::Input(format!(
                "{}: class {} out of range (config has {})",
                it.id, it.class, config.classes
            )));
        }
        if it.prepared.follower.is_none() {
            return Err(ModelError::Input(format!("{}: no follower motion", it.id)));
        }
    }
    remove_stale_temporaries(outputs);
    let layout = meta.layout.layout();
    let ad = device.clone().autodiff();
    ad.seed(options.seed);
    let mut model = TopoFormer::new(config, &ad);
    model = if config.class_prior {
        model.with_class_poses(&class_followers(
            train_items,
            config.classes,
            config.joints,
            options.prior_start,
        )?)?
    } else {
        model.with_output_bias(&mean_follower(train_items))
    };
    let mut optim = AdamConfig::new().with_epsilon(options.adam_epsilon).init();
    let mut rng = SplitMix(options.seed);
    let mut epochs_done = 0;
    let mut steps_done = 0;
    let mut elapsed_before = 0.0;
    let mut history = Vec::new();
    let mut average: Option<WeightAverage> = None;
    let mut partial: Option<PartialEpoch> = None;

    let trained_on = TrainedOn::of(meta, train_items, val_items);
    let state_file = outputs.state.join("state.json");
    if resume && state_file.exists() {
        let text =
            std::fs::read_to_string(&state_file).map_err(|e| ModelError::io(&state_file, e))?;
        let st: ResumeState = serde_json::from_str(&text).map_err(|e| {
            ModelError::checkpoint(&state_file, format!("resume state does not parse: {e}"))
        })?;
        let mut refusals = Vec::new();
        if st.config != *config {
            refusals.push(format!(
                "for a different model config ({})",
                config_differences(&st.config, config)
            ));
        }
        let mut option_changes = flagged(json_differences(
            &st.options,
            options,
            &OPTIONS_A_RESUME_MAY_CHANGE,
        ));
        if let (Some(was), Some(now)) = (&st.backend, backend_of(meta)) {
            if *was != now {
                option_changes.push(format!("--backend: {was} → {now}"));
            }
        }
        if !option_changes.is_empty() {
            refusals.push(format!(
                "with other training options ({})",
                option_changes.join(", ")
            ));
        }
        match &st.trained_on {
            Some(was) => {
                let data_changes = trained_on_differences(was, &trained_on);
                if !data_changes.is_empty() {
                    refusals.push(format!(
                        "for other training data ({})",
                        data_changes.join(", ")
                    ));
                }
            }
            None => {
                return Err(ModelError::checkpoint(
                    &state_file,
                    "resume state predates the record of what a run trains on (classes, data \
                     folder, protocol, training sequences), so --resume cannot check that this \
                     run continues on the same: train afresh without --resume",
                ))
            }
        }
        if !refusals.is_empty() {
            return Err(ModelError::checkpoint(
                &state_file,
                format!(
                    "resume state was written {}; pass the options and data of the killed run, \
                     or train afresh without --resume",
                    refusals.join("; ")
                ),
            ));
        }
        let read = |name: &str| -> Result<Bytes> {
            let p = outputs.state.join(name);
            let v = std::fs::read(&p).map_err(|e| ModelError::io(&p, e))?;
            Ok(Bytes::from_bytes_vec(v))
        };
        let record = ModuleRecord::from_bytes(read(&st.model_file)?).map_err(|e| {
            ModelError::checkpoint(outputs.state.join(&st.model_file), e.to_string())
        })?;
        model = model.try_load_record(record).map_err(|e| {
            ModelError::checkpoint(outputs.state.join(&st.model_file), e.to_string())
        })?;
        optim = optim.from_bytes(read(&st.optim_file)?).map_err(|e| {
            ModelError::checkpoint(outputs.state.join(&st.optim_file), e.to_string())
        })?;
        if let Some(saved) = &st.average {
            let path = outputs.state.join(&saved.file);
            let bytes = std::fs::read(&path).map_err(|e| ModelError::io(&path, e))?;
            average = Some(
                WeightAverage::from_bytes(&bytes, saved.epochs, &model.valid()).ok_or_else(
                    || ModelError::checkpoint(&path, "the weight average does not fit the model"),
                )?,
            );
        }
        if let Some(p) = &st.partial {
            if p.epoch != st.epochs_done || p.order.iter().any(|&(i, _)| i >= train_items.len()) {
                return Err(ModelError::checkpoint(
                    &state_file,
                    "the resume state's unfinished epoch does not follow its finished ones",
                ));
            }
        }
        partial = st.partial;
        epochs_done = st.epochs_done;
        steps_done = st.steps_done;
        rng = st.rng;
        elapsed_before = st.elapsed_s;
        history = st.history;
        // The log gets its line of an epoch before the state commits that epoch, so a run
        // killed in between has logged an epoch it will run again: the log is cut back to the
        // committed epochs (written whole, then renamed, so a kill now loses no line).
        write_jsonl(&outputs.log, &history)?;
    } else {
        if let Some(start) = &options.init_from {
            model = started_from(model, start, config, &meta.labels, &ad)?;
        }
        // A fresh run (also `resume` with nothing to resume) starts a fresh log.
        if outputs.log.exists() {
            std::fs::remove_file(&outputs.log).map_err(|e| ModelError::io(&outputs.log, e))?;
        }
    }

    let steps_per_epoch = train_items.len().div_ceil(options.batch_size);
    on_event(&Event::Start {
        epoch: epochs_done,
        epochs: options.epochs,
        steps_per_epoch,
        steps_done,
    });
    let started = Instant::now();
    let reached = |steps: usize| options.max_steps.is_some_and(|m| steps >= m);
    for epoch in epochs_done..options.epochs {
        if reached(steps_done) {
            break;
        }
        // Not dead although dropout no longer draws from the device RNG: Burn initialises
        // most parameters lazily, on first use, so the first epoch's reseed decides their
        // values (removing it changes the weights of a seeded run).
        ad.seed(options.seed.wrapping_add(epoch as u64 + 1));
        // An epoch a stopped run began continues with its batches (their windows and order
        // were drawn from the RNG then); any other draws its own.
        let (order, first_step, mut loss_sum) = match partial.take() {
            Some(p) => (p.order, p.steps, p.loss_sum),
            None => {
                let mut order = windows(train_items, options.window, &mut rng);
                rng.shuffle(&mut order);
                (order, 0, 0f64)
            }
        };
        let mut loss_n = first_step;
        let mut stopped_at = None;
        for (step, chunk) in order
            .chunks(options.batch_size)
            .enumerate()
            .skip(first_step)
        {
            if reached(steps_done) {
                stopped_at = Some(step);
                break;
            }
            let crops = chunk
                .iter()
                .map(|&(i, (start, len))| {
                    let item = &train_items[i];
                    let frames = (start, start + len);
                    let t = item.prepared.features.nrows();
                    let reference = prediction_window_around(frames, t, config.max_frames);
                    let crop = item.prepared.crop(layout, config, frames, reference);
                    crop.map(|p| (p, item.class, len))
                })
                .collect::<Result<Vec<_>>>()?;
            let refs: Vec<_> = crops
                .iter()
                .map(|(p, class, len)| (p, *class, (0, *len)))
                .collect();
            let mut shards = shard_batches(&refs, config.classes, &ad);
            if options.leader_noise > 0.0 {
                // Drawn only with noise on, so that the batches of a run without it stay
                // those of the runs before the option.
                let mut noise = SplitMix(rng.next_u64());
                for shard in &mut shards {
                    jitter_leader(shard, options.leader_noise, &mut noise);
                }
            }
            let parallel = rng.unit() < options.parallel_prob;
            let (grads, value) =
                batch_gradients(&model, &shards, parallel, &options.loss, rng.next_u64());
            if !value.is_finite() {
                return Err(ModelError::Input(format!(
                    "training diverged: non-finite loss at epoch {} step {step}",
                    epoch + 1
                )));
            }
            let lr = if options.warmup_steps > 0 {
                options.learning_rate
                    * ((steps_done + 1) as f64 / options.warmup_steps as f64).min(1.0)
            } else {
                options.learning_rate
            };
            model = optim.step(lr, model, grads);
            loss_sum += value as f64;
            loss_n += 1;
            steps_done += 1;
            on_event(&Event::Step {
                epoch,
                step,
                loss: value,
            });
        }
        let mut valid_model = model.valid();
        if options.average_from.is_some_and(|first| epoch + 1 >= first) {
            // What is validated and written is the average: the network this run yields.
            // A stopped epoch's weights join it in what is written only, not in the sums
            // the state keeps: the resumed epoch adds its finished weights.
            let mut with_this = if stopped_at.is_some() {
                average.clone()
            } else {
                average.take()
            };
            WeightAverage::add(&mut with_this, &valid_model);
            if let Some(avg) = &with_this {
                valid_model = avg.model(valid_model, device)?;
            }
            if stopped_at.is_none() {
                average = with_this;
            }
        }
        let val = validate(
            &valid_model,
            val_items,
            layout,
            config,
            options.batch_size,
            device,
        )?;
        // Weights gone non-finite (e.g. by a step with a huge learning rate) show here
        // first: stop before they are written as a checkpoint that cannot be used.
        let train_loss = (loss_sum / loss_n.max(1) as f64) as f32;
        let figures = [
            ("training loss", Some(train_loss)),
            ("teacher-forced validation MPJPE", val.teacher_forced),
            ("parallel validation MPJPE", val.parallel),
            ("autoregressive validation MPJPE", val.autoregressive),
            ("autoregressive validation AME", val.ame_autoregressive),
            ("parallel validation AME", val.ame_parallel),
        ];
        if let Some((what, _)) = figures
            .iter()
            .find(|(_, v)| v.is_some_and(|v| !v.is_finite()))
        {
            return Err(ModelError::Input(format!(
                "training diverged: the {what} of epoch {} is not finite; no checkpoint \
                 written for it (try a lower --lr)",
                epoch + 1
            )));
        }
        let elapsed = elapsed_before + started.elapsed().as_secs_f64();
        let record = EpochRecord {
            epoch: epoch + 1,
            train_loss,
            val_teacher_forced: val.teacher_forced,
            val_parallel: val.parallel,
            val_autoregressive: val.autoregressive,
            val_ame_autoregressive: val.ame_autoregressive,
            val_ame_parallel: val.ame_parallel,
            elapsed_s: elapsed,
        };
        let stopped = stopped_at.map(|step| PartialEpoch {
            epoch,
            order: order.clone(),
            steps: step,
            loss_sum,
        });
        match &stopped {
            Some(p) => on_event(&Event::Stopped {
                record: record.clone(),
                steps: p.steps,
                steps_per_epoch,
            }),
            None => {
                history.push(record.clone());
                append_jsonl(&outputs.log, &record)?;
                on_event(&Event::Epoch(record.clone()));
            }
        }

        // Checkpoint (weights + metadata), then the resume state; the state file is the
        // commit point, so a kill at any moment leaves the previous consistent state.
        let mut meta = meta.clone();
        meta.config = config.clone();
        meta.training = training_meta(&meta.training, options, &history, steps_done, elapsed);
        if let (Some(p), Some(fields)) = (&stopped, meta.training.as_object_mut()) {
            fields.insert(
                "stopped_in_epoch".into(),
                serde_json::json!({
                    "epoch": epoch + 1,
                    "steps": p.steps,
                    "of": steps_per_epoch,
                    // The figures of the network written (`last_epoch`'s are an earlier one's).
                    "figures": record,
                }),
            );
        }
        checkpoint::save(&outputs.checkpoint, &valid_model, &meta, options.precision)?;
        // A stopped epoch's files are named by the step, its average (of the finished
        // epochs only) by the last finished epoch.
        let (files, done) = match &stopped {
            Some(_) => (format!("{:04}-step{steps_done:06}", epoch + 1), epoch),
            None => (format!("{:04}", epoch + 1), epoch + 1),
        };
        save_state(
            outputs,
            &model,
            &optim,
            ResumeState {
                config: config.clone(),
                options: options.clone(),
                trained_on: Some(trained_on.clone()),
                epochs_done: done,
                steps_done,
                rng,
                elapsed_s: elapsed,
                model_file: format!("model-{files}.bpk"),
                optim_file: format!("optim-{files}.bpk"),
                history: history.clone(),
                average: average.as_ref().map(|avg| AverageFile {
                    file: format!("average-{done:04}.f64"),
                    epochs: avg.epochs,
                }),
                partial: stopped.clone(),
                backend: backend_of(&meta),
            },
            average.as_ref(),
        )?;
        if stopped.is_some() {
            break;
        }
    }
    let elapsed = elapsed_before + started.elapsed().as_secs_f64();
    let model = match &average {
        Some(avg) => avg.model(model.valid(), device)?,
        None => model.valid(),
    };
    Ok(TrainReport {
        history,
        elapsed_s: elapsed,
        steps: steps_done,
        model,
    })
}

/// The CPU backend a run's checkpoints record (`training.backend`), if the caller set it.
fn backend_of(meta: &CheckpointMeta) -> Option<String> {
    meta.training
        .get("backend")
        .and_then(|b| b.as_str())
        .map(str::to_string)
}

/// `model` carrying the weights of the checkpoint `start`, which must have been written for
/// the same config and classes (class slot k of its weights has learnt its `labels[k]`).
fn started_from(
    model: TopoFormer,
    start: &Path,
    config: &TopoFormerConfig,
    labels: &[String],
    device: &Device,
) -> Result<TopoFormer> {
    let (start_model, start_meta) = checkpoint::load(start, device)?;
    if start_meta.config != *config {
        return Err(ModelError::checkpoint(
            start,
            format!(
                "cannot start from it: it was written for another model config ({})",
                config_differences(&start_meta.config, config)
            ),
        ));
    }
    if start_meta.labels != labels {
        return Err(ModelError::checkpoint(
            start,
            format!(
                "cannot start from it: its classes [{}] are not this run's [{}]",
                start_meta.labels.join(", "),
                labels.join(", ")
            ),
        ));
    }
    let weights = checkpoint::weights(&start_model)
        .into_iter()
        .map(|(name, shape, values)| (name, (shape, values)))
        .collect();
    checkpoint::with_weights(model, &weights, device)
}

/// The fields in which two configs differ, as `name: was → now` (dotted paths, e.g.
/// `encoder.blocks: 6 → 1`), so that a refused resume says which option changed.
fn config_differences(was: &TopoFormerConfig, now: &TopoFormerConfig) -> String {
    let out = json_differences(was, now, &[]);
    let out = flagged(out);
    if out.is_empty() {
        "no field differs in its serialised form".into()
    } else {
        out.join(", ")
    }
}

/// The `topoformer train` flag that sets a field of the resume state's options or of the
/// model configuration (a dotted path of [`json_differences`]), and whether the field holds
/// the flag's value as given (`--lr: 0.0001 → 0.0005`) rather than something the flag
/// decides (`--ablation (tst.enabled: true → false)`). None for a field no flag sets.
fn train_flag(path: &str) -> Option<(&'static str, bool)> {
    let mut parts = path.split('.');
    let first = parts.next().unwrap_or_default();
    Some(match (first, parts.next(), parts.next()) {
        ("learning_rate", None, _) => ("--lr", true),
        ("batch_size", None, _) => ("--batch-size", true),
        ("window", None, _) => ("--window", true),
        ("seed", None, _) => ("--seed", true),
        ("init_from", None, _) => ("--init-from", true),
        ("leader_noise", None, _) => ("--leader-noise", true),
        ("parallel_prob", None, _) => ("--parallel-prob", true),
        ("warmup_steps", None, _) => ("--warmup-steps", true),
        ("prior_start", None, _) => ("--class-prior-start", true),
        ("adam_epsilon", None, _) => ("--adam-epsilon", true),
        ("mlp_init", None, _) => ("--mlp-init", true),
        ("average_from", None, _) => ("--average-from", true),
        // `{"aligned": {"mpjpe_weight": 0.1}}`: the weight is --loss-weight, the variant --loss.
        ("loss", Some(_), Some(_)) => ("--loss-weight", true),
        ("loss", _, _) => ("--loss", false),
        ("d_model", None, _) => ("--d-model", true),
        ("dropout", None, _) => ("--dropout", true),
        ("encoder", Some("blocks"), None) => ("--blocks", true),
        ("decoder", Some("layers"), None) => ("--decoder-layers", true),
        ("encoder" | "decoder", Some("d_ff"), None) => ("--d-ff", true),
        ("class_prior", None, _) => ("--no-class-prior", false),
        ("normalisation", None, _) => ("--normalisation", false),
        ("tst", Some("enabled"), None) | ("encoder", Some("relative"), _) => ("--ablation", false),
        _ => return None,
    })
}

/// [`json_differences`] named by the `topoformer train` flag where one sets the field
/// ([`train_flag`]); a line repeated (`--d-ff` sets the encoder's and the decoder's) once.
fn flagged(differences: Vec<(String, String)>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for (path, change) in differences {
        // No window at all is `--no-average`, not an `--average-from` of "null".
        if path == "average_from" && (change.ends_with("→ null") || change.starts_with("null →"))
        {
            let line = format!("--no-average (average_from: {change})");
            if !out.contains(&line) {
                out.push(line);
            }
            continue;
        }
        let line = match train_flag(&path) {
            Some((flag, true)) => format!("{flag}: {change}"),
            Some((flag, false)) => format!("{flag} ({path}: {change})"),
            None => format!("{path}: {change}"),
        };
        if !out.contains(&line) {
            out.push(line);
        }
    }
    out
}

/// The fields in which the serialised forms of two values differ, as (`name`, `was → now`)
/// (dotted paths), leaving out the top-level fields `ignored`.
fn json_differences<T: Serialize>(was: &T, now: &T, ignored: &[&str]) -> Vec<(String, String)> {
    fn walk(
        prefix: &str,
        a: &serde_json::Value,
        b: &serde_json::Value,
        out: &mut Vec<(String, String)>,
    ) {
        match (a, b) {
            (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let path = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    let null = serde_json::Value::Null;
                    walk(
                        &path,
                        x.get(k).unwrap_or(&null),
                        y.get(k).unwrap_or(&null),
                        out,
                    );
                }
            }
            _ if a != b => out.push((prefix.to_string(), format!("{a} → {b}"))),
            _ => {}
        }
    }
    let (Ok(mut a), Ok(mut b)) = (serde_json::to_value(was), serde_json::to_value(now)) else {
        return vec![("the values".into(), "do not serialise".into())];
    };
    for value in [&mut a, &mut b] {
        if let serde_json::Value::Object(fields) = value {
            for name in ignored {
                fields.remove(*name);
            }
        }
    }
    let mut out = Vec::new();
    walk("", &a, &b, &mut out);
    out
}

/// Per class, the Procrustes mean or median (core `metrics::procrustes_mean`,
/// `procrustes_median`) of the normalised follower frames of the training windows, `J·3`
/// values; a class without training frames gets the pose of all classes' frames.
pub fn class_followers(
    items: &[Item],
    classes: usize,
    joints: usize,
    kind: ClassPose,
) -> Result<Vec<Vec<f32>>> {
    let mut frames: Vec<Vec<Array2<f32>>> = vec![Vec::new(); classes];
    for it in items {
        if it.class >= classes {
            return Err(ModelError::Input(format!(
                "{}: class {} out of range ({classes} classes)",
                it.id, it.class
            )));
        }
        if let Some(f) = &it.prepared.follower {
            for row in f.rows() {
                let pose = Array2::from_shape_vec((joints, 3), row.to_vec())
                    .map_err(|e| ModelError::Input(format!("{}: {e}", it.id)))?;
                frames[it.class].push(pose);
            }
        }
    }
    let centre = |frames: &[&Array2<f32>]| -> Result<Vec<f32>> {
        let views: Vec<_> = frames.iter().map(|f| f.view()).collect();
        let pose = kind
            .of(&views)
            .map_err(|e| ModelError::Input(format!("class follower pose ({kind:?}): {e}")))?;
        Ok(pose.into_iter().collect())
    };
    let all: Vec<&Array2<f32>> = frames.iter().flatten().collect();
    if all.is_empty() {
        return Err(ModelError::Input(
            "no follower frames in the training data".into(),
        ));
    }
    let overall = centre(&all)?;
    frames
        .iter()
        .map(|class| {
            if class.is_empty() {
                Ok(overall.clone())
            } else {
                centre(&class.iter().collect::<Vec<_>>())
            }
        })
        .collect()
}

/// The mean normalised follower pose `[J·3]` over every training frame.
pub fn mean_follower(items: &[Item]) -> Vec<f32> {
    let mut sum: Vec<f64> = Vec::new();
    let mut n = 0f64;
    for it in items {
        if let Some(f) = &it.prepared.follower {
            if sum.is_empty() {
                sum = vec![0.0; f.ncols()];
            }
            for row in f.rows() {
                for (s, v) in sum.iter_mut().zip(row.iter()) {
                    *s += *v as f64;
                }
                n += 1.0;
            }
        }
    }
    sum.iter().map(|s| (s / n.max(1.0)) as f32).collect()
}

fn training_meta(
    base: &serde_json::Value,
    options: &TrainOptions,
    history: &[EpochRecord],
    steps: usize,
    elapsed: f64,
) -> serde_json::Value {
    let mut v = match base {
        serde_json::Value::Object(m) => m.clone(),
        _ => serde_json::Map::new(),
    };
    v.insert(
        "options".into(),
        serde_json::to_value(options).unwrap_or_default(),
    );
    v.insert("epochs_done".into(), history.len().into());
    v.insert("steps".into(), steps.into());
    v.insert("elapsed_s".into(), elapsed.into());
    if let Some(last) = history.last() {
        v.insert(
            "last_epoch".into(),
            serde_json::to_value(last).unwrap_or_default(),
        );
    }
    serde_json::Value::Object(v)
}

/// Removes the temporary files a killed run of these outputs left half-written: in the
/// resume state's folder, every one; beside the checkpoint and the log, theirs (that folder
/// may hold other runs' outputs, written at the same time).
fn remove_stale_temporaries(outputs: &Outputs) {
    use topoformer_core::files::remove_stale_temporaries as remove;
    remove(&outputs.state, None);
    for file in [&outputs.checkpoint, &outputs.log] {
        let dir = match file.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        if let Some(name) = file.file_name().and_then(|n| n.to_str()) {
            remove(dir, Some(name));
        }
    }
}

fn append_jsonl(path: &Path, record: &EpochRecord) -> Result<()> {
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
    }
    let line = serde_json::to_string(record).map_err(|e| ModelError::Config(e.to_string()))?;
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| ModelError::io(path, e))?;
    writeln!(f, "{line}").map_err(|e| ModelError::io(path, e))
}

/// Writes `records` as the whole JSONL log, atomically.
fn write_jsonl(path: &Path, records: &[EpochRecord]) -> Result<()> {
    let mut text = String::new();
    for record in records {
        text.push_str(
            &serde_json::to_string(record).map_err(|e| ModelError::Config(e.to_string()))?,
        );
        text.push('\n');
    }
    write_atomic(path, text.as_bytes())
}

fn save_state(
    outputs: &Outputs,
    model: &TopoFormer,
    optim: &burn::optim::ModuleOptimizer,
    state: ResumeState,
    average: Option<&WeightAverage>,
) -> Result<()> {
    let dir = &outputs.state;
    std::fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
    let model_bytes = model
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| ModelError::checkpoint(dir, e.to_string()))?;
    write_atomic(&dir.join(&state.model_file), &model_bytes)?;
    let optim_bytes = optim
        .into_bytes()
        .map_err(|e| ModelError::checkpoint(dir, e.to_string()))?;
    write_atomic(&dir.join(&state.optim_file), &optim_bytes)?;
    if let (Some(avg), Some(file)) = (average, &state.average) {
        write_atomic(&dir.join(&file.file), &avg.to_bytes())?;
    }
    let json = serde_json::to_vec_pretty(&state).map_err(|e| ModelError::Config(e.to_string()))?;
    write_atomic(&dir.join("state.json"), &json)?;
    // Older state files are no longer referenced.
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            let average_file = state.average.as_ref().map(|a| a.file.as_str());
            if (name.starts_with("model-")
                || name.starts_with("optim-")
                || name.starts_with("average-"))
                && name != state.model_file
                && name != state.optim_file
                && Some(name.as_str()) != average_file
            {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    Ok(())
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

    #[test]
    fn a_refused_resume_names_the_options_that_differ() {
        let was = TopoFormerConfig::paper(15, 7);
        let mut now = was.clone();
        now.encoder.blocks = 1;
        now.d_model = 16;
        // Docs review B3: named by the CLI flag where one sets the field.
        assert_eq!(
            config_differences(&was, &now),
            format!(
                "--d-model: {} → 16, --blocks: {} → 1",
                was.d_model, was.encoder.blocks
            )
        );
        // A flag that sets two fields is named once; what a flag decides shows the field; a
        // field no flag sets keeps its name.
        let mut other = was.clone();
        other.encoder.d_ff = 64;
        other.decoder.d_ff = 64;
        other.tst.enabled = false;
        other.class_prior = !was.class_prior;
        other.max_frames = 64;
        assert_eq!(
            config_differences(&was, &other),
            format!(
                "--no-class-prior (class_prior: {} → {}), --d-ff: {} → 64, max_frames: {} → \
                 64, --ablation (tst.enabled: true → false)",
                was.class_prior, other.class_prior, was.encoder.d_ff, was.max_frames
            )
        );
    }

    #[test]
    fn training_options_are_named_by_their_flags() {
        let lines = |path: &str, change: &str| flagged(vec![(path.into(), change.into())]);
        assert_eq!(
            lines("learning_rate", "0.0001 → 0.0005"),
            ["--lr: 0.0001 → 0.0005"]
        );
        assert_eq!(lines("batch_size", "6 → 8"), ["--batch-size: 6 → 8"]);
        assert_eq!(
            lines("prior_start", "\"mean\" → \"median\""),
            ["--class-prior-start: \"mean\" → \"median\""]
        );
        assert_eq!(
            lines("loss.aligned.mpjpe_weight", "0.1 → 0.2"),
            ["--loss-weight: 0.1 → 0.2"]
        );
        assert_eq!(
            lines("loss", "\"mpjpe\" → {}"),
            ["--loss (loss: \"mpjpe\" → {})"]
        );
        // A resume with or without --no-average, against a run begun the other way.
        assert_eq!(
            lines("average_from", "11 → null"),
            ["--no-average (average_from: 11 → null)"]
        );
        assert_eq!(
            lines("average_from", "null → 11"),
            ["--no-average (average_from: null → 11)"]
        );
        assert_eq!(lines("average_from", "11 → 3"), ["--average-from: 11 → 3"]);
    }
}
