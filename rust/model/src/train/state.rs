//! The files a run writes besides its checkpoint: the resume state (model and optimizer
//! burnpacks, the weight average, `state.json`), the checkpoint's `training` metadata, the
//! JSONL log, and the removal of a killed run's temporaries.

use std::io::Write;
use std::path::Path;

use burn::module::Module;
use serde::{Deserialize, Serialize};

use super::batches::SplitMix;
use super::options::{EpochRecord, Outputs, TrainOptions};
use super::resume::TrainedOn;
use crate::checkpoint::write_atomic;
use crate::config::TopoFormerConfig;
use crate::error::{ModelError, Result};
use crate::network::TopoFormer;
use crate::soup::WeightAverage;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct ResumeState {
    pub(super) config: TopoFormerConfig,
    pub(super) options: TrainOptions,
    /// Absent from states written before it was recorded: such a state is refused, since
    /// nothing says it was written for the same data.
    #[serde(default)]
    pub(super) trained_on: Option<TrainedOn>,
    pub(super) epochs_done: usize,
    pub(super) steps_done: usize,
    pub(super) rng: SplitMix,
    pub(super) elapsed_s: f64,
    pub(super) model_file: String,
    pub(super) optim_file: String,
    pub(super) history: Vec<EpochRecord>,
    /// The running sums of [`TrainOptions::average_from`] once averaging has begun: a file
    /// of the sums (f64, little-endian, in the order and shapes of the model's weights)
    /// and how many epochs they hold.
    #[serde(default)]
    pub(super) average: Option<AverageFile>,
    /// A run stopped inside an epoch (by `max_steps`): where, so that a resume finishes that
    /// epoch with the batches it began, as an uninterrupted run would. Absent when the
    /// state is at the end of epoch `epochs_done`.
    #[serde(default)]
    pub(super) partial: Option<PartialEpoch>,
    /// The CPU backend the run computed on (`training.backend` of its checkpoints), when the
    /// caller named one: another backend's arithmetic gives other weights, so a resume on
    /// one is refused like another option. Absent from states written before it was kept.
    #[serde(default)]
    pub(super) backend: Option<String>,
}

/// The epoch a run stopped in ([`ResumeState::partial`]): its 0-based index, its batches
/// (item and window, in order), how many of them were trained, and their summed loss.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct PartialEpoch {
    pub(super) epoch: usize,
    pub(super) order: Vec<(usize, (usize, usize))>,
    pub(super) steps: usize,
    pub(super) loss_sum: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct AverageFile {
    pub(super) file: String,
    pub(super) epochs: usize,
}

/// The training options of the resume state in `state` (a run's `<stem>.state/` folder).
pub fn saved_options(state: &Path) -> Result<TrainOptions> {
    let file = state.join("state.json");
    let text = std::fs::read_to_string(&file).map_err(|e| ModelError::io(&file, e))?;
    let st: ResumeState = serde_json::from_str(&text)
        .map_err(|e| ModelError::resume_state(&file, format!("does not parse: {e}")))?;
    Ok(st.options)
}

/// How far the run whose resume state is in `state` got: what `--resume` continues from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SavedProgress {
    /// Epochs finished.
    pub epochs_done: usize,
    /// Epochs the run was started for (`--epochs`).
    pub epochs: usize,
    /// Steps done of epoch `epochs_done + 1`, when the run stopped inside it (`max_steps`).
    pub steps_into_epoch: Option<usize>,
}

/// The progress recorded in the resume state in `state` (a run's `<stem>.state/` folder).
pub fn saved_progress(state: &Path) -> Result<SavedProgress> {
    let file = state.join("state.json");
    let text = std::fs::read_to_string(&file).map_err(|e| ModelError::io(&file, e))?;
    let st: ResumeState = serde_json::from_str(&text)
        .map_err(|e| ModelError::resume_state(&file, format!("does not parse: {e}")))?;
    Ok(SavedProgress {
        epochs_done: st.epochs_done,
        epochs: st.options.epochs,
        steps_into_epoch: st.partial.map(|p| p.steps),
    })
}

pub(super) fn training_meta(
    base: &serde_json::Value,
    options: &TrainOptions,
    history: &[EpochRecord],
    steps: usize,
    elapsed: f64,
) -> serde_json::Value {
    let mut v = match base {
        serde_json::Value::Object(m) => m.clone(),
        _ => serde_json::Map::new(),
    };
    v.insert(
        "options".into(),
        serde_json::to_value(options).unwrap_or_default(),
    );
    v.insert("epochs_done".into(), history.len().into());
    v.insert("steps".into(), steps.into());
    v.insert("elapsed_s".into(), elapsed.into());
    if let Some(last) = history.last() {
        v.insert(
            "last_epoch".into(),
            serde_json::to_value(last).unwrap_or_default(),
        );
    }
    serde_json::Value::Object(v)
}

/// Removes the temporary files a killed run of these outputs left half-written: in the
/// resume state's folder, every one; beside the checkpoint and the log, theirs (that folder
/// may hold other runs' outputs, written at the same time).
pub(super) fn remove_stale_temporaries(outputs: &Outputs) {
    use topoformer_core::files::remove_stale_temporaries as remove;
    remove(&outputs.state, None);
    for file in [&outputs.checkpoint, &outputs.log] {
        let dir = match file.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        if let Some(name) = file.file_name().and_then(|n| n.to_str()) {
            remove(dir, Some(name));
        }
    }
}

pub(super) fn append_jsonl(path: &Path, record: &EpochRecord) -> Result<()> {
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
    }
    let line = serde_json::to_string(record).map_err(|e| ModelError::Config(e.to_string()))?;
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| ModelError::io(path, e))?;
    writeln!(f, "{line}").map_err(|e| ModelError::io(path, e))
}

/// Writes `records` as the whole JSONL log, atomically.
pub(super) fn write_jsonl(path: &Path, records: &[EpochRecord]) -> Result<()> {
    let mut text = String::new();
    for record in records {
        text.push_str(
            &serde_json::to_string(record).map_err(|e| ModelError::Config(e.to_string()))?,
        );
        text.push('\n');
    }
    write_atomic(path, text.as_bytes())
}

pub(super) fn save_state(
    outputs: &Outputs,
    model: &TopoFormer,
    optim: &burn::optim::ModuleOptimizer,
    state: ResumeState,
    average: Option<&WeightAverage>,
) -> Result<()> {
    let dir = &outputs.state;
    std::fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
    let model_bytes = model
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| ModelError::resume_state(dir, e.to_string()))?;
    write_atomic(&dir.join(&state.model_file), &model_bytes)?;
    let optim_bytes = optim
        .into_bytes()
        .map_err(|e| ModelError::resume_state(dir, e.to_string()))?;
    write_atomic(&dir.join(&state.optim_file), &optim_bytes)?;
    if let (Some(avg), Some(file)) = (average, &state.average) {
        write_atomic(&dir.join(&file.file), &avg.to_bytes())?;
    }
    let json = serde_json::to_vec_pretty(&state).map_err(|e| ModelError::Config(e.to_string()))?;
    write_atomic(&dir.join("state.json"), &json)?;
    // Older state files are no longer referenced.
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            let average_file = state.average.as_ref().map(|a| a.file.as_str());
            if (name.starts_with("model-")
                || name.starts_with("optim-")
                || name.starts_with("average-"))
                && name != state.model_file
                && name != state.optim_file
                && Some(name.as_str()) != average_file
            {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    Ok(())
}
