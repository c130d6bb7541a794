//! Dataset kinds and their class labels.

use serde::{Deserialize, Serialize};

use crate::datasets::{chi3d, expi, sbu};
use crate::error::{Error, Result};
use crate::skeleton::LayoutId;

use super::Sequence;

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
/// must follow [`check_label_characters`].
pub fn check_label(label: &str) -> Result<&str> {
    let trimmed = label.trim();
    if trimmed.is_empty() {
        return Err(Error::InvalidInput(
            "a class label must not be empty".into(),
        ));
    }
    check_label_characters(trimmed)?;
    Ok(trimmed)
}

/// The characters a class label may hold, checked wherever a label enters or leaves the
/// core (a take's `action` as the interchange reader and writer meet it; [`check_label`]):
/// no comma, because lists of labels are written comma-separated (`train --swap-roles
/// 05,07`) and such a label could never be named in one; no control character (newline,
/// tab, …), because labels are printed one to a line, in tables and in `info`'s lists,
/// which such a character breaks. An empty label passes: a single take may have no class.
pub fn check_label_characters(label: &str) -> Result<()> {
    if label.contains(',') {
        return Err(Error::InvalidInput(format!(
            "class label {label:?} holds a comma, which separates labels in lists \
             (train --swap-roles a,b): use another character, such as '-'"
        )));
    }
    if let Some(c) = label.chars().find(|c| c.is_control()) {
        return Err(Error::InvalidInput(format!(
            "class label {label:?} holds the control character {c:?}, which breaks the \
             lines and tables labels are printed in: use printable characters only"
        )));
    }
    Ok(())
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

    /// QA s25 review #3: `convert --action $'a\nb'` was accepted and printed a class
    /// broken over two lines; a tab or any other control character is refused the same way.
    #[test]
    fn a_class_label_holds_no_control_character() {
        let err = check_label("push\nhard").unwrap_err().to_string();
        assert_eq!(
            err,
            "class label \"push\\nhard\" holds the control character '\\n', which breaks \
             the lines and tables labels are printed in: use printable characters only"
        );
        for label in ["a\tb", "a\rb", "bell\u{7}", "del\u{7f}x", "next\u{85}line"] {
            assert!(check_label(label).is_err(), "{label:?}");
            assert!(check_label_characters(label).is_err(), "{label:?}");
        }
        // Surrounding whitespace of a label given by hand is trimmed, not refused.
        assert_eq!(check_label(" greet\n").unwrap(), "greet");
        // A stored label may be empty, and any printable text without a comma.
        for label in ["", "05-shaking-hands", "Hände schütteln", "a b"] {
            assert!(check_label_characters(label).is_ok(), "{label:?}");
        }
    }
}
