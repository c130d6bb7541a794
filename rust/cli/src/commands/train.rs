//! `topoformer train`: trains TopoFormer on a dataset protocol (the optimisation of the
//! paper's section 4.2; the loss, class prior and normalisation of the shipped recipe,
//! docs/training.md).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use super::eval::coverage::untested_classes;
use super::{refuse_overwriting_inputs, ProtocolArg};
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use topoformer_core::datasets::protocol::{
    action_counts, label_case_notes, single_take_notes, split_notes, untrained_class_notes,
};
use topoformer_core::datasets::{self, Dataset, Protocol};
use topoformer_core::features::Normalisation;
use topoformer_model::checkpoint::{
    normalisation_description, read_meta, CheckpointMeta, Precision,
};
use topoformer_model::config::{Ablation, MlpInit, TopoFormerConfig};
use topoformer_model::data::{
    hold_out, hold_out_groups, hold_out_ids, items, load_protocol, mirrored_items,
    role_swapped_sequences, ProtocolData,
};
use topoformer_model::evaluate::ClassPose;
use topoformer_model::train::{
    saved_options, saved_progress, train, Event, Item, Loss, Outputs, SavedProgress, TrainOptions,
    TrainRun,
};
use topoformer_model::{CpuBackend, Decoding};

/// `--val-by`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ValBy {
    /// Single sequences, drawn from all of them.
    Takes,
    /// Whole groups: SBU subject pairs, ExPI couples, CHI3D subjects, a takes folder's
    /// first folders.
    Groups,
}

/// `--mlp-init`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum MlpInitArg {
    He,
    Uniform,
}

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder (e.g. ../shared/data/sbu-kinect).
    #[arg(long)]
    pub data: PathBuf,
    #[command(flatten)]
    pub protocol: ProtocolArg,
    /// Output checkpoint (.safetensors); the log goes to <stem>.log.jsonl and the resume
    /// state to <stem>.state/.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Ablation (the paper's Tables 4–6).
    #[arg(long, default_value = "full", value_parser = super::values::ablation())]
    pub ablation: Ablation,
    /// Model width N_d (paper: 256).
    #[arg(long)]
    pub d_model: Option<usize>,
    /// Encoder blocks (paper: 6).
    #[arg(long)]
    pub blocks: Option<usize>,
    /// Decoder layers (default 6).
    #[arg(long)]
    pub decoder_layers: Option<usize>,
    /// Feed-forward width of encoder and decoder (default 1024).
    #[arg(long)]
    pub d_ff: Option<usize>,
    /// Dropout in the encoder and decoder (paper config: 0.1).
    #[arg(long, allow_negative_numbers = true)]
    pub dropout: Option<f64>,
    /// How the MLPs' layers start: `he` (normal, zero biases) or `uniform` (Burn's Linear
    /// default, under which the TST's eight layers silence its input, so that the network
    /// ignores the leader; checkpoints written before this option used it; docs/model.md,
    /// "Initialisation").
    #[arg(long, value_enum, default_value = "he")]
    pub mlp_init: MlpInitArg,
    /// Epochs (paper: 50).
    #[arg(long, default_value_t = 50)]
    pub epochs: usize,
    /// Batch size (paper: 6).
    #[arg(long, default_value_t = 6)]
    pub batch_size: usize,
    /// Adam learning rate (paper: 1e-4).
    #[arg(long, default_value_t = 1e-4, allow_negative_numbers = true)]
    pub lr: f64,
    /// Longest training window in frames.
    #[arg(long, default_value_t = 64)]
    pub window: usize,
    /// Seed of every RNG (a CPU run is reproducible).
    #[arg(long, default_value_t = 42)]
    pub seed: u64,
    /// Share of training steps decoded in parallel (the rest teacher-forced).
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pub parallel_prob: f64,
    /// Share of training sequences held out for per-epoch validation.
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub val_fraction: f64,
    /// What --val-fraction holds out: `takes` (single sequences) or `groups` (every
    /// sequence of a share of the groups — SBU's subject pairs, ExPI's couples, CHI3D's
    /// subjects, a takes folder's first folders — so that validation, like the protocols'
    /// tests, is on people or recordings not trained on: docs/training.md, "Validation").
    #[arg(
        long,
        value_enum,
        default_value = "takes",
        conflicts_with = "init_from"
    )]
    pub val_by: ValBy,
    /// Seed that chooses the held-out validation sequences (default: --seed). Runs of other
    /// seeds given one split seed validate on the same sequences, so that an ensemble of
    /// them can be measured on sequences none of them trained on (docs/training.md,
    /// "Ensembles"). Give it again on --resume.
    #[arg(long, value_name = "SEED", conflicts_with = "init_from")]
    pub split_seed: Option<u64>,
    /// Default decoding stored in the checkpoint.
    #[arg(long, default_value = "parallel", value_parser = super::values::decoding())]
    pub decoding: Decoding,
    /// Store weights as f16 (half the file size).
    #[arg(long)]
    pub f16: bool,
    /// CPU backend (default: this build's default).
    #[arg(long, value_parser = super::values::backend())]
    pub backend: Option<CpuBackend>,
    /// Continue a killed run from <stem>.state/.
    #[arg(long)]
    pub resume: bool,
    /// Start over although <stem>.state/ holds a resumable run: its state and log are
    /// replaced when this run's first epoch is saved (without it, such a run is refused).
    #[arg(long, conflicts_with = "resume")]
    pub overwrite: bool,
    /// Linear learning-rate warm-up steps (0: constant, the paper's).
    #[arg(long, default_value_t = 0)]
    pub warmup_steps: usize,
    /// Adam's ε (Burn's default; PyTorch's is 1e-8, which on SBU fitted the training takes
    /// faster and generalised worse: docs/model.md, "Initialisation").
    #[arg(long, default_value_t = 1e-5, allow_negative_numbers = true)]
    pub adam_epsilon: f32,
    /// Average the weights of every epoch from this one (1-based) to the last and write
    /// that average (stochastic weight averaging; docs/model.md, "Weight averaging").
    /// Default: the last four fifths of the run, from epoch epochs / 5 + 1 (11 of 50).
    #[arg(long, value_name = "EPOCH", conflicts_with = "no_average")]
    pub average_from: Option<usize>,
    /// Write the last epoch's weights, not an average.
    #[arg(long)]
    pub no_average: bool,
    /// Start from this checkpoint's weights (fine-tuning, or a fork of a run for a weight
    /// soup: docs/model.md, "Weight soup"). Pass the architecture options it was trained
    /// with; on the same data and protocol the run validates on the start's validation
    /// sequences, which its weights have not seen.
    #[arg(long, value_name = "CHECKPOINT")]
    pub init_from: Option<PathBuf>,
    /// Standard deviation in metres of Gaussian noise added to the leader's joints in
    /// every training step (a regulariser; 0, the default, adds none: docs/model.md,
    /// "Leader noise").
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub leader_noise: f32,
    /// Training loss: aligned (rigidly aligned MPJPE, i.e. AME, + w × MPJPE; the shipped
    /// model's), root-relative (root-relative MPJPE + w × root error), distance
    /// (joint-distance matrices + w × MPJPE) or mpjpe (eq. 3 alone).
    #[arg(long, default_value = "aligned", value_enum)]
    pub loss: LossName,
    /// The weight w of the loss's second term.
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub loss_weight: f32,
    /// Leave out the learnable per-class pose added to the output (started at the class's
    /// mean follower pose; docs/model.md, "Class prior") — the paper's head exactly.
    #[arg(long)]
    pub no_class_prior: bool,
    /// Where the class prior starts: each class's Procrustes `mean` or `median` follower
    /// pose (the median is the single pose of least AME).
    #[arg(long, default_value = "mean", value_parser = super::values::class_pose())]
    pub class_prior_start: ClassPose,
    /// How each window is brought into the leader's frame: `leader-mean-facing` (the leader's
    /// mean over the window; places the follower better, docs/model.md, "Normalisation") or
    /// `first-person-facing` (its first frame, the paper's).
    #[arg(
        long,
        default_value = "leader-mean-facing",
        value_parser = super::values::normalisation()
    )]
    pub normalisation: Normalisation,
    /// Add a left/right mirrored copy of every training sequence (not of the validation
    /// ones), role-swapped copies included.
    #[arg(long)]
    pub mirror: bool,
    /// Add a copy of every training sequence of these classes (comma-separated labels, as
    /// `info` lists them) with leader and follower exchanged: for mutual interactions, where
    /// who acts is close to arbitrary (SBU's 05 shaking hands and 07 exchanging: the
    /// shipped model's; docs/model.md, "Augmentation by role swapping"). Validation
    /// sequences are never swapped.
    #[arg(long, value_name = "CLASS,...", value_delimiter = ',')]
    pub swap_roles: Vec<String>,
    /// Stop after this many optimizer steps (smoke tests).
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// No progress bar (log lines only).
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: Args) -> Result<()> {
    let command = super::command_line();
    let outputs = check_before_loading(&args)?;
    // Held until the process ends: a second run on these outputs would interleave its log
    // lines and states with this one's.
    let _lock = lock_outputs(&args.output, &outputs)?;
    let resuming = check_resumable_state(&args, &outputs)?;
    set_progress(|p| {
        *p = Some(RunProgress {
            state: outputs.state.clone(),
            epochs: args.epochs,
            running_epoch: None,
            resumed: resuming,
            saved: false,
        })
    });
    // The network options, checked on a stand-in of the data's size (joints and classes
    // are known only once it is loaded; they do not enter these checks).
    model_config(&args, 15, 1)?;
    let backend = match args.backend {
        Some(b) => b,
        None => CpuBackend::default_backend()?,
    };
    let device = backend.device()?;
    let saved = resumed_options(&args, &outputs, resuming)?;
    let (init_from, start) = start_checkpoint(&args, resuming)?;
    let prepared = prepare(&args, start.as_ref(), resuming, backend)?;
    let options = train_options(&args, &prepared.data, saved.as_ref(), init_from);
    let meta = checkpoint_meta(&args, &prepared, command, backend);
    let Prepared {
        config,
        train_items,
        val_items,
        ..
    } = prepared;
    let run = TrainRun {
        config: &config,
        options: &options,
        train_items: &train_items,
        val_items: &val_items,
        meta: &meta,
        outputs: &outputs,
        resume: args.resume,
    };
    let mut progress = Progress::new(&args, &outputs);
    let report = train(&run, &device, |event| progress.on(event))?;
    progress.bar.finish_and_clear();
    // Finished: a signal now interrupts nothing worth a line.
    set_progress(|p| *p = None);
    let log = if report.history.is_empty() {
        "no log yet (no epoch finished)".to_string()
    } else {
        format!("log {}", outputs.log.display())
    };
    eprintln!(
        "trained {} steps in {:.0} s; checkpoint {}; {log}",
        report.steps,
        report.elapsed_s,
        outputs.checkpoint.display(),
    );
    Ok(())
}

/// Checks everything that can be checked without the data, and gives the files the run
/// writes: loading and preparing a dataset takes seconds to minutes, and a typo should not
/// cost a whole run either.
fn check_before_loading(args: &Args) -> Result<Outputs> {
    check_numbers(args)?;
    for label in &args.swap_roles {
        // `05,,07`: an empty entry is a typo, refused before the data is loaded.
        topoformer_core::datasets::check_label(label)
            .with_context(|| format!("--swap-roles {}", args.swap_roles.join(",")))?;
    }
    let outputs = check_output(&args.output)?;
    if let Some(path) = &args.init_from {
        refuse_overwriting_inputs("--output", &args.output, &[("--init-from", path)])?;
    }
    Ok(outputs)
}

/// The options of the run `--resume` continues, or `None` for a fresh run (noting a
/// `--resume` that finds no state to continue).
fn resumed_options(args: &Args, outputs: &Outputs, resuming: bool) -> Result<Option<TrainOptions>> {
    if args.resume && !resuming {
        eprintln!(
            "note: --resume: no saved state in {}; starting a fresh run",
            outputs.state.display()
        );
    }
    Ok(if resuming {
        Some(saved_options(&outputs.state)?)
    } else {
        None
    })
}

/// Whether this run continues a saved state; refuses to start over a resumable run without
/// `--overwrite` (its state and log would go at this run's first save).
fn check_resumable_state(args: &Args, outputs: &Outputs) -> Result<bool> {
    let has_state = outputs.state.join("state.json").is_file();
    if !args.resume && has_state {
        let progress = saved_progress(&outputs.state).map(|p| describe_progress(&p));
        if args.overwrite {
            eprintln!(
                "note: --overwrite: the run in {} ({}) and its log are replaced when this \
                 run's first epoch is saved",
                outputs.state.display(),
                progress.unwrap_or_else(|e| format!("unreadable: {e}"))
            );
        } else {
            let progress = progress.map_err(anyhow::Error::from).with_context(|| {
                format!(
                    "--output {}: its resume state cannot be read; pass --overwrite to start \
                     over",
                    args.output.display()
                )
            })?;
            bail!(
                "--output {}: {} holds a resumable run ({progress}): pass --resume to \
                 continue it, or --overwrite to start over (its state and log {} are then \
                 replaced)",
                args.output.display(),
                outputs.state.display(),
                outputs.log.display()
            );
        }
    }
    Ok(args.resume && has_state)
}

/// A start checkpoint (`--init-from`), as the run records it, and the checkpoint its
/// validation split is read from with that one's metadata.
type Start = (Option<PathBuf>, Option<(PathBuf, CheckpointMeta)>);

/// `--init-from` as the run records it (absolute, so that a resume from another folder, or
/// `./base` for `base`, names the same start), and where a fork's validation sequences
/// come from: its start's checkpoint on a fresh run; resumed, its own last checkpoint (the
/// start is not read again, and may be gone).
fn start_checkpoint(args: &Args, resuming: bool) -> Result<Start> {
    let init_from = match &args.init_from {
        Some(path) => Some(
            std::path::absolute(path).with_context(|| format!("--init-from {}", path.display()))?,
        ),
        None => None,
    };
    let split_source = match (&init_from, resuming) {
        (Some(_), true) => Some(args.output.clone()),
        (Some(path), false) => Some(path.clone()),
        (None, _) => None,
    };
    let start = match split_source {
        Some(path) => {
            let meta = read_meta(&path)
                .with_context(|| format!("reading the validation split of {}", path.display()))?;
            Some((path, meta))
        }
        None => None,
    };
    Ok((init_from, start))
}

/// Loads `--data` under its protocol, refusing it without a training sequence, and prints
/// the notes on it.
fn load_training_data(args: &Args) -> Result<(Protocol, ProtocolData)> {
    let protocol = args.protocol.resolve(&args.data)?;
    eprintln!("loading {} ({})", args.data.display(), protocol.title());
    let data = load_protocol(&args.data, protocol)
        .with_context(|| format!("loading {}", args.data.display()))?;
    if data.train.is_empty() {
        bail!(
            "no training sequence in {} under {protocol}: {} test sequences, nothing to train on",
            args.data.display(),
            data.test.len()
        );
    }
    for note in data_notes(&args.data, &data, protocol)? {
        eprintln!("note: {note}");
    }
    Ok((protocol, data))
}

/// The data loaded and made into the network's items, with what the checkpoint records of
/// them.
struct Prepared {
    protocol: Protocol,
    data: ProtocolData,
    /// `--data`, absolute where it resolves.
    root: PathBuf,
    config: TopoFormerConfig,
    /// The items trained on, augmented copies included.
    train_items: Vec<Item>,
    val_items: Vec<Item>,
    /// The sequences trained on (augmented copies aside), for `eval` to tell test
    /// sequences that were trained on.
    train_ids: Vec<String>,
    /// The groups held out whole.
    val_groups: Vec<String>,
}

/// Loads the data, builds the network's configuration for it, holds out the validation
/// items and augments the training ones, saying how many of each there are.
fn prepare(
    args: &Args,
    start: Option<&(PathBuf, CheckpointMeta)>,
    resuming: bool,
    backend: CpuBackend,
) -> Result<Prepared> {
    let (protocol, data) = load_training_data(args)?;
    let joints = data.layout.layout().joint_count();
    let config = model_config(args, joints, data.labels.len())?;
    let root = std::fs::canonicalize(&args.data).unwrap_or_else(|_| args.data.clone());
    if let Some((path, meta)) = start {
        if (meta.fps - data.fps).abs() > 1e-3 {
            eprintln!(
                "note: --init-from {}: its network learnt motion at {} fps, this data is at {} fps",
                path.display(),
                meta.fps,
                data.fps
            );
        }
    }
    let split = split_validation(args, &data, &config, start, &root, protocol, resuming)?;
    let train_ids: Vec<String> = split.train.iter().map(|i| i.id.clone()).collect();
    let mut train_items = split.train;
    augment(args, &data, &config, &mut train_items)?;
    eprintln!(
        "{} training, {} validation sequences ({} test sequences not used for training); \
         {} classes, {} joints, backend {}",
        train_items.len(),
        split.validation.len(),
        data.test.len(),
        data.labels.len(),
        joints,
        backend.as_str()
    );
    Ok(Prepared {
        protocol,
        data,
        root,
        config,
        train_items,
        val_items: split.validation,
        train_ids,
        val_groups: split.groups,
    })
}

/// The metadata of the checkpoints the run writes: the network, the data it trains on
/// (which `eval` and `--resume` compare with theirs) and how it was trained.
fn checkpoint_meta(
    args: &Args,
    p: &Prepared,
    command: String,
    backend: CpuBackend,
) -> CheckpointMeta {
    let ids = |items: &[Item]| items.iter().map(|i| i.id.clone()).collect::<Vec<_>>();
    CheckpointMeta {
        config: p.config.clone(),
        layout: p.data.layout,
        labels: p.data.labels.clone(),
        fps: p.data.fps,
        normalisation: normalisation_description(p.config.normalisation).to_string(),
        decoding: args.decoding,
        data: serde_json::json!({
            "dataset": p.protocol.dataset().as_str(),
            // Absolute, so that `eval` and `--resume` can tell the same folder named
            // another way (`mine`, `./mine`) from another folder.
            "root": p.root.display().to_string(),
            "protocol": p.protocol,
            "train_sequences": p.train_items.len(),
            "train_ids": p.train_ids,
            "role_swapped_classes": args.swap_roles,
            "mirrored": args.mirror,
            "validation_sequences": ids(&p.val_items),
            "validation_groups": p.val_groups,
        }),
        training: serde_json::json!({
            "command": command,
            "ablation": args.ablation.as_str(),
            "backend": backend.as_str(),
        }),
        eval: serde_json::json!({}),
    }
}

/// The training part split into the items trained on and those validated on, with the
/// groups held out whole (`--val-by groups`, or the start's).
struct Split {
    train: Vec<Item>,
    validation: Vec<Item>,
    groups: Vec<String>,
}

/// Holds out the validation items of the training part: a fork's start's own (on the same
/// data its weights have seen the rest), else `--val-fraction` of the takes or groups.
/// Notes a class whose every training take was held out.
fn split_validation(
    args: &Args,
    data: &ProtocolData,
    config: &TopoFormerConfig,
    start: Option<&(PathBuf, CheckpointMeta)>,
    root: &Path,
    protocol: Protocol,
    resuming: bool,
) -> Result<Split> {
    let all = items(&data.train, &data.labels, config)?;
    let start_split = start.and_then(|(path, meta)| {
        validation_of_same_data(meta, root, protocol).map(|ids| (path, meta, ids))
    });
    let held_out_by = match (&start_split, args.val_by) {
        (Some(_), _) => "the --init-from checkpoint's validation sequences".to_string(),
        (None, ValBy::Takes) => format!("--val-fraction {}", args.val_fraction),
        (None, ValBy::Groups) => format!("--val-by groups --val-fraction {}", args.val_fraction),
    };
    let (train, validation, groups) = match start_split {
        Some((path, meta, ids)) => {
            if !resuming {
                eprintln!(
                    "note: --init-from {}: validating on its {} held-out sequences (its \
                     weights have seen the others), not on a split of --seed and --val-fraction",
                    path.display(),
                    ids.len()
                );
            }
            let (train, val) = hold_out_ids(all, &ids).map_err(|id| {
                anyhow::anyhow!(
                    "{}: its validation sequence {id} is not in {} under {protocol}",
                    path.display(),
                    args.data.display()
                )
            })?;
            (train, val, validation_groups_of(meta))
        }
        None => {
            let seed = args.split_seed.unwrap_or(args.seed);
            match args.val_by {
                ValBy::Takes => {
                    let (train, val) = hold_out(all, args.val_fraction, seed);
                    (train, val, Vec::new())
                }
                ValBy::Groups => {
                    hold_out_groups(all, args.val_fraction, seed).context("--val-by groups")?
                }
            }
        }
    };
    for note in held_out_class_notes(&train, &validation, &data.labels, &held_out_by) {
        eprintln!("note: {note}");
    }
    Ok(Split {
        train,
        validation,
        groups,
    })
}

/// Adds the copies `--swap-roles` and `--mirror` make of the training items `train_items`
/// (never of the validation ones): role-swapped copies of the named classes, then mirrored
/// copies of the originals and of those.
fn augment(
    args: &Args,
    data: &ProtocolData,
    config: &TopoFormerConfig,
    train_items: &mut Vec<Item>,
) -> Result<()> {
    let swapped = role_swapped_sequences(&data.train, train_items, &data.labels, &args.swap_roles)
        .context("--swap-roles")?;
    if !args.swap_roles.is_empty() {
        eprintln!(
            "note: --swap-roles {}: {} role-swapped copies of training sequences",
            args.swap_roles.join(","),
            swapped.len()
        );
    }
    train_items.extend(items(&swapped, &data.labels, config)?);
    if args.mirror {
        let mut mirrored = mirrored_items(&data.train, train_items, &data.labels, config)?;
        mirrored.extend(mirrored_items(&swapped, train_items, &data.labels, config)?);
        train_items.extend(mirrored);
    }
    Ok(())
}

/// The optimisation `args` ask for on `data`; a resumed run (`saved`) keeps the averaging
/// window it began with.
fn train_options(
    args: &Args,
    data: &ProtocolData,
    saved: Option<&TrainOptions>,
    init_from: Option<PathBuf>,
) -> TrainOptions {
    TrainOptions {
        epochs: args.epochs,
        batch_size: args.batch_size,
        learning_rate: args.lr,
        window: args.window,
        seed: args.seed,
        parallel_prob: args.parallel_prob,
        precision: if args.f16 {
            Precision::F16
        } else {
            Precision::F32
        },
        warmup_steps: args.warmup_steps,
        loss: args.loss.loss(data.layout.layout().root, args.loss_weight),
        max_steps: args.max_steps,
        prior_start: args.class_prior_start,
        adam_epsilon: args.adam_epsilon,
        average_from: match (args.no_average, args.average_from) {
            (true, _) => None,
            (false, Some(first)) => Some(first),
            // The default moves with --epochs, which a resume may raise.
            (false, None) => match saved {
                Some(options) => options.average_from,
                None => Some(args.epochs / 5 + 1),
            },
        },
        init_from,
        leader_noise: args.leader_noise,
    }
}

/// What a run shows of its progress: the bar (hidden with `--quiet`, or where stderr is
/// not a terminal) and the epoch lines, with the time left.
struct Progress<'a> {
    args: &'a Args,
    outputs: &'a Outputs,
    bar: ProgressBar,
    epochs_total: usize,
    eta: Eta,
}

impl<'a> Progress<'a> {
    fn new(args: &'a Args, outputs: &'a Outputs) -> Self {
        let bar = if args.quiet {
            ProgressBar::hidden()
        } else {
            ProgressBar::new(0)
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} steps  ETA {eta_precise}  {msg}",
            )
            .expect("static template")
            .progress_chars("=> "),
        );
        Progress {
            args,
            outputs,
            bar,
            epochs_total: args.epochs,
            eta: Eta::default(),
        }
    }

    /// A log line: printed as is with `--quiet`, above the bar otherwise.
    fn line(&self, line: String) {
        if self.args.quiet {
            eprintln!("{line}");
        } else {
            say(&self.bar, line);
        }
    }

    fn on(&mut self, event: &Event) {
        match event {
            Event::Start {
                epoch,
                epochs,
                steps_per_epoch,
                steps_done,
            } => self.started(*epoch, *epochs, *steps_per_epoch, *steps_done),
            Event::Step { epoch, loss, .. } => {
                self.eta.steps += 1;
                self.eta.steps_left = self.eta.steps_left.saturating_sub(1);
                set_progress(|p| {
                    if let Some(p) = p {
                        p.running_epoch = Some(epoch + 1);
                    }
                });
                self.bar.inc(1);
                self.bar.set_message(format!(
                    "epoch {}/{}  loss {:.1} mm",
                    epoch + 1,
                    self.epochs_total,
                    loss * 1000.0
                ));
            }
            Event::Epoch(r) => {
                // The epoch's position and the time left, as the bar shows them: where
                // stderr is a batch job's log, these lines are all there is.
                let left = match self.eta.left() {
                    Some(left) if r.epoch < self.epochs_total => {
                        format!(", ETA {}", duration(left))
                    }
                    _ => String::new(),
                };
                self.line(format!(
                    "epoch {:>3}/{}: {} elapsed{left}",
                    r.epoch,
                    self.epochs_total,
                    figures(r)
                ));
            }
            Event::Stopped {
                record,
                steps,
                steps_per_epoch,
            } => {
                // Said also with --quiet: the checkpoint is of an unfinished epoch.
                say(
                    &self.bar,
                    format!(
                        "stopped by --max-steps after {steps} of the {steps_per_epoch} steps \
                         of epoch {} (not logged; --resume finishes the epoch): {}",
                        record.epoch,
                        figures(record)
                    ),
                );
            }
            Event::Saved { .. } => set_progress(|p| {
                if let Some(p) = p {
                    p.saved = true;
                }
            }),
        }
    }

    /// Training starts at `epoch` (0-based) of `epochs` after `steps_done` steps: says
    /// where a resumed run resumes, or that it has nothing left to do, and sets the bar.
    fn started(&mut self, epoch: usize, epochs: usize, steps_per_epoch: usize, steps_done: usize) {
        self.epochs_total = epochs;
        set_progress(|p| {
            if let Some(p) = p {
                p.epochs = epochs;
                p.running_epoch = Some(epoch + 1);
            }
        });
        // Steps of epoch `epoch + 1` a stopped run did (`--max-steps`).
        let into_epoch = steps_done.saturating_sub(epoch * steps_per_epoch);
        if epoch >= epochs {
            eprintln!(
                "note: --resume: the state has {epoch} epochs done and --epochs is {epochs}: \
                 nothing left to train (raise --epochs to go on)"
            );
        } else if self.args.max_steps.is_some_and(|m| steps_done >= m) {
            eprintln!(
                "note: --resume: the state has {steps_done} steps done and --max-steps is {}: \
                 nothing left to train",
                self.args.max_steps.unwrap_or_default()
            );
        } else if epoch > 0 || into_epoch > 0 {
            let at = if into_epoch > 0 {
                format!(", at step {} of {steps_per_epoch}", into_epoch + 1)
            } else {
                String::new()
            };
            // A log line like the epochs', so said also with --quiet: a log of a resumed
            // run should show where it resumed.
            self.line(format!(
                "resuming at epoch {} of {epochs}{at} ({epoch} done, from {})",
                epoch + 1,
                self.outputs.state.display()
            ));
        }
        let total = (epochs * steps_per_epoch) as u64;
        let total = self.args.max_steps.map_or(total, |m| total.min(m as u64));
        self.eta = Eta {
            started: Some(Instant::now()),
            steps: 0,
            steps_left: total.saturating_sub(steps_done as u64),
        };
        self.bar.set_length(total);
        self.bar.set_position(steps_done as u64);
        self.bar.reset_eta();
        // Ticking only now: before its length is set the bar is drawn full, "0/0 steps",
        // while the network is built.
        self.bar.enable_steady_tick(Duration::from_millis(500));
    }
}

/// What the time left is estimated from: the steps this process has trained since its
/// start, and the steps it has still to train (`--max-steps` counted).
#[derive(Default)]
struct Eta {
    started: Option<Instant>,
    steps: u64,
    steps_left: u64,
}

impl Eta {
    /// The time the steps left take at this process's pace so far (validation included).
    fn left(&self) -> Option<Duration> {
        let started = self.started?;
        if self.steps == 0 {
            return None;
        }
        let per_step = started.elapsed().as_secs_f64() / self.steps as f64;
        Some(Duration::from_secs_f64(per_step * self.steps_left as f64))
    }
}

/// `45 s`, `12 min 5 s`, `1 h 12 min`.
fn duration(d: Duration) -> String {
    let s = d.as_secs_f64().round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {} s", s / 60, s % 60),
        _ => format!("{} h {} min", s / 3600, s % 3600 / 60),
    }
}

/// Where the run of this process is, for the line a termination signal prints
/// ([`interruption_note`]).
struct RunProgress {
    state: PathBuf,
    epochs: usize,
    /// The epoch being trained (1-based); `None` before training began (data loading).
    running_epoch: Option<usize>,
    /// Continuing a saved state (so the state in `state` is this run's from the start).
    resumed: bool,
    /// This run has saved a state.
    saved: bool,
}

static PROGRESS: Mutex<Option<RunProgress>> = Mutex::new(None);

fn set_progress(update: impl FnOnce(&mut Option<RunProgress>)) {
    update(&mut PROGRESS.lock().unwrap_or_else(|e| e.into_inner()));
}

/// The line a `train` ended by SIGINT, SIGTERM or SIGHUP prints (main's handler): where it
/// was and where `--resume` continues, read from the resume state as saved now. `None` when
/// no run is under way.
pub fn interruption_note() -> Option<String> {
    let guard = PROGRESS.lock().unwrap_or_else(|e| e.into_inner());
    let run = guard.as_ref()?;
    let during = match run.running_epoch {
        Some(epoch) => format!("during epoch {epoch} of {}", run.epochs),
        None => "before training began".to_string(),
    };
    if !(run.resumed || run.saved) {
        // A state there now is an earlier run's (`--overwrite`), or none.
        return Some(format!(
            "interrupted {during}, before this run saved any epoch: run the same command \
             again to start over"
        ));
    }
    Some(match saved_progress(&run.state) {
        Ok(saved) if saved.epochs_done >= run.epochs => format!(
            "interrupted after the last epoch was saved: {} holds all {} epochs",
            run.state.display(),
            saved.epochs_done
        ),
        Ok(saved) => {
            let next = saved.epochs_done + 1;
            let at = saved
                .steps_into_epoch
                .map_or(String::new(), |s| format!(", at step {}", s + 1));
            let during = match run.running_epoch {
                Some(epoch) if epoch < next => format!("after epoch {} of {}", epoch, run.epochs),
                _ => during,
            };
            format!("interrupted {during}; --resume continues from epoch {next}{at}")
        }
        Err(e) => format!("interrupted {during}; the resume state cannot be read: {e}"),
    })
}

/// How far a saved run got, for messages: `12 of 12 epochs done`, `3 of 12 epochs done
/// and 5 steps of epoch 4`.
fn describe_progress(p: &SavedProgress) -> String {
    let mut text = format!("{} of {} epochs done", p.epochs_done, p.epochs);
    if let Some(steps) = p.steps_into_epoch {
        text.push_str(&format!(
            " and {steps} steps of epoch {}",
            p.epochs_done + 1
        ));
    }
    text
}

/// An exclusive advisory lock (`flock`) on `<stem>.state/lock`, which holds the pid of the
/// run holding it. The kernel releases it when the process ends, however it ends, so the
/// lock of a killed run does not stand in the way of the next.
#[cfg(unix)]
fn lock_outputs(output: &Path, outputs: &Outputs) -> Result<std::fs::File> {
    use std::io::{Read, Seek, Write};
    use std::os::fd::AsRawFd;
    std::fs::create_dir_all(&outputs.state).with_context(|| {
        format!(
            "--output {}: creating {}",
            output.display(),
            outputs.state.display()
        )
    })?;
    let path = outputs.state.join("lock");
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .with_context(|| format!("--output {}: {}", output.display(), path.display()))?;
    // SAFETY: `flock` on a descriptor `file` owns and keeps open.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let error = std::io::Error::last_os_error();
        if error.kind() != std::io::ErrorKind::WouldBlock {
            // A file system without locks (some network mounts): train, unguarded.
            eprintln!(
                "note: --output {}: cannot lock {} ({error}): a second run on this output \
                 would not be stopped",
                output.display(),
                path.display()
            );
            return Ok(file);
        }
        let mut holder = String::new();
        let _ = file.read_to_string(&mut holder);
        let holder = match holder.trim().parse::<u32>() {
            Ok(pid) => format!(" (pid {pid})"),
            Err(_) => String::new(),
        };
        bail!(
            "--output {}: another `topoformer train`{holder} is writing it, its log and its \
             resume state; wait for it to end, or give another --output",
            output.display()
        );
    }
    let written = file
        .set_len(0)
        .and_then(|()| file.rewind())
        .and_then(|()| writeln!(file, "{}", std::process::id()));
    written.with_context(|| format!("--output {}: {}", output.display(), path.display()))?;
    Ok(file)
}

/// Without `flock`, no lock: two runs on one output are not stopped.
#[cfg(not(unix))]
fn lock_outputs(_output: &Path, _outputs: &Outputs) -> Result<()> {
    Ok(())
}

/// A note for every class whose every training take the validation hold-out (`how`) took:
/// the model learns nothing of it (a class of one take; `hold_out` keeps one of larger
/// classes, and whole groups or a start's sequences can take any).
fn held_out_class_notes(train: &[Item], val: &[Item], labels: &[String], how: &str) -> Vec<String> {
    labels
        .iter()
        .enumerate()
        .filter(|(class, _)| !train.iter().any(|i| i.class == *class))
        .filter_map(|(class, label)| {
            let held: Vec<&str> = val
                .iter()
                .filter(|i| i.class == class)
                .map(|i| i.id.as_str())
                .collect();
            (!held.is_empty()).then(|| {
                format!(
                    "{how} held out every training take of '{label}' ({}): the model learns \
                     nothing of it (lower --val-fraction, choose another --split-seed, or add \
                     takes of it)",
                    held.join(", ")
                )
            })
        })
        .collect()
}

/// An epoch's figures as the progress lines show them.
fn figures(r: &topoformer_model::train::EpochRecord) -> String {
    let mm = |v: Option<f32>| v.map_or("-".to_string(), |v| format!("{:.1}", v * 1000.0));
    format!(
        "train {:.1} mm | val MPJPE tf {} / parallel {} / autoregressive {} mm, AME parallel {} \
         / autoregressive {} mm | {:.0} s",
        r.train_loss * 1000.0,
        mm(r.val_teacher_forced),
        mm(r.val_parallel),
        mm(r.val_autoregressive),
        mm(r.val_ame_parallel),
        mm(r.val_ame_autoregressive),
        r.elapsed_s
    )
}

/// The validation sequences of the start checkpoint `meta` when it was trained on the data
/// folder `root` under `protocol` too (its weights have seen the rest of them).
fn validation_of_same_data(
    meta: &CheckpointMeta,
    root: &Path,
    protocol: Protocol,
) -> Option<Vec<String>> {
    let same_root = meta.data.get("root").and_then(|r| r.as_str()) == root.to_str();
    let same_protocol = meta.data.get("protocol") == serde_json::to_value(protocol).ok().as_ref();
    if !(same_root && same_protocol) {
        return None;
    }
    serde_json::from_value(meta.data.get("validation_sequences")?.clone()).ok()
}

/// The whole groups a start checkpoint held out for validation (empty where it held out
/// single takes, or was written before the record).
fn validation_groups_of(meta: &CheckpointMeta) -> Vec<String> {
    meta.data
        .get("validation_groups")
        .and_then(|g| serde_json::from_value(g.clone()).ok())
        .unwrap_or_default()
}

/// Prints `line` above the progress bar, or on stderr where the bar is not drawn (stderr
/// not a terminal), where indicatif would drop it.
fn say(bar: &ProgressBar, line: String) {
    if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}

/// What about the loaded data of the folder `root` is probably not what the user meant,
/// though it trains: a class that is tested but has no training take (the model and the
/// class-pose baselines know nothing of it), a class that is trained but has no test take
/// (`eval` scores nothing of it), takes a `split.csv` does not list, class labels differing
/// only in case, a class of one take under the cross-trial rule, no test sequence at all.
fn data_notes(root: &Path, data: &ProtocolData, protocol: Protocol) -> Result<Vec<String>> {
    let mut notes = untrained_class_notes(
        protocol,
        &action_counts(&data.train),
        &action_counts(&data.test),
    );
    // Under the cross-trial rule only a class of one take goes untested, which the
    // single-take note says; without test takes at all, the note below says it once.
    if protocol != Protocol::TakesCrossTrial && !data.test.is_empty() {
        notes.extend(
            untested_classes(&data.train, &data.test, protocol)
                .iter()
                .map(|c| {
                    format!(
                        "class '{}' has no test take under {protocol} ({}): `eval` will score \
                         nothing of it",
                        c.label, c.why
                    )
                }),
        );
    }
    notes.extend(
        split_notes(root, protocol, &data.train, &data.test)
            .with_context(|| format!("listing {}", root.display()))?,
    );
    if protocol.dataset() == Dataset::Takes {
        let all = action_counts(data.train.iter().chain(&data.test));
        notes.extend(label_case_notes(&all));
        if protocol == Protocol::TakesCrossTrial {
            notes.extend(single_take_notes(&all));
        }
    }
    if data.test.is_empty() {
        notes.push(format!(
            "no test sequence under {protocol}: `eval` will have nothing to score"
        ));
    }
    notes.extend(datasets::takes_scale_note(
        data.train
            .iter()
            .chain(&data.test)
            .map(|s| (s.id.as_str(), &s.interaction)),
    ));
    Ok(notes)
}

/// The model configuration the options ask for, for `joints` and `classes`, validated.
fn model_config(args: &Args, joints: usize, classes: usize) -> Result<TopoFormerConfig> {
    let mut config = TopoFormerConfig::paper(joints, classes);
    if let Some(d) = args.d_model {
        config.d_model = d;
    }
    if let Some(b) = args.blocks {
        config.encoder.blocks = b;
    }
    if let Some(l) = args.decoder_layers {
        config.decoder.layers = l;
    }
    if let Some(f) = args.d_ff {
        config.encoder.d_ff = f;
        config.decoder.d_ff = f;
    }
    if let Some(p) = args.dropout {
        config.dropout = p;
    }
    config.class_prior = !args.no_class_prior;
    config.normalisation = args.normalisation;
    config.mlp_init = match args.mlp_init {
        MlpInitArg::He => MlpInit::He,
        MlpInitArg::Uniform => MlpInit::Uniform,
    };
    let config = args.ablation.apply(config);
    if let Err(e) = config.validate() {
        bail!("invalid model configuration: {e}");
    }
    Ok(config)
}

/// Refuses numbers that cannot make a run: each is named with the range it must be in.
fn check_numbers(args: &Args) -> Result<()> {
    let mut problems = Vec::new();
    if !(args.lr.is_finite() && args.lr > 0.0) {
        problems.push(format!("--lr must be a positive number, got {}", args.lr));
    }
    // Checked here, not left to the run: ε 0 or NaN diverges after an epoch of loading and
    // training, with advice about --lr that does not apply.
    if !(args.adam_epsilon.is_finite() && args.adam_epsilon > 0.0) {
        problems.push(format!(
            "--adam-epsilon must be a positive number, got {}",
            args.adam_epsilon
        ));
    }
    if !(0.0..1.0).contains(&args.val_fraction) {
        problems.push(format!(
            "--val-fraction must be at least 0 and below 1, got {}",
            args.val_fraction
        ));
    }
    if !(0.0..=1.0).contains(&args.parallel_prob) {
        problems.push(format!(
            "--parallel-prob must be between 0 and 1, got {}",
            args.parallel_prob
        ));
    }
    if !(args.leader_noise.is_finite() && args.leader_noise >= 0.0) {
        problems.push(format!(
            "--leader-noise must be a finite number of metres, at least 0, got {}",
            args.leader_noise
        ));
    }
    if !(args.loss_weight.is_finite() && args.loss_weight >= 0.0) {
        problems.push(format!(
            "--loss-weight must be a finite number of at least 0, got {}",
            args.loss_weight
        ));
    }
    if let Some(p) = args.dropout {
        if !(0.0..1.0).contains(&p) {
            problems.push(format!("--dropout must be at least 0 and below 1, got {p}"));
        }
    }
    if let Some(first) = args.average_from {
        if !(1..=args.epochs).contains(&first) {
            problems.push(format!(
                "--average-from is the first epoch averaged, 1 to --epochs ({}), got {first}",
                args.epochs
            ));
        }
    }
    for (option, value) in [
        ("--d-model", args.d_model),
        ("--blocks", args.blocks),
        ("--decoder-layers", args.decoder_layers),
        ("--d-ff", args.d_ff),
        ("--epochs", Some(args.epochs)),
        ("--batch-size", Some(args.batch_size)),
        ("--max-steps", args.max_steps),
    ] {
        if value == Some(0) {
            problems.push(format!("{option} must be at least 1, got 0"));
        }
    }
    if args.window < 2 {
        problems.push(format!(
            "--window must be at least 2 frames, got {}",
            args.window
        ));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        bail!("{}", problems.join("; "))
    }
}

/// Checks `--output` before any work, and gives the files training writes beside it: a
/// `.safetensors` file (its stem names the log and the resume state), not a folder, in a
/// folder that exists or can be created.
fn check_output(output: &Path) -> Result<Outputs> {
    topoformer_core::files::check_file_target(output)?;
    super::require_extension(
        "--output",
        output,
        "safetensors",
        "a checkpoint file name",
        Some(
            "the log and the resume state are named after its stem: <stem>.log.jsonl, \
             <stem>.state/",
        ),
    )?;
    super::check_can_write("--output", output)?;
    let outputs = Outputs::beside(output);
    if outputs.log.is_dir() {
        bail!(
            "--output {}: its log {} is a folder",
            output.display(),
            outputs.log.display()
        );
    }
    if outputs.state.exists() && !outputs.state.is_dir() {
        bail!(
            "--output {}: its resume state {} is a file, not a folder",
            output.display(),
            outputs.state.display()
        );
    }
    Ok(outputs)
}

/// `--loss`, parsed by clap (the root-relative loss needs the layout, known once the data
/// is loaded).
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum LossName {
    RootRelative,
    Distance,
    Aligned,
    Mpjpe,
}

impl LossName {
    fn loss(self, root: usize, weight: f32) -> Loss {
        match self {
            LossName::RootRelative => Loss::RootRelative {
                root,
                root_weight: weight,
            },
            LossName::Distance => Loss::Distance {
                mpjpe_weight: weight,
            },
            LossName::Aligned => Loss::Aligned {
                mpjpe_weight: weight,
            },
            LossName::Mpjpe => Loss::Mpjpe,
        }
    }
}
