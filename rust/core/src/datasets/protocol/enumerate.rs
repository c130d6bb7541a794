//! Dataset detection, sequence enumeration and loading.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::datasets::{chi3d, expi, interchange, read_text, sbu};
use crate::error::{Error, Result};
use crate::interaction::Interaction;

use super::agreement::check_takes_agree;
use super::{Dataset, Protocol, TAKES_SPLIT_FILE};

/// One sequence of a dataset folder, not yet loaded.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SequenceRef {
    /// Stable id inside the dataset: `acro1/a-frame3`, `s03/Grab 1`, `s01s02/05/001`.
    pub id: String,
    pub path: PathBuf,
    pub dataset: Dataset,
    /// Couple (`acro1`), subject (`s03`) or subject pair (`s01s02`).
    pub group: String,
    /// Class label (see [`labels`](super::labels)).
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

pub(super) fn not_a_dataset_folder(root: &Path) -> Error {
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
pub(super) fn take_files(root: &Path) -> Result<Vec<PathBuf>> {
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
/// need not exist, nor its folder (it would be created); the folder is resolved as far as it
/// exists ([`files::relative_inside`](crate::files::relative_inside)), so `./x.json` from
/// inside the folder counts. The folder, not the file: a link among the takes is read as a
/// take wherever it points.
pub fn is_read_as_take(root: &Path, path: &Path) -> bool {
    if path.extension().is_none_or(|e| e != "json") {
        return false;
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let Some(inside) = crate::files::relative_inside(root, parent) else {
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
pub(super) fn take_id(root: &Path, path: &Path) -> String {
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
/// `convert --action` trims it), trial = its rank among the usable takes of its group and
/// class (by id, from 1). Every file is read; for each bad one, why it cannot be used (the
/// error names the file), for `topoformer info` to list them all. Only a folder that cannot
/// be read is an error.
pub(super) fn enumerate_takes_collecting(root: &Path) -> Result<(Vec<SequenceRef>, Vec<Error>)> {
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
pub(super) fn number_trials(refs: &mut [SequenceRef]) {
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

/// Lists the sequences of a dataset folder, sorted by id. A sequence that cannot be placed
/// (a take folder without its file, a file not named as the dataset names them) or, in a
/// takes folder, read is an error: the first of them (`topoformer info` lists them all).
pub fn enumerate(root: &Path, dataset: Dataset) -> Result<Vec<SequenceRef>> {
    let (refs, bad) = enumerate_collecting(root, dataset)?;
    match bad.into_iter().next() {
        Some(first_error) => Err(first_error),
        None => Ok(refs),
    }
}

/// The id `<dataset>/<sequence id>` that a dataset folder's load gives the sequence of
/// `path` as its source (`sbu/s01s02/05/001`, `expi/acro1/a-frame1`, `chi3d/s02/Hug 1`),
/// when the path has that dataset's folder structure; `None` otherwise. What names a take
/// without a path of this machine (a GLB's extras): every SBU file is `skeleton_pos.txt`,
/// every ExPI one `mocap_cleaned.tsv`.
pub fn dataset_take_id(path: &Path) -> Option<String> {
    let name = |p: &Path| p.file_name()?.to_str().map(str::to_string);
    let file = name(path)?;
    let parent = path.parent()?;
    if file == sbu::FILE_NAME {
        return sbu::sequence_id(path).map(|(id, _)| format!("{}/{id}", Dataset::Sbu));
    }
    if file == expi::FILE_NAME {
        let (folder, couple) = (name(parent)?, name(parent.parent()?)?);
        return (is_couple(&couple) && expi::parse_folder_name(&folder).is_some())
            .then(|| format!("{}/{couple}/{folder}", Dataset::Expi));
    }
    let stem = file.strip_suffix(".json")?;
    let subject = name(parent.parent()?)?;
    (name(parent)? == "joints3d_25"
        && is_subject(&subject)
        && chi3d::parse_file_stem(stem).is_some())
    .then(|| format!("{}/{subject}/{stem}", Dataset::Chi3d))
}

/// [`enumerate`] that goes on past the sequences it cannot place: the others, and one error
/// for each (naming its file or folder), for `topoformer info` to list them all as it does a
/// takes folder's bad takes. Only a folder that cannot be read, or that holds nothing of
/// `dataset` at all, is an error.
pub(super) fn enumerate_collecting(
    root: &Path,
    dataset: Dataset,
) -> Result<(Vec<SequenceRef>, Vec<Error>)> {
    let mut out = Vec::new();
    let mut bad = Vec::new();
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
                            bad.push(Error::InvalidInput(format!(
                                "ExPI sequence folder {} is not named '<action><n>' \
                                 (for example a-frame3), so its action and trial are unknown",
                                seq_dir.display()
                            )));
                        }
                        continue;
                    };
                    if !path.is_file() {
                        bad.push(Error::InvalidInput(format!(
                            "ExPI sequence folder {} has no {}",
                            seq_dir.display(),
                            expi::FILE_NAME
                        )));
                        continue;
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
                    let Some((action, trial)) = chi3d::parse_file_stem(stem) else {
                        bad.push(Error::InvalidInput(format!(
                            "CHI3D file {} is not named '<Action> <N>.json'",
                            path.display()
                        )));
                        continue;
                    };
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
                    let Some(label) = sbu::class_label(&class) else {
                        bad.push(Error::InvalidInput(format!(
                            "SBU class folder {} is not one of 01–08",
                            class_dir.display()
                        )));
                        continue;
                    };
                    for (take, take_dir) in dir_entries(&class_dir)? {
                        if !take_dir.is_dir() {
                            continue;
                        }
                        let path = take_dir.join(sbu::FILE_NAME);
                        if !path.is_file() {
                            bad.push(Error::InvalidInput(format!(
                                "SBU take folder {} has no {}",
                                take_dir.display(),
                                sbu::FILE_NAME
                            )));
                            continue;
                        }
                        let Ok(trial) = take.parse() else {
                            bad.push(Error::InvalidInput(format!(
                                "SBU take folder {} is not a number",
                                take_dir.display()
                            )));
                            continue;
                        };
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
        Dataset::Takes => (out, bad) = enumerate_takes_collecting(root)?,
    }
    if out.is_empty() && bad.is_empty() {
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
    Ok((out, bad))
}

/// Loads one enumerated sequence (SBU actors from `annotations`, where given).
pub(super) fn load(
    r: &SequenceRef,
    annotations: Option<&BTreeMap<String, sbu::Annotation>>,
) -> Result<Sequence> {
    let source = format!("{}/{}", r.dataset, r.id);
    let read = || -> Result<Interaction> {
        Ok(match r.dataset {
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
                // Trimmed as in `enumerate_takes_collecting`: "handover " is the class "handover".
                let mut take = interchange::read(&r.path)?;
                take.action = take.action.trim().to_string();
                take
            }
        })
    };
    // Every error of a folder's load names its file, whichever reader found it.
    let interaction = read().map_err(|e| e.in_file(&r.path))?;
    Ok(Sequence {
        id: r.id.clone(),
        interaction,
    })
}

pub(super) fn sbu_annotations(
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
pub(super) fn load_enumerated(
    root: &Path,
    dataset: Dataset,
    refs: &[SequenceRef],
) -> Result<Vec<Sequence>> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::datasets::protocol::split_refs;

    /// A file in its dataset's folders is named as a folder load names it; any other path,
    /// and a dataset's file name in other folders, is not.
    #[test]
    fn a_dataset_file_is_named_by_its_sequence_id() {
        let id = |p: &str| dataset_take_id(Path::new(p));
        assert_eq!(
            id("/data/sbu/s01s02/05/001/skeleton_pos.txt").as_deref(),
            Some("sbu/s01s02/05/001")
        );
        assert_eq!(
            id("/data/ExPI/acro1/a-frame1/mocap_cleaned.tsv").as_deref(),
            Some("expi/acro1/a-frame1")
        );
        assert_eq!(
            id("/data/chi3d/train/s02/joints3d_25/Hug 1.json").as_deref(),
            Some("chi3d/s02/Hug 1")
        );
        for other in [
            "/tmp/skeleton_pos.txt",
            "/data/x/05/001/skeleton_pos.txt",
            "/data/ExPI/couple1/a-frame1/mocap_cleaned.tsv",
            "/data/ExPI/acro1/notes/mocap_cleaned.tsv",
            "/data/chi3d/s02/joints3d_25/notes.json",
            "/data/takes/pairA/greet-1.json",
            "take.bvh",
            "",
        ] {
            assert_eq!(id(other), None, "{other}");
        }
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
