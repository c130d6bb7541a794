//! `topoformer`: the command-line edge of the project. Library errors become one-line
//! messages and a non-zero exit here.

use clap::{Parser, Subcommand};

/// Every command's `eprintln!` (this macro shadows std's in the modules below): a line on
/// stderr that is dropped, not a panic, when stderr is gone — `train … 2>&1 | head`, or a
/// `| tee log` that was killed. std's panics ("failed printing to stderr"), which ended a
/// training run there with exit code 101 and no message anyone could read. Notes and
/// progress are for a reader; a command's product (a checkpoint, a report) does not depend
/// on one.
macro_rules! eprintln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

mod commands;

#[derive(Parser)]
#[command(
    name = "topoformer",
    version,
    about = "TopoFormer: reactive motion prediction for two-person interactions"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Describe a motion file, a dataset folder (layout, frames, fps, actions, protocols) or a
    /// checkpoint.
    Info(commands::info::Args),
    /// Convert any supported file to the project's interchange format.
    Convert(commands::convert::Args),
    /// Per-frame chain-pair Gauss linking integrals, as CSV or JSON.
    Gli(commands::gli::Args),
    /// AME / JME / AIF of a predicted interaction against ground truth.
    Metrics(commands::metrics::Args),
    /// Write both people as animated armatures with limb meshes, one glTF binary (GLB).
    ExportGltf(commands::export_gltf::Args),
    /// Write the leader and the follower as one BVH file each (motion capture for other tools).
    ExportBvh(commands::export_bvh::Args),
    /// Train a TopoFormer model.
    #[cfg(feature = "model")]
    Train(Box<commands::train::Args>),
    /// Evaluate checkpoints and baselines with the paper's tables.
    #[cfg(feature = "model")]
    Eval(commands::eval::Args),
    /// Predict the follower for one leader motion.
    #[cfg(feature = "model")]
    Predict(commands::predict::Args),
    /// One checkpoint with the mean weights of forks of one run (a weight soup).
    #[cfg(feature = "model")]
    Average(commands::average::Args),
    /// One checkpoint holding several networks, predicting the mean of their predictions
    /// (an ensemble of independently trained runs).
    #[cfg(feature = "model")]
    Ensemble(commands::average::Args),
}

fn main() {
    let cli = Cli::parse();
    remove_temporaries_on_termination();
    let result = match cli.command {
        Command::Info(args) => commands::info::run(args),
        Command::Convert(args) => commands::convert::run(args),
        Command::Gli(args) => commands::gli::run(args),
        Command::Metrics(args) => commands::metrics::run(args),
        Command::ExportGltf(args) => commands::export_gltf::run(args),
        Command::ExportBvh(args) => commands::export_bvh::run(args),
        #[cfg(feature = "model")]
        Command::Train(args) => commands::train::run(*args),
        #[cfg(feature = "model")]
        Command::Eval(args) => commands::eval::run(args),
        #[cfg(feature = "model")]
        Command::Predict(args) => commands::predict::run(args),
        #[cfg(feature = "model")]
        Command::Average(args) => {
            commands::average::run(args, topoformer_model::soup::Combine::Soup)
        }
        #[cfg(feature = "model")]
        Command::Ensemble(args) => {
            commands::average::run(args, topoformer_model::soup::Combine::Ensemble)
        }
    };
    if let Err(err) = result {
        if is_broken_pipe(&err) {
            // The reader of our output went away (e.g. `| head`): not an error of ours.
            return;
        }
        eprintln!("error: {}{}", one_line(&err), bvh_reading_flags(&err));
        std::process::exit(1);
    }
}

/// The flags that set the reading a BVH height refusal names (the core says it in words, and
/// each front end in its own terms).
fn bvh_reading_flags(err: &anyhow::Error) -> String {
    let Some(fit) = err
        .chain()
        .find_map(|c| c.downcast_ref::<topoformer_core::Error>()?.bvh_fit())
    else {
        return String::new();
    };
    let unit = fit
        .unit_to_metres
        .map_or("<metres per file unit>".to_string(), |u| u.to_string());
    format!(
        " (here: --bvh-up {} --bvh-unit {unit} reads it so; --bvh-any-height turns the \
         check off)",
        fit.up.name()
    )
}

/// The chain of causes on one line, skipping causes whose text the message already ends
/// with (library errors often embed their source in their own message).
fn one_line(err: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if msg.ends_with(&text) {
            continue;
        }
        if !msg.is_empty() {
            msg.push_str(": ");
        }
        msg.push_str(&text);
    }
    msg
}

fn is_broken_pipe(err: &anyhow::Error) -> bool {
    let broken = Some(std::io::ErrorKind::BrokenPipe);
    err.chain().any(|c| {
        // serde_json's writer wraps the io error in its own, without a `source`.
        c.downcast_ref::<std::io::Error>().map(|e| e.kind()) == broken
            || c.downcast_ref::<serde_json::Error>()
                .and_then(|e| e.io_error_kind())
                == broken
    })
}

/// Ctrl-C, a job's time limit (SIGTERM) or a closed terminal (SIGHUP) during a write would
/// otherwise leave its hidden temporary file (`.NAME.tmp-PID-N`, as large as the GLB or
/// checkpoint it was to become) beside the untouched output. A thread waits for them,
/// says where an interrupted `train` can be resumed, removes the temporary files of the
/// writes under way, and ends the process as the signal would have (so a shell still sees
/// it killed by the signal).
#[cfg(unix)]
fn remove_temporaries_on_termination() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
        // The signals' default: the process ends at once, as without this handler.
        return;
    };
    std::thread::spawn(move || {
        if let Some(signal) = signals.forever().next() {
            // A batch log's last line: that a training run was cut off, and how it goes on.
            #[cfg(feature = "model")]
            if let Some(note) = commands::train::interruption_note() {
                eprintln!("{note}");
            }
            topoformer_core::files::remove_in_flight_temporaries();
            let _ = signal_hook::low_level::emulate_default_handler(signal);
            std::process::exit(128 + signal);
        }
    });
}

#[cfg(not(unix))]
fn remove_temporaries_on_termination() {}
