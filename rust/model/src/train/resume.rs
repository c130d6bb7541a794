//! What a run was trained on, and the refusals of a `--resume` (or an `--init-from`) whose
//! data, options or model config differ, named by the `topoformer train` flags.

use std::path::Path;

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use super::batches::Item;
use crate::checkpoint::{self, CheckpointMeta};
use crate::config::TopoFormerConfig;
use crate::error::{ModelError, Result};
use crate::network::TopoFormer;

/// What a run trains on, kept in its resume state so that `--resume` can refuse other data:
/// class slot k of the weights has learnt `labels[k]`, and the weights have seen the
/// training sequences, so continuing them on other labels would relabel what they learnt,
/// and on another split could train on what is then tested.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainedOn {
    /// The class labels, in slot order.
    pub labels: Vec<String>,
    /// The dataset, data folder and protocol, as the checkpoint's `data` records them
    /// (`dataset`, `root`, `protocol`; null where absent).
    pub dataset: serde_json::Value,
    /// See [`TrainedOn::dataset`].
    pub root: serde_json::Value,
    /// See [`TrainedOn::dataset`].
    pub protocol: serde_json::Value,
    /// The ids of the training items (mirrored copies included), in training order.
    pub train_ids: Vec<String>,
    /// The ids of the validation items.
    pub validation_ids: Vec<String>,
    /// [`content_fingerprint`] of the training items: takes re-converted or edited under
    /// the same ids (another frame rate, other joints) are other data. Absent from states
    /// written before it was kept.
    #[serde(default)]
    pub train_content: Option<String>,
    /// [`content_fingerprint`] of the validation items.
    #[serde(default)]
    pub validation_content: Option<String>,
}

impl TrainedOn {
    /// What a run of `meta` on these items trains on.
    pub fn of(meta: &CheckpointMeta, train_items: &[Item], val_items: &[Item]) -> Self {
        let field = |name: &str| meta.data.get(name).cloned().unwrap_or_default();
        Self {
            labels: meta.labels.clone(),
            dataset: field("dataset"),
            root: field("root"),
            protocol: field("protocol"),
            train_ids: train_items.iter().map(|i| i.id.clone()).collect(),
            validation_ids: val_items.iter().map(|i| i.id.clone()).collect(),
            train_content: Some(content_fingerprint(train_items)),
            validation_content: Some(content_fingerprint(val_items)),
        }
    }
}

/// A 64-bit FNV-1a hash, in hex, of what `items` hold bit for bit: each item's class, its
/// network inputs and its follower, with their shapes. Not cryptographic: it tells a
/// resume that the takes under the same ids are no longer the ones it trained on.
pub fn content_fingerprint(items: &[Item]) -> String {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            hash ^= u64::from(b);
            hash = hash.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for item in items {
        eat(&(item.class as u64).to_le_bytes());
        let arrays = [
            Some(&item.prepared.features),
            item.prepared.follower.as_ref(),
        ];
        for array in arrays.into_iter().flatten() {
            for &d in array.shape() {
                eat(&(d as u64).to_le_bytes());
            }
            for v in array.iter() {
                eat(&v.to_bits().to_le_bytes());
            }
        }
    }
    format!("{hash:016x}")
}

/// The ways in which `now` differs from `was`, as `name: was → now`; lists of ids by their
/// counts and a few of the ids only one side has.
pub(super) fn trained_on_differences(was: &TrainedOn, now: &TrainedOn) -> Vec<String> {
    let mut out = Vec::new();
    if was.labels != now.labels {
        out.push(format!(
            "classes: [{}] → [{}]",
            was.labels.join(", "),
            now.labels.join(", ")
        ));
    }
    for (name, a, b) in [
        ("dataset", &was.dataset, &now.dataset),
        ("data folder", &was.root, &now.root),
        ("protocol", &was.protocol, &now.protocol),
    ] {
        if a != b {
            out.push(format!("{name}: {} → {}", cli_name(a), cli_name(b)));
        }
    }
    for (name, a, b) in [
        ("training sequences", &was.train_ids, &now.train_ids),
        (
            "validation sequences",
            &was.validation_ids,
            &now.validation_ids,
        ),
    ] {
        if a != b {
            out.push(format!("{name}: {}", id_list_difference(a, b)));
        }
    }
    for (name, ids_same, a, b) in [
        (
            "training sequences",
            was.train_ids == now.train_ids,
            &was.train_content,
            &now.train_content,
        ),
        (
            "validation sequences",
            was.validation_ids == now.validation_ids,
            &was.validation_content,
            &now.validation_content,
        ),
    ] {
        if let (true, Some(a), Some(b)) = (ids_same, a, b) {
            if a != b {
                out.push(format!(
                    "{name}: the same ids with other contents (takes re-converted or edited \
                     since the run began)"
                ));
            }
        }
    }
    out
}

/// A recorded dataset or protocol as `--protocol` names it (`sbu-fold1`, not serde's
/// `{"sbu_fold":1}`), the dataset by its name, anything else as its JSON.
fn cli_name(value: &serde_json::Value) -> String {
    use topoformer_core::datasets::{Dataset, Protocol};
    if let Ok(protocol) = serde_json::from_value::<Protocol>(value.clone()) {
        return protocol.to_string();
    }
    if let Ok(dataset) = serde_json::from_value::<Dataset>(value.clone()) {
        return dataset.as_str().to_string();
    }
    value.to_string()
}

/// `20 → 14 (only before: a, b, c and 3 more; only now: d)`, or `the same ids in another
/// order`.
fn id_list_difference(was: &[String], now: &[String]) -> String {
    let few = |ids: Vec<&String>| -> String {
        const SHOWN: usize = 3;
        let mut s = ids
            .iter()
            .take(SHOWN)
            .map(|i| i.as_str())
            .collect::<Vec<_>>()
            .join(", ");
        if ids.len() > SHOWN {
            s.push_str(&format!(" and {} more", ids.len() - SHOWN));
        }
        s
    };
    let only_before: Vec<&String> = was.iter().filter(|i| !now.contains(i)).collect();
    let only_now: Vec<&String> = now.iter().filter(|i| !was.contains(i)).collect();
    let mut parts = Vec::new();
    if !only_before.is_empty() {
        parts.push(format!("only before: {}", few(only_before)));
    }
    if !only_now.is_empty() {
        parts.push(format!("only now: {}", few(only_now)));
    }
    if parts.is_empty() {
        parts.push("the same ids in another order or number".into());
    }
    format!("{} → {} ({})", was.len(), now.len(), parts.join("; "))
}

/// The options a resumed run may change: how many epochs or steps to run, and how the
/// checkpoint is stored. Every other option changes what the weights learn (the batches,
/// the rate, the loss, the seed of the dropout masks), so a resume refuses a change to it.
pub(super) const OPTIONS_A_RESUME_MAY_CHANGE: [&str; 3] = ["epochs", "max_steps", "precision"];

/// The CPU backend a run's checkpoints record (`training.backend`), if the caller set it.
pub(super) fn backend_of(meta: &CheckpointMeta) -> Option<String> {
    meta.training
        .get("backend")
        .and_then(|b| b.as_str())
        .map(str::to_string)
}

/// `model` carrying the weights of the checkpoint `start`, which must have been written for
/// the same config and classes (class slot k of its weights has learnt its `labels[k]`).
pub(super) fn started_from(
    model: TopoFormer,
    start: &Path,
    config: &TopoFormerConfig,
    labels: &[String],
    device: &Device,
) -> Result<TopoFormer> {
    let (start_model, start_meta) = checkpoint::load(start, device)?;
    if start_meta.config != *config {
        return Err(ModelError::checkpoint(
            start,
            format!(
                "cannot start from it: it was written for another model config ({})",
                config_differences(&start_meta.config, config)
            ),
        ));
    }
    if start_meta.labels != labels {
        return Err(ModelError::checkpoint(
            start,
            format!(
                "cannot start from it: its classes [{}] are not this run's [{}]",
                start_meta.labels.join(", "),
                labels.join(", ")
            ),
        ));
    }
    let weights = checkpoint::weights(&start_model)
        .into_iter()
        .map(|(name, shape, values)| (name, (shape, values)))
        .collect();
    checkpoint::with_weights(model, &weights, device)
}

/// The fields in which two configs differ, as `name: was → now` (dotted paths, e.g.
/// `encoder.blocks: 6 → 1`), so that a refused resume says which option changed.
pub(super) fn config_differences(was: &TopoFormerConfig, now: &TopoFormerConfig) -> String {
    let out = json_differences(was, now, &[]);
    let out = flagged(out);
    if out.is_empty() {
        "no field differs in its serialised form".into()
    } else {
        out.join(", ")
    }
}

/// The `topoformer train` flag that sets a field of the resume state's options or of the
/// model configuration (a dotted path of [`json_differences`]), and whether the field holds
/// the flag's value as given (`--lr: 0.0001 → 0.0005`) rather than something the flag
/// decides (`--ablation (tst.enabled: true → false)`). None for a field no flag sets.
fn train_flag(path: &str) -> Option<(&'static str, bool)> {
    let mut parts = path.split('.');
    let first = parts.next().unwrap_or_default();
    Some(match (first, parts.next(), parts.next()) {
        ("learning_rate", None, _) => ("--lr", true),
        ("batch_size", None, _) => ("--batch-size", true),
        ("window", None, _) => ("--window", true),
        ("seed", None, _) => ("--seed", true),
        ("init_from", None, _) => ("--init-from", true),
        ("leader_noise", None, _) => ("--leader-noise", true),
        ("parallel_prob", None, _) => ("--parallel-prob", true),
        ("warmup_steps", None, _) => ("--warmup-steps", true),
        ("prior_start", None, _) => ("--class-prior-start", true),
        ("adam_epsilon", None, _) => ("--adam-epsilon", true),
        ("mlp_init", None, _) => ("--mlp-init", true),
        ("average_from", None, _) => ("--average-from", true),
        // `{"aligned": {"mpjpe_weight": 0.1}}`: the weight is --loss-weight, the variant --loss.
        ("loss", Some(_), Some(_)) => ("--loss-weight", true),
        ("loss", _, _) => ("--loss", false),
        ("d_model", None, _) => ("--d-model", true),
        ("dropout", None, _) => ("--dropout", true),
        ("encoder", Some("blocks"), None) => ("--blocks", true),
        ("decoder", Some("layers"), None) => ("--decoder-layers", true),
        ("encoder" | "decoder", Some("d_ff"), None) => ("--d-ff", true),
        ("class_prior", None, _) => ("--no-class-prior", false),
        ("normalisation", None, _) => ("--normalisation", false),
        ("tst", Some("enabled"), None) | ("encoder", Some("relative"), _) => ("--ablation", false),
        _ => return None,
    })
}

/// [`json_differences`] named by the `topoformer train` flag where one sets the field
/// ([`train_flag`]); a line repeated (`--d-ff` sets the encoder's and the decoder's) once.
pub(super) fn flagged(differences: Vec<(String, String)>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for (path, change) in differences {
        // No window at all is `--no-average`, not an `--average-from` of "null".
        if path == "average_from" && (change.ends_with("→ null") || change.starts_with("null →"))
        {
            let line = format!("--no-average (average_from: {change})");
            if !out.contains(&line) {
                out.push(line);
            }
            continue;
        }
        let line = match train_flag(&path) {
            Some((flag, true)) => format!("{flag}: {change}"),
            Some((flag, false)) => format!("{flag} ({path}: {change})"),
            None => format!("{path}: {change}"),
        };
        if !out.contains(&line) {
            out.push(line);
        }
    }
    out
}

/// The fields in which the serialised forms of two values differ, as (`name`, `was → now`)
/// (dotted paths), leaving out the top-level fields `ignored`.
pub(super) fn json_differences<T: Serialize>(
    was: &T,
    now: &T,
    ignored: &[&str],
) -> Vec<(String, String)> {
    fn walk(
        prefix: &str,
        a: &serde_json::Value,
        b: &serde_json::Value,
        out: &mut Vec<(String, String)>,
    ) {
        match (a, b) {
            (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let path = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    let null = serde_json::Value::Null;
                    walk(
                        &path,
                        x.get(k).unwrap_or(&null),
                        y.get(k).unwrap_or(&null),
                        out,
                    );
                }
            }
            _ if a != b => out.push((prefix.to_string(), format!("{a} → {b}"))),
            _ => {}
        }
    }
    let (Ok(mut a), Ok(mut b)) = (serde_json::to_value(was), serde_json::to_value(now)) else {
        return vec![("the values".into(), "do not serialise".into())];
    };
    for value in [&mut a, &mut b] {
        if let serde_json::Value::Object(fields) = value {
            for name in ignored {
                fields.remove(*name);
            }
        }
    }
    let mut out = Vec::new();
    walk("", &a, &b, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_resume_names_the_options_that_differ() {
        let was = TopoFormerConfig::paper(15, 7);
        let mut now = was.clone();
        now.encoder.blocks = 1;
        now.d_model = 16;
        // Docs review B3: named by the CLI flag where one sets the field.
        assert_eq!(
            config_differences(&was, &now),
            format!(
                "--d-model: {} → 16, --blocks: {} → 1",
                was.d_model, was.encoder.blocks
            )
        );
        // A flag that sets two fields is named once; what a flag decides shows the field; a
        // field no flag sets keeps its name.
        let mut other = was.clone();
        other.encoder.d_ff = 64;
        other.decoder.d_ff = 64;
        other.tst.enabled = false;
        other.class_prior = !was.class_prior;
        other.max_frames = 64;
        assert_eq!(
            config_differences(&was, &other),
            format!(
                "--no-class-prior (class_prior: {} → {}), --d-ff: {} → 64, max_frames: {} → \
                 64, --ablation (tst.enabled: true → false)",
                was.class_prior, other.class_prior, was.encoder.d_ff, was.max_frames
            )
        );
    }

    /// QA s25 finding 8: a refused resume names the protocols as `--protocol` does, not by
    /// their serde forms (`{"sbu_fold":1}`).
    #[test]
    fn a_refused_resume_names_protocols_by_their_cli_names() {
        use topoformer_core::datasets::Protocol;
        let trained_on = |protocol: Protocol| TrainedOn {
            labels: vec!["a".into()],
            dataset: serde_json::json!("sbu"),
            root: serde_json::json!("/data/sbu"),
            protocol: serde_json::to_value(protocol).unwrap(),
            train_ids: vec!["x".into()],
            validation_ids: Vec::new(),
            train_content: None,
            validation_content: None,
        };
        let was = trained_on(Protocol::SbuInterformer);
        let now = trained_on(Protocol::SbuFold(1));
        assert_eq!(
            trained_on_differences(&was, &now),
            ["protocol: sbu-interformer → sbu-fold1"]
        );
        let mut elsewhere = trained_on(Protocol::SbuInterformer);
        elsewhere.root = serde_json::json!("/data/other");
        assert_eq!(
            trained_on_differences(&was, &elsewhere),
            [r#"data folder: "/data/sbu" → "/data/other""#]
        );
    }

    #[test]
    fn training_options_are_named_by_their_flags() {
        let lines = |path: &str, change: &str| flagged(vec![(path.into(), change.into())]);
        assert_eq!(
            lines("learning_rate", "0.0001 → 0.0005"),
            ["--lr: 0.0001 → 0.0005"]
        );
        assert_eq!(lines("batch_size", "6 → 8"), ["--batch-size: 6 → 8"]);
        assert_eq!(
            lines("prior_start", "\"mean\" → \"median\""),
            ["--class-prior-start: \"mean\" → \"median\""]
        );
        assert_eq!(
            lines("loss.aligned.mpjpe_weight", "0.1 → 0.2"),
            ["--loss-weight: 0.1 → 0.2"]
        );
        assert_eq!(
            lines("loss", "\"mpjpe\" → {}"),
            ["--loss (loss: \"mpjpe\" → {})"]
        );
        // A resume with or without --no-average, against a run begun the other way.
        assert_eq!(
            lines("average_from", "11 → null"),
            ["--no-average (average_from: 11 → null)"]
        );
        assert_eq!(
            lines("average_from", "null → 11"),
            ["--no-average (average_from: null → 11)"]
        );
        assert_eq!(lines("average_from", "11 → 3"), ["--average-from: 11 → 3"]);
    }
}
