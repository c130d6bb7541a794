//! What the tests share: running the binary, scratch folders, sample takes and takes
//! folders, a tiny `train`, and reading its results.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use topoformer_core::datasets::{interchange, synthetic};

pub(crate) fn topoformer(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_topoformer"))
        .args(args)
        .output()
        .expect("the topoformer binary runs")
}

pub(crate) fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// `args` fails with one line on stderr containing every one of `expected`, and no panic.
pub(crate) fn fails_with(args: &[&str], expected: &[&str]) -> String {
    let out = topoformer(args);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    for e in expected {
        assert!(err.contains(e), "{args:?}: {e:?} missing from {err}");
    }
    err
}

/// `args` gives an option a value outside its fixed set: clap refuses the command line, exit
/// code 2 (docs/cli.md, "Exit codes"), naming the value and listing every one of `listed`
/// among the possible values.
pub(crate) fn refused_value(args: &[&str], bad: &str, listed: &[&str]) -> String {
    let out = topoformer(args);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.contains(&format!("invalid value '{bad}'")),
        "{args:?}: {err}"
    );
    let possible = err
        .split("[possible values: ")
        .nth(1)
        .and_then(|r| r.split(']').next())
        .unwrap_or_else(|| panic!("{args:?}: no possible values in {err}"));
    let possible: Vec<&str> = possible.split(", ").collect();
    for value in listed {
        assert!(
            possible.contains(value),
            "{args:?}: {value:?} missing from {err}"
        );
    }
    err
}

pub(crate) fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("topoformer-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub(crate) fn shipped_model() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/topoformer-sbu.safetensors")
}

pub(crate) fn sample_file(dir: &Path) -> PathBuf {
    let path = dir.join("sample.json");
    interchange::write(&path, &synthetic::handshake().unwrap()).unwrap();
    path
}

/// A take of two random walks of `frames` frames in `layout` (seeded), written to `path`.
pub(crate) fn walk_take(
    path: &Path,
    layout: topoformer_core::LayoutId,
    fps: f32,
    action: &str,
    frames: usize,
    seed: u64,
) -> PathBuf {
    let (a, b) =
        topoformer_core::gli::synthetic::random_walk_pair(layout.layout(), frames, seed, 0.5);
    let take = topoformer_core::Interaction::new(
        layout,
        fps,
        action,
        "random walks",
        a.mapv(|v| v as f32),
        b.mapv(|v| v as f32),
    )
    .unwrap();
    interchange::write(path, &take).unwrap();
    path.to_path_buf()
}

/// Writes the synthetic handshake as `<takes>/<id>.json` with class `action` at `fps`.
pub(crate) fn write_take(takes: &Path, id: &str, action: &str, fps: f32) {
    let mut take = synthetic::handshake().unwrap();
    take.action = action.to_string();
    take.fps = fps;
    interchange::write(&takes.join(format!("{id}.json")), &take).unwrap();
}

/// A fresh takes folder `dir/name` of the synthetic handshake at `fps`: pairA and pairB,
/// two takes each of greet and shove.
pub(crate) fn takes_folder_at(dir: &Path, name: &str, fps: f32) -> PathBuf {
    let takes = dir.join(name);
    let _ = std::fs::remove_dir_all(&takes);
    for group in ["pairA", "pairB"] {
        for (class, n) in [("greet", 1), ("greet", 2), ("shove", 1), ("shove", 2)] {
            write_take(&takes, &format!("{group}/{class}-{n}"), class, fps);
        }
    }
    takes
}

/// A fresh takes folder `dir/takes` at the handshake's own 15 fps: pairA and pairB, two
/// takes each of greet and shove.
pub(crate) fn takes_folder(dir: &Path) -> PathBuf {
    takes_folder_at(dir, "takes", 15.0)
}

/// A `train` command line with the default recipe cut to a tiny network, quiet unless
/// [`TinyTrain::loud`]: one place for the options the tests' runs share.
pub(crate) struct TinyTrain {
    args: Vec<String>,
    d_model: &'static str,
    d_ff: &'static str,
    quiet: bool,
    extra: Vec<String>,
}

impl TinyTrain {
    /// `train --data data --output output`, d_model 32, one block and decoder layer, d_ff 64.
    pub(crate) fn new(data: &str, output: &Path) -> Self {
        TinyTrain {
            args: vec![
                "train".into(),
                "--data".into(),
                data.into(),
                "--output".into(),
                output.display().to_string(),
            ],
            d_model: "32",
            d_ff: "64",
            quiet: true,
            extra: Vec::new(),
        }
    }

    /// Another width: `--d-model d_model --d-ff d_ff`.
    pub(crate) fn width(mut self, d_model: &'static str, d_ff: &'static str) -> Self {
        (self.d_model, self.d_ff) = (d_model, d_ff);
        self
    }

    /// Without `--quiet`: the lines printed above the progress bar are printed too.
    pub(crate) fn loud(mut self) -> Self {
        self.quiet = false;
        self
    }

    /// Adds `extra` after the shared options.
    pub(crate) fn args(mut self, extra: &[&str]) -> Self {
        self.extra.extend(extra.iter().map(|a| a.to_string()));
        self
    }

    /// The command, not started.
    pub(crate) fn command(&self) -> Command {
        let mut command = Command::new(env!("CARGO_BIN_EXE_topoformer"));
        command.args(&self.args).args([
            "--d-model",
            self.d_model,
            "--blocks",
            "1",
            "--decoder-layers",
            "1",
            "--d-ff",
            self.d_ff,
        ]);
        if self.quiet {
            command.arg("--quiet");
        }
        command.args(&self.extra);
        command
    }

    /// Runs it to its end.
    pub(crate) fn output(&self) -> Output {
        self.command().output().expect("the topoformer binary runs")
    }
}

/// `train` on `data` with the default recipe cut to a tiny network, quietly.
pub(crate) fn train_tiny(data: &str, checkpoint: &Path, extra: &[&str]) -> Output {
    TinyTrain::new(data, checkpoint).args(extra).output()
}

/// [`train_tiny`], which must succeed; its stderr.
pub(crate) fn train_tiny_ok(data: &str, checkpoint: &Path, extra: &[&str]) -> String {
    let out = train_tiny(data, checkpoint, extra);
    assert!(out.status.success(), "train {extra:?}: {}", stderr(&out));
    stderr(&out)
}

/// `args`, which must succeed.
pub(crate) fn succeeds(args: &[&str]) -> Output {
    let out = topoformer(args);
    assert!(out.status.success(), "{args:?}: {}", stderr(&out));
    out
}

/// A JSON file, parsed.
pub(crate) fn read_json(path: &Path) -> serde_json::Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `eval` with `args` and `--json json`, which must succeed: its output and the report.
pub(crate) fn eval_json(args: &[&str], json: &Path) -> (Output, serde_json::Value) {
    let mut all = vec!["eval"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--json", json.to_str().unwrap()]);
    let out = succeeds(&all);
    (out, read_json(json))
}

/// `metrics --json` of `prediction` against `ground_truth`, which must succeed.
pub(crate) fn metrics_json(prediction: &Path, ground_truth: &Path) -> serde_json::Value {
    let out = topoformer(&[
        "metrics",
        "--prediction",
        prediction.to_str().unwrap(),
        "--ground-truth",
        ground_truth.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The whole-sequence AME (metres) of the row `name` of an `eval --json` report.
pub(crate) fn whole_sequence_ame(report: &serde_json::Value, name: &str) -> f64 {
    report["results"]
        .as_array()
        .expect("a results list")
        .iter()
        .find(|r| r["name"] == name)
        .unwrap_or_else(|| panic!("no row {name:?} in {report}"))["report"]["ame_mean"]
        .as_f64()
        .expect("a number")
}

/// `bytes` of a checkpoint with its stored config (the `meta` JSON's `config`) edited by
/// `edit`, and without the metadata checksum, which files written before session 20 lack,
/// so that the edit is read as such a file's: the weights and their checksum stay.
///
/// rust/model/tests/network.rs has its own copy: the model crate exports nothing that
/// forges a checkpoint (it would be test-only API on the library's public surface), and
/// the two test crates share no support file. Change both together.
pub(crate) fn with_config_edited(bytes: &[u8], edit: impl Fn(&mut serde_json::Value)) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let metadata = header["__metadata__"].as_object_mut().unwrap();
    let mut meta: serde_json::Value =
        serde_json::from_str(metadata["meta"].as_str().unwrap()).unwrap();
    edit(&mut meta["config"]);
    metadata.insert("meta".into(), meta.to_string().into());
    metadata.remove("meta_checksum");
    let mut text = header.to_string().into_bytes();
    // safetensors aligns the tensor data to 8 bytes by padding the header with spaces.
    text.resize(text.len().div_ceil(8) * 8, b' ');
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + n..]);
    out
}
