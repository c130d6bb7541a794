//! `topoformer export-bvh`: the leader and the follower of a motion file (a predicted
//! reaction from `predict`, a dataset take) as one BVH file each, for tools that take
//! motion capture rather than glTF.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use topoformer_core::datasets::bvh_writer::{self, BvhWriteOptions};
use topoformer_core::datasets::Format;

use super::{refuse_overwriting_inputs, write_output, BvhArgs, UpAxis};

#[derive(clap::Args)]
pub struct Args {
    /// Motion file (interchange .json from `predict`, ExPI .tsv, CHI3D .json, SBU
    /// skeleton_pos.txt, a two-person BVH).
    pub input: PathBuf,
    /// Write the leader here (.bvh).
    #[arg(long)]
    pub leader: Option<PathBuf>,
    /// Write the follower here (.bvh).
    #[arg(long)]
    pub follower: Option<PathBuf>,
    /// Metres per unit of the written files: 0.01 centimetres (default, the BVH
    /// convention), 1 metres (what Blender's own BVH exporter writes).
    #[arg(
        long,
        value_name = "METRES",
        default_value_t = 0.01,
        allow_negative_numbers = true
    )]
    pub unit: f64,
    /// Up axis of the written files: y (default, the BVH convention) or z (Blender's).
    #[arg(long, value_name = "AXIS", value_enum, default_value_t = UpAxis::Y)]
    pub up: UpAxis,
    /// Input format (default: detected from the file).
    #[arg(long)]
    pub input_format: Option<String>,
    #[command(flatten)]
    pub bvh: BvhArgs,
}

pub fn run(args: Args) -> Result<()> {
    let outputs: Vec<(&str, &PathBuf)> =
        [("--leader", &args.leader), ("--follower", &args.follower)]
            .into_iter()
            .filter_map(|(name, path)| path.as_ref().map(|p| (name, p)))
            .collect();
    if outputs.is_empty() {
        bail!("nothing to write: give --leader FILE.bvh, --follower FILE.bvh or both");
    }
    if let [(_, a), (_, b)] = outputs[..] {
        if super::same_file(a, b) || a == b {
            bail!("--leader and --follower name the same file {}", a.display());
        }
    }
    if !(args.unit.is_finite() && args.unit > 0.0) {
        bail!(
            "--unit is the metres per unit of the written files and must be positive, got {}",
            args.unit
        );
    }
    for (option, path) in &outputs {
        refuse_overwriting_inputs(option, path, &[("input", args.input.as_path())])?;
        topoformer_core::files::check_file_target(path)?;
        super::require_extension(option, path, "bvh", "a BVH file name", None)?;
    }
    let format = args
        .input_format
        .as_deref()
        .map(Format::parse)
        .transpose()?;
    let read = args.bvh.options()?;
    args.bvh.check_applies(&[(args.input.as_path(), format)])?;
    let interaction =
        super::read_pair_of_people(&args.input, format, &read, super::Pairing::ConvertFirst)?;
    super::note_reading(&args.input, format);
    let options = BvhWriteOptions {
        unit_to_metres: args.unit,
        up: args.up.into(),
    };
    // Both texts first: a refused motion leaves neither file behind.
    let mut texts = Vec::with_capacity(outputs.len());
    for (option, path) in &outputs {
        let motion = if *option == "--leader" {
            &interaction.leader
        } else {
            &interaction.follower
        };
        let text =
            bvh_writer::to_text(interaction.layout, motion.view(), interaction.fps, &options)
                .with_context(|| format!("{}: the {}", args.input.display(), &option[2..]))?;
        texts.push((path, text));
    }
    for (path, text) in &texts {
        topoformer_core::files::write_atomic(path, text.as_bytes())?;
    }
    if interaction.layout != topoformer_core::LayoutId::Kinect15 {
        eprintln!(
            "note: the joints keep the {} layout's names; topoformer reads BVH back onto \
             kinect15 names only (Blender and other tools read any)",
            interaction.layout
        );
    }
    write_output(None, |out| {
        for (path, _) in &texts {
            writeln!(out, "{}", path.display())?;
        }
        Ok(())
    })
}
