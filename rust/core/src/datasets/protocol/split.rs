//! The train/test protocols and their splits, and loading a protocol's parts.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::datasets::{expi, read_text, sbu};
use crate::error::{Error, Result};
use crate::interaction::Interaction;

use super::agreement::check_takes_agree;
use super::enumerate::{load, not_a_dataset_folder, sbu_annotations};
use super::{detect_dataset, enumerate, Dataset, Sequence, SequenceRef};

/// The file in a takes folder that assigns its takes to train and test.
pub const TAKES_SPLIT_FILE: &str = "split.csv";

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
pub(super) fn split_enumerated(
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

/// The `split.csv` text that the `takes-split` protocol reads back as the parts `train`
/// and `test` (`topoformer info --write-split`: a folder's split as it is now, pinned so
/// that takes added later no longer move it). An id that the file cannot hold (a comma or
/// a line break in it) is an error naming it.
pub fn takes_split_csv(train: &[SequenceRef], test: &[SequenceRef]) -> Result<String> {
    let mut text = String::from("take,split\n");
    for (part, refs) in [("train", train), ("test", test)] {
        for r in refs {
            if r.id.contains([',', '\n', '\r']) {
                return Err(Error::InvalidInput(format!(
                    "take '{}' ({}): {TAKES_SPLIT_FILE} cannot list an id with a comma or a \
                     line break; rename the file",
                    r.id,
                    r.path.display()
                )));
            }
            text.push_str(&format!("{},{part}\n", r.id));
        }
    }
    Ok(text)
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
