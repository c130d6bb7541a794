//! Dataset folders: enumeration, class labels, train/test protocols and summaries.
//!
//! Protocols (decisions in `docs/formats.md`):
//! - [`Protocol::ExpiCrossSubject`]: ExPI's "common action split", exactly as published
//!   (train on acro2, test on acro1, listed trials of the 7 common actions).
//! - [`Protocol::ExpiCrossTrial`]: both couples, the 7 common actions, 7:3 per action.
//! - [`Protocol::Chi3dCrossTrial`]: all subject pairs, 7:3 per action.
//! - [`Protocol::SbuInterformer`]: InterFormer's published split (`annotations.csv`).
//! - [`Protocol::SbuFold`]: the dataset's 5-fold protocol by subject pair (fold `k` tests).
//! - [`Protocol::TakesCrossTrial`] and [`Protocol::TakesSplit`]: a folder of the user's own
//!   takes in the interchange format ([`Dataset::Takes`]), split by the 7:3 cross-trial rule
//!   or by the folder's `split.csv`.
//!
//! The 7:3 cross-trial rule: per action, sort the sequences by (trial number, group) — so
//! the couples / subject pairs interleave — and put the first `round(0.7 · n)` (half up)
//! into train, the rest into test. Later trials are tested; every action is in both parts
//! when it has at least two sequences.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::interaction::Interaction;
use crate::skeleton::LayoutId;

use super::{chi3d, expi, interchange, read, read_text, sbu, Format};

/// A dataset with a folder structure the project knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dataset {
    Expi,
    Chi3d,
    Sbu,
    /// A folder of the user's own takes: interchange files (`*.json`, any depth), each with
    /// its class in `action`; the first folder under the root is the take's group (a
    /// performer pair or a session). Layout, frame rate and classes come from the files.
    Takes,
}

/// The file in a takes folder that assigns its takes to train and test.
pub const TAKES_SPLIT_FILE: &str = "split.csv";

impl Dataset {
    pub fn as_str(self) -> &'static str {
        match self {
            Dataset::Expi => "expi",
            Dataset::Chi3d => "chi3d",
            Dataset::Sbu => "sbu",
            Dataset::Takes => "takes",
        }
    }

    /// The dataset's skeleton layout; `None` for a takes folder, whose files say.
    pub fn layout(self) -> Option<LayoutId> {
        match self {
            Dataset::Expi => Some(LayoutId::Expi),
            Dataset::Chi3d => Some(LayoutId::Chi3d),
            Dataset::Sbu => Some(LayoutId::Kinect15),
            Dataset::Takes => None,
        }
    }
}

impl std::fmt::Display for Dataset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The class labels of a dataset, in a stable order (the index is the class id).
/// ExPI: the 7 common actions, then the couples' own actions; CHI3D: the 8 actions as
/// spelled in its file names; SBU: `01-approaching` … `08-punching`, its 8 classes.
/// A takes folder has no fixed labels: [`labels_of`] gives them from its sequences.
pub fn labels(dataset: Dataset) -> Vec<String> {
    match dataset {
        Dataset::Expi => expi::ACTIONS.iter().map(|s| s.to_string()).collect(),
        Dataset::Chi3d => chi3d::ACTIONS.iter().map(|s| s.to_string()).collect(),
        Dataset::Sbu => sbu::CLASSES.iter().map(|(_, l)| l.to_string()).collect(),
        Dataset::Takes => Vec::new(),
    }
}

/// Checks a class label the user gives (`convert --action`, a `--swap-roles` entry) and
/// returns it trimmed: it must not be empty (a takes folder needs a class on every take) and
/// must not hold a comma, because lists of labels are written comma-separated
/// (`train --swap-roles 05,07`) and such a label could never be named in one.
pub fn check_label(label: &str) -> Result<&str> {
    let trimmed = label.trim();
    if trimmed.is_empty() {
        return Err(Error::InvalidInput(
            "a class label must not be empty".into(),
        ));
    }
    if trimmed.contains(',') {
        return Err(Error::InvalidInput(format!(
            "class label {trimmed:?} holds a comma, which separates labels in lists \
             (train --swap-roles a,b): use another character, such as '-'"
        )));
    }
    Ok(trimmed)
}

/// The class labels of a protocol's sequences: the dataset's fixed ones (for SBU those of
/// its classes the sequences hold, in code order: the copy without hugging gives the 7 the
/// shipped model has, a full download 8), or for a takes folder every action found, sorted.
pub fn labels_of<'a>(
    dataset: Dataset,
    sequences: impl IntoIterator<Item = &'a Sequence>,
) -> Vec<String> {
    let mut found: Vec<String> = sequences
        .into_iter()
        .map(|s| s.interaction.action.clone())
        .collect();
    match dataset {
        Dataset::Takes => {
            found.sort();
            found.dedup();
            found
        }
        Dataset::Sbu => labels(dataset)
            .into_iter()
            .filter(|label| found.contains(label))
            .collect(),
        fixed => labels(fixed),
    }
}

/// One sequence of a dataset folder, not yet loaded.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SequenceRef {
    /// Stable id inside the dataset: `acro1/a-frame3`, `s03/Grab 1`, `s01s02/05/001`.
    pub id: String,
    pub path: PathBuf,
    pub dataset: Dataset,
    /// Couple (`acro1`), subject (`s03`) or subject pair (`s01s02`).
    pub group: String,
    /// Class label (see [`labels`]).
    pub action: String,
    /// Trial / take number.
    pub trial: u32,
}

/// The group (couple, subject, subject pair, or a takes folder's first folder) of the
/// sequence `id`: its first path component, `.` for a take at a takes folder's root. A
/// loaded [`Sequence`] keeps only its id; this is how its [`SequenceRef::group`] is
/// recovered, for validation on whole groups (`train --val-by groups`).
pub fn group_of(id: &str) -> &str {
    match id.split_once('/') {
        Some((group, _)) => group,
        None => ".",
    }
}

/// A loaded sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    pub id: String,
    pub interaction: Interaction,
}

/// Train and test sequences of a protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct Split {
    pub train: Vec<Sequence>,
    pub test: Vec<Sequence>,
}

/// A train/test protocol. Serialised as e.g. `"expi_cross_subject"` or `{"sbu_fold": 3}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    ExpiCrossSubject,
    ExpiCrossTrial,
    Chi3dCrossTrial,
    SbuInterformer,
    /// Fold 1–5 of the SBU 5-fold protocol is the test part.
    SbuFold(u8),
    /// A takes folder, 7:3 per action by take order ([`cross_trial`]).
    TakesCrossTrial,
    /// A takes folder, split as its `split.csv` says ([`TAKES_SPLIT_FILE`]).
    TakesSplit,
}

impl Protocol {
    pub fn dataset(self) -> Dataset {
        match self {
            Protocol::ExpiCrossSubject | Protocol::ExpiCrossTrial => Dataset::Expi,
            Protocol::Chi3dCrossTrial => Dataset::Chi3d,
            Protocol::SbuInterformer | Protocol::SbuFold(_) => Dataset::Sbu,
            Protocol::TakesCrossTrial | Protocol::TakesSplit => Dataset::Takes,
        }
    }

    /// The protocol a dataset folder is evaluated with when none is named: InterFormer's
    /// split for SBU, the paper's cross-trial split for ExPI and CHI3D, and for a takes
    /// folder its `split.csv` if it has one, else the cross-trial rule.
    pub fn default_for(root: &Path) -> Result<Protocol> {
        match detect_dataset(root) {
            Some(Dataset::Sbu) => Ok(Protocol::SbuInterformer),
            Some(Dataset::Expi) => Ok(Protocol::ExpiCrossTrial),
            Some(Dataset::Chi3d) => Ok(Protocol::Chi3dCrossTrial),
            Some(Dataset::Takes) if root.join(TAKES_SPLIT_FILE).is_file() => {
                Ok(Protocol::TakesSplit)
            }
            Some(Dataset::Takes) => Ok(Protocol::TakesCrossTrial),
            None => Err(not_a_dataset_folder(root)),
        }
    }

    /// A human-readable name, for table headings and messages.
    pub fn title(self) -> String {
        match self {
            Protocol::ExpiCrossSubject => "ExPI, cross-subject (common action split)".into(),
            Protocol::ExpiCrossTrial => "ExPI, cross-trial (7:3)".into(),
            Protocol::Chi3dCrossTrial => "CHI3D, cross-trial (7:3)".into(),
            Protocol::SbuInterformer => "SBU, InterFormer split".into(),
            Protocol::SbuFold(k) => format!("SBU, 5-fold protocol, fold {k}"),
            Protocol::TakesCrossTrial => "takes folder, cross-trial (7:3)".into(),
            Protocol::TakesSplit => format!("takes folder, {TAKES_SPLIT_FILE}"),
        }
    }

    /// Every protocol, folds 1–5 included.
    pub fn all() -> Vec<Protocol> {
        let mut v = vec![
            Protocol::ExpiCrossSubject,
            Protocol::ExpiCrossTrial,
            Protocol::Chi3dCrossTrial,
            Protocol::SbuInterformer,
        ];
        v.extend((1..=5).map(Protocol::SbuFold));
        v.extend([Protocol::TakesCrossTrial, Protocol::TakesSplit]);
        v
    }

    /// Parses `expi-cs`, `expi-ct`, `chi3d-ct`, `sbu-interformer`, `sbu-fold1` … `sbu-fold5`,
    /// `takes-ct`, `takes-split` (also the snake-case serde names, `_` or `-`,
    /// case-insensitive).
    pub fn parse(name: &str) -> Result<Protocol> {
        let n = name.to_ascii_lowercase().replace('_', "-");
        let p = match n.as_str() {
            "expi-cs" | "expi-cross-subject" => Protocol::ExpiCrossSubject,
            "expi-ct" | "expi-cross-trial" => Protocol::ExpiCrossTrial,
            "chi3d-ct" | "chi3d-cross-trial" => Protocol::Chi3dCrossTrial,
            "sbu-interformer" | "sbu" => Protocol::SbuInterformer,
            "takes-ct" | "takes-cross-trial" => Protocol::TakesCrossTrial,
            "takes-split" => Protocol::TakesSplit,
            other => match other
                .strip_prefix("sbu-fold")
                .map(|k| k.trim_start_matches('-'))
            {
                Some(k) => match k.parse::<u8>() {
                    Ok(k @ 1..=5) => Protocol::SbuFold(k),
                    _ => {
                        return Err(Error::InvalidInput(format!(
                            "SBU fold must be 1 to 5, got '{k}'"
                        )))
                    }
                },
                None => {
                    return Err(Error::InvalidInput(format!(
                        "unknown protocol '{name}' (expected expi-cs, expi-ct, chi3d-ct, \
                         sbu-interformer, sbu-fold1 … sbu-fold5, takes-ct or takes-split)"
                    )))
                }
            },
        };
        Ok(p)
    }
}

impl std::fmt::Display for Protocol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Protocol::ExpiCrossSubject => f.write_str("expi-cs"),
            Protocol::ExpiCrossTrial => f.write_str("expi-ct"),
            Protocol::Chi3dCrossTrial => f.write_str("chi3d-ct"),
            Protocol::SbuInterformer => f.write_str("sbu-interformer"),
            Protocol::SbuFold(k) => write!(f, "sbu-fold{k}"),
            Protocol::TakesCrossTrial => f.write_str("takes-ct"),
            Protocol::TakesSplit => f.write_str("takes-split"),
        }
    }
}

fn dir_entries(dir: &Path) -> Result<Vec<(String, PathBuf)>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        out.push((
            entry.file_name().to_string_lossy().into_owned(),
            entry.path(),
        ));
    }
    out.sort();
    Ok(out)
}

fn is_couple(name: &str) -> bool {
    name.strip_prefix("acro")
        .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

fn is_subject(name: &str) -> bool {
    name.len() >= 2 && name.starts_with('s') && name[1..].bytes().all(|b| b.is_ascii_digit())
}

/// The CHI3D folder holding the subject folders: `<root>/train` if present, else `<root>`.
fn chi3d_subjects_dir(root: &Path) -> PathBuf {
    let train = root.join("train");
    if train.is_dir() {
        train
    } else {
        root.to_path_buf()
    }
}

/// "an ExPI", "a takes": the dataset with its article, for messages.
fn dataset_article(dataset: Dataset) -> String {
    match dataset {
        Dataset::Expi => "an ExPI".into(),
        Dataset::Chi3d => "a CHI3D".into(),
        Dataset::Sbu => "an SBU".into(),
        Dataset::Takes => "a takes".into(),
    }
}

/// Recognises a dataset folder by its structure: `acroN/<take>/mocap_cleaned.tsv` (ExPI),
/// `[train/]sXX/joints3d_25/` (CHI3D), `sXXsYY/<class>/<take>/skeleton_pos.txt` (SBU), or
/// else any `*.json` file at any depth (a takes folder, whose names may borrow a dataset's).
pub fn detect_dataset(root: &Path) -> Option<Dataset> {
    let entries = dir_entries(root).ok()?;
    if entries.iter().any(|(n, p)| {
        is_couple(n)
            && dir_entries(p).is_ok_and(|takes| {
                takes
                    .iter()
                    .any(|(_, take_dir)| take_dir.join(expi::FILE_NAME).is_file())
            })
    }) {
        return Some(Dataset::Expi);
    }
    if entries
        .iter()
        .any(|(n, p)| sbu::is_pair_name(n) && holds_sbu_takes(p))
    {
        return Some(Dataset::Sbu);
    }
    if let Ok(subjects) = dir_entries(&chi3d_subjects_dir(root)) {
        if subjects
            .iter()
            .any(|(n, p)| is_subject(n) && p.join("joints3d_25").is_dir())
        {
            return Some(Dataset::Chi3d);
        }
    }
    match take_files(root) {
        Ok(files) if !files.is_empty() => Some(Dataset::Takes),
        _ => None,
    }
}

fn not_a_dataset_folder(root: &Path) -> Error {
    if !root.is_dir() {
        let what = if root.exists() {
            "is not a folder"
        } else {
            "does not exist"
        };
        return Error::InvalidInput(format!("{} {what}", root.display()));
    }
    Error::InvalidInput(format!(
        "{} is not a dataset folder (expected acroN/ for ExPI, [train/]sXX/joints3d_25/ for \
         CHI3D, sXXsYY/ for SBU, or interchange .json takes)",
        root.display()
    ))
}

/// Whether `pair_dir` holds `<class>/<take>/skeleton_pos.txt` (SBU's own files, not a
/// takes folder that borrowed its names).
fn holds_sbu_takes(pair_dir: &Path) -> bool {
    let Ok(classes) = dir_entries(pair_dir) else {
        return false;
    };
    classes.iter().any(|(_, class_dir)| {
        dir_entries(class_dir).is_ok_and(|takes| {
            takes
                .iter()
                .any(|(_, take_dir)| take_dir.join(sbu::FILE_NAME).is_file())
        })
    })
}

/// The `*.json` files under `root` at any depth, sorted; hidden entries and training
/// outputs skipped.
///
/// `train --output <folder>/model.safetensors` is a natural thing to do in a takes folder:
/// its resume state `model.state/` holds a `state.json` that is no take, so `*.state`
/// folders are skipped (as are the log and checkpoint files, which are not `*.json` anyway).
fn take_files(root: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut pending = vec![root.to_path_buf()];
    while let Some(dir) = pending.pop() {
        for (name, path) in dir_entries(&dir)? {
            if name.starts_with('.') {
                continue;
            }
            if path.is_dir() {
                if !name.ends_with(".state") {
                    pending.push(path);
                }
            } else if name.ends_with(".json") {
                out.push(path);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Whether a file written at `path` would be read as a take of the takes folder `root`
/// next time (a `.json` file under it, outside the folders `take_files` skips). `path`
/// need not exist; its folder is resolved where it exists, so `./x.json` from inside the
/// folder counts.
pub fn is_read_as_take(root: &Path, path: &Path) -> bool {
    if path.extension().is_none_or(|e| e != "json") {
        return false;
    }
    let Ok(root) = root.canonicalize() else {
        return false;
    };
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let Ok(parent) = parent.canonicalize() else {
        return false;
    };
    let Ok(inside) = parent.strip_prefix(&root) else {
        return false;
    };
    !inside.components().any(|c| {
        let name = c.as_os_str().to_string_lossy();
        name.starts_with('.') || name.ends_with(".state")
    }) && !path
        .file_name()
        .is_some_and(|n| n.to_string_lossy().starts_with('.'))
}

/// The id of the take file `path` of the takes folder `root`: its path under `root`, with
/// `/` between folders, without `.json`.
fn take_id(root: &Path, path: &Path) -> String {
    let relative = path.strip_prefix(root).unwrap_or(path);
    let parts: Vec<String> = relative
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let id = parts.join("/");
    id.strip_suffix(".json").unwrap_or(&id).to_string()
}

/// The takes of a takes folder: id = the path under `root` without `.json`, group = its
/// first folder (`.` at the top), class from the file (surrounding whitespace trimmed, as
/// `convert --action` trims it), trial = its rank among the takes of its group and class (by
/// id, from 1). Every file is read, so a bad one fails here.
fn enumerate_takes(root: &Path) -> Result<Vec<SequenceRef>> {
    let (refs, bad) = enumerate_takes_collecting(root)?;
    match bad.into_iter().next() {
        Some(first_error) => Err(first_error),
        None => Ok(refs),
    }
}

/// [`enumerate_takes`] that goes on past bad takes: the usable takes (numbered among
/// themselves), and for each bad file why it cannot be used (the error names the file), for `topoformer info` to list
/// them all. Only a folder that cannot be read is an error.
fn enumerate_takes_collecting(root: &Path) -> Result<(Vec<SequenceRef>, Vec<Error>)> {
    let mut out = Vec::new();
    let mut bad = Vec::new();
    for path in take_files(root)? {
        let id = take_id(root, &path);
        let group = group_of(&id).to_string();
        let take = match interchange::read(&path) {
            Ok(take) => take,
            // Every *.json of the folder is read as a take: one that is no take at all (a
            // report saved here) is to be moved out, not fixed.
            Err(e) if interchange::is_not_a_take(&e) => {
                let why = match chi3d_folder_of(&path) {
                    // The folder named is above a CHI3D dataset or inside it.
                    Some(chi3d) => format!(
                        "{}: it is a CHI3D joints3d_25 file; read the CHI3D dataset from its \
                         folder {} (topoformer info {0})",
                        interchange::NOT_A_TAKE,
                        chi3d.display()
                    ),
                    None => format!(
                        "{}: move it out of the takes folder {} (every .json file in it is \
                         read as a take)",
                        interchange::NOT_A_TAKE,
                        root.display()
                    ),
                };
                bad.push(Error::format(&path, "top level", why));
                continue;
            }
            Err(e) => {
                bad.push(e);
                continue;
            }
        };
        let action = take.action.trim();
        if action.is_empty() {
            let why = Error::InvalidInput(format!(
                "{}: the take has no class: set its \"action\" (topoformer convert --action LABEL)",
                path.display()
            ));
            bad.push(why);
            continue;
        }
        out.push(SequenceRef {
            id,
            path,
            dataset: Dataset::Takes,
            group,
            action: action.to_string(),
            trial: 0,
        });
    }
    out.sort_by(|a, b| a.id.cmp(&b.id));
    number_trials(&mut out);
    Ok((out, bad))
}

/// The CHI3D dataset folder (the one holding the `sXX` subject folders) of a file at
/// `<folder>/sXX/joints3d_25/<Action N>.json`, or `None` for a file elsewhere.
fn chi3d_folder_of(path: &Path) -> Option<PathBuf> {
    let joints = path.parent()?;
    let subject = joints.parent()?;
    let is_chi3d =
        joints.file_name()? == "joints3d_25" && is_subject(&subject.file_name()?.to_string_lossy());
    let folder = subject.parent()?;
    is_chi3d.then(|| match folder.as_os_str().is_empty() {
        true => PathBuf::from("."),
        false => folder.to_path_buf(),
    })
}

/// Numbers each take of `refs` (sorted by id) by its rank among the takes of its group
/// and class, from 1: the trial number of the cross-trial rule.
fn number_trials(refs: &mut [SequenceRef]) {
    let mut seen: BTreeMap<(String, String), u32> = BTreeMap::new();
    for r in refs {
        let n = seen.entry((r.group.clone(), r.action.clone())).or_insert(0);
        *n += 1;
        r.trial = *n;
    }
}

/// Every file that loading `protocol` from `root` reads: the enumerated takes, plus the
/// SBU `annotations.csv` and a takes folder's `split.csv` where they are. Listed without
/// reading any of them, so that a command can refuse an output that would overwrite its
/// data before it starts (`eval --json data/take.json`).
pub fn files_read(root: &Path, protocol: Protocol) -> Result<Vec<PathBuf>> {
    let dataset = protocol.dataset();
    let mut files: Vec<PathBuf> = enumerate(root, dataset)?
        .into_iter()
        .map(|r| r.path)
        .collect();
    let extra = match dataset {
        Dataset::Sbu => Some(root.join(sbu::ANNOTATIONS)),
        Dataset::Takes => Some(root.join(TAKES_SPLIT_FILE)),
        Dataset::Expi | Dataset::Chi3d => None,
    };
    files.extend(extra.filter(|p| p.is_file()));
    Ok(files)
}

/// Lists the sequences of a dataset folder, sorted by id.
pub fn enumerate(root: &Path, dataset: Dataset) -> Result<Vec<SequenceRef>> {
    let mut out = Vec::new();
    match dataset {
        Dataset::Expi => {
            for (couple, dir) in dir_entries(root)? {
                if !(is_couple(&couple) && dir.is_dir()) {
                    continue;
                }
                for (name, seq_dir) in dir_entries(&dir)? {
                    if !seq_dir.is_dir() {
                        continue;
                    }
                    let path = seq_dir.join(expi::FILE_NAME);
                    let Some((action, trial)) = expi::parse_folder_name(&name) else {
                        // A folder without capture data is not a take (notes, renders);
                        // one with data but another name would silently drop a take.
                        if path.is_file() {
                            return Err(Error::InvalidInput(format!(
                                "ExPI sequence folder {} is not named '<action><n>' \
                                 (for example a-frame3), so its action and trial are unknown",
                                seq_dir.display()
                            )));
                        }
                        continue;
                    };
                    if !path.is_file() {
                        return Err(Error::InvalidInput(format!(
                            "ExPI sequence folder {} has no {}",
                            seq_dir.display(),
                            expi::FILE_NAME
                        )));
                    }
                    out.push(SequenceRef {
                        id: format!("{couple}/{name}"),
                        path,
                        dataset,
                        group: couple.clone(),
                        action,
                        trial,
                    });
                }
            }
        }
        Dataset::Chi3d => {
            for (subject, dir) in dir_entries(&chi3d_subjects_dir(root))? {
                let joints = dir.join("joints3d_25");
                if !(is_subject(&subject) && joints.is_dir()) {
                    continue;
                }
                for (name, path) in dir_entries(&joints)? {
                    let Some(stem) = name.strip_suffix(".json") else {
                        continue;
                    };
                    let (action, trial) = chi3d::parse_file_stem(stem).ok_or_else(|| {
                        Error::InvalidInput(format!(
                            "CHI3D file {} is not named '<Action> <N>.json'",
                            path.display()
                        ))
                    })?;
                    out.push(SequenceRef {
                        id: format!("{subject}/{stem}"),
                        path,
                        dataset,
                        group: subject.clone(),
                        action,
                        trial,
                    });
                }
            }
        }
        Dataset::Sbu => {
            for (pair, dir) in dir_entries(root)? {
                if !(sbu::is_pair_name(&pair) && dir.is_dir()) {
                    continue;
                }
                for (class, class_dir) in dir_entries(&dir)? {
                    if !class_dir.is_dir() {
                        continue;
                    }
                    let label = sbu::class_label(&class).ok_or_else(|| {
                        Error::InvalidInput(format!(
                            "SBU class folder {} is not one of 01–08",
                            class_dir.display()
                        ))
                    })?;
                    for (take, take_dir) in dir_entries(&class_dir)? {
                        if !take_dir.is_dir() {
                            continue;
                        }
                        let path = take_dir.join(sbu::FILE_NAME);
                        if !path.is_file() {
                            return Err(Error::InvalidInput(format!(
                                "SBU take folder {} has no {}",
                                take_dir.display(),
                                sbu::FILE_NAME
                            )));
                        }
                        let trial = take.parse().map_err(|_| {
                            Error::InvalidInput(format!(
                                "SBU take folder {} is not a number",
                                take_dir.display()
                            ))
                        })?;
                        out.push(SequenceRef {
                            id: format!("{pair}/{class}/{take}"),
                            path,
                            dataset,
                            group: pair.clone(),
                            action: label.to_string(),
                            trial,
                        });
                    }
                }
            }
        }
        Dataset::Takes => out = enumerate_takes(root)?,
    }
    if out.is_empty() {
        // Mostly a protocol of another dataset (`--protocol sbu-fold1` on a takes folder):
        // say what the folder is and which protocols fit it.
        let what = match detect_dataset(root) {
            Some(found) if found != dataset => {
                let fits: Vec<String> = Protocol::all()
                    .into_iter()
                    .filter(|p| p.dataset() == found)
                    .filter(|p| *p != Protocol::TakesSplit || root.join(TAKES_SPLIT_FILE).is_file())
                    .map(|p| p.to_string())
                    .collect();
                format!(
                    ": it is {} folder, whose protocols are {}",
                    dataset_article(found),
                    fits.join(", ")
                )
            }
            _ => String::new(),
        };
        return Err(Error::InvalidInput(format!(
            "{} holds no {dataset} sequences{what}",
            root.display()
        )));
    }
    out.sort_by(|a, b| a.id.cmp(&b.id));
    Ok(out)
}

/// Loads one enumerated sequence (SBU actors from `annotations`, where given).
fn load(
    r: &SequenceRef,
    annotations: Option<&BTreeMap<String, sbu::Annotation>>,
) -> Result<Sequence> {
    let source = format!("{}/{}", r.dataset, r.id);
    let interaction = match r.dataset {
        Dataset::Expi => {
            let text = read_text(&r.path)?;
            expi::parse(&r.path, &text, &r.action, &source)?
        }
        Dataset::Chi3d => {
            let text = read_text(&r.path)?;
            chi3d::parse(&r.path, &text, &r.action, &source)?.0
        }
        Dataset::Sbu => {
            let actor = annotations.and_then(|a| a.get(&r.id)).and_then(|a| a.actor);
            sbu::read_with_actor(&r.path, actor, &r.action, &source)?.0
        }
        Dataset::Takes => {
            // Trimmed as in `enumerate_takes`: "handover " is the class "handover".
            let mut take = interchange::read(&r.path)?;
            take.action = take.action.trim().to_string();
            take
        }
    };
    Ok(Sequence {
        id: r.id.clone(),
        interaction,
    })
}

fn sbu_annotations(
    root: &Path,
    required: bool,
) -> Result<Option<BTreeMap<String, sbu::Annotation>>> {
    let path = root.join(sbu::ANNOTATIONS);
    if path.is_file() {
        sbu::read_annotations(&path).map(Some)
    } else if required {
        Err(Error::InvalidInput(format!(
            "{} is missing; the SBU InterFormer split needs it",
            path.display()
        )))
    } else {
        Ok(None)
    }
}

/// Loads every sequence of a dataset folder (sorted by id).
pub fn load_all(root: &Path, dataset: Dataset) -> Result<Vec<Sequence>> {
    load_enumerated(root, dataset, &enumerate(root, dataset)?)
}

/// Loads the sequences `refs` of the folder `root`.
fn load_enumerated(root: &Path, dataset: Dataset, refs: &[SequenceRef]) -> Result<Vec<Sequence>> {
    let ann = if dataset == Dataset::Sbu {
        sbu_annotations(root, false)?
    } else {
        None
    };
    let mut all = refs
        .iter()
        .map(|r| load(r, ann.as_ref()))
        .collect::<Result<Vec<_>>>()?;
    check_takes_agree(root, dataset, all.iter_mut())?;
    Ok(all)
}

/// Frame rates of the takes of one folder that differ by at most this share of the larger
/// (0.05 %) count as one rate: a rate written with a rounded frame time (30.0003 fps for a
/// BVH frame time of 0.033333 s read unsnapped, 15.0001 fps for 0.066666 s) is the 30 or 15
/// fps of the other takes, while a real difference (25 against 30 fps, or even NTSC 29.97
/// against 30, 1/1001 ≈ 0.0999 %) changes how many frames a window or a horizon holds and
/// is refused. The add-on, which only compares rates to warn, allows 1 %.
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
fn check_takes_agree<'a>(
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

/// Takes per class label.
pub fn action_counts<'a>(
    sequences: impl IntoIterator<Item = &'a Sequence>,
) -> BTreeMap<String, usize> {
    let mut counts = BTreeMap::new();
    for s in sequences {
        *counts.entry(s.interaction.action.clone()).or_insert(0) += 1;
    }
    counts
}

fn takes(n: usize) -> String {
    if n == 1 {
        "1 take".into()
    } else {
        format!("{n} takes")
    }
}

/// Class labels that differ only in case (`Greet` and `greet`): most likely one class typed
/// two ways, which would train as two. One note per set of such labels, naming each with
/// its number of takes.
pub fn label_case_notes(counts: &BTreeMap<String, usize>) -> Vec<String> {
    let mut by_folded: BTreeMap<String, Vec<(&String, usize)>> = BTreeMap::new();
    for (label, n) in counts {
        by_folded
            .entry(label.to_lowercase())
            .or_default()
            .push((label, *n));
    }
    by_folded
        .into_values()
        .filter(|labels| labels.len() > 1)
        .map(|labels| {
            let listed: Vec<String> = labels
                .iter()
                .map(|(l, n)| format!("'{l}' ({})", takes(*n)))
                .collect();
            format!(
                "class labels {} differ only in case: they are {} classes; if they are one, \
                 set the same \"action\" in their takes (topoformer convert FILE --action \
                 LABEL -o FILE)",
                listed.join(" and "),
                labels.len()
            )
        })
        .collect()
}

/// Classes of a takes folder with a single take: the cross-trial rule trains on it and
/// tests nothing of the class (it needs 2 takes to put one in each part).
pub fn single_take_notes(counts: &BTreeMap<String, usize>) -> Vec<String> {
    counts
        .iter()
        .filter(|(_, n)| **n == 1)
        .map(|(label, _)| {
            format!(
                "class '{label}' has 1 take: {} trains on it and tests nothing of '{label}' \
                 (a class needs 2 takes to be tested)",
                Protocol::TakesCrossTrial
            )
        })
        .collect()
}

/// Classes tested under `protocol` with no training take: a model trained on the folder
/// learns nothing of them. `train` and `test` count takes per class.
pub fn untrained_class_notes(
    protocol: Protocol,
    train: &BTreeMap<String, usize>,
    test: &BTreeMap<String, usize>,
) -> Vec<String> {
    test.iter()
        .filter(|(label, _)| !train.contains_key(*label))
        .map(|(label, n)| {
            format!(
                "class '{label}' has no training take under {protocol} ({n} test take{}): the \
                 model learns nothing of it, and `eval` scores the class-pose baselines without \
                 its test takes",
                if *n == 1 { "" } else { "s" }
            )
        })
        .collect()
}

/// The ids shown of a longer list in a note or message: the first few, then how many more
/// (`a, b, c and 4 more`).
pub fn some_ids(ids: &[&str]) -> String {
    const SHOWN: usize = 3;
    let shown = ids[..ids.len().min(SHOWN)].join(", ");
    if ids.len() > SHOWN {
        format!("{shown} and {} more", ids.len() - SHOWN)
    } else {
        shown
    }
}

/// The note on the takes of `all` (a takes folder's ids) that `split.csv` does not list,
/// `split` being the ids it does. Leaving takes out is allowed (a take kept aside on
/// purpose), so this is a note, not an error; but a take added to the folder and forgotten
/// in the file would otherwise vanish from training and testing unseen.
fn unlisted_note(root: &Path, all: &[&str], split: &BTreeSet<&str>) -> Option<String> {
    let unlisted: Vec<&str> = all
        .iter()
        .copied()
        .filter(|id| !split.contains(id))
        .collect();
    (!unlisted.is_empty()).then(|| {
        format!(
            "{} does not list {} of the {} takes ({}): {} trains and tests on none of them; \
             add a 'take-id,train|test' line for each to use",
            root.join(TAKES_SPLIT_FILE).display(),
            unlisted.len(),
            all.len(),
            some_ids(&unlisted),
            Protocol::TakesSplit
        )
    })
}

/// What `train` and `eval` should know about how `protocol` split the folder at `root`
/// into `train` and `test` (loaded by [`load_split`]): for a takes folder, the takes whose
/// follower TopoFormer predicted ([`predicted_takes_note`]); for `takes-split`, the takes
/// its `split.csv` does not list. Only the folder is listed (no take is read again).
pub fn split_notes(
    root: &Path,
    protocol: Protocol,
    train: &[Sequence],
    test: &[Sequence],
) -> Result<Vec<String>> {
    let mut notes = Vec::new();
    if protocol.dataset() == Dataset::Takes {
        notes.extend(predicted_takes_note(train, test));
    }
    if protocol.dataset() == Dataset::Sbu {
        let ids: Vec<&str> = train.iter().chain(test).map(|s| s.id.as_str()).collect();
        notes.extend(sbu_guessed_leaders_note(root, &ids)?);
    }
    if protocol == Protocol::TakesSplit {
        let ids: Vec<String> = take_files(root)?
            .iter()
            .map(|path| take_id(root, path))
            .collect();
        let all: Vec<&str> = ids.iter().map(String::as_str).collect();
        let split: BTreeSet<&str> = train.iter().chain(test).map(|s| s.id.as_str()).collect();
        notes.extend(unlisted_note(root, &all, &split));
    }
    Ok(notes)
}

/// The note on the SBU takes `ids` of the folder `root` whose leader is not the annotated
/// actor but the travel rule's guess ([`sbu::LeaderRule::FartherTravel`]): every take when
/// the folder has no `annotations.csv` (the dataset as its authors distribute it), else the
/// takes it gives no actor. The guess casts the other person in about one take of five, so
/// training or testing on it is said, not silent.
fn sbu_guessed_leaders_note(root: &Path, ids: &[&str]) -> Result<Option<String>> {
    const RULE: &str = "the person who travels farther leads, the other person than the \
                        annotated actor in about one SBU take of five";
    if ids.is_empty() {
        return Ok(None);
    }
    let path = root.join(sbu::ANNOTATIONS);
    if !path.is_file() {
        return Ok(Some(format!(
            "no {} at {}: in all {} takes {RULE}; put the dataset's {} there to cast the \
             annotated actors",
            sbu::ANNOTATIONS,
            root.display(),
            ids.len(),
            sbu::ANNOTATIONS
        )));
    }
    let annotations = sbu::read_annotations(&path)?;
    let guessed: Vec<&str> = ids
        .iter()
        .copied()
        .filter(|id| annotations.get(*id).and_then(|a| a.actor).is_none())
        .collect();
    Ok((!guessed.is_empty()).then(|| {
        format!(
            "{} gives no actor for {} of {} takes ({}): in them {RULE}",
            path.display(),
            guessed.len(),
            ids.len(),
            some_ids(&guessed)
        )
    }))
}

/// The note on the takes whose follower a TopoFormer model predicted (their `source` says
/// so, [`crate::interaction::is_predicted_source`]): a `predict` output written into a
/// takes folder is read as a capture, and would teach a network a model's reactions, or
/// score one against them. A note, not an error: training on predictions can be meant.
pub fn predicted_takes_note(train: &[Sequence], test: &[Sequence]) -> Option<String> {
    fn predicted(part: &[Sequence]) -> Vec<&str> {
        part.iter()
            .filter(|s| crate::interaction::is_predicted_source(&s.interaction.source))
            .map(|s| s.id.as_str())
            .collect()
    }
    let (in_train, in_test) = (predicted(train), predicted(test));
    if in_train.is_empty() && in_test.is_empty() {
        return None;
    }
    let mut parts = Vec::new();
    for (ids, part) in [(&in_train, "training"), (&in_test, "test")] {
        if !ids.is_empty() {
            parts.push(format!("{} {part} ({})", ids.len(), some_ids(ids)));
        }
    }
    Some(format!(
        "takes with a follower predicted by TopoFormer, not captured (their source says so): \
         {}; a network trained on them learns a model's reactions, and a test on them scores \
         against one: move them out of the folder unless that is meant",
        parts.join(" and ")
    ))
}

/// ExPI's common action split: (couple, action, trials) for train, then for test.
pub const EXPI_CROSS_SUBJECT_TRAIN: [(&str, &str, &[u32]); 7] = [
    ("acro2", "a-frame", &[1, 2, 3, 4, 5]),
    ("acro2", "around-the-back", &[3, 4, 5, 6, 7]),
    ("acro2", "coochie", &[1, 2, 3, 4, 5]),
    ("acro2", "frog-classic", &[3, 4, 5, 6, 7]),
    ("acro2", "noser", &[1, 2, 3, 4, 5]),
    ("acro2", "toss-out", &[1, 2, 3, 4, 5]),
    ("acro2", "cartwheel", &[2, 3, 4, 5, 6]),
];
/// See [`EXPI_CROSS_SUBJECT_TRAIN`].
pub const EXPI_CROSS_SUBJECT_TEST: [(&str, &str, &[u32]); 7] = [
    ("acro1", "a-frame", &[1, 2, 3, 4, 5]),
    ("acro1", "around-the-back", &[1, 2, 3, 4, 5]),
    ("acro1", "coochie", &[1, 2, 3, 4, 5]),
    ("acro1", "frog-classic", &[1, 2, 4, 5, 6]),
    ("acro1", "noser", &[1, 2, 3, 4, 6]),
    ("acro1", "toss-out", &[1, 2, 3, 4, 5]),
    ("acro1", "cartwheel", &[3, 4, 5, 6, 7]),
];

/// The 7:3 cross-trial assignment: per action, sorted by (trial, group), the first
/// `round(0.7 n)` train. Returns (train, test) ids in id order.
pub fn cross_trial(refs: &[SequenceRef]) -> (Vec<&SequenceRef>, Vec<&SequenceRef>) {
    let mut by_action: BTreeMap<&str, Vec<&SequenceRef>> = BTreeMap::new();
    for r in refs {
        by_action.entry(r.action.as_str()).or_default().push(r);
    }
    let (mut train, mut test) = (Vec::new(), Vec::new());
    for (_, mut v) in by_action {
        v.sort_by(|a, b| (a.trial, &a.group, &a.id).cmp(&(b.trial, &b.group, &b.id)));
        let n_train = (7 * v.len() + 5) / 10;
        for (k, r) in v.into_iter().enumerate() {
            if k < n_train {
                train.push(r);
            } else {
                test.push(r);
            }
        }
    }
    train.sort_by(|a, b| a.id.cmp(&b.id));
    test.sort_by(|a, b| a.id.cmp(&b.id));
    (train, test)
}

/// The sequence refs of a protocol's train and test parts (nothing loaded yet).
pub fn split_refs(root: &Path, protocol: Protocol) -> Result<(Vec<SequenceRef>, Vec<SequenceRef>)> {
    split_enumerated(root, protocol, &enumerate(root, protocol.dataset())?)
}

/// [`split_refs`] of the folder's sequences `refs`, already enumerated.
fn split_enumerated(
    root: &Path,
    protocol: Protocol,
    refs: &[SequenceRef],
) -> Result<(Vec<SequenceRef>, Vec<SequenceRef>)> {
    let cloned = |v: Vec<&SequenceRef>| v.into_iter().cloned().collect::<Vec<_>>();
    match protocol {
        Protocol::ExpiCrossSubject => {
            let pick = |list: &[(&str, &str, &[u32])]| -> Result<Vec<SequenceRef>> {
                let mut out = Vec::new();
                let mut missing = Vec::new();
                for (couple, action, trials) in list {
                    for t in trials.iter() {
                        let id = format!("{couple}/{action}{t}");
                        match refs.iter().find(|r| r.id == id) {
                            Some(r) => out.push(r.clone()),
                            None => missing.push(id),
                        }
                    }
                }
                if missing.is_empty() {
                    Ok(out)
                } else {
                    Err(Error::InvalidInput(format!(
                        "{}: the ExPI cross-subject split needs {} missing sequence(s): {}",
                        root.display(),
                        missing.len(),
                        missing.join(", ")
                    )))
                }
            };
            Ok((
                pick(&EXPI_CROSS_SUBJECT_TRAIN)?,
                pick(&EXPI_CROSS_SUBJECT_TEST)?,
            ))
        }
        Protocol::ExpiCrossTrial => {
            let common: Vec<SequenceRef> = refs
                .iter()
                .filter(|r| expi::COMMON_ACTIONS.contains(&r.action.as_str()))
                .filter(|r| r.group == "acro1" || r.group == "acro2")
                .cloned()
                .collect();
            for couple in ["acro1", "acro2"] {
                for action in expi::COMMON_ACTIONS {
                    if !common
                        .iter()
                        .any(|r| r.group == couple && r.action == action)
                    {
                        return Err(Error::InvalidInput(format!(
                            "{}: the ExPI cross-trial split needs {couple}'s {action} \
                             sequences, found none",
                            root.display()
                        )));
                    }
                }
            }
            let (train, test) = cross_trial(&common);
            Ok((cloned(train), cloned(test)))
        }
        Protocol::Chi3dCrossTrial => {
            let (train, test) = cross_trial(refs);
            Ok((cloned(train), cloned(test)))
        }
        Protocol::SbuInterformer => {
            let ann = sbu_annotations(root, true)?.unwrap_or_default();
            let (mut train, mut test) = (Vec::new(), Vec::new());
            for r in refs {
                match ann.get(&r.id).and_then(|a| a.split) {
                    Some(sbu::InterformerSplit::Train) => train.push(r.clone()),
                    Some(sbu::InterformerSplit::Test) => test.push(r.clone()),
                    None => {}
                }
            }
            for (id, a) in &ann {
                if a.split.is_some() && !refs.iter().any(|r| &r.id == id) {
                    return Err(Error::InvalidInput(format!(
                        "{}: {} lists {id} in the InterFormer split, but the folder has no \
                         such sequence",
                        root.display(),
                        sbu::ANNOTATIONS
                    )));
                }
            }
            Ok((train, test))
        }
        Protocol::SbuFold(k) => {
            if !(1..=5).contains(&k) {
                return Err(Error::InvalidInput(format!(
                    "SBU fold must be 1 to 5, got {k}"
                )));
            }
            let fold = sbu::FOLDS[usize::from(k - 1)];
            let (mut train, mut test) = (Vec::new(), Vec::new());
            for r in refs {
                if !sbu::FOLDS.iter().any(|f| f.contains(&r.group.as_str())) {
                    return Err(Error::InvalidInput(format!(
                        "{}: subject pair {} is in none of the 5 SBU folds",
                        root.display(),
                        r.group
                    )));
                }
                if fold.contains(&r.group.as_str()) {
                    test.push(r.clone());
                } else {
                    train.push(r.clone());
                }
            }
            Ok((train, test))
        }
        Protocol::TakesCrossTrial => {
            let (train, test) = cross_trial(refs);
            Ok((cloned(train), cloned(test)))
        }
        Protocol::TakesSplit => takes_split(root, refs),
    }
}

/// The train and test takes of a takes folder as its `split.csv` assigns them: a header
/// `take,split`, then one line per take: its id (the path under the folder, without
/// `.json`) and `train` or `test`. Takes it does not list are left out; listing a take the
/// folder does not have, twice, or with another split is an error naming the line.
fn takes_split(root: &Path, refs: &[SequenceRef]) -> Result<(Vec<SequenceRef>, Vec<SequenceRef>)> {
    let path = root.join(TAKES_SPLIT_FILE);
    if !path.is_file() {
        return Err(Error::InvalidInput(format!(
            "{} is missing; the takes-split protocol needs it (a header 'take,split', then \
             one 'take-id,train|test' line per take; or use --protocol takes-ct)",
            path.display()
        )));
    }
    let text = read_text(&path)?;
    let bad =
        |line: usize, why: String| Error::InvalidInput(format!("{}:{line}: {why}", path.display()));
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    match lines.next() {
        Some((_, "take,split")) => {}
        Some((n, header)) => {
            return Err(bad(
                n,
                format!("expected the header 'take,split', got '{header}'"),
            ))
        }
        None => return Err(bad(1, "empty file".into())),
    }
    let (mut train, mut test) = (Vec::new(), Vec::new());
    let mut listed = BTreeMap::new();
    for (n, line) in lines {
        if line.is_empty() {
            continue;
        }
        let Some((take, split)) = line.split_once(',') else {
            return Err(bad(n, format!("expected 'take,split', got '{line}'")));
        };
        let take = take.trim().trim_end_matches(".json");
        let Some(r) = refs.iter().find(|r| r.id == take) else {
            return Err(bad(n, format!("no take '{take}' in {}", root.display())));
        };
        if let Some(first) = listed.insert(take.to_string(), n) {
            return Err(bad(
                n,
                format!("take '{take}' is listed again (first on line {first})"),
            ));
        }
        match split.trim() {
            "train" => train.push(r.clone()),
            "test" => test.push(r.clone()),
            other => {
                return Err(bad(
                    n,
                    format!("split must be 'train' or 'test', got '{other}'"),
                ))
            }
        }
    }
    // In id order, as every protocol's parts are: the file's line order changes nothing
    // (not even which takes `train` holds out for validation).
    train.sort_by(|a, b| a.id.cmp(&b.id));
    test.sort_by(|a, b| a.id.cmp(&b.id));
    if train.is_empty() || test.is_empty() {
        return Err(Error::InvalidInput(format!(
            "{}: the split needs takes in both parts ({} train, {} test)",
            path.display(),
            train.len(),
            test.len()
        )));
    }
    Ok((train, test))
}

/// Loads a protocol's train and test sequences from a dataset folder (raw: native frame
/// rate and size, converted to metres and the canonical frame).
pub fn load_split(root: impl AsRef<Path>, protocol: Protocol) -> Result<Split> {
    let root = root.as_ref();
    let (train, test) = split_refs(root, protocol)?;
    let ann = if protocol.dataset() == Dataset::Sbu {
        sbu_annotations(root, false)?
    } else {
        None
    };
    let mut train = train
        .iter()
        .map(|r| load(r, ann.as_ref()))
        .collect::<Result<Vec<_>>>()?;
    let mut test = test
        .iter()
        .map(|r| load(r, ann.as_ref()))
        .collect::<Result<Vec<_>>>()?;
    check_takes_agree(
        root,
        protocol.dataset(),
        train.iter_mut().chain(test.iter_mut()),
    )?;
    Ok(Split { train, test })
}

/// Optional preprocessing applied by [`load_split_with`] after reading (readers stay raw).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LoadOptions {
    /// Resample every sequence to this frame rate ([`crate::features::resample_interaction`]).
    pub fps: Option<f32>,
    /// Scale every sequence so its leader (the first subject) is this tall, head to toe
    /// ([`crate::features::scale_interaction`]).
    pub height_m: Option<f32>,
}

impl LoadOptions {
    /// The paper's preprocessing for a protocol: CHI3D is resampled 50 → 25 fps and scaled so
    /// that the first subject is 1.70 m tall; ExPI and SBU are used as recorded.
    pub fn paper(protocol: Protocol) -> LoadOptions {
        match protocol.dataset() {
            Dataset::Chi3d => LoadOptions {
                fps: Some(25.0),
                height_m: Some(1.70),
            },
            Dataset::Expi | Dataset::Sbu | Dataset::Takes => LoadOptions::default(),
        }
    }

    /// Applies the options to one interaction.
    pub fn apply(&self, interaction: Interaction) -> Result<Interaction> {
        let mut out = interaction;
        if let Some(fps) = self.fps {
            if fps != out.fps {
                out = crate::features::resample_interaction(&out, fps)?;
            }
        }
        if let Some(h) = self.height_m {
            out = crate::features::scale_interaction(&out, h)?.0;
        }
        Ok(out)
    }
}

/// [`load_split`] followed by [`LoadOptions::apply`] on every sequence.
pub fn load_split_with(
    root: impl AsRef<Path>,
    protocol: Protocol,
    options: &LoadOptions,
) -> Result<Split> {
    let split = load_split(root, protocol)?;
    let apply = |v: Vec<Sequence>| -> Result<Vec<Sequence>> {
        v.into_iter()
            .map(|s| {
                Ok(Sequence {
                    interaction: options.apply(s.interaction).map_err(|e| match e {
                        Error::InvalidInput(m) => Error::InvalidInput(format!("{}: {m}", s.id)),
                        other => other,
                    })?,
                    id: s.id,
                })
            })
            .collect()
    };
    Ok(Split {
        train: apply(split.train)?,
        test: apply(split.test)?,
    })
}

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
    /// For a takes folder, every take that cannot be used, with why (the figures above
    /// leave them out).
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

/// Summarises a dataset folder (every sequence is loaded, so errors surface) or one file.
///
/// A takes folder is summarised over its usable takes: a take that cannot be read, has no
/// class or differs from the folder's layout or rate is listed in
/// [`Description::bad_takes`] rather than stopping the summary, so that one look shows
/// every file to fix.
pub fn describe(path: impl AsRef<Path>) -> Result<Description> {
    let path = path.as_ref();
    let mut bad_takes = Vec::new();
    // A folder is enumerated once: its loads and its protocols' splits share the list.
    let mut refs = Vec::new();
    let (dataset, format, interactions, protocols) = if path.is_dir() {
        let dataset = detect_dataset(path).ok_or_else(|| not_a_dataset_folder(path))?;
        let all;
        (refs, all) = if dataset == Dataset::Takes {
            let (refs, all, bad) = usable_takes(path)?;
            bad_takes = bad;
            (refs, all)
        } else {
            let refs = enumerate(path, dataset)?;
            let all = load_enumerated(path, dataset, &refs)?;
            (refs, all)
        };
        (
            Some(dataset),
            None,
            all.into_iter().map(|s| s.interaction).collect::<Vec<_>>(),
            protocol_summaries(path, dataset, &refs)?,
        )
    } else {
        let format = Format::detect(path)?;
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
        notes.extend(super::reading_notes(path, Some(format)));
    }
    if dataset == Some(Dataset::Takes) {
        notes.extend(label_case_notes(&actions));
        notes.extend(single_take_notes(&actions));
    }
    notes.extend(default_protocol_notes(path, &refs));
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

/// What `train` and `eval` would note about the default protocol's split of the takes
/// folder `root` (its usable takes `refs`): with a `split.csv`, the classes it tests but
/// never trains and the takes it does not list. Nothing when the split fails (the protocol
/// summary says why) or for other folders.
fn default_protocol_notes(root: &Path, refs: &[SequenceRef]) -> Vec<String> {
    if refs.is_empty() || !matches!(Protocol::default_for(root), Ok(Protocol::TakesSplit)) {
        return Vec::new();
    }
    let Ok((train, test)) = split_enumerated(root, Protocol::TakesSplit, refs) else {
        return Vec::new();
    };
    let counts = |part: &[SequenceRef]| {
        let mut counts = BTreeMap::new();
        for r in part {
            *counts.entry(r.action.clone()).or_insert(0) += 1;
        }
        counts
    };
    let mut notes = untrained_class_notes(Protocol::TakesSplit, &counts(&train), &counts(&test));
    let all: Vec<&str> = refs.iter().map(|r| r.id.as_str()).collect();
    let split: BTreeSet<&str> = train.iter().chain(&test).map(|r| r.id.as_str()).collect();
    notes.extend(unlisted_note(root, &all, &split));
    notes
}

/// The usable takes of a takes folder (refs renumbered among themselves, and loaded), and
/// one line per bad take saying why it cannot be used.
fn usable_takes(root: &Path) -> Result<(Vec<SequenceRef>, Vec<Sequence>, Vec<String>)> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_class_label_is_non_empty_and_holds_no_comma() {
        assert_eq!(check_label("  greet ").unwrap(), "greet");
        assert!(check_label(" ").unwrap_err().to_string().contains("empty"));
        let err = check_label("a,b").unwrap_err().to_string();
        assert!(err.contains("\"a,b\" holds a comma"), "{err}");
    }

    #[test]
    fn a_takes_folder_ignores_training_outputs_saved_in_it() {
        let root = std::env::temp_dir().join(format!(
            "topoformer-core-protocol-{}-outputs",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&root);
        let mut take = crate::datasets::synthetic::handshake().unwrap();
        take.action = "greet".into();
        interchange::write(&root.join("pairA/greet-1.json"), &take).unwrap();
        // What `train --output <root>/model.safetensors` leaves beside the takes.
        std::fs::create_dir_all(root.join("model.state")).unwrap();
        std::fs::write(root.join("model.state/state.json"), "{}").unwrap();
        std::fs::write(root.join("model.log.jsonl"), "{}\n").unwrap();
        std::fs::write(root.join("model.safetensors"), b"not json").unwrap();

        assert_eq!(detect_dataset(&root), Some(Dataset::Takes));
        let refs = enumerate(&root, Dataset::Takes).unwrap();
        let ids: Vec<&str> = refs.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(ids, ["pairA/greet-1"]);
        assert_eq!(refs[0].group, "pairA");
        assert!(describe(&root).is_ok());
    }

    /// A protocol of another dataset names what the folder is and its protocols.
    #[test]
    fn the_wrong_protocol_names_the_folder_s_dataset_and_protocols() {
        let root = std::env::temp_dir().join(format!(
            "topoformer-core-protocol-{}-wrong",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&root);
        let mut take = crate::datasets::synthetic::handshake().unwrap();
        take.action = "greet".into();
        interchange::write(&root.join("pairA/greet-1.json"), &take).unwrap();
        let err = split_refs(&root, Protocol::SbuFold(1))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(
                "holds no sbu sequences: it is a takes folder, whose protocols are \
                          takes-ct"
            ),
            "{err}"
        );
        std::fs::write(root.join(TAKES_SPLIT_FILE), "take,split\n").unwrap();
        let err = split_refs(&root, Protocol::ExpiCrossTrial)
            .unwrap_err()
            .to_string();
        assert!(
            err.ends_with("whose protocols are takes-ct, takes-split"),
            "{err}"
        );
    }

    /// Takes the split.csv does not list are noted with their count and first ids.
    #[test]
    fn unlisted_takes_are_noted_with_count_and_ids() {
        let root = Path::new("/data/mine");
        let all = ["a/1", "a/2", "b/1", "b/2", "c/1", "c/2"];
        let split: BTreeSet<&str> = ["a/1", "b/1"].into_iter().collect();
        let note = unlisted_note(root, &all, &split).unwrap();
        assert!(
            note.contains("split.csv does not list 4 of the 6 takes (a/2, b/2, c/1 and 1 more)"),
            "{note}"
        );
        let every: BTreeSet<&str> = all.into_iter().collect();
        assert_eq!(unlisted_note(root, &all, &every), None);
    }

    /// A stray JSON document in a takes folder is named as no take, to move out; a report
    /// written there is recognised before it is written.
    #[test]
    fn a_json_that_is_no_take_is_named_in_a_takes_folder() {
        let root = std::env::temp_dir().join(format!(
            "topoformer-core-protocol-{}-stray",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&root);
        let mut take = crate::datasets::synthetic::handshake().unwrap();
        take.action = "greet".into();
        interchange::write(&root.join("pairA/greet-1.json"), &take).unwrap();
        std::fs::write(root.join("results.json"), r#"{"results": []}"#).unwrap();
        let err = enumerate(&root, Dataset::Takes).unwrap_err().to_string();
        assert!(
            err.contains("results.json: top level: is not an interchange take (no \"format\"")
                && err.contains("move it out of the takes folder"),
            "{err}"
        );
        assert!(is_read_as_take(&root, &root.join("pairA/new.json")));
        assert!(!is_read_as_take(&root, &root.join("report.md")));
        assert!(!is_read_as_take(&root, &root.join("m.state/x.json")));
        assert!(!is_read_as_take(
            &root,
            &std::env::temp_dir().join("x.json")
        ));
    }

    #[test]
    fn a_group_is_the_first_path_component_of_the_id() {
        assert_eq!(group_of("s01s02/05/001"), "s01s02");
        assert_eq!(group_of("acro1/a-frame3"), "acro1");
        assert_eq!(group_of("s03/Grab 1"), "s03");
        assert_eq!(group_of("pairA/sub/greet-1"), "pairA");
        assert_eq!(group_of("greet-1"), ".");
    }
}
