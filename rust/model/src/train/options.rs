//! What a run is given and what it gives back: the run, its training options, the outputs it writes,
//! the events it reports, the log's records and the report of a finished run.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::batches::{Item, Loss};
use crate::checkpoint::{CheckpointMeta, Precision};
use crate::config::TopoFormerConfig;
use crate::evaluate::ClassPose;
use crate::network::TopoFormer;

/// Training hyper-parameters (not part of the network). The defaults are the library's,
/// not the recipe `topoformer train` runs (its loss and weight averaging differ:
/// docs/training.md, "The CLI's recipe and the library's defaults").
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
    /// End of an epoch (its log line written, its checkpoint and state not yet).
    Epoch(EpochRecord),
    /// The checkpoint and the resume state are written: from now on `--resume` continues
    /// after `epochs_done` epochs (inside the next one after a `Stopped`).
    Saved {
        /// Epochs finished in the state written.
        epochs_done: usize,
    },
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

/// One training run: the network, how it is trained, on what, what every checkpoint's
/// metadata says, and where it writes. Named fields because two of them are sequence
/// lists and three are flags or paths a positional call could swap unnoticed.
#[derive(Clone, Copy)]
pub struct TrainRun<'a> {
    /// The network to train.
    pub config: &'a TopoFormerConfig,
    /// How it is trained.
    pub options: &'a TrainOptions,
    /// The training sequences.
    pub train_items: &'a [Item],
    /// The per-epoch validation sequences (may be empty).
    pub val_items: &'a [Item],
    /// Written into every checkpoint; its `training` field is completed with the options,
    /// epochs and time.
    pub meta: &'a CheckpointMeta,
    /// The checkpoint, log and resume state.
    pub outputs: &'a Outputs,
    /// Continue from `outputs.state` when it exists (see [`train`](super::train)).
    pub resume: bool,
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
