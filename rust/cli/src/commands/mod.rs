#[cfg(feature = "model")]
pub mod average;
pub mod convert;
#[cfg(feature = "model")]
pub mod eval;
pub mod export_gltf;
pub mod gli;
pub mod info;
pub mod metrics;
#[cfg(feature = "model")]
pub mod predict;
#[cfg(feature = "model")]
pub mod train;

use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use anyhow::{Context, Result};
use topoformer_core::datasets::bvh::{bvh_units_listed, BvhOptions};
use topoformer_core::datasets::{self, Format, Protocol, ReadOptions};
use topoformer_core::skeleton::Axis;

/// `--protocol`, as `train` and `eval` take it.
#[derive(clap::Args)]
pub struct ProtocolArg {
    /// Protocol: sbu-interformer, sbu-fold1 … sbu-fold5, expi-ct, expi-cs, chi3d-ct; for a
    /// folder of your own interchange takes, takes-ct (7:3 per class) or takes-split (its
    /// split.csv). Default: the folder's own — sbu-interformer, expi-ct, chi3d-ct, or
    /// takes-split where a split.csv is, else takes-ct.
    #[arg(long = "protocol", value_name = "PROTOCOL")]
    pub name: Option<String>,
}

impl ProtocolArg {
    /// The named protocol, or the one of the dataset folder `data`.
    #[cfg_attr(not(feature = "model"), allow(dead_code))]
    pub fn resolve(&self, data: &Path) -> Result<Protocol> {
        Ok(match &self.name {
            Some(name) => Protocol::parse(name)?,
            None => Protocol::default_for(data)?,
        })
    }
}

/// The checkpoint `predict` uses unless given one: `$TOPOFORMER_CHECKPOINT`, else the
/// shipped model of the checkout this binary was built from (as the Python module's
/// `default_checkpoint`, which also looks inside its installed package).
pub fn default_checkpoint() -> Result<std::path::PathBuf> {
    if let Some(path) = std::env::var_os("TOPOFORMER_CHECKPOINT") {
        let path = std::path::PathBuf::from(path);
        if !path.is_file() {
            anyhow::bail!(
                "TOPOFORMER_CHECKPOINT is set to {}, which is not a file",
                path.display()
            );
        }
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

/// Prints, as notes on stderr, what the user should know about how `path` is read where the
/// file does not say (an SBU take outside its dataset folder gets a guessed leader).
pub fn note_reading(path: &Path, format: Option<Format>) {
    for note in datasets::reading_notes(path, format) {
        eprintln!("note: {note}");
    }
}

/// How BVH input is read: the options of every command that reads a motion file (a flattened
/// clap group, so the flags and their help are the same everywhere).
#[derive(clap::Args, Debug, Default, Clone)]
pub struct BvhArgs {
    /// BVH input: metres per file unit — 0.01 centimetres (default: Mixamo and most BVH
    /// files), 1 metres (Blender's own BVH exporter), 0.0254 inches, 0.056444 CMU units.
    #[arg(
        long = "bvh-unit",
        value_name = "METRES",
        allow_negative_numbers = true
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

/// `--bvh-up`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum UpAxis {
    X,
    Y,
    Z,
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
            bvh.up = match up {
                UpAxis::X => Axis::X,
                UpAxis::Y => Axis::Y,
                UpAxis::Z => Axis::Z,
            };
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
/// `main` recognises), or against a temporary file next to `path` that is
/// renamed into place only when everything was written: a failure never leaves half a file.
/// Missing parent folders are created, as the library's writers do.
pub fn write_output(
    path: Option<&Path>,
    write: impl FnOnce(&mut dyn Write) -> Result<()>,
) -> Result<()> {
    if let Some(path) = path {
        // Before any work, so a folder never gets a half-made temporary file either.
        topoformer_core::files::check_file_target(path)?;
    }
    let Some(path) = path else {
        let stdout = io::stdout();
        let mut out = BufWriter::new(stdout.lock());
        write(&mut out)?;
        out.flush()?;
        return Ok(());
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let tmp = temp_path(path);
    let result = (|| {
        let file = fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let mut out = BufWriter::new(file);
        write(&mut out)?;
        out.into_inner()
            .map_err(|e| e.into_error())
            .and_then(|f| f.sync_all())
            .with_context(|| format!("writing {}", tmp.display()))?;
        fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// `.<name>.tmp-<pid>-0`, the naming of the library's `files::write_atomic` (docs/formats.md);
/// one CLI process writes each output once, so the counter part is always 0.
fn temp_path(path: &Path) -> std::path::PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}-0", std::process::id()))
}

/// Whether `a` and `b` are one existing file (the same device and inode on Unix, so that
/// symbolic and hard links and `./x` against `x` all count; canonical paths elsewhere).
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (fs::metadata(a), fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        match (fs::canonicalize(a), fs::canonicalize(b)) {
            (Ok(x), Ok(y)) => x == y,
            _ => false,
        }
    }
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

/// `--decoding` (predict, train) and `--export-decoding` (eval): the message lists the values.
#[cfg(feature = "model")]
pub fn parse_decoding(name: &str) -> Result<topoformer_model::Decoding> {
    topoformer_model::Decoding::parse(name)
        .with_context(|| format!("unknown decoding {name:?} (expected parallel or autoregressive)"))
}
