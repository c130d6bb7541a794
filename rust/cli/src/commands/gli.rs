//! `topoformer gli`: per-frame chain-pair Gauss linking integrals of one motion file.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use ndarray::{Array2, Array3};
use serde::Serialize;
use topoformer_core::gli::{cross_gli, intra_gli};
use topoformer_core::skeleton::{CHAINS, CHAIN_NAMES, INTRA_PAIR_INDEX};

use super::{refuse_overwriting_inputs, write_output, BvhArgs, FormatArg};

#[derive(clap::Args)]
pub struct Args {
    /// Motion file (ExPI .tsv, CHI3D .json, SBU skeleton_pos.txt, BVH, interchange .json).
    pub input: PathBuf,
    /// Input format (default: detected from the file). `--format` is that of the output.
    #[arg(long, value_parser = super::values::format())]
    pub input_format: Option<topoformer_core::datasets::Format>,
    /// Which pairs: the 15 intra-person pairs of each person, the 6 × 6 cross-person matrix,
    /// or both.
    #[arg(long, value_enum, default_value_t = Pairs::Both)]
    pub pairs: Pairs,
    /// Output format.
    #[arg(long, value_enum, default_value_t = FormatArg::Csv)]
    pub format: FormatArg,
    /// Output file (default: standard output).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    #[command(flatten)]
    pub bvh: BvhArgs,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Pairs {
    Intra,
    Cross,
    Both,
}

#[derive(Serialize)]
struct GliReport {
    layout: String,
    fps: f32,
    frames: usize,
    chains: [&'static str; CHAINS],
    /// Column names of the intra arrays (pairs of chain names).
    intra_pairs: Vec<String>,
    /// `[T][15]` (nested lists), columns in `intra_pairs` order.
    #[serde(skip_serializing_if = "Option::is_none", serialize_with = "as_nested")]
    leader_intra: Option<Array2<f64>>,
    #[serde(skip_serializing_if = "Option::is_none", serialize_with = "as_nested")]
    follower_intra: Option<Array2<f64>>,
    /// `[T][6][6]`: leader chain i against follower chain j.
    #[serde(skip_serializing_if = "Option::is_none", serialize_with = "as_nested")]
    cross: Option<Array3<f64>>,
}

fn as_nested<S: serde::Serializer, D: ndarray::Dimension>(
    array: &Option<ndarray::Array<f64, D>>,
    serializer: S,
) -> std::result::Result<S::Ok, S::Error> {
    use serde::Serialize;
    array
        .as_ref()
        .map(|a| super::nested(a.view().into_dyn()))
        .serialize(serializer)
}

pub fn run(args: Args) -> Result<()> {
    if let Some(output) = &args.output {
        refuse_overwriting_inputs("--output", output, &[("input", &args.input)])?;
    }
    let options = args.bvh.options()?;
    args.bvh
        .check_applies(&[(&args.input, args.input_format)])?;
    let interaction = super::read_pair_of_people(
        &args.input,
        args.input_format,
        &options,
        super::Pairing::ConvertFirst,
    )?;
    super::note_reading(&args.input, args.input_format, &interaction);
    let layout = interaction.layout();
    let leader = interaction.leader.mapv(f64::from);
    let follower = interaction.follower.mapv(f64::from);
    let want_intra = args.pairs != Pairs::Cross;
    let want_cross = args.pairs != Pairs::Intra;
    let report = GliReport {
        layout: layout.id.to_string(),
        fps: interaction.fps,
        frames: interaction.frames(),
        chains: CHAIN_NAMES,
        intra_pairs: INTRA_PAIR_INDEX
            .iter()
            .map(|&(a, b)| format!("{}-{}", CHAIN_NAMES[a], CHAIN_NAMES[b]))
            .collect(),
        leader_intra: want_intra
            .then(|| intra_gli(layout, leader.view()))
            .transpose()?,
        follower_intra: want_intra
            .then(|| intra_gli(layout, follower.view()))
            .transpose()?,
        cross: want_cross
            .then(|| cross_gli(layout, leader.view(), follower.view()))
            .transpose()?,
    };
    write_output(args.output.as_deref(), |out| match args.format {
        FormatArg::Json => serde_json::to_writer(&mut *out, &report).context("writing JSON"),
        FormatArg::Csv => write_csv(out, &report),
    })
}

fn write_csv(out: &mut dyn Write, report: &GliReport) -> Result<()> {
    let mut header = vec!["frame".to_string()];
    if report.leader_intra.is_some() {
        for who in ["leader", "follower"] {
            header.extend(report.intra_pairs.iter().map(|p| format!("{who}:{p}")));
        }
    }
    if report.cross.is_some() {
        for a in CHAIN_NAMES {
            for b in CHAIN_NAMES {
                header.push(format!("cross:leader.{a}-follower.{b}"));
            }
        }
    }
    writeln!(out, "{}", header.join(","))?;
    for t in 0..report.frames {
        let mut row = vec![t.to_string()];
        for intra in [&report.leader_intra, &report.follower_intra]
            .into_iter()
            .flatten()
        {
            row.extend(intra.row(t).iter().map(|v| format!("{v:.9}")));
        }
        if let Some(cross) = &report.cross {
            row.extend(
                cross
                    .index_axis(ndarray::Axis(0), t)
                    .iter()
                    .map(|v| format!("{v:.9}")),
            );
        }
        writeln!(out, "{}", row.join(","))?;
    }
    Ok(())
}
