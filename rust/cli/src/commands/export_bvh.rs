//! `topoformer export-bvh`: the leader and the follower of a motion file (a predicted
//! reaction from `predict`, a dataset take) as one BVH file each, for tools that take
//! motion capture rather than glTF.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use topoformer_core::datasets::bvh_writer::{self, BvhWriteOptions};
use topoformer_core::datasets::{self, Format};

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
    /// convention), 1 metres (what Blender's own BVH exporter writes); 0.0001 to 10.
    #[arg(
        long = "unit",
        value_name = "METRES",
        default_value_t = 0.01,
        allow_negative_numbers = true
    )]
    pub out_unit: f64,
    /// Up axis of the written files: y (default, the BVH convention) or z (Blender's).
    #[arg(long = "up", value_name = "AXIS", value_enum, default_value_t = UpAxis::Y)]
    pub out_up: UpAxis,
    /// Input format (default: detected from the file).
    #[arg(long, value_parser = super::values::format())]
    pub input_format: Option<Format>,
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
        if same_target(a, b) {
            bail!("--leader and --follower name the same file {}", a.display());
        }
    }
    // Checked before any reading (the writer checks it too).
    if !(args.out_unit.is_finite() && bvh_writer::UNIT_RANGE_M.contains(&args.out_unit)) {
        bail!(
            "--unit is the metres per unit of the written files, from {} to {} (0.01: \
             centimetres, 1: metres), got {}",
            bvh_writer::UNIT_RANGE_M.start(),
            bvh_writer::UNIT_RANGE_M.end(),
            args.out_unit
        );
    }
    for (option, path) in &outputs {
        refuse_overwriting_inputs(option, path, &[("input", args.input.as_path())])?;
        topoformer_core::files::check_file_target(path)?;
        super::require_extension(option, path, "bvh", "a BVH file name", None)?;
    }
    let format = args.input_format;
    let read = args.bvh.options()?;
    args.bvh.check_applies(&[(args.input.as_path(), format)])?;
    // Each file needs only its own person: a one-person file (a BVH of the leader alone)
    // gives the leader; only --follower needs a second person.
    let people = datasets::read_people(&args.input, format, &read)?;
    super::note_reading_people(&args.input, format, &people);
    let options = BvhWriteOptions {
        unit_to_metres: args.out_unit,
        up: args.out_up.into(),
    };
    // Both texts first: a refused motion leaves neither file behind.
    let mut texts = Vec::with_capacity(outputs.len());
    for (option, path) in &outputs {
        let person = usize::from(*option == "--follower");
        let Some(motion) = people.people.get(person) else {
            bail!(
                "{}: holds one person, the leader; --follower needs a file of two (leave out \
                 --follower, or pair the files first: topoformer convert {} --second \
                 FOLLOWER.bvh -o pair.json)",
                args.input.display(),
                args.input.display()
            );
        };
        let text = bvh_writer::to_text(people.layout, motion.view(), people.fps, &options)
            .with_context(|| format!("{}: the {}", args.input.display(), &option[2..]))?;
        texts.push((option, path, text));
    }
    for (option, path, text) in &texts {
        topoformer_core::files::write_atomic(path, text.as_bytes())
            .with_context(|| format!("{option} {}", path.display()))?;
    }
    if people.layout != topoformer_core::LayoutId::Kinect15 {
        eprintln!(
            "note: the joints keep the {} layout's names; topoformer reads BVH back onto \
             kinect15 names only (Blender and other tools read any)",
            people.layout
        );
    }
    write_output(None, |out| {
        for (_, path, _) in &texts {
            writeln!(out, "{}", path.display())?;
        }
        Ok(())
    })
}

/// Whether two output paths name one file, also before it exists (`a.bvh` and `./a.bvh`,
/// or an absolute spelling): the same folder and the same name.
fn same_target(a: &Path, b: &Path) -> bool {
    if super::same_file(a, b) {
        return true;
    }
    let place = |p: &Path| {
        let dir = p.parent().filter(|d| !d.as_os_str().is_empty());
        let dir = std::fs::canonicalize(dir.unwrap_or_else(|| Path::new("."))).ok();
        (dir, p.file_name().map(|n| n.to_owned()))
    };
    let (dir_a, name_a) = place(a);
    dir_a.is_some() && (dir_a, name_a) == place(b)
}
