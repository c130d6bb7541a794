//! `topoformer metrics`: AME / JME / AIF of a predicted follower against ground truth.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Result};
use serde::Serialize;
use topoformer_core::datasets::Format;
use topoformer_core::metrics::{self, ErrorReport, SequenceErrors, DEFAULT_AIF_THRESHOLD};

use super::{write_output, BvhArgs};

#[derive(clap::Args)]
pub struct Args {
    /// The prediction (any readable file; its follower is the predicted person).
    #[arg(long)]
    pub prediction: PathBuf,
    /// The ground truth (same layout, frame count and frame rate).
    #[arg(long)]
    pub ground_truth: PathBuf,
    /// Format of the prediction (default: detected from the file).
    #[arg(long, value_parser = super::values::format())]
    pub prediction_format: Option<Format>,
    /// Format of the ground truth (default: detected from the file).
    #[arg(long, value_parser = super::values::format())]
    pub ground_truth_format: Option<Format>,
    /// GLI jump above which a chain pair counts as interpenetrating (AIF).
    #[arg(long, default_value_t = DEFAULT_AIF_THRESHOLD, allow_negative_numbers = true)]
    pub threshold: f32,
    /// Horizons in seconds, comma-separated and increasing (default: the paper's
    /// 0.2,0.6,1.0,1.4,2.0,2.4,2.8,3.2,3.6,4.0); e.g. 0.2,0.6,1.0,1.4,2.0,2.4,2.8,3.0 for
    /// CHI3D's Table 2.
    #[arg(long, value_name = "S,S,…", allow_negative_numbers = true)]
    pub horizons: Option<String>,
    /// Print JSON (with the per-frame, per-pair AIF flags) instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub bvh: BvhArgs,
}

#[derive(Serialize)]
struct MetricsOutput {
    layout: String,
    fps: f32,
    frames: usize,
    errors: ErrorReport,
    /// `None` (JSON `null`) for a take of one frame: AIF counts GLI jumps between
    /// consecutive frames, and one frame has none, while AME and JME are defined.
    aif: Option<AifOutput>,
}

/// [`metrics::Aif`] with its arrays as nested lists (`counts [T−1]`, `flags [T−1][6][6]`).
#[derive(Serialize)]
struct AifOutput {
    threshold: f32,
    mean: f32,
    counts: serde_json::Value,
    flags: serde_json::Value,
}

impl From<&metrics::Aif> for AifOutput {
    fn from(aif: &metrics::Aif) -> Self {
        AifOutput {
            threshold: aif.threshold,
            mean: aif.mean,
            counts: super::nested(aif.counts.view().into_dyn()),
            flags: super::nested(aif.flags.view().into_dyn()),
        }
    }
}

pub fn run(args: Args) -> Result<()> {
    let horizons = super::horizons(args.horizons.as_deref())?;
    let options = args.bvh.options()?;
    let (pred_format, gt_format) = (args.prediction_format, args.ground_truth_format);
    args.bvh.check_applies(&[
        (&args.prediction, pred_format),
        (&args.ground_truth, gt_format),
    ])?;
    let pred = super::read_pair_of_people(
        &args.prediction,
        pred_format,
        &options,
        super::Pairing::ConvertFirst,
    )?;
    let gt = super::read_pair_of_people(
        &args.ground_truth,
        gt_format,
        &options,
        super::Pairing::ConvertFirst,
    )?;
    super::note_reading(&args.prediction, pred_format, &pred);
    super::note_reading(&args.ground_truth, gt_format, &gt);
    super::check_comparable(&args.prediction, &pred, &args.ground_truth, &gt)?;
    if (pred.fps - gt.fps).abs() > 1e-3 {
        bail!(
            "{} is at {} fps but {} at {} fps",
            args.prediction.display(),
            pred.fps,
            args.ground_truth.display(),
            gt.fps
        );
    }
    super::check_same_leader(&args.prediction, &pred, &args.ground_truth, &gt)?;
    let errors = SequenceErrors::new(pred.follower.view(), gt.follower.view(), gt.fps)?;
    super::check_horizons_at(&horizons, [gt.fps])?;
    let report = metrics::error_report(std::slice::from_ref(&errors), &horizons)?;
    let aif = if gt.frames() < 2 {
        None
    } else {
        Some(metrics::aif(
            gt.layout(),
            pred.leader.view(),
            pred.follower.view(),
            gt.leader.view(),
            gt.follower.view(),
            args.threshold,
        )?)
    };
    let out = MetricsOutput {
        layout: gt.layout.to_string(),
        fps: gt.fps,
        frames: gt.frames(),
        errors: report,
        aif: aif.as_ref().map(AifOutput::from),
    };
    write_output(None, |w| {
        if args.json {
            writeln!(w, "{}", serde_json::to_string(&out)?)?;
        } else {
            print_table(w, &out, aif.as_ref().map(metrics::Aif::total))?;
        }
        Ok(())
    })?;
    // The table has no row for a horizon the clip does not reach (the JSON has one, with
    // `sequences` 0 and nulls): said, or a horizon asked for would vanish without a word.
    let unreached = unreached_horizons(&horizons, &[(gt.frames(), gt.fps)]);
    if !args.json && !unreached.is_empty() {
        eprintln!(
            "note: the table has no row for {}: the clip is {}",
            horizons_named(&unreached),
            clip_length(gt.frames(), gt.fps)
        );
    }
    Ok(())
}

/// The horizons of `horizons` (seconds) that none of `clips` (frames, fps) is long enough
/// to reach ([`metrics::horizon_frames`]): no figure can be given at them.
pub(super) fn unreached_horizons(horizons: &[f32], clips: &[(usize, f32)]) -> Vec<f32> {
    horizons
        .iter()
        .copied()
        .filter(|&h| {
            !clips
                .iter()
                .any(|&(frames, fps)| metrics::horizon_frames(h, fps).is_ok_and(|n| frames >= n))
        })
        .collect()
}

/// "horizon 5 s" or "horizons 5, 10 s", as the tables label them.
pub(super) fn horizons_named(horizons: &[f32]) -> String {
    let labels: Vec<String> = horizons
        .iter()
        .map(|&h| metrics::horizon_label(h))
        .collect();
    let noun = if labels.len() == 1 {
        "horizon"
    } else {
        "horizons"
    };
    format!("{noun} {} s", labels.join(", "))
}

/// "29 frames (1.93 s at 15 fps)": how far a clip reaches.
pub(super) fn clip_length(frames: usize, fps: f32) -> String {
    format!(
        "{} ({:.2} s at {fps} fps)",
        super::count(frames, "frame"),
        frames as f32 / fps
    )
}

fn mm(v: Option<f32>) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{:.1}", v * 1000.0))
}

fn print_table(w: &mut dyn Write, out: &MetricsOutput, flagged: Option<u64>) -> Result<()> {
    writeln!(
        w,
        "{} at {} fps, layout {}",
        super::count(out.frames, "frame"),
        out.fps,
        out.layout
    )?;
    let aif = match (&out.aif, flagged) {
        (Some(aif), Some(flagged)) => {
            format!("{:.5} ({flagged} flagged pair-transitions)", aif.mean)
        }
        _ => format!(
            "n/a ({}: AIF counts GLI jumps between consecutive frames)",
            super::count(out.frames, "frame")
        ),
    };
    writeln!(
        w,
        "whole sequence: AME {} mm, JME {} mm, AIF {aif}",
        mm(out.errors.ame_mean),
        mm(out.errors.jme_mean),
    )?;
    writeln!(w)?;
    writeln!(
        w,
        "| horizon (s) | AME at (mm) | AME up to (mm) | JME at (mm) | JME up to (mm) |"
    )?;
    writeln!(w, "| --- | --- | --- | --- | --- |")?;
    for row in &out.errors.horizons {
        if row.sequences == 0 {
            continue;
        }
        let horizon = metrics::horizon_label(row.horizon_s);
        writeln!(
            w,
            "| {horizon} | {} | {} | {} | {} |",
            mm(row.ame_at),
            mm(row.ame_upto),
            mm(row.jme_at),
            mm(row.jme_upto)
        )?;
    }
    Ok(())
}
