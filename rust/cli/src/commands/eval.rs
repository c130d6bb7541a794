//! `topoformer eval`: the paper's tables (AME at horizons with counts, whole-sequence AME,
//! JME, AIF) for checkpoints, their decoding modes and four baselines, on a protocol's test
//! sequences; printed, and written as markdown and JSON.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use ndarray::Array3;
use topoformer_core::body::{bone_lengths, with_bone_lengths};
use topoformer_core::datasets::interchange;
use topoformer_core::datasets::protocol::{action_counts, some_ids};
use topoformer_core::datasets::{Protocol, Sequence};
use topoformer_core::floor::on_floor_of;
use topoformer_core::interaction::PREDICTED_SOURCE;
use topoformer_core::{Interaction, Layout};
use topoformer_model::checkpoint::{self, CheckpointMeta, Precision};
use topoformer_model::data::{load_protocol, ProtocolData};
use topoformer_model::evaluate::{
    markdown, score, ClassPose, ClassPoseBaseline, MeanPoseBaseline, MethodResult, MirrorBaseline,
};
use topoformer_model::{CpuBackend, Decoding, Predictor};

use super::{refuse_overwriting_inputs, same_file, write_output, ProtocolArg};

pub(crate) mod coverage;

use coverage::UntestedClass;

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder.
    #[arg(long)]
    pub data: PathBuf,
    #[command(flatten)]
    pub protocol: ProtocolArg,
    /// A checkpoint to evaluate, optionally named: `NAME=PATH`. Repeatable.
    #[arg(long = "checkpoint", short = 'c')]
    pub checkpoints: Vec<String>,
    /// Decoding modes evaluated.
    // The full path makes clap take one value (the list of modes it names), not many.
    #[arg(long, default_value = "both", value_parser = super::values::decodings())]
    pub decoding: ::std::vec::Vec<Decoding>,
    /// Skip the baselines (mean training pose, class mean and median pose, mirrored leader).
    #[arg(long)]
    pub no_baselines: bool,
    /// Write the tables as markdown here.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Write every figure as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the first checkpoint again, with these evaluation figures in its metadata
    /// (e.g. the shipped model under models/).
    #[arg(long)]
    pub export: Option<PathBuf>,
    /// Store the exported checkpoint's weights as f16 (with --export, the only file it
    /// applies to: without it clap refuses the flag rather than ignoring it).
    #[arg(long, requires = "export")]
    pub f16: bool,
    /// Default decoding of the exported checkpoint (default: the one with the lower
    /// whole-sequence AME).
    #[arg(long, value_parser = super::values::decoding())]
    pub export_decoding: Option<Decoding>,
    /// CPU backend (default: this build's default).
    #[arg(long, value_parser = super::values::backend())]
    pub backend: Option<CpuBackend>,
    /// Also score every method with its prediction carried over to the test follower's own
    /// body (median bone lengths; bone directions kept): how much of the error is the body.
    /// This gives the methods ground-truth information, so those rows are marked.
    #[arg(long)]
    pub follower_body: bool,
    /// Horizons in seconds, comma-separated and increasing (default: the paper's
    /// 0.2,0.6,1.0,1.4,2.0,2.4,2.8,3.2,3.6,4.0); e.g. 0.2,0.6,1.0,1.4,2.0,2.4,2.8,3.0 for
    /// CHI3D's Table 2.
    #[arg(long, value_name = "S,S,…", allow_negative_numbers = true)]
    pub horizons: Option<String>,
    /// Write every row's predictions here, one interchange take per test sequence:
    /// DIR/<row's folder>/<sequence id>.json (the leader as evaluated, the predicted
    /// follower, marked as predicted), and the test sequences as scored under
    /// DIR/ground-truth/. Refused inside --data.
    #[arg(long, value_name = "DIR")]
    pub export_predictions: Option<PathBuf>,
    /// Also score every checkpoint with its follower put on the leader's floor, as
    /// `topoformer predict`, Python and the add-on do by default (one vertical shift per
    /// sequence; with --follower-body, after the body). Without it the network is measured
    /// at its own height, as trained.
    #[arg(long)]
    pub floor_contact: bool,
}

/// The suffix of a row whose predictions were put on the leader's floor (`--floor-contact`).
const ON_FLOOR: &str = " — on the leader's floor";

/// `predictions` put on the floors of their test leaders.
fn on_leaders_floors(test: &[Sequence], predictions: &[Array3<f32>]) -> Result<Vec<Array3<f32>>> {
    test.iter()
        .zip(predictions)
        .map(|(s, p)| Ok(on_floor_of(p.view(), s.interaction.leader.view())?))
        .collect()
}

/// The results of one checkpoint per decoding mode.
type ModeResults = Vec<(Decoding, MethodResult)>;

/// The suffix of a row whose predictions were given the test follower's body.
const BODY_GIVEN: &str = " — follower's body given";

/// Each test follower's own body (median bone lengths), for `--follower-body`.
fn followers_bodies(layout: &Layout, test: &[Sequence]) -> Result<Vec<Vec<f32>>> {
    test.iter()
        .map(|s| {
            bone_lengths(layout, s.interaction.follower.view())
                .with_context(|| format!("measuring the follower of {}", s.id))
        })
        .collect()
}

/// `predictions` carried over to the bodies of their test followers.
fn on_bodies(
    layout: &Layout,
    bodies: &[Vec<f32>],
    predictions: &[Array3<f32>],
) -> Result<Vec<Array3<f32>>> {
    bodies
        .iter()
        .zip(predictions)
        .map(|(body, p)| Ok(with_bone_lengths(layout, p.view(), body)?))
        .collect()
}

/// The checkpoints of `-c`, each with its name.
type CheckpointSpecs = Vec<(String, PathBuf)>;

/// The checkpoints of `-c`: `NAME=PATH` or `PATH` (named by its stem), with every name
/// distinct, since the names are the rows of the tables.
fn checkpoint_specs(specs: &[String]) -> Result<CheckpointSpecs> {
    let mut out: Vec<(String, PathBuf)> = Vec::new();
    for spec in specs {
        let (name, path) = match spec.split_once('=') {
            Some((n, p)) => (n.trim().to_string(), PathBuf::from(p)),
            None => {
                let p = PathBuf::from(spec);
                let n = p
                    .file_stem()
                    .map(|s| s.to_string_lossy().to_string())
                    .unwrap_or_else(|| spec.clone());
                (n, p)
            }
        };
        if name.is_empty() {
            bail!("--checkpoint {spec:?}: the name before '=' is empty (NAME=PATH)");
        }
        if path.as_os_str().is_empty() {
            bail!("--checkpoint {spec:?}: no file after '=' (NAME=PATH)");
        }
        if let Some((_, other)) = out.iter().find(|(n, _)| *n == name) {
            bail!(
                "--checkpoint {spec:?}: the name {name:?} is already that of {}; name each \
                 checkpoint differently (NAME=PATH)",
                other.display()
            );
        }
        out.push((name, path));
    }
    Ok(out)
}

/// Why a protocol's test part is empty, and what would fill it.
fn why_no_test(data: &ProtocolData, protocol: Protocol) -> String {
    match protocol {
        Protocol::TakesCrossTrial => {
            let counts = action_counts(&data.train);
            let listed: Vec<String> = counts.iter().map(|(a, n)| format!("{a} ×{n}")).collect();
            format!(
                "the 7:3 rule tests a class's later takes, from 2 takes of the class on; the \
                 folder has {} (give a class at least 2 takes)",
                listed.join(", ")
            )
        }
        _ => format!(
            "the protocol puts {} sequences in training and none in testing",
            data.train.len()
        ),
    }
}

/// Why a checkpoint's figures may be flattered: test sequences it trained on.
#[derive(Debug, Clone, PartialEq)]
struct Leakage {
    /// The note printed on stderr.
    note: String,
    /// The test ids it recorded training on; empty when only "may have" is known (older
    /// checkpoints, another split or folder).
    ids: Vec<String>,
}

impl Leakage {
    /// The footnote under the tables, for the rows of checkpoint `name` (marked `†`).
    fn footnote(&self, name: &str, tests: usize) -> String {
        if self.ids.is_empty() {
            format!(
                "† {name}: may have been trained on test sequences: it {}",
                self.note
            )
        } else {
            let ids: Vec<&str> = self.ids.iter().map(String::as_str).collect();
            format!(
                "† {name}: trained on {} of the {tests} test sequences ({})",
                self.ids.len(),
                some_ids(&ids)
            )
        }
    }

    /// The `trained_on_test` field of each of its rows in the JSON report: the count and
    /// ids when known (`sequences` is null when not), with the note.
    fn json(&self, tests: usize) -> serde_json::Value {
        serde_json::json!({
            "sequences": (!self.ids.is_empty()).then_some(self.ids.len()),
            "of": tests,
            "ids": self.ids,
            "note": self.note,
        })
    }
}

/// Refuses a checkpoint `-c name=path` whose layout or classes do not fit the test data
/// (naming it and the classes it lacks), and tells when it was trained on another folder or
/// protocol than the one evaluated: the test sequences may then have been trained on. The
/// note is returned, for stderr and for the tables and the JSON to mark its rows: the files
/// people paste into reports must carry it, not only the terminal.
fn check_checkpoint_fits(
    name: &str,
    path: &Path,
    data: &ProtocolData,
    data_root: &Path,
    protocol: Protocol,
) -> Result<(Option<Leakage>, CheckpointMeta)> {
    let meta = checkpoint::read_meta(path)
        .with_context(|| format!("-c {name}={}: reading the checkpoint", path.display()))?;
    if meta.layout != data.layout {
        // The data can be brought to the model's layout, but that is another test set than
        // the dataset's protocol defines: the user decides, eval does not do it silently.
        let hint = if topoformer_core::retarget::can_retarget(data.layout, meta.layout) {
            format!(
                ": to evaluate it on these takes retargeted, `topoformer convert FILE --layout \
                 {} --action CLASS -o TAKES/GROUP/NAME.json` each into a takes folder \
                 (docs/formats.md, \"Retargeting\") and evaluate on that",
                meta.layout
            )
        } else {
            String::new()
        };
        bail!(
            "-c {name}={}: the model is for layout {}, the data is {}{hint}",
            path.display(),
            meta.layout,
            data.layout
        );
    }
    let missing: BTreeSet<&str> = data
        .test
        .iter()
        .map(|s| s.interaction.action.as_str())
        .filter(|a| !meta.labels.iter().any(|l| l == a))
        .collect();
    if !missing.is_empty() {
        let missing: Vec<String> = missing.iter().map(|a| format!("'{a}'")).collect();
        bail!(
            "-c {name}={}: the checkpoint's classes ({}) lack {} of the test sequences of {}: \
             evaluate it on data of its own classes",
            path.display(),
            meta.labels.join(", "),
            missing.join(", "),
            data_root.display()
        );
    }
    let train_ids: Vec<&str> = data.train.iter().map(|s| s.id.as_str()).collect();
    let test_ids: Vec<&str> = data.test.iter().map(|s| s.id.as_str()).collect();
    let leakage = leakage_note(&meta.data, &train_ids, &test_ids, data_root, protocol);
    Ok((leakage, meta))
}

/// Why some test sequences (`test_ids`, of `data_root` under `protocol`, whose training part
/// is `train_ids`) may have been trained on by a checkpoint whose `meta.data` is `stored`,
/// or `None` when nothing says so. What the checkpoint recorded decides, most telling first:
/// - its training ids (`train_ids`, checkpoints since this check): a test id among them;
/// - on the same dataset and protocol, its validation ids and training count (older
///   checkpoints): the same split of the same data puts every validation id in the
///   training part, and as many training sequences there as it had (twice as many with
///   `--mirror`); anything else is another split, or data changed since;
/// - otherwise the data folder (only when it can be resolved: a relative one is relative to
///   where training ran) and the protocol.
fn leakage_note(
    stored: &serde_json::Value,
    train_ids: &[&str],
    test_ids: &[&str],
    data_root: &Path,
    protocol: Protocol,
) -> Option<Leakage> {
    let ids = |key: &str| -> Option<Vec<&str>> {
        stored
            .get(key)?
            .as_array()?
            .iter()
            .map(|v| v.as_str())
            .collect()
    };
    let stored_dataset = stored.get("dataset").and_then(|d| d.as_str());
    let stored_root = stored
        .get("root")
        .and_then(|r| r.as_str())
        .map(PathBuf::from);
    let stored_protocol = stored
        .get("protocol")
        .and_then(|p| serde_json::from_value::<Protocol>(p.clone()).ok());
    let same_dataset = stored_dataset.is_none_or(|d| d == protocol.dataset().as_str());
    let here = format!("{} under {protocol}", data_root.display());
    if let (true, Some(trained)) = (same_dataset, ids("train_ids")) {
        let trained: BTreeSet<&str> = trained.into_iter().collect();
        let shared: Vec<&str> = test_ids
            .iter()
            .copied()
            .filter(|id| trained.contains(id))
            .collect();
        return (!shared.is_empty()).then(|| Leakage {
            note: format!(
                "was trained on sequences with the ids of {} of the {} test sequences of {here} \
                 ({}): if they are the same takes, those were trained on",
                shared.len(),
                test_ids.len(),
                some_ids(&shared)
            ),
            ids: shared.iter().map(|id| id.to_string()).collect(),
        });
    }
    if same_dataset && stored_protocol == Some(protocol) {
        if let Some(validation) = ids("validation_sequences") {
            let training: BTreeSet<&str> = train_ids.iter().copied().collect();
            let tested: BTreeSet<&str> = test_ids.iter().copied().collect();
            let in_test: Vec<&str> = validation
                .iter()
                .copied()
                .filter(|id| tested.contains(id))
                .collect();
            let elsewhere: Vec<&str> = validation
                .iter()
                .copied()
                .filter(|id| !training.contains(id) && !tested.contains(id))
                .collect();
            let expected = train_ids.len().saturating_sub(validation.len());
            let count = stored.get("train_sequences").and_then(|n| n.as_u64());
            let count_fits = count.is_none_or(|n| {
                usize::try_from(n).is_ok_and(|n| n == expected || n == 2 * expected)
            });
            let why = if !in_test.is_empty() {
                format!(
                    "validated on {} of the test sequences of {here} ({})",
                    in_test.len(),
                    some_ids(&in_test)
                )
            } else if !elsewhere.is_empty() {
                format!(
                    "validated on sequences that {here} does not hold ({})",
                    some_ids(&elsewhere)
                )
            } else if !count_fits {
                format!(
                    "trained on {} sequences, but {here} has {expected} training sequences \
                     besides its validation ones (takes added or removed since?)",
                    count.unwrap_or_default()
                )
            } else {
                return None;
            };
            return Some(Leakage {
                note: format!(
                    "was {why}: it was trained on another split, and some test sequences may \
                     have been trained on"
                ),
                ids: Vec::new(),
            });
        }
    }
    let other_protocol = stored_protocol.is_some_and(|p| p != protocol);
    // A relative folder was relative to where training ran: resolved from here it names
    // another folder or none, so it tells nothing unless it exists from here.
    let other_root = stored_root.as_ref().is_some_and(|r| {
        match (std::fs::canonicalize(r), std::fs::canonicalize(data_root)) {
            (Ok(a), Ok(b)) => a != b,
            (Err(_), _) if r.is_relative() => false,
            (Err(_), Ok(b)) => r.as_path() != b,
            (_, Err(_)) => r.as_path() != data_root,
        }
    });
    (other_root || other_protocol).then(|| Leakage {
        note: format!(
            "was trained on {} under {}, and is evaluated on {here}: if they share sequences, \
             some test sequences may have been trained on",
            stored_root.map_or("?".into(), |r| r.display().to_string()),
            stored_protocol.map_or("?".into(), |p| p.to_string()),
        ),
        ids: Vec::new(),
    })
}

/// Where a row of the tables came from: the JSON report says it, and `--export-predictions`
/// writes the row's predictions under its folder.
struct RowSource {
    /// The checkpoint as given to `-c` and [`checkpoint_summary`] of its metadata; `None`
    /// for a baseline.
    checkpoint: Option<(PathBuf, serde_json::Value)>,
    /// The row's folder under `--export-predictions` ([`folder_name_problem`] holds for it).
    folder: String,
    /// How the predictions were made, for the `source` of each exported take.
    how: String,
}

/// The folder under `--export-predictions` of the test sequences as scored.
const GROUND_TRUTH_FOLDER: &str = "ground-truth";

/// The rows of the tables with where each came from, and where to export their
/// predictions.
struct Rows<'a> {
    results: Vec<MethodResult>,
    sources: Vec<RowSource>,
    /// The rows of each checkpoint that trained on test sequences.
    leaked: LeakedRows,
    /// `--export-predictions`, and the data and protocol the takes are of (for their
    /// `source`).
    export: Option<(&'a Path, &'a Path, Protocol)>,
}

impl Rows<'_> {
    /// With `--export-predictions`, writes the test sequences as scored (after the
    /// protocol's resampling and scaling), so that `topoformer metrics` compares each
    /// exported prediction with its truth.
    fn export_ground_truth(&self, test: &[Sequence]) -> Result<()> {
        if let Some((dir, data, _)) = self.export {
            let truth = dir.join(GROUND_TRUTH_FOLDER);
            for s in test {
                write_take(&truth, &s.id, &s.interaction, data)?;
            }
        }
        Ok(())
    }

    /// Adds the row `result`, scored on `tests` from `predictions`, exporting them when
    /// asked.
    fn add(
        &mut self,
        result: MethodResult,
        source: RowSource,
        tests: &[Sequence],
        predictions: &[Array3<f32>],
    ) -> Result<()> {
        if let Some((dir, data, protocol)) = self.export {
            let folder = dir.join(&source.folder);
            for (s, prediction) in tests.iter().zip(predictions) {
                let it = &s.interaction;
                let take = Interaction::new(
                    it.layout,
                    it.fps,
                    it.action.clone(),
                    format!(
                        "{PREDICTED_SOURCE}: topoformer eval {}, test sequence {} of {} under \
                         {protocol}",
                        source.how,
                        s.id,
                        data.display()
                    ),
                    it.leader.clone(),
                    prediction.clone(),
                )
                .with_context(|| format!("{}: the prediction of {}", result.name, s.id))?;
                write_take(&folder, &s.id, &take, data)?;
            }
        }
        self.results.push(result);
        self.sources.push(source);
        Ok(())
    }
}

/// Writes `take` as `<folder>/<id>.json`; an id is a relative path of plain names (as
/// every dataset's are), never one that climbs out of `folder`. A file that would land in
/// `data` is refused: [`check_prediction_export`] rules that out by the names, this by
/// where the file really is (a folder on the way that is a link into the data).
fn write_take(folder: &Path, id: &str, take: &Interaction, data: &Path) -> Result<()> {
    let plain = !id.is_empty()
        && Path::new(id)
            .components()
            .all(|c| matches!(c, std::path::Component::Normal(_)));
    if !plain {
        bail!("--export-predictions: the test sequence id {id:?} is not a relative path");
    }
    let path = folder.join(format!("{id}.json"));
    if topoformer_core::files::relative_inside(data, &path).is_some() {
        bail!(
            "--export-predictions: {} would be written inside --data {}; write the \
             predictions outside it",
            path.display(),
            data.display()
        );
    }
    interchange::write(&path, take).with_context(|| format!("writing {}", path.display()))
}

/// Why `folder` cannot be the name of a folder that reports are shared in (Linux, macOS and
/// Windows alike), or `None` when it can: the names of `--export-predictions`' folders are
/// the rows', which users choose (`-c NAME=PATH`).
fn folder_name_problem(folder: &str) -> Option<&'static str> {
    const WINDOWS_RESERVED: [&str; 4] = ["con", "prn", "aux", "nul"];
    let stem = folder.split('.').next().unwrap_or_default().to_lowercase();
    let numbered_device = (stem.starts_with("com") || stem.starts_with("lpt"))
        && stem.len() == 4
        && stem[3..].chars().all(|c| c.is_ascii_digit());
    if folder.is_empty() {
        Some("it is empty")
    } else if folder.contains(['/', '\\']) {
        Some("it holds a path separator, / or \\")
    } else if folder.starts_with('.') {
        Some("a name beginning with '.' is hidden, or climbs out of the folder")
    } else if folder.chars().any(char::is_control) {
        Some("it holds a control character")
    } else if folder.contains(['<', '>', ':', '"', '|', '?', '*']) {
        Some("Windows refuses the characters < > : \" | ? * in names")
    } else if folder.ends_with([' ', '.']) {
        Some("Windows drops a trailing space or dot")
    } else if WINDOWS_RESERVED.contains(&stem.as_str()) || numbered_device {
        Some("Windows reserves it for a device")
    } else {
        None
    }
}

/// The `--export-predictions` folder of the rows of checkpoint `name` in decoding `mode`,
/// with `variant` (`""`, `-follower-body`, …).
fn checkpoint_folder(name: &str, mode: Decoding, variant: &str) -> String {
    format!("{name}-{}{variant}", mode.as_str())
}

/// The folder suffixes of the rows with the follower's body given and on the leader's
/// floor.
const BODY_FOLDER: &str = "-follower-body";
const FLOOR_FOLDER: &str = "-on-leaders-floor";

/// Refuses, before any work, a `--export-predictions` that cannot hold the predictions: a
/// file, a folder inside `--data` (its takes would be mixed with the dataset's, and in a
/// takes folder read as takes), one that takes no new file, or checkpoint names that
/// cannot name the folders (or name one folder on a file system that ignores case).
fn check_prediction_export(
    dir: &Path,
    data: &Path,
    checkpoints: &[(String, PathBuf)],
) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        bail!(
            "--export-predictions {}: is a file; give a folder (it is created when missing)",
            dir.display()
        );
    }
    if topoformer_core::files::relative_inside(data, dir).is_some() {
        bail!(
            "--export-predictions {}: the folder is inside --data {}, where the predictions \
             would be mixed with the dataset's sequences (and in a takes folder read as \
             takes); write them outside it",
            dir.display(),
            data.display()
        );
    }
    // The data inside one of the folders written (`--export-predictions .` from where the
    // data folder is named `ground-truth`, or after a row) would take the takes written.
    // (The data being the folder itself was refused above.)
    let first_folder = topoformer_core::files::relative_inside(dir, data).and_then(|within| {
        within
            .components()
            .next()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
    });
    if let Some(first) = first_folder {
        let written = first == GROUND_TRUTH_FOLDER
            || first.starts_with("baseline-")
            || checkpoints
                .iter()
                .any(|(name, _)| first.starts_with(&format!("{name}-")));
        if written {
            bail!(
                "--export-predictions {}: --data {} is inside {first}, one of the folders it \
                 writes; give a folder that does not hold the data there",
                dir.display(),
                data.display()
            );
        }
    }
    super::check_can_write_folder("--export-predictions", dir)?;
    let mut folders: Vec<(String, &str)> = Vec::new();
    for (name, _) in checkpoints {
        let folder = checkpoint_folder(name, Decoding::Parallel, "");
        if let Some(why) = folder_name_problem(&folder) {
            bail!(
                "--checkpoint {name}=…: with --export-predictions the name is that of a \
                 folder ({folder}, …), and it cannot be: {why}; give -c another NAME=PATH"
            );
        }
        if let Some((_, other)) = folders
            .iter()
            .find(|(f, _)| f.eq_ignore_ascii_case(&folder))
        {
            bail!(
                "--checkpoint {name}=…: its --export-predictions folders would be those of \
                 -c {other} on a file system that ignores case (macOS, Windows); name them \
                 apart by more than case"
            );
        }
        folders.push((folder, name));
    }
    Ok(())
}

/// What a JSON row records of its checkpoint's metadata: the ablation (for a soup or an
/// ensemble, its members' — one name when they agree, else the list), the network's
/// configuration, the default decoding, the data it was trained on (without the ids) and
/// the training command.
fn checkpoint_summary(meta: &CheckpointMeta) -> serde_json::Value {
    fn ablations(training: &serde_json::Value, out: &mut BTreeSet<String>) {
        if let Some(a) = training["ablation"].as_str() {
            out.insert(a.to_string());
        }
        for key in ["soup_of", "ensemble_of"] {
            for member in training[key].as_array().into_iter().flatten() {
                ablations(&member["training"], out);
            }
        }
    }
    let mut found = BTreeSet::new();
    ablations(&meta.training, &mut found);
    let ablation = match found.len() {
        0 => serde_json::Value::Null,
        1 => found.into_iter().next().into(),
        _ => found.into_iter().collect::<Vec<_>>().into(),
    };
    let data = &meta.data;
    serde_json::json!({
        "ablation": ablation,
        "config": meta.config,
        "decoding": meta.decoding.as_str(),
        "labels": meta.labels,
        "fps": meta.fps,
        "data": {
            "dataset": data["dataset"],
            "protocol": data["protocol"],
            "train_sequences": data["train_sequences"],
            "mirrored": data["mirrored"],
            "role_swapped_classes": data["role_swapped_classes"],
        },
        "command": meta.training["command"],
    })
}

/// Adds to each JSON row where it came from: `checkpoint` (the file as given to `-c`, null
/// for a baseline) with `checkpoint_summary`, and `predictions` (its folder under
/// `--export-predictions`, when given).
fn add_sources(rows: &mut serde_json::Value, sources: &[RowSource], export: Option<&Path>) {
    let Some(rows) = rows.as_array_mut() else {
        return;
    };
    for (row, source) in rows.iter_mut().zip(sources) {
        let Some(fields) = row.as_object_mut() else {
            continue;
        };
        let (path, summary) = match &source.checkpoint {
            Some((path, summary)) => (path.display().to_string().into(), summary.clone()),
            None => (serde_json::Value::Null, serde_json::Value::Null),
        };
        fields.insert("checkpoint".into(), path);
        fields.insert("checkpoint_summary".into(), summary);
        if let Some(dir) = export {
            let folder = dir.join(&source.folder).display().to_string();
            fields.insert("predictions".into(), folder.into());
        }
    }
}

/// The rows of each checkpoint that trained on test sequences (every row of it: each mode,
/// body and floor variant), its name and why.
type LeakedRows = Vec<(std::ops::Range<usize>, String, Leakage)>;

/// The `note:` lines of one evaluation, kept for the JSON report: on a terminal they scroll
/// by, and the report is what gets pasted elsewhere.
#[derive(Default)]
struct Notes(Vec<String>);

impl Notes {
    fn say(&mut self, note: String) {
        eprintln!("note: {note}");
        self.0.push(note);
    }
}

pub fn run(args: Args) -> Result<()> {
    let (checkpoints, horizons) = check_arguments(&args)?;
    let protocol = args.protocol.resolve(&args.data)?;
    refuse_writing_into_data(&args, protocol)?;
    let backend = match args.backend {
        Some(b) => b,
        None => CpuBackend::default_backend()?,
    };
    let mut notes = Notes::default();
    let data = load_test_data(&args, protocol, &horizons, &mut notes)?;
    let untested = note_untested_classes(&data, protocol, &horizons, &mut notes);
    let checkpoints = load_checkpoints(
        checkpoints,
        &data,
        &args.data,
        protocol,
        backend,
        &mut notes,
    )?;
    let scoring = Scoring {
        test: &data.test,
        layout: data.layout.layout(),
        horizons: &horizons,
        bodies: args
            .follower_body
            .then(|| followers_bodies(data.layout.layout(), &data.test))
            .transpose()?,
        floor_contact: args.floor_contact,
    };
    let mut rows = Rows {
        results: Vec::new(),
        sources: Vec::new(),
        leaked: LeakedRows::new(),
        export: args
            .export_predictions
            .as_deref()
            .map(|dir| (dir, args.data.as_path(), protocol)),
    };
    rows.export_ground_truth(&data.test)?;
    let mut per_checkpoint: Vec<(String, PathBuf, ModeResults)> = Vec::new();
    for checkpoint in checkpoints {
        let first_row = rows.results.len();
        let mine =
            evaluate_checkpoint(&scoring, &checkpoint, &args.decoding, &mut rows, &mut notes)?;
        if let Some(l) = checkpoint.leakage {
            let range = first_row..rows.results.len();
            rows.leaked.push((range, checkpoint.name.clone(), l));
        }
        per_checkpoint.push((checkpoint.name, checkpoint.path, mine));
    }
    if !args.no_baselines {
        evaluate_baselines(&scoring, &data.train, &mut rows, &mut notes)?;
    }
    if rows.results.is_empty() {
        bail!("nothing to evaluate: give --checkpoint or drop --no-baselines");
    }
    write_reports(&args, protocol, &data, &horizons, &rows, &notes, &untested)?;
    if let Some(out) = &args.export {
        let tests = data.test.len();
        export_checkpoint(
            &args,
            out,
            backend,
            per_checkpoint.first(),
            &rows.leaked,
            protocol,
            tests,
        )?;
    }
    Ok(())
}

/// The files `--markdown`, `--json` and `--export` write, with their options.
fn outputs(args: &Args) -> Vec<(&'static str, &PathBuf)> {
    [
        ("--markdown", &args.markdown),
        ("--json", &args.json),
        ("--export", &args.export),
    ]
    .into_iter()
    .filter_map(|(o, p)| p.as_ref().map(|p| (o, p)))
    .collect()
}

/// Checks every argument that can be checked without the data (the evaluation can take
/// minutes, and a typo should not cost them), giving the checkpoints of `-c` and the
/// horizons.
fn check_arguments(args: &Args) -> Result<(CheckpointSpecs, Vec<f32>)> {
    let checkpoints = checkpoint_specs(&args.checkpoints)?;
    if checkpoints.is_empty() && args.no_baselines {
        bail!("nothing to evaluate: give --checkpoint or drop --no-baselines");
    }
    let horizons = super::horizons(args.horizons.as_deref())?;
    if args.export.is_some() && checkpoints.is_empty() {
        bail!("--export needs a --checkpoint (it writes the first one again)");
    }
    if let Some(export) = &args.export {
        super::require_extension(
            "--export",
            export,
            "safetensors",
            "a checkpoint file name",
            None,
        )?;
    }
    if args.export_decoding.is_some() && args.export.is_none() {
        bail!("--export-decoding is the default decoding of the --export file; give --export");
    }
    let outputs = outputs(args);
    let inputs: Vec<(&str, &std::path::Path)> = checkpoints
        .iter()
        .map(|(_, p)| ("checkpoint", p.as_path()))
        .collect();
    for (i, (option, path)) in outputs.iter().enumerate() {
        topoformer_core::files::check_file_target(path)?;
        super::check_can_write(option, path)?;
        refuse_overwriting_inputs(option, path, &inputs)?;
        for (other, other_path) in &outputs[..i] {
            if path == other_path || same_file(path, other_path) {
                bail!(
                    "{other} and {option} both name {}: give each its own file",
                    path.display()
                );
            }
        }
    }
    if let Some(dir) = &args.export_predictions {
        check_prediction_export(dir, &args.data, &checkpoints)?;
    }
    Ok((checkpoints, horizons))
}

/// Refuses an output that is a file of the data `protocol` reads, or that lands in a takes
/// folder: `--json data/s01s02/01/001/skeleton_pos.txt` (or a take of a takes folder) would
/// be replaced by the report, destroying the dataset.
fn refuse_writing_into_data(args: &Args, protocol: Protocol) -> Result<()> {
    let data_files = topoformer_core::datasets::protocol::files_read(&args.data, protocol)
        .with_context(|| format!("listing {}", args.data.display()))?;
    let data_inputs: Vec<(&str, &std::path::Path)> = data_files
        .iter()
        .map(|p| ("--data file", p.as_path()))
        .collect();
    for (option, path) in outputs(args) {
        refuse_overwriting_inputs(option, path, &data_inputs)?;
        // A report saved among the takes is read as one next time, and, being no take,
        // makes `info`, `train` and `eval` refuse the folder: refused now, before minutes
        // of evaluating, rather than breaking the next run.
        if protocol.dataset() == topoformer_core::datasets::Dataset::Takes
            && topoformer_core::datasets::protocol::is_read_as_take(&args.data, path)
        {
            bail!(
                "{option} {}: the file would be inside the takes folder {}, where every .json \
                 file is read as a take, and the next train, eval or info would refuse the \
                 folder; write it outside the folder",
                path.display(),
                args.data.display()
            );
        }
    }
    Ok(())
}

/// Loads the data under `protocol` and refuses it when it has no test sequence or a
/// horizon is shorter than one of its frames, noting what else about the split and the
/// horizons the tables would not say.
fn load_test_data(
    args: &Args,
    protocol: Protocol,
    horizons: &[f32],
    notes: &mut Notes,
) -> Result<ProtocolData> {
    let data = load_protocol(&args.data, protocol)
        .with_context(|| format!("loading {}", args.data.display()))?;
    for note in topoformer_core::datasets::protocol::split_notes(
        &args.data,
        protocol,
        &data.train,
        &data.test,
    )
    .with_context(|| format!("listing {}", args.data.display()))?
    {
        notes.say(note);
    }
    if data.test.is_empty() {
        bail!(
            "no test sequence in {} under {protocol}: {}",
            args.data.display(),
            why_no_test(&data, protocol)
        );
    }
    super::check_horizons_at(horizons, data.test.iter().map(|s| s.interaction.fps))?;
    note_unreached_horizons(&data.test, horizons, notes);
    Ok(data)
}

/// A horizon past every test sequence gets a column of dashes and a count of 0: said once,
/// with the longest sequence, rather than left to be read off the tables.
fn note_unreached_horizons(test: &[Sequence], horizons: &[f32], notes: &mut Notes) {
    let lengths: Vec<(usize, f32)> = test
        .iter()
        .map(|s| (s.interaction.frames(), s.interaction.fps))
        .collect();
    let unreached = super::metrics::unreached_horizons(horizons, &lengths);
    if let Some(&(frames, fps)) = lengths
        .iter()
        .max_by(|a, b| (a.0 as f32 / a.1).total_cmp(&(b.0 as f32 / b.1)))
        .filter(|_| !unreached.is_empty())
    {
        notes.say(format!(
            "no test sequence reaches {}: the longest is {}; those columns are empty",
            super::metrics::horizons_named(&unreached),
            super::metrics::clip_length(frames, fps)
        ));
    }
}

/// Notes the classes the per-class figures leave out: those with training takes and no
/// test take (returned with their notes, which the markdown and JSON carry too), and those
/// whose test takes end before a later horizon.
fn note_untested_classes(
    data: &ProtocolData,
    protocol: Protocol,
    horizons: &[f32],
    notes: &mut Notes,
) -> Vec<(UntestedClass, String)> {
    let untested = coverage::untested_classes(&data.train, &data.test, protocol);
    let tested = action_counts(&data.test).len();
    let classes = tested + untested.len();
    let untested: Vec<(UntestedClass, String)> = untested
        .into_iter()
        .map(|class| {
            let note = coverage::untested_note(&class, protocol, tested, classes);
            (class, note)
        })
        .collect();
    for (_, note) in &untested {
        notes.say(note.clone());
    }
    if let Some(note) = coverage::dropping_out_note(&data.test, horizons) {
        notes.say(note);
    }
    untested
}

/// A checkpoint of `-c`, checked against the data and loaded.
struct Checkpoint {
    name: String,
    path: PathBuf,
    /// Why its figures may be flattered, when they may.
    leakage: Option<Leakage>,
    /// [`checkpoint_summary`] of its metadata.
    summary: serde_json::Value,
    predictor: Predictor,
}

/// Checks every checkpoint against the data, and loads it whole (a header that reads but
/// broken weights), before any of them is evaluated: a mismatch found after minutes of
/// predicting would waste them.
fn load_checkpoints(
    checkpoints: CheckpointSpecs,
    data: &ProtocolData,
    data_root: &Path,
    protocol: Protocol,
    backend: CpuBackend,
    notes: &mut Notes,
) -> Result<Vec<Checkpoint>> {
    checkpoints
        .into_iter()
        .map(|(name, path)| {
            let (leakage, meta) = check_checkpoint_fits(&name, &path, data, data_root, protocol)?;
            if let Some(l) = &leakage {
                notes.say(format!("-c {name} {}", l.note));
            }
            // The network at its own height; --floor-contact adds the rows with the floor
            // step.
            let predictor = Predictor::load_on(&path, backend)
                .with_context(|| format!("-c {name}={}: loading the checkpoint", path.display()))?
                .with_floor_contact(false);
            Ok(Checkpoint {
                summary: checkpoint_summary(&meta),
                name,
                path,
                leakage,
                predictor,
            })
        })
        .collect()
}

/// What every row is scored on and with.
struct Scoring<'a> {
    test: &'a [Sequence],
    layout: &'static Layout,
    horizons: &'a [f32],
    /// Each test follower's own body, with `--follower-body`.
    bodies: Option<Vec<Vec<f32>>>,
    floor_contact: bool,
}

/// A checkpoint's predictions as one of its rows scores them: as predicted, on the test
/// follower's body (`--follower-body`), on the leader's floor (`--floor-contact`), or both.
#[derive(Clone, Copy)]
struct Variant {
    body: bool,
    floor: bool,
}

/// How the rows given the follower's body and put on the leader's floor were made, for the
/// `source` of their exported takes.
const BODY_HOW: &str = ", on the test follower's own body (median bone lengths)";
const FLOOR_HOW: &str = ", on the leader's floor";

impl Variant {
    /// The variants asked for, the predictions as made first.
    fn asked(s: &Scoring) -> Vec<Variant> {
        let body = s.bodies.is_some();
        [(false, false), (true, false), (false, true), (true, true)]
            .into_iter()
            .filter(|&(b, f)| (!b || body) && (!f || s.floor_contact))
            .map(|(body, floor)| Variant { body, floor })
            .collect()
    }

    /// The row's name, after the checkpoint's and the mode's (`base`).
    fn row(self, base: &str) -> String {
        match (self.body, self.floor) {
            (false, false) => base.to_string(),
            (true, false) => format!("{base}{BODY_GIVEN}"),
            (false, true) => format!("{base}{ON_FLOOR}"),
            (true, true) => format!("{base}{BODY_GIVEN}, on the leader's floor"),
        }
    }

    /// The suffix of its folder under `--export-predictions`.
    fn folder(self) -> String {
        let body = if self.body { BODY_FOLDER } else { "" };
        let floor = if self.floor { FLOOR_FOLDER } else { "" };
        format!("{body}{floor}")
    }

    /// How it was made, after the mode.
    fn how(self) -> String {
        match (self.body, self.floor) {
            (false, false) => ", at the network's own height".to_string(),
            (body, floor) => {
                let body = if body { BODY_HOW } else { "" };
                let floor = if floor { FLOOR_HOW } else { "" };
                format!("{body}{floor}")
            }
        }
    }

    /// `predictions` as this variant scores them.
    fn apply(self, s: &Scoring, predictions: &[Array3<f32>]) -> Result<Vec<Array3<f32>>> {
        let mut out = predictions.to_vec();
        if let (true, Some(bodies)) = (self.body, &s.bodies) {
            out = on_bodies(s.layout, bodies, &out)?;
        }
        if self.floor {
            out = on_leaders_floors(s.test, &out)?;
        }
        Ok(out)
    }
}

/// Notes a checkpoint whose network learnt motion at another rate than the test sequences
/// are at: it is fed them resampled, as `predict`, Python and the add-on do, since at their
/// own rate it would see every motion faster or slower than it is.
fn note_other_rate(c: &Checkpoint, test: &[Sequence], notes: &mut Notes) {
    // Its layout was checked against the data by `check_checkpoint_fits` (the same
    // metadata, parsed the same way).
    let fps = c.predictor.fps();
    let rates: BTreeSet<String> = test
        .iter()
        .filter(|s| (s.interaction.fps - fps).abs() > 1e-3)
        .map(|s| s.interaction.fps.to_string())
        .collect();
    if !rates.is_empty() {
        notes.say(format!(
            "-c {}: its network learnt motion at {fps} fps, the test sequences are at {} fps: \
             predicting at {fps} fps and resampling the follower back, as `topoformer \
             predict` does",
            c.name,
            rates.into_iter().collect::<Vec<_>>().join(", "),
        ));
    }
}

/// Predicts every test sequence in `mode`, with the seconds it took.
fn predict_all(
    predictor: &Predictor,
    test: &[Sequence],
    mode: Decoding,
) -> Result<(Vec<Array3<f32>>, f64)> {
    let started = Instant::now();
    let preds = test
        .iter()
        .map(|s| {
            predictor
                .predict_at_rate(
                    s.interaction.leader.view(),
                    s.interaction.fps,
                    &s.interaction.action,
                    mode,
                )
                .with_context(|| format!("predicting {}", s.id))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((preds, started.elapsed().as_secs_f64()))
}

/// Scores checkpoint `c` in every decoding of `modes`, adding its rows (each variant asked
/// for), and gives its results per mode (for `--export`).
fn evaluate_checkpoint(
    s: &Scoring,
    c: &Checkpoint,
    modes: &[Decoding],
    rows: &mut Rows,
    notes: &mut Notes,
) -> Result<ModeResults> {
    note_other_rate(c, s.test, notes);
    let mut mine = Vec::new();
    for &mode in modes {
        let (preds, secs) = predict_all(&c.predictor, s.test, mode)?;
        let m = mode.as_str();
        let base = format!("{} ({m})", c.name);
        for variant in Variant::asked(s) {
            let scored = variant.apply(s, &preds)?;
            let r = score(
                &variant.row(&base),
                s.layout,
                s.test,
                &scored,
                secs,
                s.horizons,
            )?;
            if !(variant.body || variant.floor) {
                eprintln!(
                    "{}: whole-sequence AME {} mm, AIF {} ({:.1} s)",
                    r.name,
                    r.report
                        .ame_mean
                        .map_or("n/a".to_string(), |m| format!("{:.1}", m * 1000.0)),
                    r.aif.map_or("n/a".to_string(), |a| format!("{a:.4}")),
                    secs
                );
                mine.push((mode, r.clone()));
            }
            let source = RowSource {
                checkpoint: Some((c.path.clone(), c.summary.clone())),
                folder: checkpoint_folder(&c.name, mode, &variant.folder()),
                how: format!("-c {}={} ({m}){}", c.name, c.path.display(), variant.how()),
            };
            rows.add(r, source, s.test, &scored)?;
        }
    }
    Ok(mine)
}

/// A baseline's row: its name in the tables, its folder under `--export-predictions` and
/// what it predicts (for the `source` of its exported takes).
struct Baseline<'a> {
    name: &'a str,
    folder: &'a str,
    what: &'a str,
}

/// Scores one baseline fitted on the training split on `tests` (the test split, or the
/// part of it the baseline can predict), with `tests_bodies` their followers'.
fn score_baseline(
    s: &Scoring,
    rows: &mut Rows,
    b: Baseline,
    tests: &[Sequence],
    tests_bodies: Option<&Vec<Vec<f32>>>,
    predict: &dyn Fn(&Sequence) -> topoformer_model::Result<Array3<f32>>,
) -> Result<()> {
    let started = Instant::now();
    let preds = tests
        .iter()
        .map(predict)
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let secs = started.elapsed().as_secs_f64();
    let source = |folder: String, how: String| RowSource {
        checkpoint: None,
        folder,
        how,
    };
    rows.add(
        score(b.name, s.layout, tests, &preds, secs, s.horizons)?,
        source(b.folder.to_string(), format!("baseline: {}", b.what)),
        tests,
        &preds,
    )?;
    if let Some(tests_bodies) = tests_bodies {
        let given = on_bodies(s.layout, tests_bodies, &preds)?;
        let name = format!("{}{BODY_GIVEN}", b.name);
        rows.add(
            score(&name, s.layout, tests, &given, secs, s.horizons)?,
            source(
                format!("{}{BODY_FOLDER}", b.folder),
                format!("baseline: {}{BODY_HOW}", b.what),
            ),
            tests,
            &given,
        )?;
    }
    Ok(())
}

/// The four baselines, fitted on `train`: the mean training pose, the class mean and median
/// poses, the mirrored leader.
fn evaluate_baselines(
    s: &Scoring,
    train: &[Sequence],
    rows: &mut Rows,
    notes: &mut Notes,
) -> Result<()> {
    let layout = s.layout;
    let mean = MeanPoseBaseline::fit(layout, train)?;
    score_baseline(
        s,
        rows,
        Baseline {
            name: "baseline: mean training pose",
            folder: "baseline-mean-training-pose",
            what: "mean training pose",
        },
        s.test,
        s.bodies.as_ref(),
        &|q| mean.predict(layout, q.interaction.leader.view()),
    )?;
    evaluate_class_pose_baselines(s, train, rows, notes)?;
    let mirror = MirrorBaseline::fit(layout, train)?;
    score_baseline(
        s,
        rows,
        Baseline {
            name: "baseline: mirrored leader",
            folder: "baseline-mirrored-leader",
            what: "mirrored leader",
        },
        s.test,
        s.bodies.as_ref(),
        &|q| mirror.predict(layout, q.interaction.leader.view()),
    )
}

/// The class mean and median pose baselines. A class seen only in testing has no class
/// pose: those rows are scored on the test sequences of the other classes, and say so in
/// their names.
fn evaluate_class_pose_baselines(
    s: &Scoring,
    train: &[Sequence],
    rows: &mut Rows,
    notes: &mut Notes,
) -> Result<()> {
    let layout = s.layout;
    let class_mean = ClassPoseBaseline::fit(layout, train)?;
    let class_median = ClassPoseBaseline::fit_kind(layout, train, ClassPose::Median)?;
    let posed: Vec<Sequence> = s
        .test
        .iter()
        .filter(|q| class_mean.knows(&q.interaction.action))
        .cloned()
        .collect();
    let unposed: BTreeSet<&str> = s
        .test
        .iter()
        .map(|q| q.interaction.action.as_str())
        .filter(|a| !class_mean.knows(a))
        .collect();
    let suffix = if unposed.is_empty() {
        String::new()
    } else {
        let classes: Vec<String> = unposed.iter().map(|a| format!("'{a}'")).collect();
        notes.say(format!(
            "no training take of class {}: the class-pose baselines are scored on the other \
             {} of the {} test sequences",
            classes.join(", "),
            posed.len(),
            s.test.len()
        ));
        format!(
            " ({} of {} test sequences; no training take of {})",
            posed.len(),
            s.test.len(),
            classes.join(", ")
        )
    };
    if posed.is_empty() {
        notes.say("no test sequence has a class pose: those baselines are left out".into());
        return Ok(());
    }
    let posed_bodies = s
        .bodies
        .as_ref()
        .map(|_| followers_bodies(layout, &posed))
        .transpose()?;
    for (kind, fitted) in [("mean", &class_mean), ("median", &class_median)] {
        score_baseline(
            s,
            rows,
            Baseline {
                name: &format!("baseline: class {kind} pose{suffix}"),
                folder: &format!("baseline-class-{kind}-pose"),
                what: &format!("class {kind} pose"),
            },
            &posed,
            posed_bodies.as_ref(),
            &|q| fitted.predict(layout, q.interaction.leader.view(), &q.interaction.action),
        )?;
    }
    Ok(())
}

/// Prints the tables, and writes them as `--markdown` and every figure as `--json`.
fn write_reports(
    args: &Args,
    protocol: Protocol,
    data: &ProtocolData,
    horizons: &[f32],
    rows: &Rows,
    notes: &Notes,
    untested: &[(UntestedClass, String)],
) -> Result<()> {
    let title = format!(
        "{} — {} test sequences, {} fps",
        protocol.title(),
        data.test.len(),
        data.fps
    );
    let tests = data.test.len();
    let mut md = marked_markdown(&title, &rows.results, &rows.leaked, tests);
    // A class in no table is not seen missing: the files pasted into reports say it.
    for (_, note) in untested {
        md.push_str(&format!("\nNote: {note}.\n"));
    }
    write_output(None, |out| Ok(writeln!(out, "{md}")?))?;
    let mut results = serde_json::to_value(&rows.results)?;
    mark_json_rows(&mut results, &rows.leaked, tests);
    add_sources(
        &mut results,
        &rows.sources,
        args.export_predictions.as_deref(),
    );
    let mut json = serde_json::json!({
        "protocol": protocol,
        "data": args.data.display().to_string(),
        "test_sequences": data.test.iter().map(|s| s.id.clone()).collect::<Vec<_>>(),
        "fps": data.fps,
        "horizons_s": horizons,
        "command": super::command_line(),
        "results": results,
        "notes": notes.0,
        "empty_classes": untested.iter().map(|(c, _)| c.json()).collect::<Vec<_>>(),
    });
    if let Some(dir) = &args.export_predictions {
        json["ground_truth"] = dir.join(GROUND_TRUTH_FOLDER).display().to_string().into();
    }
    if let Some(p) = &args.markdown {
        write_output(Some(p), |w| Ok(w.write_all(md.as_bytes())?))?;
    }
    if let Some(p) = &args.json {
        write_output(Some(p), |w| {
            Ok(serde_json::to_writer_pretty(&mut *w, &json)?)
        })?;
    }
    Ok(())
}

/// Writes the first checkpoint (`first`: its name, path and results per mode) again as
/// `out`, with its evaluation figures in its metadata and the default decoding asked for
/// (else the one of lower whole-sequence AME).
fn export_checkpoint(
    args: &Args,
    out: &Path,
    backend: CpuBackend,
    first: Option<&(String, PathBuf, ModeResults)>,
    leaked_rows: &LeakedRows,
    protocol: Protocol,
    tests: usize,
) -> Result<()> {
    let Some((_, path, mine)) = first else {
        bail!("--export needs a --checkpoint");
    };
    let device = backend.device()?;
    let (networks, mut meta) = checkpoint::load_ensemble(path, &device)?;
    meta.decoding = match args.export_decoding {
        Some(d) => d,
        None => mine
            .iter()
            .min_by(|a, b| {
                let x = a.1.report.ame_mean.unwrap_or(f32::INFINITY);
                let y = b.1.report.ame_mean.unwrap_or(f32::INFINITY);
                x.total_cmp(&y)
            })
            .map(|m| m.0)
            .unwrap_or(meta.decoding),
    };
    let mut exported = serde_json::to_value(mine.iter().map(|m| &m.1).collect::<Vec<_>>())?;
    // The first checkpoint's rows are the first of the results: its marks carry over.
    if let Some((_, name, l)) = leaked_rows.first().filter(|(r, ..)| r.start == 0) {
        mark_json_rows(
            &mut exported,
            &[(0..mine.len(), name.clone(), l.clone())],
            tests,
        );
    }
    meta.eval = serde_json::json!({
        "protocol": protocol,
        "command": super::command_line(),
        "results": exported,
    });
    let precision = if args.f16 {
        Precision::F16
    } else {
        Precision::F32
    };
    let refs: Vec<_> = networks.iter().collect();
    checkpoint::save_ensemble(out, &refs, &meta, precision)?;
    eprintln!(
        "wrote {} ({:?}, default decoding {})",
        out.display(),
        precision,
        meta.decoding.as_str()
    );
    Ok(())
}

/// The tables of `results`, with the rows of a checkpoint that trained on test sequences
/// marked `†` and a footnote per such checkpoint under them.
fn marked_markdown(
    title: &str,
    results: &[MethodResult],
    leaked: &[(std::ops::Range<usize>, String, Leakage)],
    tests: usize,
) -> String {
    let mut marked = results.to_vec();
    for (rows, ..) in leaked {
        for r in &mut marked[rows.clone()] {
            r.name.push_str(" †");
        }
    }
    let mut md = markdown(title, &marked);
    if !leaked.is_empty() {
        md.push('\n');
        for (_, name, l) in leaked {
            md.push_str(&l.footnote(name, tests));
            md.push_str("\n\n");
        }
        md.pop();
    }
    md
}

/// Adds `trained_on_test` ([`Leakage::json`]) to the leaked rows of the JSON `rows`.
fn mark_json_rows(
    rows: &mut serde_json::Value,
    leaked: &[(std::ops::Range<usize>, String, Leakage)],
    tests: usize,
) {
    let Some(rows) = rows.as_array_mut() else {
        return;
    };
    for (range, _, l) in leaked {
        for row in rows[range.clone()].iter_mut() {
            if let Some(fields) = row.as_object_mut() {
                fields.insert("trained_on_test".into(), l.json(tests));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    const TRAIN: [&str; 5] = ["s01/01/001", "s01/02/001", "s02/01/001", "s02/02/001", "v1"];
    const TEST: [&str; 2] = ["s03/01/001", "s03/02/001"];

    fn note(stored: serde_json::Value, protocol: Protocol) -> Option<String> {
        let here = std::env::temp_dir();
        leakage_note(&stored, &TRAIN, &TEST, &here, protocol).map(|l| l.note)
    }

    /// The shipped model stores the folder relative to where it was trained
    /// (`../shared/data/sbu-kinect`); evaluated from elsewhere on the same dataset and
    /// protocol, its validation ids and training count say it is the same split: no note.
    #[test]
    fn the_same_split_from_another_folder_is_not_noted() {
        let shipped = json!({
            "dataset": "sbu",
            "protocol": "sbu_interformer",
            "root": "../shared/data/sbu-kinect-not-here",
            "train_sequences": 4,
            "validation_sequences": ["v1"],
        });
        assert_eq!(note(shipped.clone(), Protocol::SbuInterformer), None);
        // Trained with --mirror: twice as many training items.
        let mut mirrored = shipped.clone();
        mirrored["train_sequences"] = json!(8);
        assert_eq!(note(mirrored, Protocol::SbuInterformer), None);

        // Another split of the same data: a validation sequence is tested here.
        let mut other = shipped.clone();
        other["validation_sequences"] = json!(["s03/02/001"]);
        let n = note(other, Protocol::SbuInterformer).unwrap();
        assert!(
            n.contains("validated on 1 of the test sequences") && n.contains("s03/02/001"),
            "{n}"
        );
        // Takes added since: the training count no longer fits.
        let mut grown = shipped.clone();
        grown["train_sequences"] = json!(3);
        let n = note(grown, Protocol::SbuInterformer).unwrap();
        assert!(n.contains("trained on 3 sequences"), "{n}");
        // Another protocol: the folder and protocol are named.
        let n = note(shipped, Protocol::SbuFold(1)).unwrap();
        assert!(
            n.contains("../shared/data/sbu-kinect-not-here under sbu-interformer"),
            "{n}"
        );
    }

    /// Checkpoints that store their training ids are judged by them, whatever the folder.
    #[test]
    fn stored_training_ids_decide() {
        let stored = json!({
            "dataset": "sbu",
            "protocol": "sbu_fold",
            "root": "/elsewhere/sbu",
            "train_ids": ["s01/01/001", "s03/01/001"],
            "validation_sequences": [],
        });
        let n = note(stored.clone(), Protocol::SbuInterformer).unwrap();
        assert!(
            n.contains("the ids of 1 of the 2 test sequences") && n.contains("s03/01/001"),
            "{n}"
        );
        let mut apart = stored;
        apart["train_ids"] = json!(["s01/01/001"]);
        assert_eq!(note(apart, Protocol::SbuInterformer), None);
    }

    /// Without ids, the folder decides, and only when it can be resolved.
    #[test]
    fn without_ids_the_folder_decides_when_it_resolves() {
        let relative = json!({"dataset": "sbu", "protocol": "sbu_interformer",
            "root": "../no/such/folder"});
        assert_eq!(note(relative, Protocol::SbuInterformer), None);
        let here = std::env::temp_dir();
        let same = json!({"dataset": "sbu", "protocol": "sbu_interformer",
            "root": here.display().to_string()});
        assert_eq!(note(same, Protocol::SbuInterformer), None);
        let other = json!({"dataset": "sbu", "protocol": "sbu_interformer", "root": "/"});
        let n = note(other, Protocol::SbuInterformer).unwrap();
        assert!(n.contains("was trained on / under sbu-interformer"), "{n}");
    }
}
