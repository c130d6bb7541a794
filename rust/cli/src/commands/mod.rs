//! The subcommands of `topoformer`, one module each, and what they share: the command line
//! recorded in checkpoints, reading a pair of people, protocol and BVH options, the default
//! checkpoint, output checks and writes.

#[cfg(feature = "model")]
pub mod average;
pub mod convert;
#[cfg(feature = "model")]
pub mod eval;
pub mod export_bvh;
pub mod export_gltf;
pub mod gli;
pub mod info;
pub mod metrics;
#[cfg(feature = "model")]
pub mod predict;
#[cfg(feature = "model")]
pub mod train;
pub mod values;

use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use anyhow::Result;
use topoformer_core::datasets::bvh::{bvh_units_listed, BvhOptions};
use topoformer_core::datasets::{self, Format, Protocol, ReadOptions};
use topoformer_core::skeleton::Axis;

/// This process's command line as a shell would take it back: each argument that a shell
/// would split or expand single-quoted (`--swap-roles 'High Five'`), so that the `command`
/// a checkpoint or a report records runs again when pasted (joined by spaces alone, a
/// class label with a space became two arguments).
pub fn command_line() -> String {
    std::env::args()
        .map(|arg| shell_quoted(&arg))
        .collect::<Vec<_>>()
        .join(" ")
}

/// `arg` as one shell word: unchanged when it holds only characters no shell treats
/// specially, else in single quotes (a `'` inside written `'\''`).
fn shell_quoted(arg: &str) -> String {
    let plain = !arg.is_empty()
        && arg
            .chars()
            .all(|c| c.is_alphanumeric() || "-_./=:,+@%^".contains(c));
    if plain {
        arg.to_string()
    } else {
        format!("'{}'", arg.replace('\'', "'\\''"))
    }
}

/// How a command reads a file it needs two people from: `convert` has `--second` for the
/// follower's own file, the others do not.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Pairing {
    /// The command pairs a one-person BVH with `--second FOLLOWER.bvh`.
    Second,
    /// The command reads pairs only: `convert` must pair the files first.
    ConvertFirst,
}

/// [`datasets::read_with`] of a two-person file, where a one-person BVH file (the core's
/// message is the same for every front end) is told how this command pairs it.
pub fn read_pair_of_people(
    path: &Path,
    format: Option<Format>,
    options: &ReadOptions,
    pairing: Pairing,
) -> Result<topoformer_core::Interaction> {
    datasets::read_with(path, format, options).map_err(|e| {
        if !datasets::bvh::is_one_person(&e) {
            return e.into();
        }
        let hint = match pairing {
            Pairing::Second => "give the follower's file too: --second FOLLOWER.bvh".to_string(),
            Pairing::ConvertFirst => format!(
                "pair it with the follower's file first: topoformer convert {} --second \
                 FOLLOWER.bvh -o pair.json, then give pair.json",
                path.display()
            ),
        };
        anyhow::anyhow!("{e}; {hint}")
    })
}

/// `--protocol`, as `train` and `eval` take it.
#[derive(clap::Args)]
pub struct ProtocolArg {
    /// Protocol: sbu-interformer, sbu-fold1 … sbu-fold5, expi-ct, expi-cs, chi3d-ct; for a
    /// folder of your own interchange takes, takes-ct (7:3 per class) or takes-split (its
    /// split.csv). Default: the folder's own — sbu-interformer, expi-ct, chi3d-ct, or
    /// takes-split where a split.csv is, else takes-ct.
    #[arg(long = "protocol", value_name = "PROTOCOL", value_parser = values::protocol())]
    pub name: Option<Protocol>,
}

impl ProtocolArg {
    /// The named protocol, or the one of the dataset folder `data`.
    #[cfg_attr(not(feature = "model"), allow(dead_code))]
    pub fn resolve(&self, data: &Path) -> Result<Protocol> {
        Ok(match self.name {
            Some(protocol) => protocol,
            None => Protocol::default_for(data)?,
        })
    }
}

/// The checkpoint `predict` uses unless given one: `$TOPOFORMER_CHECKPOINT`, else the
/// shipped model of the checkout this binary was built from (as the Python module's
/// `default_checkpoint`, which also looks inside its installed package).
pub fn default_checkpoint() -> Result<std::path::PathBuf> {
    if let Some(path) = topoformer_core::files::checkpoint_from_env()? {
        return Ok(path);
    }
    // The checkout's root is two levels above this crate (rust/cli).
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let shipped = manifest
        .ancestors()
        .nth(2)
        .unwrap_or(manifest)
        .join("models")
        .join("topoformer-sbu.safetensors");
    if shipped.is_file() {
        return Ok(shipped);
    }
    anyhow::bail!(
        "no --checkpoint given, TOPOFORMER_CHECKPOINT is not set and the shipped model {} is \
         not there: give --checkpoint",
        shipped.display()
    )
}

/// An array as JSON nests it (`[T][6][6]` lists, row-major): what a script's `json.load`
/// gives back as the array (`numpy.asarray(value)`), rather than ndarray's own serde form.
pub fn nested<T: serde::Serialize>(array: ndarray::ArrayViewD<'_, T>) -> serde_json::Value {
    if array.ndim() <= 1 {
        let items: Vec<&T> = array.iter().collect();
        return serde_json::to_value(items).unwrap_or(serde_json::Value::Null);
    }
    serde_json::Value::Array(array.outer_iter().map(nested).collect())
}

/// Prints, as notes on stderr, what the user should know about how `path` was read where
/// the file does not say (an SBU take outside its dataset folder gets a guessed leader), and
/// people whose height says the coordinates are not metres (`datasets::scale_note`).
pub fn note_reading(path: &Path, format: Option<Format>, read: &topoformer_core::Interaction) {
    let people = [read.leader.view(), read.follower.view()];
    note(path, format, read.layout, &people);
}

/// [`note_reading`] of a file read for its people (one or two).
pub fn note_reading_people(path: &Path, format: Option<Format>, read: &datasets::People) {
    let people: Vec<_> = read.people.iter().map(|p| p.view()).collect();
    note(path, format, read.layout, &people);
}

fn note(
    path: &Path,
    format: Option<Format>,
    layout: topoformer_core::LayoutId,
    people: &[ndarray::ArrayView3<f32>],
) {
    for note in datasets::reading_notes(path, format) {
        eprintln!("note: {note}");
    }
    if let Some(note) = datasets::scale_note(layout, people) {
        eprintln!("note: {}: {note}", path.display());
    }
}

/// Refuses a prediction and a ground truth that cannot be scored frame by frame against
/// each other: another layout (with the `convert` that brings one to the other's, as `eval`
/// gives: a prediction for an ExPI or CHI3D take is Kinect-15, `predict` retargets it for
/// the shipped model) or another frame count. `metrics` and `export-gltf --ground-truth`
/// refuse in the same words, rather than the library's shapes of GLI arrays.
pub fn check_comparable(
    prediction: &Path,
    pred: &topoformer_core::Interaction,
    ground_truth: &Path,
    gt: &topoformer_core::Interaction,
) -> Result<()> {
    use topoformer_core::retarget::can_retarget;

    if pred.layout != gt.layout {
        // Converting the ground truth first: the prediction is what the model made.
        let (file, to, what) = if can_retarget(gt.layout, pred.layout) {
            (ground_truth, pred.layout, "the ground truth")
        } else if can_retarget(pred.layout, gt.layout) {
            (prediction, gt.layout, "the prediction")
        } else {
            anyhow::bail!(
                "{} uses layout {} but {} uses {}",
                prediction.display(),
                pred.layout,
                ground_truth.display(),
                gt.layout
            );
        };
        // Written to the working folder, not beside the file: beside a dataset's file (a
        // CHI3D `joints3d_25/`) it would become a bad sequence of that dataset.
        let stem = file.file_stem().unwrap_or_default().to_string_lossy();
        let converted = format!("{stem}-{to}.json");
        anyhow::bail!(
            "{} uses layout {} but {} uses {}: convert {what} to {to} first, `topoformer \
             convert {} --layout {to} -o {}`, and compare with that",
            prediction.display(),
            pred.layout,
            ground_truth.display(),
            gt.layout,
            shell_quoted(&file.display().to_string()),
            shell_quoted(&converted)
        );
    }
    if pred.frames() != gt.frames() {
        anyhow::bail!(
            "{} has {} but {} has {}",
            prediction.display(),
            count(pred.frames(), "frame"),
            ground_truth.display(),
            gt.frames()
        );
    }
    Ok(())
}

/// The mean distance (metres, over frames and joints) above which a prediction's leader is
/// not the ground truth's: 1 cm. A prediction writes its leader as given (`predict`, the
/// add-on), so a real pair differs by float rounding or a rebake, far below this; another
/// take, or the other person, differs by tens of centimetres.
const SAME_LEADER_TOLERANCE_M: f32 = 0.01;

/// Refuses a prediction whose leader is not the ground truth's: its follower would be scored
/// against another reaction (and AIF computed on a pair that never met). When the
/// prediction's leader is the ground truth's follower the roles are swapped, which is what
/// an SBU take read outside its dataset folder (no `annotations.csv`, see its note) gives in
/// about one take of five, so the message says so. Shapes that differ are left to the
/// callers' own checks (layout, frame count).
pub fn check_same_leader(
    prediction: &Path,
    pred: &topoformer_core::Interaction,
    ground_truth: &Path,
    gt: &topoformer_core::Interaction,
) -> Result<()> {
    fn mean_distance(a: ndarray::ArrayView3<f32>, b: ndarray::ArrayView3<f32>) -> f32 {
        let (frames, joints) = (a.shape()[0], a.shape()[1]);
        let mut total = 0.0f64;
        for (p, q) in a.rows().into_iter().zip(b.rows()) {
            let d: f32 = p.iter().zip(q).map(|(x, y)| (x - y) * (x - y)).sum();
            total += f64::from(d.sqrt());
        }
        (total / (frames * joints).max(1) as f64) as f32
    }
    if pred.leader.shape() != gt.leader.shape() {
        return Ok(());
    }
    let apart = mean_distance(pred.leader.view(), gt.leader.view());
    if apart.is_finite() && apart <= SAME_LEADER_TOLERANCE_M {
        return Ok(());
    }
    let swapped = mean_distance(pred.leader.view(), gt.follower.view());
    let cm = |m: f32| format!("{:.1} cm", m * 100.0);
    if swapped <= SAME_LEADER_TOLERANCE_M {
        anyhow::bail!(
            "the leader of {} is the follower of {} (roles swapped): the prediction answers \
             the other person. Read the ground truth as the prediction's input was read (an \
             SBU take outside its dataset folder has no annotations.csv and may cast the \
             other person as leader), or predict from the ground truth's leader",
            prediction.display(),
            ground_truth.display()
        );
    }
    anyhow::bail!(
        "the leader of {} is not the leader of {} (they are {} apart on average, more than \
         {}): the prediction was made for another motion",
        prediction.display(),
        ground_truth.display(),
        cm(apart),
        cm(SAME_LEADER_TOLERANCE_M)
    )
}

/// How BVH input is read: the options of every command that reads a motion file (a flattened
/// clap group, so the flags and their help are the same everywhere).
#[derive(clap::Args, Debug, Default, Clone)]
pub struct BvhArgs {
    /// BVH input: metres per file unit (the help lists the core's `BVH_UNITS`).
    #[arg(
        long = "bvh-unit",
        value_name = "METRES",
        allow_negative_numbers = true,
        help = bvh_unit_help()
    )]
    pub unit: Option<f64>,
    /// BVH input: the file's up axis — y (default, the BVH convention) or z (Blender's own
    /// BVH exporter).
    #[arg(long = "bvh-up", value_name = "AXIS", value_enum)]
    pub up: Option<UpAxis>,
    /// BVH input: read a person whose standing height is outside 0.8–2.6 m (a small child, a
    /// take lying down) instead of refusing it as a unit or up-axis mistake.
    #[arg(long = "bvh-any-height")]
    pub any_height: bool,
}

/// `--bvh-unit`'s help, from the core's one list of units (`BVH_UNITS`), so that it names
/// every unit the readers and the Python module know (a hand-written list went stale).
fn bvh_unit_help() -> String {
    let units: Vec<String> = topoformer_core::datasets::bvh::BVH_UNITS
        .iter()
        .enumerate()
        .map(|(i, u)| {
            let default = if i == 0 { "default: " } else { "" };
            format!("{} {} ({default}{})", u.metres, u.name, u.used_by)
        })
        .collect();
    format!("BVH input: metres per file unit — {}", units.join(", "))
}

/// `--bvh-up`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum UpAxis {
    X,
    Y,
    Z,
}

impl From<UpAxis> for Axis {
    fn from(up: UpAxis) -> Axis {
        match up {
            UpAxis::X => Axis::X,
            UpAxis::Y => Axis::Y,
            UpAxis::Z => Axis::Z,
        }
    }
}

impl BvhArgs {
    /// Whether any BVH option was given.
    pub fn given(&self) -> bool {
        self.unit.is_some() || self.up.is_some() || self.any_height
    }

    /// The reading options these flags make (checked: a unit must be a positive number).
    pub fn options(&self) -> Result<ReadOptions> {
        let mut bvh = BvhOptions::default();
        if let Some(unit) = self.unit {
            if !(unit.is_finite() && unit > 0.0) {
                anyhow::bail!(
                    "--bvh-unit is the metres per BVH length unit and must be positive ({}), \
                     got {unit}",
                    bvh_units_listed()
                );
            }
            bvh.unit_to_metres = unit;
        }
        if let Some(up) = self.up {
            bvh.up = up.into();
        }
        bvh.check_height = !self.any_height;
        Ok(ReadOptions { bvh })
    }

    /// The BVH flags given, as spelled on the command line.
    fn given_flags(&self) -> Vec<&'static str> {
        [
            (self.unit.is_some(), "--bvh-unit"),
            (self.up.is_some(), "--bvh-up"),
            (self.any_height, "--bvh-any-height"),
        ]
        .into_iter()
        .filter_map(|(given, flag)| given.then_some(flag))
        .collect()
    }

    /// Refuses BVH flags on a command none of whose `inputs` (path, format given) is BVH:
    /// an option that changes nothing is a mistake the user should hear about. An input that
    /// is missing or cannot be read is reported as such (the error of reading it), not as
    /// "not BVH"; a folder (a dataset for `info`) is not BVH.
    pub fn check_applies(&self, inputs: &[(&Path, Option<Format>)]) -> Result<()> {
        if !self.given() {
            return Ok(());
        }
        let mut formats = Vec::with_capacity(inputs.len());
        for &(path, format) in inputs {
            let metadata =
                std::fs::metadata(path).map_err(|e| topoformer_core::Error::io(path, e))?;
            formats.push(match format {
                Some(f) => Some(f),
                None if metadata.is_dir() => None,
                None => Some(Format::detect(path)?),
            });
        }
        if formats.contains(&Some(Format::Bvh)) {
            return Ok(());
        }
        let flags = self.given_flags();
        let named = match flags.as_slice() {
            [one] => format!("{one} applies"),
            [init @ .., last] => format!("{} and {last} apply", init.join(", ")),
            [] => return Ok(()),
        };
        let (path, format) = (inputs[0].0, formats[0]);
        anyhow::bail!(
            "{named} to BVH input; {} is {}",
            path.display(),
            format.map_or("a folder, not a BVH file".to_string(), |f| format!(
                "{f}, not BVH"
            ))
        )
    }
}

/// Tabular output formats.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FormatArg {
    Csv,
    Json,
}

/// Runs `write` against standard output (locked and buffered; every command prints through
/// here, because `println!` panics on a closed pipe where `writeln!` returns the error that
/// `main` recognises), or against a buffer that the library's `files::write_atomic` writes
/// to `path` only when everything was written: a failure never leaves half a file, and a
/// symbolic link, pipe or device named by `path` stays what it is (one writer for the CLI
/// and the libraries, so they cannot differ on that).
pub fn write_output(
    path: Option<&Path>,
    write: impl FnOnce(&mut dyn Write) -> Result<()>,
) -> Result<()> {
    let Some(path) = path else {
        let stdout = io::stdout();
        let mut out = BufWriter::new(stdout.lock());
        write(&mut out)?;
        out.flush()?;
        return Ok(());
    };
    // Before any work, so a folder is refused before the output is computed.
    topoformer_core::files::check_file_target(path)?;
    let mut bytes = Vec::new();
    write(&mut bytes)?;
    topoformer_core::files::write_atomic(path, &bytes)?;
    Ok(())
}

/// Refuses, before any work, an output that cannot be written where it is asked for: the
/// nearest existing folder on its way is a file, or takes no new file (read-only, a
/// pseudo-filesystem such as `/proc`). `eval` and `train` write their outputs only after
/// minutes of work, which such an output used to lose at the end. A stream (`/dev/stdout`)
/// passes; nothing is left behind (the probe file is removed, no folder is created).
pub fn check_can_write(option: &str, path: &Path) -> Result<()> {
    if topoformer_core::files::is_stream(path) {
        return Ok(());
    }
    topoformer_core::files::check_parent_folders(path)?;
    // Through a symbolic link the file written is the one it names.
    let real = fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    probe_folder(
        option,
        path,
        topoformer_core::files::nearest_existing_parent(&real),
    )
}

/// [`check_can_write`] for an output folder `dir` (`eval --export-predictions`): files can
/// be created in it, or in the nearest folder on its way when it does not exist yet.
pub fn check_can_write_folder(option: &str, dir: &Path) -> Result<()> {
    topoformer_core::files::check_parent_folders(dir)?;
    let real = fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    let existing = if real.is_dir() {
        real.as_path()
    } else {
        topoformer_core::files::nearest_existing_parent(&real)
    };
    probe_folder(option, dir, existing)
}

/// Refuses `option path` when no new file can be created in `existing` (the folder it would
/// be written in, or the nearest one on its way that exists).
fn probe_folder(option: &str, path: &Path, existing: &Path) -> Result<()> {
    let probe = existing.join(format!(".topoformer-write-check-{}", std::process::id()));
    match fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(file) => {
            drop(file);
            let _ = fs::remove_file(&probe);
            Ok(())
        }
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => Ok(()),
        Err(e) => anyhow::bail!(
            "{option} {}: cannot write a file in {}: {e}",
            path.display(),
            existing.display()
        ),
    }
}

/// `--output` of a command writing an interchange take (`convert`, `predict`): `.json`.
pub fn require_interchange_output(path: &Path) -> Result<()> {
    require_extension(
        "--output",
        path,
        "json",
        "an interchange file name",
        Some("the output is interchange JSON, which the readers recognise by .json"),
    )
}

/// Refuses an output `path` whose extension is not `ext` (any case): every reader, and
/// `topoformer info`, chooses how to read a file by its extension, so an interchange take
/// named `.bvh` or a checkpoint named `.txt` could not be read back. `what` names the file
/// kind for the message ("an interchange file name"), `why` optionally says more.
pub fn require_extension(
    option: &str,
    path: &Path,
    ext: &str,
    what: &str,
    why: Option<&str>,
) -> Result<()> {
    // A pipe or device (`-o /dev/stdout`) is streamed, not read back by its name.
    if topoformer_core::files::is_stream(path)
        || path
            .extension()
            .is_some_and(|e| e.to_string_lossy().eq_ignore_ascii_case(ext))
    {
        return Ok(());
    }
    let why = why.map_or(String::new(), |w| format!(" ({w})"));
    anyhow::bail!(
        "{option} {}: give {what} ending in .{ext}{why}",
        path.display()
    )
}

pub use topoformer_core::files::same_file;

/// The horizons of `--horizons S,S,…` (seconds, comma-separated) of `eval` and `metrics`,
/// or the paper's `HORIZONS_S` when it is not given. Refused, naming the option, unless
/// every item is a number and the list is one the core accepts
/// (`metrics::check_horizons`: at least one, positive, finite, increasing). Checked here
/// and not by clap, as every number out of range is (exit code 1, the option and the value
/// named): whether a horizon is at least one frame also depends on the data's frame rate,
/// which the command checks once it knows it ([`check_horizons_at`]).
pub fn horizons(given: Option<&str>) -> Result<Vec<f32>> {
    let Some(text) = given else {
        return Ok(topoformer_core::metrics::HORIZONS_S.to_vec());
    };
    let shown = if text.is_empty() {
        "--horizons".to_string()
    } else {
        format!("--horizons {text}")
    };
    let mut horizons = Vec::new();
    if !text.trim().is_empty() {
        for item in text.split(',') {
            let item = item.trim();
            match item.parse::<f32>() {
                Ok(h) => horizons.push(h),
                Err(_) => anyhow::bail!(
                    "{shown}: {item:?} is not a number of seconds (give them \
                     comma-separated, e.g. --horizons 0.2,0.6,1.0)"
                ),
            }
        }
    }
    topoformer_core::metrics::check_horizons(&horizons)
        .map_err(|e| anyhow::anyhow!("{shown}: {e}"))?;
    Ok(horizons)
}

/// Refuses a horizon shorter than one frame at one of the frame rates `fps` (a column that
/// no frame can fill), naming `--horizons`.
pub fn check_horizons_at(horizons: &[f32], fps: impl IntoIterator<Item = f32>) -> Result<()> {
    for fps in fps {
        for &h in horizons {
            topoformer_core::metrics::horizon_frames(h, fps)
                .map_err(|e| anyhow::anyhow!("--horizons: {e}"))?;
        }
    }
    Ok(())
}

/// `n` and `noun`, plural unless `n` is 1 ("1 frame", "54 frames").
pub fn count(n: usize, noun: &str) -> String {
    format!("{n} {noun}{}", if n == 1 { "" } else { "s" })
}

/// Refuses an output that is one of the inputs: writing it would destroy the input (the
/// atomic rename replaces it only once the output is complete, but replace it, it does).
/// `inputs` pairs each file with the option that named it, for the message. An output that
/// does not exist yet cannot be an input.
pub fn refuse_overwriting_inputs(
    option: &str,
    output: &Path,
    inputs: &[(&str, &Path)],
) -> Result<()> {
    for (what, input) in inputs {
        if same_file(output, input) {
            anyhow::bail!(
                "{option} {} is the same file as the {what} {}: writing it would destroy the \
                 {what}; give another output file",
                output.display(),
                input.display()
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::shell_quoted;

    #[test]
    fn arguments_a_shell_would_split_are_quoted() {
        assert_eq!(shell_quoted("--swap-roles"), "--swap-roles");
        assert_eq!(shell_quoted("runs/a.safetensors"), "runs/a.safetensors");
        assert_eq!(shell_quoted("mine=m.safetensors"), "mine=m.safetensors");
        assert_eq!(shell_quoted("High Five,greet"), "'High Five,greet'");
        assert_eq!(shell_quoted("it's"), r"'it'\''s'");
        assert_eq!(shell_quoted("$HOME"), "'$HOME'");
        assert_eq!(shell_quoted(""), "''");
    }
}
