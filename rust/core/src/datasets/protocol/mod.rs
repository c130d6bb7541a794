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

mod agreement;
mod dataset;
mod enumerate;
mod notes;
mod split;
mod summary;

pub use agreement::{same_frame_rate, TAKES_FPS_TOLERANCE};
pub use dataset::{check_label, check_label_characters, labels, labels_of, Dataset};
pub use enumerate::{
    dataset_take_id, detect_dataset, enumerate, files_read, group_of, is_read_as_take, load_all,
    Sequence, SequenceRef,
};
pub use notes::{
    action_counts, label_case_notes, predicted_folder_note, predicted_takes_note,
    single_take_notes, some_ids, split_notes, untrained_class_notes,
};
pub use split::{
    cross_trial, load_split, load_split_with, split_refs, takes_split_csv, LoadOptions, Protocol,
    Split, EXPI_CROSS_SUBJECT_TEST, EXPI_CROSS_SUBJECT_TRAIN, TAKES_SPLIT_FILE,
};
pub use summary::{describe, describe_as, Description, ProtocolSummary};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::datasets::interchange;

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
}
