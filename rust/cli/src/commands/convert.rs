//! `topoformer convert`: any supported file to the interchange format — also how your own
//! captures become a takes folder for `train` / `eval` (`--action`, `--fps`), and how an ExPI
//! or CHI3D take is put in the shipped model's layout (`--layout kinect15`).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use topoformer_core::datasets::{self, bvh, Format};
use topoformer_core::interaction::MAX_FPS;
use topoformer_core::{features, retarget, LayoutId};

use super::{refuse_overwriting_inputs, BvhArgs};

#[derive(clap::Args)]
pub struct Args {
    /// Input file (ExPI .tsv, CHI3D .json, SBU skeleton_pos.txt, interchange .json; a BVH
    /// pair with --second).
    pub input: PathBuf,
    /// Input format (default: detected from the file; a file whose name and first bytes do
    /// not tell is read as this).
    #[arg(long, value_parser = super::values::format(), conflicts_with = "second")]
    pub input_format: Option<Format>,
    /// Second BVH file of a two-person capture (the follower); the first is the leader.
    #[arg(long)]
    pub second: Option<PathBuf>,
    /// Set the take's class label (a takes folder for `train --protocol takes-ct` needs
    /// one on every take).
    #[arg(long)]
    pub action: Option<String>,
    /// Resample to this frame rate (the takes of one folder must share one).
    #[arg(long, allow_negative_numbers = true)]
    pub fps: Option<f32>,
    /// Express both people in this layout (ExPI and CHI3D to kinect15, e.g. for the shipped
    /// model; docs/formats.md, "Retargeting").
    #[arg(long)]
    pub layout: Option<String>,
    /// Output interchange file (.json).
    #[arg(short, long)]
    pub output: PathBuf,
    #[command(flatten)]
    pub bvh: BvhArgs,
}

pub fn run(mut args: Args) -> Result<()> {
    if let Some(action) = &args.action {
        let checked =
            datasets::check_label(action).with_context(|| format!("--action {action:?}"))?;
        args.action = Some(checked.to_string());
    }
    if let Some(fps) = args.fps {
        // Checked before any reading so a typo costs nothing; the same range as the core's.
        if !(fps.is_finite() && fps > 0.0 && fps <= MAX_FPS) {
            bail!("--fps must be a positive frame rate of at most {MAX_FPS}, got {fps}");
        }
    }
    let mut inputs = vec![("input", args.input.as_path())];
    if let Some(second) = &args.second {
        inputs.push(("--second", second.as_path()));
    }
    // Rewriting an interchange take in place (e.g. to set its --action) is fine: the write
    // is atomic and the content is the take's. Any other input would be replaced by JSON.
    let format = args.input_format;
    let in_place_ok = args.second.is_none()
        && match format {
            Some(f) => f == Format::Interchange,
            None => matches!(Format::detect(&args.input), Ok(Format::Interchange)),
        };
    if !in_place_ok {
        refuse_overwriting_inputs("--output", &args.output, &inputs)?;
    }
    topoformer_core::files::check_file_target(&args.output)?;
    super::require_interchange_output(&args.output)?;
    let options = args.bvh.options()?;
    args.bvh.check_applies(&[(&args.input, format)])?;
    if let Some(second) = &args.second {
        // The BVH reader's own error for another format ("line 1: no MOTION section") does
        // not say that --second is what made it read the file as BVH.
        for (what, path) in [("the input", &args.input), ("--second", second)] {
            if let Ok(format) = Format::detect(path) {
                if format != Format::Bvh {
                    bail!(
                        "--second pairs two one-person BVH files (the leader's, then the \
                         follower's), but {what} {} is {format}, not BVH; convert a \
                         two-person file without --second",
                        path.display()
                    );
                }
            }
        }
    }
    let mut interaction = match &args.second {
        Some(second) => bvh::read_pair(&args.input, second, &options.bvh)?,
        None => super::read_pair_of_people(&args.input, format, &options, super::Pairing::Second)?,
    };
    super::note_reading(&args.input, format, &interaction);
    if let Some(action) = &args.action {
        interaction.action = action.clone();
    }
    if let Some(name) = &args.layout {
        let to = LayoutId::parse(name)?;
        interaction = retarget::interaction(&interaction, to)?;
    }
    if let Some(fps) = args.fps {
        if fps != interaction.fps {
            // The core refuses resamplings that leave under 2 frames or make far too many
            // (features::MAX_UPSAMPLING): one rule for the CLI, the module and the add-on.
            interaction = features::resample_interaction(&interaction, fps)
                .with_context(|| format!("--fps {fps} for {}", args.input.display()))?;
        }
    }
    datasets::interchange::write(&args.output, &interaction)?;
    eprintln!(
        "wrote {} ({}, {} at {} fps{})",
        args.output.display(),
        super::count(interaction.frames(), "frame"),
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
