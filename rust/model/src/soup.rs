//! Several checkpoints made into one: a weight soup, one network whose weights are the mean
//! of several networks' (docs/model.md, "Weight soup"), and the running sum behind it, which
//! training also keeps to average its epochs (docs/model.md, "Weight averaging"); or an
//! ensemble, which keeps every network and predicts the mean of their predictions
//! (docs/model.md, "Ensemble").
//!
//! Averaging weights only makes sense for networks that share a start — forks of one run
//! (`topoformer train --init-from`) — since independently initialised networks put the same
//! feature in different units and their mean is none of them. What it buys is part of an
//! ensemble's gain at the size and speed of one network; independently initialised networks
//! go into an ensemble instead.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use burn::tensor::Device;

use topoformer_core::datasets::group_of;

use crate::checkpoint::{self, CheckpointMeta};
use crate::error::{ModelError, Result};
use crate::network::TopoFormer;

/// The mean of the weights of `checkpoints` (two or more single networks of one config,
/// layout, class list, frame rate and data), with the first one's metadata: its `data` lists
/// every distinct sequence any of them trained on (none where one of them does not list its
/// own), and `training.soup_of` each checkpoint's file (absolute) and training record.
pub fn average(checkpoints: &[PathBuf], device: &Device) -> Result<(TopoFormer, CheckpointMeta)> {
    let (networks, meta) = gather(checkpoints, device, Combine::Soup)?;
    let mut sum = None;
    for network in &networks {
        WeightAverage::add(&mut sum, network);
    }
    let Some((model, sum)) = networks.into_iter().next().zip(sum) else {
        return Err(ModelError::Input("no checkpoint to average".into()));
    };
    Ok((sum.model(model, device)?, meta))
}

/// Every network of `checkpoints` (two or more, single networks or ensembles, of one config,
/// layout, class list, frame rate and data) as one ensemble, whose prediction is the mean of
/// theirs; its metadata is merged as [`average`]'s, with `training.ensemble_of` in place of
/// `soup_of`.
pub fn ensemble(
    checkpoints: &[PathBuf],
    device: &Device,
) -> Result<(Vec<TopoFormer>, CheckpointMeta)> {
    gather(checkpoints, device, Combine::Ensemble)
}

/// What several checkpoints are made into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Combine {
    /// One network with their mean weights ([`average`]).
    Soup,
    /// All their networks, predicting the mean of their predictions ([`ensemble`]).
    Ensemble,
}

/// [`average`] (one network) or [`ensemble`] (all of them), as `combine` says: the networks
/// a checkpoint of the result holds, and its metadata.
pub fn combine(
    checkpoints: &[PathBuf],
    device: &Device,
    combine: Combine,
) -> Result<(Vec<TopoFormer>, CheckpointMeta)> {
    match combine {
        Combine::Soup => average(checkpoints, device).map(|(model, meta)| (vec![model], meta)),
        Combine::Ensemble => ensemble(checkpoints, device),
    }
}

/// The networks of `checkpoints` and their merged metadata (the first one's, with the union
/// of their training sequences and a record of each under `soup_of` / `ensemble_of`).
fn gather(
    checkpoints: &[PathBuf],
    device: &Device,
    combine: Combine,
) -> Result<(Vec<TopoFormer>, CheckpointMeta)> {
    let (verb, record) = match combine {
        Combine::Soup => ("averaging", "soup_of"),
        Combine::Ensemble => ("an ensemble", "ensemble_of"),
    };
    let Some((first, rest)) = checkpoints.split_first() else {
        return Err(ModelError::Input(format!("{verb} needs checkpoints")));
    };
    if rest.is_empty() {
        return Err(ModelError::Input(format!(
            "{}: {verb} needs two or more checkpoints",
            first.display()
        )));
    }
    let load = |path: &Path| match combine {
        Combine::Soup => checkpoint::load(path, device).map(|(m, meta)| (vec![m], meta)),
        Combine::Ensemble => checkpoint::load_ensemble(path, device),
    };
    let (mut networks, meta) = load(first)?;
    let mut members = vec![member(first, &meta)];
    let mut every_member_lists_its_training = meta.data.get("train_ids").is_some();
    let mut train_ids = ids(&meta, "train_ids");
    for path in rest {
        let (more, other_meta) = load(path)?;
        check_same_kind(first, &meta, path, &other_meta, combine)?;
        networks.extend(more);
        members.push(member(path, &other_meta));
        every_member_lists_its_training &= other_meta.data.get("train_ids").is_some();
        train_ids.extend(ids(&other_meta, "train_ids"));
    }

    let mut meta = meta;
    // A validation sequence of one member that another trained on is not held out any more.
    let validation: Vec<String> = ids(&meta, "validation_sequences")
        .into_iter()
        .filter(|id| !train_ids.contains(id))
        .collect();
    if let Some(data) = meta.data.as_object_mut() {
        if every_member_lists_its_training {
            data.insert("train_sequences".into(), train_ids.len().into());
            data.insert("train_ids".into(), serde_json::json!(train_ids));
            data.insert("validation_sequences".into(), serde_json::json!(validation));
            // Likewise a held-out group (`train --val-by groups`) of which another member
            // trained on a sequence.
            if let Some(groups) = data.get("validation_groups").and_then(|g| g.as_array()) {
                let unseen: Vec<serde_json::Value> = groups
                    .iter()
                    .filter(|g| !train_ids.iter().any(|id| Some(group_of(id)) == g.as_str()))
                    .cloned()
                    .collect();
                data.insert("validation_groups".into(), unseen.into());
            }
        } else {
            // A member of before the record: what the whole trained on is not known, and a
            // partial list would tell `eval` that test sequences were not trained on.
            for field in [
                "train_sequences",
                "train_ids",
                "validation_sequences",
                "validation_groups",
            ] {
                data.remove(field);
            }
        }
    }
    meta.training = serde_json::json!({ record: members });
    meta.eval = serde_json::json!({});
    Ok((networks, meta))
}

/// The ids of the list `field` of a checkpoint's `data` (empty where absent).
fn ids(meta: &CheckpointMeta, field: &str) -> BTreeSet<String> {
    meta.data
        .get(field)
        .and_then(|v| serde_json::from_value::<Vec<String>>(v.clone()).ok())
        .unwrap_or_default()
        .into_iter()
        .collect()
}

fn member(path: &Path, meta: &CheckpointMeta) -> serde_json::Value {
    let path = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    serde_json::json!({ "checkpoint": path.display().to_string(), "training": meta.training })
}

/// Refuses to combine `path` with `first` unless both are networks of one kind, trained on
/// one dataset folder under one protocol.
fn check_same_kind(
    first: &Path,
    a: &CheckpointMeta,
    path: &Path,
    b: &CheckpointMeta,
    combine: Combine,
) -> Result<()> {
    let data = |m: &CheckpointMeta, k: &str| m.data.get(k).cloned().unwrap_or_default();
    let differs = [
        ("model config", a.config != b.config),
        ("skeleton layout", a.layout != b.layout),
        ("classes", a.labels != b.labels),
        ("frame rate", a.fps != b.fps),
        ("dataset", data(a, "dataset") != data(b, "dataset")),
        ("data folder", data(a, "root") != data(b, "root")),
        ("protocol", data(a, "protocol") != data(b, "protocol")),
    ];
    let what: Vec<&str> = differs
        .iter()
        .filter(|(_, d)| *d)
        .map(|(name, _)| *name)
        .collect();
    if what.is_empty() {
        Ok(())
    } else {
        Err(ModelError::checkpoint(
            path,
            format!(
                "cannot be {} with {}: they differ in {}",
                match combine {
                    Combine::Soup => "averaged",
                    Combine::Ensemble => "put in an ensemble",
                },
                first.display(),
                what.join(", ")
            ),
        ))
    }
}

/// A running sum of networks' weights (f64) and how many it holds: the epochs of one run
/// (`TrainOptions::average_from`, whose resume state keeps the sums) or the runs of a soup.
#[derive(Clone)]
pub(crate) struct WeightAverage {
    sums: Vec<(String, Vec<usize>, Vec<f64>)>,
    pub(crate) epochs: usize,
}

impl WeightAverage {
    /// Adds `model`'s weights (starting the sum when there is none).
    pub(crate) fn add(average: &mut Option<WeightAverage>, model: &TopoFormer) {
        let weights = checkpoint::weights(model);
        match average {
            None => {
                *average = Some(WeightAverage {
                    sums: weights
                        .into_iter()
                        .map(|(name, shape, v)| {
                            (name, shape, v.iter().map(|&x| f64::from(x)).collect())
                        })
                        .collect(),
                    epochs: 1,
                })
            }
            Some(avg) => {
                for ((_, _, sum), (_, _, v)) in avg.sums.iter_mut().zip(weights) {
                    for (s, x) in sum.iter_mut().zip(v) {
                        *s += f64::from(x);
                    }
                }
                avg.epochs += 1;
            }
        }
    }

    /// The sums, flat, as little-endian f64 bytes (the resume state's file).
    pub(crate) fn to_bytes(&self) -> Vec<u8> {
        self.sums
            .iter()
            .flat_map(|(_, _, sum)| sum.iter().flat_map(|s| s.to_le_bytes()))
            .collect()
    }

    /// The sums read back from [`WeightAverage::to_bytes`], laid out as `model`'s weights.
    pub(crate) fn from_bytes(
        bytes: &[u8],
        epochs: usize,
        model: &TopoFormer,
    ) -> Option<WeightAverage> {
        let layout = checkpoint::weights(model);
        let total: usize = layout.iter().map(|(_, _, v)| v.len()).sum();
        if bytes.len() != total * 8 {
            return None;
        }
        let mut values = bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap_or_default()));
        let sums = layout
            .into_iter()
            .map(|(name, shape, v)| (name, shape, values.by_ref().take(v.len()).collect()))
            .collect();
        Some(WeightAverage { sums, epochs })
    }

    /// `model` carrying the mean weights.
    pub(crate) fn model(&self, model: TopoFormer, device: &Device) -> Result<TopoFormer> {
        let n = self.epochs as f64;
        let mean = self
            .sums
            .iter()
            .map(|(name, shape, sum)| {
                let values = sum.iter().map(|s| (s / n) as f32).collect();
                (name.clone(), (shape.clone(), values))
            })
            .collect();
        checkpoint::with_weights(model, &mean, device)
    }
}
