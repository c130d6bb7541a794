//! User-facing notes on a folder's takes and splits: probably a mistake, not an error.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use crate::datasets::sbu;
use crate::error::Result;

use super::enumerate::{take_files, take_id};
use super::split::split_enumerated;
use super::{Dataset, Protocol, Sequence, SequenceRef, TAKES_SPLIT_FILE};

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
///
/// [`load_split`]: super::load_split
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
pub(super) fn sbu_guessed_leaders_note(root: &Path, ids: &[&str]) -> Result<Option<String>> {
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
    predicted_note(&[(train, "training "), (test, "test ")])
}

/// [`predicted_takes_note`] for a whole folder, before any split (`info`).
pub fn predicted_folder_note(takes: &[Sequence]) -> Option<String> {
    predicted_note(&[(takes, "")])
}

/// The predicted-takes note over the parts of a folder, each with the word that names it.
fn predicted_note(parts: &[(&[Sequence], &str)]) -> Option<String> {
    let listed: Vec<String> = parts
        .iter()
        .filter_map(|(part, word)| {
            let ids: Vec<&str> = part
                .iter()
                .filter(|s| crate::interaction::is_predicted_source(&s.interaction.source))
                .map(|s| s.id.as_str())
                .collect();
            (!ids.is_empty()).then(|| format!("{} {word}({})", ids.len(), some_ids(&ids)))
        })
        .collect();
    if listed.is_empty() {
        return None;
    }
    Some(format!(
        "takes with a follower predicted by TopoFormer, not captured (their source says so): \
         {}; a network trained on them learns a model's reactions, and a test on them scores \
         against one: move them out of the folder unless that is meant",
        listed.join(" and ")
    ))
}

/// What `train` and `eval` would note about the default protocol's split of the takes
/// folder `root` (its usable takes `refs`): with a `split.csv`, the classes it tests but
/// never trains and the takes it does not list. Nothing when the split fails (the protocol
/// summary says why) or for other folders.
pub(super) fn default_protocol_notes(root: &Path, refs: &[SequenceRef]) -> Vec<String> {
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
