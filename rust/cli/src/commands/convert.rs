//! `topoformer convert`: any supported file to the interchange format — also how your own
//! captures become a takes folder for `train` / `eval` (`--action`, `--fps`), and how an ExPI
//! or CHI3D take is put in the shipped model's layout (`--layout kinect15`).

use std::path::PathBuf;

use anyhow::{bail, Result};
use topoformer_core::{datasets, features, retarget, LayoutId};

#[derive(clap::Args)]
pub struct Args {
    /// Input file (ExPI .tsv, CHI3D .json, SBU skeleton_pos.txt, interchange .json; a BVH
    /// pair with --second).
    pub input: PathBuf,
    /// Second BVH file of a two-person capture (the follower); the first is the leader.
    #[arg(long)]
    pub second: Option<PathBuf>,
    /// Set the take's class label (a takes folder for `train --protocol takes-ct` needs
    /// one on every take).
    #[arg(long)]
    pub action: Option<String>,
    /// Resample to this frame rate (the takes of one folder must share one).
    #[arg(long)]
    pub fps: Option<f32>,
    /// Express both people in this layout (ExPI and CHI3D to kinect15, e.g. for the shipped
    /// model; docs/formats.md, "Retargeting").
    #[arg(long)]
    pub layout: Option<String>,
    /// Output interchange file (.json).
    #[arg(short, long)]
    pub output: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    let mut interaction = match &args.second {
        Some(second) => datasets::read_bvh_pair(&args.input, second)?,
        None => datasets::read(&args.input, None)?,
    };
    if let Some(action) = &args.action {
        if action.trim().is_empty() {
            bail!("--action must be a non-empty class label");
        }
        interaction.action = action.trim().to_string();
    }
    if let Some(name) = &args.layout {
        let to = LayoutId::parse(name)?;
        interaction = retarget::interaction(&interaction, to)?;
    }
    if let Some(fps) = args.fps {
        if !(fps.is_finite() && fps > 0.0) {
            bail!("--fps must be a positive frame rate, got {fps}");
        }
        if fps != interaction.fps {
            interaction = features::resample_interaction(&interaction, fps)?;
        }
    }
    datasets::interchange::write(&args.output, &interaction)?;
    eprintln!(
        "wrote {} ({} frames, {} at {} fps{})",
        args.output.display(),
        interaction.frames(),
        interaction.layout,
        interaction.fps,
        if interaction.action.is_empty() {
            String::new()
        } else {
            format!(", class {}", interaction.action)
        }
    );
    Ok(())
}
