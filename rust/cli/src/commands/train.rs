//! `topoformer train`: trains TopoFormer on a dataset protocol (paper section 4.2 defaults).

use std::path::PathBuf;
use std::time::Duration;

use super::ProtocolArg;
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use topoformer_core::features::Normalisation;
use topoformer_model::checkpoint::{normalisation_description, CheckpointMeta, Precision};
use topoformer_model::config::{Ablation, TopoFormerConfig};
use topoformer_model::data::{hold_out, items, load_protocol, mirrored_items};
use topoformer_model::evaluate::ClassPose;
use topoformer_model::train::{train, Event, Loss, Outputs, TrainOptions};
use topoformer_model::{CpuBackend, Decoding};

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
    /// Ablation: full, no-tst, no-srrpe, no-srrpe-query, no-srrpe-key, no-srrpe-value, mlp-pe.
    #[arg(long, default_value = "full")]
    pub ablation: String,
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
    #[arg(long)]
    pub dropout: Option<f64>,
    /// Epochs (paper: 50).
    #[arg(long, default_value_t = 50)]
    pub epochs: usize,
    /// Batch size (paper: 6).
    #[arg(long, default_value_t = 6)]
    pub batch_size: usize,
    /// Adam learning rate (paper: 1e-4).
    #[arg(long, default_value_t = 1e-4)]
    pub lr: f64,
    /// Longest training window in frames.
    #[arg(long, default_value_t = 64)]
    pub window: usize,
    /// Seed of every RNG (a CPU run is reproducible).
    #[arg(long, default_value_t = 42)]
    pub seed: u64,
    /// Share of training steps decoded in parallel (the rest teacher-forced).
    #[arg(long, default_value_t = 0.5)]
    pub parallel_prob: f64,
    /// Share of training sequences held out for per-epoch validation.
    #[arg(long, default_value_t = 0.1)]
    pub val_fraction: f64,
    /// Default decoding stored in the checkpoint: parallel or autoregressive.
    #[arg(long, default_value = "parallel")]
    pub decoding: String,
    /// Store weights as f16 (half the file size).
    #[arg(long)]
    pub f16: bool,
    /// CPU backend: flex or ndarray (default: this build's default).
    #[arg(long)]
    pub backend: Option<String>,
    /// Continue a killed run from <stem>.state/.
    #[arg(long)]
    pub resume: bool,
    /// Linear learning-rate warm-up steps (0: constant, the paper's).
    #[arg(long, default_value_t = 0)]
    pub warmup_steps: usize,
    /// Training loss: aligned (rigidly aligned MPJPE, i.e. AME, + w × MPJPE; the shipped
    /// model's), root-relative (root-relative MPJPE + w × root error), distance
    /// (joint-distance matrices + w × MPJPE) or mpjpe (eq. 3 alone).
    #[arg(long, default_value = "aligned")]
    pub loss: String,
    /// The weight w of the loss's second term.
    #[arg(long, default_value_t = 0.1)]
    pub loss_weight: f32,
    /// Leave out the learnable per-class pose added to the output (started at the class's
    /// mean follower pose; docs/model.md, "Class prior") — the paper's head exactly.
    #[arg(long)]
    pub no_class_prior: bool,
    /// Where the class prior starts: each class's Procrustes `mean` or `median` follower
    /// pose (the median is the single pose of least AME).
    #[arg(long, default_value = "mean")]
    pub class_prior_start: String,
    /// How each window is brought into the leader's frame: `leader-mean-facing` (the leader's
    /// mean over the window; places the follower better, docs/model.md, "Normalisation") or
    /// `first-person-facing` (its first frame, the paper's).
    #[arg(long, default_value = "leader-mean-facing")]
    pub normalisation: String,
    /// Add a left/right mirrored copy of every training sequence (not of the validation ones).
    #[arg(long)]
    pub mirror: bool,
    /// Stop after this many optimizer steps (smoke tests).
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// No progress bar (log lines only).
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(args: Args) -> Result<()> {
    let command: Vec<String> = std::env::args().collect();
    let protocol = args.protocol.resolve(&args.data)?;
    let ablation = Ablation::parse(&args.ablation)
        .with_context(|| format!("unknown ablation {:?}", args.ablation))?;
    let decoding = Decoding::parse(&args.decoding)
        .with_context(|| format!("unknown decoding {:?}", args.decoding))?;
    let backend = match &args.backend {
        Some(b) => CpuBackend::parse(b)?,
        None => CpuBackend::default_backend()?,
    };
    let device = backend.device()?;

    eprintln!("loading {} ({})", args.data.display(), protocol.title());
    let data = load_protocol(&args.data, protocol)
        .with_context(|| format!("loading {}", args.data.display()))?;
    let joints = data.layout.layout().joint_count();
    let mut config = TopoFormerConfig::paper(joints, data.labels.len());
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
    config.normalisation = Normalisation::parse(&args.normalisation)?;
    let config = ablation.apply(config);
    if let Err(e) = config.validate() {
        bail!("invalid model configuration: {e}");
    }
    let all = items(&data.train, &data.labels, &config)?;
    let (mut train_items, val_items) = hold_out(all, args.val_fraction, args.seed);
    if args.mirror {
        let mirrored = mirrored_items(&data.train, &train_items, &data.labels, &config)?;
        train_items.extend(mirrored);
    }
    eprintln!(
        "{} training, {} validation sequences ({} test sequences not used for training); \
         {} classes, {} joints, backend {}",
        train_items.len(),
        val_items.len(),
        data.test.len(),
        data.labels.len(),
        joints,
        backend.as_str()
    );

    let options = TrainOptions {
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
        loss: match args.loss.as_str() {
            "root-relative" => Loss::RootRelative {
                root: data.layout.layout().root,
                root_weight: args.loss_weight,
            },
            "distance" => Loss::Distance {
                mpjpe_weight: args.loss_weight,
            },
            "aligned" => Loss::Aligned {
                mpjpe_weight: args.loss_weight,
            },
            "mpjpe" => Loss::Mpjpe,
            other => bail!("unknown loss {other:?} (root-relative, aligned, distance, mpjpe)"),
        },
        max_steps: args.max_steps,
        prior_start: match args.class_prior_start.as_str() {
            "mean" => ClassPose::Mean,
            "median" => ClassPose::Median,
            other => bail!("unknown --class-prior-start {other:?} (mean, median)"),
        },
    };
    let meta = CheckpointMeta {
        config: config.clone(),
        layout: data.layout,
        labels: data.labels.clone(),
        fps: data.fps,
        normalisation: normalisation_description(config.normalisation).to_string(),
        decoding,
        data: serde_json::json!({
            "dataset": protocol.dataset().as_str(),
            "root": args.data.display().to_string(),
            "protocol": protocol,
            "train_sequences": train_items.len(),
            "validation_sequences": val_items.iter().map(|i| i.id.clone()).collect::<Vec<_>>(),
        }),
        training: serde_json::json!({
            "command": command.join(" "),
            "ablation": ablation.as_str(),
            "backend": backend.as_str(),
        }),
        eval: serde_json::json!({}),
    };
    let outputs = Outputs::beside(&args.output);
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
    bar.enable_steady_tick(Duration::from_millis(500));
    let mut epochs_total = args.epochs;
    let report = train(
        &config,
        &options,
        &train_items,
        &val_items,
        &meta,
        &outputs,
        &device,
        args.resume,
        |event| match event {
            Event::Start {
                epoch,
                epochs,
                steps_per_epoch,
            } => {
                epochs_total = *epochs;
                let total = (epochs * steps_per_epoch) as u64;
                let total = args.max_steps.map_or(total, |m| total.min(m as u64));
                bar.set_length(total);
                bar.set_position((epoch * steps_per_epoch) as u64);
                bar.reset_eta();
            }
            Event::Step { epoch, loss, .. } => {
                bar.inc(1);
                bar.set_message(format!(
                    "epoch {}/{epochs_total}  loss {:.1} mm",
                    epoch + 1,
                    loss * 1000.0
                ));
            }
            Event::Epoch(r) => {
                let mm =
                    |v: Option<f32>| v.map_or("-".to_string(), |v| format!("{:.1}", v * 1000.0));
                let line = format!(
                    "epoch {:>3}: train {:.1} mm | val MPJPE tf {} / parallel {} / autoregressive {} mm, AME {} mm | {:.0} s",
                    r.epoch,
                    r.train_loss * 1000.0,
                    mm(r.val_teacher_forced),
                    mm(r.val_parallel),
                    mm(r.val_autoregressive),
                    mm(r.val_ame_autoregressive),
                    r.elapsed_s
                );
                if args.quiet {
                    eprintln!("{line}");
                } else {
                    bar.println(line);
                }
            }
        },
    )?;
    bar.finish_and_clear();
    eprintln!(
        "trained {} steps in {:.0} s; checkpoint {}; log {}",
        report.steps,
        report.elapsed_s,
        outputs.checkpoint.display(),
        outputs.log.display()
    );
    Ok(())
}
