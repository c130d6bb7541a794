//! `topoformer eval`: the paper's tables (AME at horizons with counts, whole-sequence AME,
//! JME, AIF) for checkpoints, their decoding modes and two baselines, on a protocol's test
//! sequences; printed, and written as markdown and JSON.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use ndarray::Array3;
use topoformer_core::body::{bone_lengths, with_bone_lengths};
use topoformer_core::datasets::protocol::action_counts;
use topoformer_core::datasets::{Protocol, Sequence};
use topoformer_core::floor::on_floor_of;
use topoformer_core::Layout;
use topoformer_model::checkpoint::{self, Precision};
use topoformer_model::data::{load_protocol, ProtocolData};
use topoformer_model::evaluate::{
    markdown, score, ClassPose, ClassPoseBaseline, MeanPoseBaseline, MethodResult, MirrorBaseline,
};
use topoformer_model::{CpuBackend, Decoding, Predictor};

use super::{parse_decoding, refuse_overwriting_inputs, same_file, write_output, ProtocolArg};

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
    /// Decoding modes: both, parallel or autoregressive.
    #[arg(long, default_value = "both")]
    pub decoding: String,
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
    /// Store the exported checkpoint's weights as f16.
    #[arg(long)]
    pub f16: bool,
    /// Default decoding of the exported checkpoint (default: the one with the lower
    /// whole-sequence AME).
    #[arg(long)]
    pub export_decoding: Option<String>,
    /// CPU backend (flex or ndarray).
    #[arg(long)]
    pub backend: Option<String>,
    /// Also score every method with its prediction carried over to the test follower's own
    /// body (median bone lengths; bone directions kept): how much of the error is the body.
    /// This gives the methods ground-truth information, so those rows are marked.
    #[arg(long)]
    pub follower_body: bool,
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

/// The checkpoints of `-c`: `NAME=PATH` or `PATH` (named by its stem), with every name
/// distinct, since the names are the rows of the tables.
fn checkpoint_specs(specs: &[String]) -> Result<Vec<(String, PathBuf)>> {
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

/// Refuses a checkpoint `-c name=path` whose layout or classes do not fit the test data
/// (naming it and the classes it lacks), and notes when it was trained on another folder or
/// protocol than the one evaluated: the test sequences may then have been trained on.
fn check_checkpoint_fits(
    name: &str,
    path: &Path,
    data: &ProtocolData,
    data_root: &Path,
    protocol: Protocol,
) -> Result<()> {
    let meta = checkpoint::read_meta(path)
        .with_context(|| format!("-c {name}={}: reading the checkpoint", path.display()))?;
    if meta.layout != data.layout {
        bail!(
            "-c {name}={}: the model is for layout {}, the data is {}",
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
    let resolved = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let stored_root = meta
        .data
        .get("root")
        .and_then(|r| r.as_str())
        .map(PathBuf::from);
    let stored_protocol = meta
        .data
        .get("protocol")
        .and_then(|p| serde_json::from_value::<Protocol>(p.clone()).ok());
    let other_root = stored_root
        .as_ref()
        .is_some_and(|r| resolved(r) != resolved(data_root));
    let other_protocol = stored_protocol.is_some_and(|p| p != protocol);
    if other_root || other_protocol {
        eprintln!(
            "note: -c {name} was trained on {} under {}, and is evaluated on {} under \
             {protocol}: if they share sequences, some test sequences may have been trained on",
            stored_root.map_or("?".into(), |r| r.display().to_string()),
            stored_protocol.map_or("?".into(), |p| p.to_string()),
            data_root.display()
        );
    }
    Ok(())
}

pub fn run(args: Args) -> Result<()> {
    // Every argument is checked before the evaluation, which can take minutes.
    let checkpoints = checkpoint_specs(&args.checkpoints)?;
    let modes: Vec<Decoding> = match args.decoding.as_str() {
        "both" => vec![Decoding::Parallel, Decoding::Autoregressive],
        other => vec![Decoding::parse(other).with_context(|| {
            format!("unknown decoding {other:?} (expected both, parallel or autoregressive)")
        })?],
    };
    let export_decoding = args
        .export_decoding
        .as_deref()
        .map(parse_decoding)
        .transpose()?;
    if args.export.is_some() && checkpoints.is_empty() {
        bail!("--export needs a --checkpoint (it writes the first one again)");
    }
    if export_decoding.is_some() && args.export.is_none() {
        bail!("--export-decoding is the default decoding of the --export file; give --export");
    }
    let outputs: Vec<(&str, &PathBuf)> = [
        ("--markdown", &args.markdown),
        ("--json", &args.json),
        ("--export", &args.export),
    ]
    .into_iter()
    .filter_map(|(o, p)| p.as_ref().map(|p| (o, p)))
    .collect();
    let inputs: Vec<(&str, &std::path::Path)> = checkpoints
        .iter()
        .map(|(_, p)| ("checkpoint", p.as_path()))
        .collect();
    for (i, (option, path)) in outputs.iter().enumerate() {
        topoformer_core::files::check_file_target(path)?;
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
    let protocol = args.protocol.resolve(&args.data)?;
    let backend = match &args.backend {
        Some(b) => CpuBackend::parse(b)?,
        None => CpuBackend::default_backend()?,
    };
    let data = load_protocol(&args.data, protocol)
        .with_context(|| format!("loading {}", args.data.display()))?;
    if data.test.is_empty() {
        bail!(
            "no test sequence in {} under {protocol}: {}",
            args.data.display(),
            why_no_test(&data, protocol)
        );
    }
    // Every checkpoint is checked against the data before any of them is evaluated: a
    // mismatch found after minutes of predicting would waste them.
    for (name, path) in &checkpoints {
        check_checkpoint_fits(name, path, &data, &args.data, protocol)?;
    }
    let layout = data.layout.layout();
    let bodies = args
        .follower_body
        .then(|| followers_bodies(layout, &data.test))
        .transpose()?;
    let mut results: Vec<MethodResult> = Vec::new();
    let mut per_checkpoint: Vec<(String, PathBuf, ModeResults)> = Vec::new();

    for (name, path) in checkpoints {
        // The network at its own height; --floor-contact adds the rows with the floor step.
        let predictor = Predictor::load_on(&path, backend)
            .with_context(|| format!("loading checkpoint {}", path.display()))?
            .with_floor_contact(false);
        if predictor.layout() != data.layout {
            bail!(
                "{}: the model is for layout {}, the data is {}",
                path.display(),
                predictor.layout(),
                data.layout
            );
        }
        let mut mine = Vec::new();
        for &mode in &modes {
            let started = Instant::now();
            let preds = data
                .test
                .iter()
                .map(|s| {
                    predictor
                        .predict_with(s.interaction.leader.view(), &s.interaction.action, mode)
                        .with_context(|| format!("predicting {}", s.id))
                })
                .collect::<Result<Vec<_>>>()?;
            let secs = started.elapsed().as_secs_f64();
            let r = score(
                &format!("{name} ({})", mode.as_str()),
                layout,
                &data.test,
                &preds,
                secs,
            )?;
            eprintln!(
                "{}: whole-sequence AME {} mm, AIF {} ({:.1} s)",
                r.name,
                r.report
                    .ame_mean
                    .map_or("n/a".to_string(), |m| format!("{:.1}", m * 1000.0)),
                r.aif.map_or("n/a".to_string(), |a| format!("{a:.4}")),
                secs
            );
            results.push(r.clone());
            mine.push((mode, r));
            if let Some(bodies) = &bodies {
                let given = on_bodies(layout, bodies, &preds)?;
                let name = format!("{name} ({}){BODY_GIVEN}", mode.as_str());
                results.push(score(&name, layout, &data.test, &given, secs)?);
            }
            if args.floor_contact {
                let floored = on_leaders_floors(&data.test, &preds)?;
                let row = format!("{name} ({}){ON_FLOOR}", mode.as_str());
                results.push(score(&row, layout, &data.test, &floored, secs)?);
                if let Some(bodies) = &bodies {
                    let given = on_leaders_floors(&data.test, &on_bodies(layout, bodies, &preds)?)?;
                    let row = format!(
                        "{name} ({}){BODY_GIVEN}, on the leader's floor",
                        mode.as_str()
                    );
                    results.push(score(&row, layout, &data.test, &given, secs)?);
                }
            }
        }
        per_checkpoint.push((name, path, mine));
    }

    if !args.no_baselines {
        // Fits one baseline on the training split and scores it on `tests` (the test split,
        // or the part of it the baseline can predict), with `tests_bodies` their followers'.
        let mut baseline =
            |name: &str,
             tests: &[Sequence],
             tests_bodies: Option<&Vec<Vec<f32>>>,
             predict: &dyn Fn(&Sequence) -> topoformer_model::Result<Array3<f32>>|
             -> Result<()> {
                let started = Instant::now();
                let preds = tests
                    .iter()
                    .map(predict)
                    .collect::<std::result::Result<Vec<_>, _>>()?;
                let secs = started.elapsed().as_secs_f64();
                results.push(score(name, layout, tests, &preds, secs)?);
                if let Some(tests_bodies) = tests_bodies {
                    let given = on_bodies(layout, tests_bodies, &preds)?;
                    let name = format!("{name}{BODY_GIVEN}");
                    results.push(score(&name, layout, tests, &given, secs)?);
                }
                Ok(())
            };
        let mean = MeanPoseBaseline::fit(layout, &data.train)?;
        baseline(
            "baseline: mean training pose",
            &data.test,
            bodies.as_ref(),
            &|s| mean.predict(layout, s.interaction.leader.view()),
        )?;
        // A class seen only in testing has no class pose: those rows are scored on the test
        // sequences of the other classes, and say so in their names.
        let class_mean = ClassPoseBaseline::fit(layout, &data.train)?;
        let class_median = ClassPoseBaseline::fit_kind(layout, &data.train, ClassPose::Median)?;
        let posed: Vec<Sequence> = data
            .test
            .iter()
            .filter(|s| class_mean.knows(&s.interaction.action))
            .cloned()
            .collect();
        let unposed: BTreeSet<&str> = data
            .test
            .iter()
            .map(|s| s.interaction.action.as_str())
            .filter(|a| !class_mean.knows(a))
            .collect();
        let suffix = if unposed.is_empty() {
            String::new()
        } else {
            let classes: Vec<String> = unposed.iter().map(|a| format!("'{a}'")).collect();
            eprintln!(
                "note: no training take of class {}: the class-pose baselines are scored on \
                 the other {} of the {} test sequences",
                classes.join(", "),
                posed.len(),
                data.test.len()
            );
            format!(
                " ({} of {} test sequences; no training take of {})",
                posed.len(),
                data.test.len(),
                classes.join(", ")
            )
        };
        if posed.is_empty() {
            eprintln!("note: no test sequence has a class pose: those baselines are left out");
        } else {
            let posed_bodies = bodies
                .as_ref()
                .map(|_| followers_bodies(layout, &posed))
                .transpose()?;
            for (kind, fitted) in [("mean", &class_mean), ("median", &class_median)] {
                baseline(
                    &format!("baseline: class {kind} pose{suffix}"),
                    &posed,
                    posed_bodies.as_ref(),
                    &|s| fitted.predict(layout, s.interaction.leader.view(), &s.interaction.action),
                )?;
            }
        }
        let mirror = MirrorBaseline::fit(layout, &data.train)?;
        baseline(
            "baseline: mirrored leader",
            &data.test,
            bodies.as_ref(),
            &|s| mirror.predict(layout, s.interaction.leader.view()),
        )?;
    }
    if results.is_empty() {
        bail!("nothing to evaluate: give --checkpoint or drop --no-baselines");
    }

    let title = format!(
        "{} — {} test sequences, {} fps",
        protocol.title(),
        data.test.len(),
        data.fps
    );
    let md = markdown(&title, &results);
    write_output(None, |out| Ok(writeln!(out, "{md}")?))?;
    let json = serde_json::json!({
        "protocol": protocol,
        "data": args.data.display().to_string(),
        "test_sequences": data.test.iter().map(|s| s.id.clone()).collect::<Vec<_>>(),
        "fps": data.fps,
        "command": std::env::args().collect::<Vec<_>>().join(" "),
        "results": results,
    });
    if let Some(p) = &args.markdown {
        write_output(Some(p), |w| Ok(w.write_all(md.as_bytes())?))?;
    }
    if let Some(p) = &args.json {
        write_output(Some(p), |w| {
            Ok(serde_json::to_writer_pretty(&mut *w, &json)?)
        })?;
    }
    if let Some(out) = &args.export {
        let Some((_, path, mine)) = per_checkpoint.first() else {
            bail!("--export needs a --checkpoint");
        };
        let device = backend.device()?;
        let (model, mut meta) = checkpoint::load(path, &device)?;
        meta.decoding = match export_decoding {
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
        meta.eval = serde_json::json!({
            "protocol": protocol,
            "command": std::env::args().collect::<Vec<_>>().join(" "),
            "results": mine.iter().map(|m| &m.1).collect::<Vec<_>>(),
        });
        let precision = if args.f16 {
            Precision::F16
        } else {
            Precision::F32
        };
        checkpoint::save(out, &model, &meta, precision)?;
        eprintln!(
            "wrote {} ({:?}, default decoding {})",
            out.display(),
            precision,
            meta.decoding.as_str()
        );
    }
    Ok(())
}
