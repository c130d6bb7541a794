//! `topoformer convert`: any supported file to the interchange format.

use std::path::PathBuf;

use anyhow::Result;
use topoformer_core::datasets;

#[derive(clap::Args)]
pub struct Args {
    /// Input file (ExPI .tsv, CHI3D .json, SBU skeleton_pos.txt, interchange .json; a BVH
    /// pair with --second).
    pub input: PathBuf,
    /// Second BVH file of a two-person capture (the follower); the first is the leader.
    #[arg(long)]
    pub second: Option<PathBuf>,
    /// Output interchange file (.json).
    #[arg(short, long)]
    pub output: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    let interaction = match &args.second {
        Some(second) => datasets::read_bvh_pair(&args.input, second)?,
        None => datasets::read(&args.input, None)?,
    };
    datasets::interchange::write(&args.output, &interaction)?;
    eprintln!(
        "wrote {} ({} frames, {} at {} fps)",
        args.output.display(),
        interaction.frames(),
        interaction.layout,
        interaction.fps
    );
    Ok(())
}
