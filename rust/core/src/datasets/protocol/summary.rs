//! Summaries of a dataset folder or one file, for `topoformer info`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::datasets::{read, Format};
use crate::error::{Error, Result};
use crate::interaction::Interaction;
use crate::skeleton::LayoutId;

use super::agreement::usable_takes;
use super::enumerate::{enumerate_collecting, load, not_a_dataset_folder, sbu_annotations};
use super::notes::{default_protocol_notes, predicted_folder_note, sbu_guessed_leaders_note};
use super::split::split_enumerated;
use super::{
    detect_dataset, label_case_notes, single_take_notes, Dataset, Protocol, Sequence, SequenceRef,
    TAKES_SPLIT_FILE,
};

/// A summary of a dataset folder or one file, for `topoformer info`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Description {
    pub path: PathBuf,
    /// The dataset, for a dataset folder.
    pub dataset: Option<Dataset>,
    /// The file format, for one file.
    pub format: Option<Format>,
    pub layout: LayoutId,
    pub joints: usize,
    /// Persons per sequence (always 2: leader and follower).
    pub persons: usize,
    pub sequences: usize,
    /// Total frames over all sequences, and the shortest and longest sequence.
    pub frames: usize,
    pub min_frames: usize,
    pub max_frames: usize,
    pub fps: f32,
    /// Sequences per action label (empty label = unknown).
    pub actions: BTreeMap<String, usize>,
    /// For a dataset folder, the protocols that apply to it, the default (what `train` and
    /// `eval` use unnamed) first: what each trains and tests on.
    pub protocols: Vec<ProtocolSummary>,
    /// For a takes folder, what is probably a mistake but not an error: class labels that
    /// differ only in case, classes with one take ([`label_case_notes`],
    /// [`single_take_notes`]). `topoformer info` prints them on stderr.
    pub notes: Vec<String>,
    /// For a dataset folder, every take (sequence) that cannot be used, one line each naming
    /// its file (or folder) and why (the figures above leave them out).
    pub bad_takes: Vec<String>,
}

/// How a protocol splits a dataset folder.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProtocolSummary {
    pub protocol: Protocol,
    pub name: String,
    pub train: usize,
    pub test: usize,
    /// Why the protocol cannot split this folder (then `train` = `test` = 0).
    pub error: Option<String>,
}

impl std::fmt::Display for Description {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "path:      {}", self.path.display())?;
        match (self.dataset, self.format) {
            (Some(d), _) => writeln!(f, "dataset:   {d}")?,
            (None, Some(fmt)) => writeln!(f, "format:    {fmt}")?,
            _ => {}
        }
        writeln!(f, "layout:    {} ({} joints)", self.layout, self.joints)?;
        writeln!(f, "persons:   {} (leader, follower)", self.persons)?;
        writeln!(f, "sequences: {}", self.sequences)?;
        if self.sequences > 1 {
            writeln!(
                f,
                "frames:    {} in all, {} to {} per sequence",
                self.frames, self.min_frames, self.max_frames
            )?;
        } else {
            writeln!(f, "frames:    {}", self.frames)?;
        }
        writeln!(
            f,
            "fps:       {} ({:.2} s{})",
            self.fps,
            self.frames as f32 / self.fps,
            if self.sequences > 1 { " in all" } else { "" }
        )?;
        let actions: Vec<String> = self
            .actions
            .iter()
            .map(|(a, n)| {
                let a = if a.is_empty() { "(none)" } else { a };
                if self.sequences > 1 {
                    format!("{a} ×{n}")
                } else {
                    a.to_string()
                }
            })
            .collect();
        write!(f, "actions:   {}", actions.join(", "))?;
        for (k, p) in self.protocols.iter().enumerate() {
            let split = match &p.error {
                Some(why) => format!("cannot split: {why}"),
                None => format!("{} train, {} test", p.train, p.test),
            };
            write!(
                f,
                "\n{:<11}{:<16} {split} ({}){}",
                if k == 0 { "protocols:" } else { "" },
                p.protocol.to_string(),
                p.name,
                if k == 0 { ", the default" } else { "" }
            )?;
        }
        if !self.bad_takes.is_empty() {
            write!(
                f,
                "\nbad takes: {}, left out of the figures above:",
                self.bad_takes.len()
            )?;
            for why in &self.bad_takes {
                write!(f, "\n  {why}")?;
            }
        }
        Ok(())
    }
}

/// The protocols of `dataset` and how they split the folder at `root` (the default first);
/// a protocol that cannot split it says why, except `takes-split` in a folder without a
/// `split.csv`, which does not apply there.
fn protocol_summaries(
    root: &Path,
    dataset: Dataset,
    refs: &[SequenceRef],
) -> Result<Vec<ProtocolSummary>> {
    let default = Protocol::default_for(root)?;
    let mut protocols: Vec<Protocol> = Protocol::all()
        .into_iter()
        .filter(|p| p.dataset() == dataset && *p != default)
        .collect();
    protocols.insert(0, default);
    protocols.retain(|p| *p != Protocol::TakesSplit || root.join(TAKES_SPLIT_FILE).is_file());
    Ok(protocols
        .into_iter()
        .map(|protocol| {
            let (train, test, error) = match split_enumerated(root, protocol, refs) {
                Ok((train, test)) => (train.len(), test.len(), None),
                Err(e) => (0, 0, Some(e.to_string())),
            };
            ProtocolSummary {
                protocol,
                name: protocol.title(),
                train,
                test,
                error,
            }
        })
        .collect())
}

/// The sequences of the ExPI, CHI3D or SBU folder `root` that can be placed and read
/// (loaded), and one line for each of the others saying why, naming its file. Their ids and
/// trial numbers come from their names, so the good ones split as they would with the bad
/// ones fixed.
fn usable_sequences(
    root: &Path,
    dataset: Dataset,
) -> Result<(Vec<SequenceRef>, Vec<Sequence>, Vec<String>)> {
    let (refs, bad) = enumerate_collecting(root, dataset)?;
    let mut bad: Vec<String> = bad.into_iter().map(|e| e.to_string()).collect();
    let annotations = if dataset == Dataset::Sbu {
        sbu_annotations(root, false)?
    } else {
        None
    };
    let (mut good, mut loaded) = (Vec::new(), Vec::new());
    for r in refs {
        match load(&r, annotations.as_ref()) {
            Ok(s) => {
                loaded.push(s);
                good.push(r);
            }
            // The readers' format errors name the file; what `Interaction` refuses (a
            // coordinate out of range, …) is named here, once.
            Err(e) => {
                let shown = e.to_string();
                let file = r.path.display().to_string();
                bad.push(if shown.contains(&file) {
                    shown
                } else {
                    e.in_file(&r.path).to_string()
                });
            }
        }
    }
    Ok((good, loaded, bad))
}

/// Summarises a dataset folder (every sequence is loaded, so errors surface) or one file.
///
/// A folder is summarised over its usable sequences: one that cannot be placed or read (and
/// in a takes folder, a take without a class or of another layout or rate than the folder's)
/// is listed in [`Description::bad_takes`] rather than stopping the summary, so that one
/// look shows every file to fix. A folder that cannot be read, or an SBU `annotations.csv`
/// that does not parse, still stops it: they concern every sequence.
pub fn describe(path: impl AsRef<Path>) -> Result<Description> {
    describe_as(path, None)
}

/// [`describe`] with the format of a file named rather than detected (for a file its name
/// misleads, e.g. an SBU take saved as `.tsv`). A format given for a folder is refused: a
/// dataset folder's files are read by the dataset's own reader.
pub fn describe_as(path: impl AsRef<Path>, format: Option<Format>) -> Result<Description> {
    let path = path.as_ref();
    if let (true, Some(format)) = (path.is_dir(), format) {
        return Err(Error::InvalidInput(format!(
            "{} is a folder: a format ({format}) names how one file is read, and a dataset \
             folder's files are read by its own reader",
            path.display()
        )));
    }
    let mut bad_takes = Vec::new();
    // A folder is enumerated once: its loads and its protocols' splits share the list.
    let mut refs = Vec::new();
    let mut predicted = None;
    let mut scale = None;
    let (dataset, format, interactions, protocols) = if path.is_dir() {
        let dataset = detect_dataset(path).ok_or_else(|| not_a_dataset_folder(path))?;
        let all;
        (refs, all, bad_takes) = if dataset == Dataset::Takes {
            usable_takes(path)?
        } else {
            usable_sequences(path, dataset)?
        };
        if dataset == Dataset::Takes {
            predicted = predicted_folder_note(&all);
        }
        scale =
            crate::datasets::takes_scale_note(all.iter().map(|s| (s.id.as_str(), &s.interaction)));
        (
            Some(dataset),
            None,
            all.into_iter().map(|s| s.interaction).collect::<Vec<_>>(),
            protocol_summaries(path, dataset, &refs)?,
        )
    } else {
        let format = match format {
            Some(format) => format,
            None => Format::detect(path)?,
        };
        (
            None,
            Some(format),
            vec![read(path, Some(format))?],
            Vec::new(),
        )
    };
    let Some(first) = interactions.first() else {
        return Err(Error::InvalidInput(format!(
            "{}: no usable take: {}",
            path.display(),
            bad_takes.join("; ")
        )));
    };
    let mut actions = BTreeMap::new();
    for i in &interactions {
        *actions.entry(i.action.clone()).or_insert(0) += 1;
    }
    let mut notes = Vec::new();
    if let Some(format) = format {
        notes.extend(crate::datasets::reading_notes(path, Some(format)));
        let it = first;
        scale = crate::datasets::scale_note(it.layout, &[it.leader.view(), it.follower.view()])
            .map(|note| format!("{}: {note}", path.display()));
    }
    notes.extend(scale);
    if dataset == Some(Dataset::Takes) {
        notes.extend(label_case_notes(&actions));
        notes.extend(single_take_notes(&actions));
        notes.extend(predicted);
    }
    notes.extend(default_protocol_notes(path, &refs));
    // What `train` notes of such a split (it trains; `eval` then refuses the folder).
    if let Some(default) = protocols.first() {
        if default.error.is_none() && default.test == 0 {
            notes.push(format!(
                "no test sequence under {}, the default protocol: `eval` will have nothing \
                 to score",
                default.protocol
            ));
        }
    }
    if dataset == Some(Dataset::Sbu) {
        let ids: Vec<&str> = refs.iter().map(|r| r.id.as_str()).collect();
        notes.extend(sbu_guessed_leaders_note(path, &ids)?);
    }
    let lengths: Vec<usize> = interactions.iter().map(Interaction::frames).collect();
    Ok(Description {
        path: path.to_path_buf(),
        dataset,
        format,
        layout: first.layout,
        joints: first.layout().joint_count(),
        persons: 2,
        sequences: interactions.len(),
        frames: lengths.iter().sum(),
        min_frames: lengths.iter().copied().min().unwrap_or(0),
        max_frames: lengths.iter().copied().max().unwrap_or(0),
        fps: first.fps,
        actions,
        protocols,
        notes,
        bad_takes,
    })
}
