//! `topoformer info`: what a motion file, a dataset folder or a checkpoint holds.

use std::path::{Path, PathBuf};

use anyhow::Result;
use topoformer_core::datasets::protocol::{split_refs, takes_split_csv, TAKES_SPLIT_FILE};
use topoformer_core::datasets::{self, bvh, Dataset, Format, Protocol};

use super::{write_output, BvhArgs};

#[derive(clap::Args)]
pub struct Args {
    /// A motion file, a dataset folder (ExPI, CHI3D, SBU Kinect, a folder of your own takes;
    /// with how each protocol splits it) or a checkpoint (.safetensors).
    pub path: PathBuf,
    /// Format of a motion file (default: detected from the file); not for a folder or a
    /// checkpoint.
    #[arg(long, value_parser = super::values::format())]
    pub input_format: Option<Format>,
    /// Print JSON instead of the human-readable summary.
    #[arg(long)]
    pub json: bool,
    /// For a takes folder: write its default protocol's split, as it is now, as a
    /// split.csv (`take,split` lines) to this file — the folder's own split.csv pins it,
    /// so that takes added later no longer move takes between train and test.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["json", "input_format"])]
    pub write_split: Option<PathBuf>,
    #[command(flatten)]
    pub bvh: BvhArgs,
}

pub fn run(args: Args) -> Result<()> {
    if let Some(out) = &args.write_split {
        return write_split(&args.path, out);
    }
    if is_checkpoint(&args.path) {
        if let Some(format) = args.input_format {
            anyhow::bail!(
                "{}: --input-format {format} names how a motion file is read; a checkpoint \
                 is described without it",
                args.path.display()
            );
        }
        return checkpoint(&args);
    }
    let format = args.input_format;
    let bvh = match format {
        // A folder goes on to `describe_as`, which refuses a format for it.
        Some(format) => format == Format::Bvh && !args.path.is_dir(),
        None => args.path.is_file() && matches!(Format::detect(&args.path), Ok(Format::Bvh)),
    };
    if bvh {
        return bvh_file(&args);
    }
    args.bvh.check_applies(&[(&args.path, format)])?;
    let summary = datasets::describe_as(&args.path, format)?;
    for note in &summary.notes {
        eprintln!("note: {note}");
    }
    write_output(None, |out| {
        if args.json {
            writeln!(out, "{}", serde_json::to_string_pretty(&summary)?)?;
        } else {
            writeln!(out, "{summary}")?;
        }
        Ok(())
    })?;
    // The summary lists the bad takes and why each protocol cannot split the folder; the
    // exit status says the folder cannot be used as it is (`train` and `eval` would refuse
    // it), for scripts. With --json the list is in the JSON on stdout, not "above".
    let listed = if args.json {
        "listed in bad_takes of the JSON"
    } else {
        "listed above"
    };
    if !summary.bad_takes.is_empty() {
        anyhow::bail!(
            "{}: {} take(s) cannot be used ({listed}); train and eval refuse the folder \
             until they are fixed or moved out",
            args.path.display(),
            summary.bad_takes.len()
        );
    }
    // The default protocol (first) is what `train` and `eval` use unnamed.
    if let Some(default) = summary.protocols.first() {
        if let Some(why) = &default.error {
            anyhow::bail!(
                "{}: its default protocol {} cannot split it, so train and eval refuse the \
                 folder without another --protocol: {why}",
                args.path.display(),
                default.protocol
            );
        }
    }
    Ok(())
}

/// `--write-split`: the default protocol's parts of the takes folder `folder`, written as a
/// split.csv that the `takes-split` protocol reads back as the same parts.
fn write_split(folder: &Path, out: &Path) -> Result<()> {
    let is_takes = folder.is_dir() && datasets::detect_dataset(folder) == Some(Dataset::Takes);
    if !is_takes {
        anyhow::bail!(
            "--write-split: {} is not a folder of your own takes (only such a folder is split \
             by a split.csv)",
            folder.display()
        );
    }
    let existing = folder.join(TAKES_SPLIT_FILE);
    let mut inputs = vec![("folder", folder)];
    if existing.is_file() {
        inputs.push(("folder's own split.csv", existing.as_path()));
    }
    super::refuse_overwriting_inputs("--write-split", out, &inputs)?;
    let protocol = Protocol::default_for(folder)?;
    let (train, test) = split_refs(folder, protocol)?;
    topoformer_core::files::write_atomic(out, takes_split_csv(&train, &test)?.as_bytes())?;
    eprintln!(
        "wrote {}: {} train and {} test takes, {protocol}'s split of {} (read back as it by \
         takes-split when it is the folder's {TAKES_SPLIT_FILE})",
        out.display(),
        train.len(),
        test.len(),
        folder.display()
    );
    Ok(())
}

/// A BVH file: one person or two, read with the `--bvh-*` options, with each person's
/// standing height (what tells a unit or up-axis mistake).
fn bvh_file(args: &Args) -> Result<()> {
    let people = datasets::read_people(&args.path, Some(Format::Bvh), &args.bvh.options()?)?;
    let heights: Vec<f64> = people
        .people
        .iter()
        .filter_map(|p| bvh::standing_height(people.layout, p.view()))
        .collect();
    let (frames, fps, n) = (people.frames(), people.fps, people.people.len());
    let joints = people.layout.layout().joint_count();
    write_output(None, |out| {
        if args.json {
            let value = serde_json::json!({
                "path": args.path,
                "format": Format::Bvh,
                "layout": people.layout,
                "joints": joints,
                "persons": n,
                "sequences": 1,
                "frames": frames,
                "min_frames": frames,
                "max_frames": frames,
                "fps": fps,
                "actions": { "": 1 },
                "protocols": [],
                "standing_heights_m": heights,
            });
            writeln!(out, "{}", serde_json::to_string_pretty(&value)?)?;
            return Ok(());
        }
        writeln!(out, "path:      {}", args.path.display())?;
        writeln!(out, "format:    bvh")?;
        writeln!(out, "layout:    {} ({joints} joints)", people.layout)?;
        if n == 1 {
            writeln!(
                out,
                "persons:   1 (the leader only: `predict --input` takes it as it is; a \
                 follower needs its own file, `convert <leader> --second <follower>`)"
            )?;
        } else {
            writeln!(out, "persons:   2 (leader, follower)")?;
        }
        writeln!(out, "sequences: 1")?;
        writeln!(out, "frames:    {frames}")?;
        writeln!(out, "fps:       {fps} ({:.2} s)", frames as f32 / fps)?;
        let h: Vec<String> = heights.iter().map(|h| format!("{h:.2} m")).collect();
        writeln!(
            out,
            "heights:   {} (standing: median head to lowest joint)",
            h.join(", ")
        )?;
        writeln!(out, "actions:   (none)")?;
        Ok(())
    })
}

fn is_checkpoint(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("safetensors"))
}

#[cfg(not(feature = "model"))]
fn checkpoint(args: &Args) -> Result<()> {
    anyhow::bail!(
        "{}: reading checkpoints needs the CLI built with its `model` feature",
        args.path.display()
    )
}

/// The checkpoint's metadata: everything but the weights (`--json`: all of it). The weights
/// are loaded too, so that a file `predict` would refuse (weights that do not fit the
/// stored config) is refused here rather than described as a model it is not.
#[cfg(feature = "model")]
fn checkpoint(args: &Args) -> Result<()> {
    let device = topoformer_model::CpuBackend::default_backend()?.device()?;
    let (loaded, meta) = topoformer_model::checkpoint::load_ensemble(&args.path, &device)?;
    let networks = loaded.len();
    let precision = topoformer_model::checkpoint::stored_precision(&args.path)?;
    write_output(None, |out| {
        if args.json {
            let mut value = serde_json::to_value(&meta)?;
            if let Some(fields) = value.as_object_mut() {
                fields.insert("networks".into(), networks.into());
                fields.insert("precision".into(), serde_json::to_value(precision)?);
            }
            writeln!(out, "{}", serde_json::to_string_pretty(&value)?)?;
        } else {
            write!(out, "{}", describe(&args.path, &meta, networks, precision))?;
        }
        Ok(())
    })
}

#[cfg(feature = "model")]
fn describe(
    path: &Path,
    meta: &topoformer_model::checkpoint::CheckpointMeta,
    networks: usize,
    precision: Option<topoformer_model::checkpoint::Precision>,
) -> String {
    use std::fmt::Write;

    use serde_json::Value;
    use topoformer_model::checkpoint::Precision;
    use topoformer_model::config::RelativeEncoding;

    let c = &meta.config;
    let relative = match c.encoder.relative {
        RelativeEncoding::SrRpe { query, key, value } => {
            let tables: Vec<&str> = [(query, "query"), (key, "key"), (value, "value")]
                .into_iter()
                .filter_map(|(on, name)| on.then_some(name))
                .collect();
            format!("srRPE ({} tables)", tables.join(", "))
        }
        RelativeEncoding::MlpPe => "MLP positional encoding".into(),
        RelativeEncoding::None => "no relative encoding".into(),
    };
    let text = |v: &Value| match v {
        Value::String(s) => s.clone(),
        Value::Null => "–".into(),
        other => other.to_string(),
    };
    let (data, training) = (&meta.data, &meta.training);
    let mut out = String::new();
    let mut line = |label: &str, value: String| {
        let _ = writeln!(out, "  {label:<13} {value}");
    };
    line(
        "layout",
        format!(
            "{} ({} joints), {} fps",
            meta.layout.as_str(),
            c.joints,
            meta.fps
        ),
    );
    line(
        "classes",
        format!("{}: {}", meta.labels.len(), meta.labels.join(", ")),
    );
    line(
        "network",
        format!(
            "N_d {}, TST {}, {} × {} heads with {relative}, {}{}",
            c.d_model,
            if c.tst.enabled { "on" } else { "off" },
            super::count(c.encoder.blocks, "encoder block"),
            c.encoder.heads,
            super::count(c.decoder.layers, "decoder layer"),
            if c.class_prior { ", class prior" } else { "" }
        ),
    );
    // An `--f16` checkpoint reads as the f32 one it was made from; only its weights differ.
    line(
        "weights",
        match precision {
            Some(Precision::F16) => "f16 (widened to f32 when loaded)".into(),
            Some(Precision::F32) => "f32".into(),
            None => "f16 and f32 mixed".into(),
        },
    );
    line(
        "normalisation",
        normalisation_option(c.normalisation).into(),
    );
    line(
        "decoding",
        format!("{:?} by default", meta.decoding).to_lowercase(),
    );
    let mut augmented = String::new();
    if let Some(classes) = data["role_swapped_classes"]
        .as_array()
        .filter(|c| !c.is_empty())
    {
        let classes: Vec<String> = classes.iter().map(&text).collect();
        augmented += &format!(", role-swapped copies of {}", classes.join(", "));
    }
    if data["mirrored"] == Value::Bool(true) {
        augmented += ", mirrored copies";
    }
    let mut validation = String::new();
    if let Some(groups) = data["validation_groups"]
        .as_array()
        .filter(|g| !g.is_empty())
    {
        let groups: Vec<String> = groups.iter().map(&text).collect();
        validation = format!("; validation on the held-out groups {}", groups.join(", "));
    }
    let folder = data["root"]
        .as_str()
        .map_or(String::new(), |r| format!(" in {r}"));
    line(
        "data",
        format!(
            "{}{folder}, protocol {}, {} training sequences{augmented}{validation}",
            text(&data["dataset"]),
            protocol_option(&data["protocol"]),
            text(&data["train_sequences"])
        ),
    );
    // One run: its epochs, steps, time, seed and the checkpoint it started from.
    let run = |training: &Value| {
        // "1 epoch", not "1 epochs"; "– epochs" where the run did not record it.
        let counted = |v: &Value, noun: &str| match v.as_u64() {
            Some(n) => super::count(n as usize, noun),
            None => format!("{} {noun}s", text(v)),
        };
        let mut s = format!(
            "{}, {}, {} s, seed {}",
            counted(&training["epochs_done"], "epoch"),
            counted(&training["steps"], "step"),
            training["elapsed_s"]
                .as_f64()
                .map_or("–".into(), |t| format!("{t:.0}")),
            text(&training["options"]["seed"])
        );
        if let Some(start) = training["options"]["init_from"].as_str() {
            s.push_str(&format!(", started from {start}"));
        }
        let stopped = &training["stopped_in_epoch"];
        if stopped.is_object() {
            s.push_str(&format!(
                ", stopped by --max-steps after {} of the {} steps of epoch {}",
                text(&stopped["steps"]),
                text(&stopped["of"]),
                text(&stopped["epoch"])
            ));
        }
        s
    };
    // The per-epoch validation figures of the last finished epoch (of the network the run
    // wrote then: within the averaging window, the average), in mm.
    let validation_figures = |training: &Value| -> Option<String> {
        // A run stopped inside an epoch wrote the network of that moment.
        let stopped = training["stopped_in_epoch"]["figures"].as_object();
        let last = stopped.or(training["last_epoch"].as_object())?;
        let when = match stopped {
            Some(_) => " (stopped in it)",
            None => "",
        };
        let mm = |key: &str| {
            last.get(key)
                .and_then(Value::as_f64)
                .map_or("–".into(), |m| format!("{:.1}", m * 1e3))
        };
        let count = data["validation_sequences"].as_array().map(Vec::len);
        if count == Some(0) {
            return Some("none (no sequence held out)".into());
        }
        Some(format!(
            "{} held-out sequences; epoch {}{when}: AME parallel {} / autoregressive {} mm, \
             MPJPE teacher-forced {} / parallel {} / autoregressive {} mm",
            count.map_or("–".into(), |n| n.to_string()),
            last.get("epoch").map_or("–".into(), &text),
            mm("val_ame_parallel"),
            mm("val_ame_autoregressive"),
            mm("val_teacher_forced"),
            mm("val_parallel"),
            mm("val_autoregressive"),
        ))
    };
    // A soup's or an ensemble's members, one line each (a member that is itself a soup or
    // an ensemble says so, with its count).
    let member = |m: &Value| {
        let t = &m["training"];
        let what = match (t["soup_of"].as_array(), t["ensemble_of"].as_array()) {
            (Some(runs), _) => format!("a weight soup of {} runs", runs.len()),
            (_, Some(members)) => format!("an ensemble of {} checkpoints", members.len()),
            _ => run(t),
        };
        format!("{}: {what}", text(&m["checkpoint"]))
    };
    match (
        training["soup_of"].as_array(),
        training["ensemble_of"].as_array(),
    ) {
        (Some(members), _) => {
            line(
                "training",
                format!("the mean of the weights of {} runs:", members.len()),
            );
            for m in members {
                line("", member(m));
            }
        }
        (_, Some(members)) => {
            line(
                "training",
                format!(
                    "an ensemble of {networks} networks (the mean of their predictions) from \
                     {} checkpoints:",
                    members.len()
                ),
            );
            for m in members {
                line("", member(m));
            }
        }
        _ => {
            line("training", run(training));
            if let Some(figures) = validation_figures(training) {
                line("validation", figures);
            }
            if networks > 1 {
                line(
                    "networks",
                    format!("{networks} (the mean of their predictions)"),
                );
            }
        }
    }
    line("command", text(&training["command"]));
    let results = meta.eval["results"].as_array().cloned().unwrap_or_default();
    if results.is_empty() {
        line("evaluation", "none stored".into());
    }
    for (i, r) in results.iter().enumerate() {
        let mm = |v: &Value| v.as_f64().map_or("–".into(), |m| format!("{:.1}", m * 1e3));
        line(
            if i == 0 { "evaluation" } else { "" },
            format!(
                "{}: AME {} mm, JME {} mm, AIF {} ({} sequences, {})",
                text(&r["name"]),
                mm(&r["report"]["ame_mean"]),
                mm(&r["report"]["jme_mean"]),
                r["aif"].as_f64().map_or("–".into(), |a| format!("{a:.4}")),
                text(&r["report"]["sequences"]),
                protocol_option(&meta.eval["protocol"])
            ),
        );
    }
    format!("{}: TopoFormer checkpoint\n{out}", path.display())
}

/// The `--normalisation` spelling of a mode (the library's names are the serde ones).
#[cfg(feature = "model")]
fn normalisation_option(n: topoformer_core::features::Normalisation) -> &'static str {
    use topoformer_core::features::Normalisation;
    match n {
        Normalisation::FirstPersonFacing => "first-person-facing",
        Normalisation::LeaderMeanFacing => "leader-mean-facing",
        Normalisation::ExpiPerFrame => "expi-per-frame",
        Normalisation::None => "none",
    }
}

/// The `--protocol` spelling of a protocol stored in a checkpoint (serde's `sbu_interformer`
/// is `sbu-interformer`); anything that does not parse is shown as stored.
#[cfg(feature = "model")]
fn protocol_option(v: &serde_json::Value) -> String {
    match serde_json::from_value::<datasets::Protocol>(v.clone()) {
        Ok(p) => p.to_string(),
        Err(_) => match v {
            serde_json::Value::String(s) => s.clone(),
            serde_json::Value::Null => "–".into(),
            other => other.to_string(),
        },
    }
}
