//! `topoformer info`: what a file or a dataset folder holds.

use std::path::PathBuf;

use anyhow::Result;
use topoformer_core::datasets;

#[derive(clap::Args)]
pub struct Args {
    /// A motion file or a dataset folder (ExPI, CHI3D, SBU Kinect).
    pub path: PathBuf,
    /// Print JSON instead of the human-readable summary.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    let summary = datasets::describe(&args.path)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{summary}");
    }
    Ok(())
}
