//! `topoformer export-gltf`: both people of a motion file as animated armatures in one GLB, with
//! the interpenetration flags as animated limb colours and in the file's extras.

use std::path::PathBuf;

use anyhow::{Context, Result};
use topoformer_core::datasets::Format;
use topoformer_core::metrics::{self, DEFAULT_AIF_THRESHOLD};
use topoformer_gltf::{write_glb, ExportOptions};

use super::{refuse_overwriting_inputs, write_output, BvhArgs};

#[derive(clap::Args)]
pub struct Args {
    /// Motion file (ExPI .tsv, CHI3D .json, SBU skeleton_pos.txt, BVH, interchange .json).
    pub input: PathBuf,
    /// Output GLB file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Input format (default: detected from the file).
    #[arg(long, value_parser = super::values::format())]
    pub input_format: Option<Format>,
    /// Ground-truth interaction (same layout and frames): colour the AIF flags of the input
    /// against it and store the AIF. Without it, the ground-truth-free flags are used.
    #[arg(long)]
    pub ground_truth: Option<PathBuf>,
    /// Format of the ground truth (default: detected from the file).
    #[arg(long, value_parser = super::values::format(), requires = "ground_truth")]
    pub ground_truth_format: Option<Format>,
    /// GLI jump above which a chain pair is flagged.
    #[arg(long, default_value_t = DEFAULT_AIF_THRESHOLD, allow_negative_numbers = true)]
    pub threshold: f32,
    /// Write no flags (no colour animation, no flags in the extras). Refused with
    /// --ground-truth or --threshold, which only make flags, rather than ignoring them.
    #[arg(long, conflicts_with_all = ["ground_truth", "threshold"])]
    pub no_flags: bool,
    /// Radius of the limb cylinders in metres (above 0, at most 1).
    #[arg(long, default_value_t = topoformer_gltf::LIMB_RADIUS, allow_negative_numbers = true)]
    pub limb_radius: f32,
    #[command(flatten)]
    pub bvh: BvhArgs,
}

pub fn run(args: Args) -> Result<()> {
    topoformer_gltf::check_limb_radius(args.limb_radius, "--limb-radius")?;
    let mut inputs = vec![("input", args.input.as_path())];
    if let Some(gt) = &args.ground_truth {
        inputs.push(("--ground-truth", gt.as_path()));
    }
    refuse_overwriting_inputs("--output", &args.output, &inputs)?;
    topoformer_core::files::check_file_target(&args.output)?;
    // Binary glTF only (the library refuses .gltf itself, with its own reason): a GLB
    // under another name is opened by no viewer nor by `topoformer info`.
    super::require_extension(
        "--output",
        &args.output,
        "glb",
        "a binary glTF file name",
        None,
    )?;
    let format = args.input_format;
    let options = args.bvh.options()?;
    let mut read_inputs = vec![(args.input.as_path(), format)];
    if let Some(gt) = &args.ground_truth {
        read_inputs.push((gt.as_path(), args.ground_truth_format));
    }
    args.bvh.check_applies(&read_inputs)?;
    let interaction =
        super::read_pair_of_people(&args.input, format, &options, super::Pairing::ConvertFirst)?;
    super::note_reading(&args.input, format, &interaction);
    let layout = interaction.layout();
    let frames = interaction.frames();
    let mut opts = ExportOptions {
        limb_radius: args.limb_radius,
        ..ExportOptions::default()
    };
    let flags = if args.no_flags || frames < 2 {
        if !args.no_flags {
            eprintln!("note: {frames} frame(s): no frame transitions, so no flags");
        }
        None
    } else if let Some(gt_path) = &args.ground_truth {
        let gt_format = args.ground_truth_format;
        let gt =
            super::read_pair_of_people(gt_path, gt_format, &options, super::Pairing::ConvertFirst)?;
        super::note_reading(gt_path, gt_format, &gt);
        super::check_comparable(&args.input, &interaction, gt_path, &gt)?;
        super::check_same_leader(&args.input, &interaction, gt_path, &gt)?;
        let aif = metrics::aif(
            layout,
            interaction.leader.view(),
            interaction.follower.view(),
            gt.leader.view(),
            gt.follower.view(),
            args.threshold,
        )
        .with_context(|| format!("AIF against {}", gt_path.display()))?;
        opts.aif = Some(aif.mean as f64);
        Some(aif.flags)
    } else {
        let f = metrics::interpenetration_flags(
            layout,
            interaction.leader.view(),
            interaction.follower.view(),
            args.threshold,
        )?;
        Some(f.flags)
    };
    write_glb(
        &args.output,
        &interaction,
        flags.as_ref().map(|f| f.view()),
        &opts,
    )
    .with_context(|| format!("exporting {}", args.input.display()))?;
    write_output(None, |out| Ok(writeln!(out, "{}", args.output.display())?))
}
