//! `topoformer average`: one checkpoint whose weights are the mean of several forks of one
//! run (`train --init-from`), a weight soup (docs/model.md, "Weight soup"); and
//! `topoformer ensemble`: one checkpoint holding several networks, predicting the mean of
//! their predictions (docs/model.md, "Ensemble").

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use topoformer_model::checkpoint::{self, Precision};
use topoformer_model::soup::{self, Combine};
use topoformer_model::CpuBackend;

use super::{refuse_overwriting_inputs, same_file};

#[derive(clap::Args)]
pub struct Args {
    /// The checkpoints (two or more of one config, classes and data). `average`: single
    /// networks forked from one start (the weights of independently initialised networks do
    /// not average); `ensemble`: any, ensembles included.
    #[arg(required = true, num_args = 2..)]
    pub checkpoints: Vec<PathBuf>,
    /// The checkpoint written (.safetensors).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Store the weights as 16-bit floats (half the size).
    #[arg(long)]
    pub f16: bool,
}

pub fn run(args: Args, combine: Combine) -> Result<()> {
    let inputs: Vec<(&str, &std::path::Path)> = args
        .checkpoints
        .iter()
        .map(|p| ("checkpoint", p.as_path()))
        .collect();
    refuse_overwriting_inputs("--output", &args.output, &inputs)?;
    for (k, a) in args.checkpoints.iter().enumerate() {
        if let Some(b) = args.checkpoints[k + 1..].iter().find(|b| same_file(a, b)) {
            bail!(
                "{} and {} are the same checkpoint: each run goes in once",
                a.display(),
                b.display()
            );
        }
    }
    topoformer_core::files::check_file_target(&args.output)?;
    super::check_can_write("--output", &args.output)?;
    super::require_extension(
        "--output",
        &args.output,
        "safetensors",
        "a checkpoint file name",
        None,
    )?;
    let device = CpuBackend::default_backend()?.device()?;
    let (networks, mut meta) = soup::combine(&args.checkpoints, &device, combine)?;
    if let Some(training) = meta.training.as_object_mut() {
        training.insert("command".into(), super::command_line().into());
    }
    let precision = if args.f16 {
        Precision::F16
    } else {
        Precision::F32
    };
    let refs: Vec<_> = networks.iter().collect();
    checkpoint::save_ensemble(&args.output, &refs, &meta, precision)
        .with_context(|| format!("writing {}", args.output.display()))?;
    match combine {
        Combine::Soup => eprintln!(
            "wrote {}: the mean of the weights of {} checkpoints",
            args.output.display(),
            args.checkpoints.len()
        ),
        Combine::Ensemble => eprintln!(
            "wrote {}: an ensemble of {} networks from {} checkpoints",
            args.output.display(),
            networks.len(),
            args.checkpoints.len()
        ),
    }
    Ok(())
}
