//! Takes of one folder agreeing on layout and frame rate.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::skeleton::LayoutId;

use super::enumerate::{enumerate_takes_collecting, load, number_trials};
use super::{Dataset, Sequence, SequenceRef};

/// Frame rates of the takes of one folder that differ by at most this share of the larger
/// (0.05 %) count as one rate: a rate written with a rounded frame time (30.0003 fps for a
/// BVH frame time of 0.033333 s read unsnapped, 15.0001 fps for 0.066666 s) is the 30 or 15
/// fps of the other takes, while a real difference (25 against 30 fps, or even NTSC 29.97
/// against 30, 1/1001 ≈ 0.0999 %) changes how many frames a window or a horizon holds and
/// is refused. Prediction decides by the same rule whether a leader is resampled to the
/// model's rate (`Predictor::resamples`, which the CLI and the add-on ask).
pub const TAKES_FPS_TOLERANCE: f32 = 5e-4;

/// Whether two frame rates count as one ([`TAKES_FPS_TOLERANCE`]).
pub fn same_frame_rate(a: f32, b: f32) -> bool {
    (a - b).abs() <= TAKES_FPS_TOLERANCE * a.abs().max(b.abs())
}

/// The interchange file of the take `id` in the takes folder `root`.
fn take_path(root: &Path, id: &str) -> PathBuf {
    root.join(format!("{id}.json"))
}

/// A takes folder's files must share one layout and frame rate: one model is trained on
/// them, and its windows and horizons are counted in frames. The folder's rate is the one
/// most of its takes have (the earliest take's among equally common ones); a take within
/// [`TAKES_FPS_TOLERANCE`] of it is given exactly that rate, so that every later count of
/// frames agrees. Every take that differs is named by its file, with the fix.
pub(super) fn check_takes_agree<'a>(
    root: &Path,
    dataset: Dataset,
    sequences: impl IntoIterator<Item = &'a mut Sequence>,
) -> Result<()> {
    if dataset != Dataset::Takes {
        return Ok(());
    }
    let mut sequences: Vec<&mut Sequence> = sequences.into_iter().collect();
    let problems = unify_takes(&mut sequences);
    if problems.is_empty() {
        Ok(())
    } else {
        Err(Error::InvalidInput(takes_disagree_message(
            root, &sequences, &problems,
        )))
    }
}

/// One take that does not share the folder's layout or rate.
struct Disagreement {
    /// Index into the sequences checked.
    index: usize,
    /// `is chi3d` or `is at 30 fps`.
    what: String,
    /// Whether it is the rate (the fix is `convert --fps`) rather than the layout.
    rate: bool,
}

/// The reference take of a takes folder (the first of the most common exact rate).
fn reference_take(sequences: &[&mut Sequence]) -> Option<usize> {
    let mut counts: Vec<(f32, usize, usize)> = Vec::new(); // (rate, takes, first index)
    for (i, s) in sequences.iter().enumerate() {
        match counts.iter_mut().find(|c| c.0 == s.interaction.fps) {
            Some(c) => c.1 += 1,
            None => counts.push((s.interaction.fps, 1, i)),
        }
    }
    // Most takes first, then the earliest; `max_by` would keep the last of equals.
    counts
        .iter()
        .min_by(|a, b| b.1.cmp(&a.1).then(a.2.cmp(&b.2)))
        .map(|c| c.2)
}

/// Gives every take within tolerance the folder's exact rate, and returns the takes whose
/// layout or rate differs from the folder's.
fn unify_takes(sequences: &mut [&mut Sequence]) -> Vec<Disagreement> {
    let Some(reference) = reference_take(sequences) else {
        return Vec::new();
    };
    let (layout, fps) = (
        sequences[reference].interaction.layout,
        sequences[reference].interaction.fps,
    );
    let mut problems = Vec::new();
    for (index, s) in sequences.iter_mut().enumerate() {
        let (l, f) = (s.interaction.layout, s.interaction.fps);
        if l != layout {
            problems.push(Disagreement {
                index,
                what: format!("is {l}"),
                rate: false,
            });
        } else if !same_frame_rate(f, fps) {
            problems.push(Disagreement {
                index,
                what: format!("is at {f} fps"),
                rate: true,
            });
        } else {
            s.interaction.fps = fps;
        }
    }
    problems
}

/// One line naming the folder's layout and rate, every take that differs by its file, and
/// the fix.
fn takes_disagree_message(
    root: &Path,
    sequences: &[&mut Sequence],
    problems: &[Disagreement],
) -> String {
    let reference = reference_take(sequences).unwrap_or(0);
    let first = &sequences[reference];
    let (layout, fps) = (first.interaction.layout, first.interaction.fps);
    let sharing = sequences
        .iter()
        .filter(|s| s.interaction.layout == layout && same_frame_rate(s.interaction.fps, fps))
        .count();
    let listed: Vec<String> = problems
        .iter()
        .map(|p| {
            format!(
                "{} {}",
                take_path(root, &sequences[p.index].id).display(),
                p.what
            )
        })
        .collect();
    let mut fixes = Vec::new();
    if problems.iter().any(|p| p.rate) {
        fixes.push(format!(
            "resample a take with `topoformer convert FILE --fps {fps} -o FILE`"
        ));
    }
    if problems.iter().any(|p| !p.rate) {
        fixes.push(if layout == LayoutId::Kinect15 {
            "`topoformer convert FILE --layout kinect15 -o FILE` puts an ExPI or CHI3D take in \
             Kinect-15"
                .to_string()
        } else {
            "keep the takes of one layout in a folder of their own".to_string()
        });
    }
    format!(
        "{}: the takes of one folder must share one layout and frame rate (within {:.2} %); the \
         folder's is {layout} at {fps} fps ({sharing} of {} takes, e.g. {}), but {}: {}",
        root.display(),
        f64::from(TAKES_FPS_TOLERANCE) * 100.0,
        sequences.len(),
        take_path(root, &first.id).display(),
        listed.join(", "),
        fixes.join("; ")
    )
}

/// The usable takes of a takes folder (refs renumbered among themselves, and loaded), and
/// one line per bad take saying why it cannot be used.
pub(super) fn usable_takes(root: &Path) -> Result<(Vec<SequenceRef>, Vec<Sequence>, Vec<String>)> {
    let (refs, bad) = enumerate_takes_collecting(root)?;
    let mut bad_takes: Vec<String> = bad.into_iter().map(|e| e.to_string()).collect();
    let (mut good_refs, mut loaded) = (Vec::new(), Vec::new());
    for r in refs {
        match load(&r, None) {
            Ok(s) => {
                loaded.push(s);
                good_refs.push(r);
            }
            Err(e) => bad_takes.push(e.to_string()),
        }
    }
    let mut views: Vec<&mut Sequence> = loaded.iter_mut().collect();
    let problems = unify_takes(&mut views);
    let mut odd = vec![false; views.len()];
    if let Some(reference) = reference_take(&views) {
        let (layout, fps) = (
            views[reference].interaction.layout,
            views[reference].interaction.fps,
        );
        for p in &problems {
            let file = take_path(root, &views[p.index].id);
            let fix = if p.rate {
                format!(
                    "resample it: topoformer convert {0} --fps {fps} -o {0}",
                    file.display()
                )
            } else {
                "a folder's takes share one layout".to_string()
            };
            bad_takes.push(format!(
                "{}: {}, not the folder's {layout} at {fps} fps ({fix})",
                file.display(),
                p.what
            ));
            odd[p.index] = true;
        }
    }
    let mut keep = odd.iter().map(|o| !o);
    loaded.retain(|_| keep.next().unwrap_or(true));
    let mut keep = odd.iter().map(|o| !o);
    good_refs.retain(|_| keep.next().unwrap_or(true));
    number_trials(&mut good_refs);
    Ok((good_refs, loaded, bad_takes))
}
