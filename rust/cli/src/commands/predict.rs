//! `topoformer predict`: the follower for one leader motion, written in the interchange format.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use topoformer_core::body::{bone_lengths, with_bone_lengths};
use topoformer_core::datasets::{self, interchange, Format, People, ReadOptions};
use topoformer_core::floor::on_floor_of;
use topoformer_core::{retarget, Interaction};
use topoformer_model::{CpuBackend, Decoding, Predictor};

use super::{refuse_overwriting_inputs, BvhArgs};

#[derive(clap::Args)]
pub struct Args {
    /// Trained checkpoint (.safetensors); default: $TOPOFORMER_CHECKPOINT, else the shipped
    /// model (`models/topoformer-sbu.safetensors` of the checkout this binary was built from).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Motion file holding the leader (any format `topoformer info` reads, or a one-person
    /// BVH file: the leader alone); its leader is used and its follower, if any, ignored. An
    /// ExPI or CHI3D take is retargeted to a Kinect-15 model's layout; at another frame rate
    /// than the model's it is predicted at the model's and the follower resampled back.
    #[arg(long)]
    pub input: PathBuf,
    /// Input format (default: detected).
    // `--format` was its name before every command that reads a motion file took
    // `--input-format`: kept, hidden, so that existing scripts run.
    #[arg(long, alias = "format", value_parser = super::values::format())]
    pub input_format: Option<Format>,
    /// Use the file's second person as the leader.
    #[arg(long)]
    pub second_person: bool,
    /// Interaction class (one of the checkpoint's labels; default: the file's own action).
    #[arg(long)]
    pub action: Option<String>,
    /// Output interchange file (.json): the leader as given and the predicted follower, at
    /// the input's frame rate (one follower pose per leader frame).
    #[arg(long, short)]
    pub output: PathBuf,
    /// Decoding (default: the checkpoint's).
    #[arg(long, value_parser = super::values::decoding())]
    pub decoding: Option<Decoding>,
    /// CPU backend (default: this build's default).
    #[arg(long, value_parser = super::values::backend())]
    pub backend: Option<CpuBackend>,
    /// Put the predicted reaction on the body of the follower (second person) in this
    /// motion file, or of the one person of a one-person BVH file: each bone's median length
    /// over its frames, bone directions the model's. The input itself is fine: then the
    /// person who is not the leader.
    #[arg(long, value_name = "FILE")]
    pub follower_body: Option<PathBuf>,
    /// Format of the --follower-body file (default: detected from it; the input's own
    /// format when it is the input).
    #[arg(long, value_parser = super::values::format(), requires = "follower_body")]
    pub follower_body_format: Option<Format>,
    #[command(flatten)]
    pub bvh: BvhArgs,
    /// Keep the network's own height for the follower. By default it is shifted vertically
    /// (after --follower-body) so that its floor — the median over the frames of its lowest
    /// joint's height — is the leader's.
    #[arg(long)]
    pub keep_model_height: bool,
}

pub fn run(args: Args) -> Result<()> {
    let checkpoint = match &args.checkpoint {
        Some(path) => path.clone(),
        None => super::default_checkpoint()?,
    };
    // Everything that can be checked without the model first.
    let mut inputs = vec![
        ("--checkpoint", checkpoint.as_path()),
        ("--input", args.input.as_path()),
    ];
    if let Some(body) = &args.follower_body {
        inputs.push(("--follower-body", body.as_path()));
    }
    refuse_overwriting_inputs("--output", &args.output, &inputs)?;
    topoformer_core::files::check_file_target(&args.output)?;
    super::require_interchange_output(&args.output)?;
    let requested_mode = args.decoding;
    let format = args.input_format;
    let options = args.bvh.options()?;
    let mut read_inputs = vec![(args.input.as_path(), format)];
    if let Some(body) = &args.follower_body {
        read_inputs.push((body.as_path(), args.follower_body_format));
    }
    args.bvh.check_applies(&read_inputs)?;
    let backend = match args.backend {
        Some(b) => b,
        None => CpuBackend::default_backend()?,
    };
    // The floor step is taken here, after the body step (which moves the feet: it keeps
    // the root and changes the legs' lengths).
    let predictor = Predictor::load_on(&checkpoint, backend)
        .with_context(|| format!("loading {}", checkpoint.display()))?
        .with_floor_contact(false);
    // No "reading FILE" context: the readers' errors name the file already.
    let input = datasets::read_people(&args.input, format, &options)?;
    super::note_reading_people(&args.input, format, &input);
    let input = in_models_layout(input, &args.input, &predictor)?;
    if args.second_person && input.people.len() < 2 {
        bail!(
            "--second-person: {} holds one person (a one-person BVH file), who is the leader; \
             leave out --second-person",
            args.input.display()
        );
    }
    let action = match &args.action {
        // Trimmed as `convert --action` and the takes folders trim a label (`" kick "`).
        Some(a) => datasets::check_label(a)
            .with_context(|| format!("--action {a:?}"))?
            .to_string(),
        None if !input.action.is_empty() => {
            // The file's own class: one of another dataset (ExPI's `a-frame`) is no label
            // of this checkpoint, and the fix is the option, not the file.
            if !predictor.labels().contains(&input.action) {
                bail!(
                    "{}: its class {:?} is not one of the checkpoint's; pass --action (one of \
                     {:?})",
                    args.input.display(),
                    input.action,
                    predictor.labels()
                );
            }
            input.action.clone()
        }
        None => bail!(
            "{} names no action; pass --action (one of {:?})",
            args.input.display(),
            predictor.labels()
        ),
    };
    let leader = input.people[usize::from(args.second_person)].clone();
    let fps = input.fps;
    if predictor.resamples(fps)? {
        eprintln!(
            "note: predicting at the model's {} fps and resampling the follower back to the \
             input's {fps} fps",
            predictor.fps()
        );
    }
    let mode = requested_mode.unwrap_or_else(|| predictor.decoding());
    // The library's rate handling, as the Python module's `Model.predict(fps=)` and the
    // add-on use: the leader is written as given and the follower has one pose per leader
    // frame. (The floor step is off on `predictor`; it is taken below, after the body.)
    let bar = WindowBar::default();
    let mut follower = predictor.predict_at_rate_reporting(
        leader.view(),
        fps,
        &action,
        mode,
        &mut |done, total| bar.tell(done, total),
    )?;
    bar.finish();
    // The command as typed: a default checkpoint by its file name only (its absolute path
    // is this machine's, and the file, a GLB made from it, gets shared).
    let model = match &args.checkpoint {
        Some(path) => format!("--checkpoint {}", path.display()),
        None => format!(
            "with the default checkpoint {}",
            checkpoint.file_name().unwrap_or_default().to_string_lossy()
        ),
    };
    let mut source = format!(
        "{}: topoformer predict {model} ({}) from {}",
        topoformer_core::interaction::PREDICTED_SOURCE,
        mode.as_str(),
        args.input.display()
    );
    if let Some(path) = &args.follower_body {
        // Reading the input again: its format and its non-leading person; another file: its
        // own format (named or detected) and its follower.
        let is_input = path == &args.input;
        let format = if is_input {
            args.follower_body_format.or(format)
        } else {
            args.follower_body_format
        };
        let lengths = follower_body(
            path,
            format,
            is_input.then_some(args.second_person),
            &options,
            &predictor,
        )?;
        follower = with_bone_lengths(predictor.layout().layout(), follower.view(), &lengths)
            .with_context(|| {
                format!(
                    "putting the reaction on the follower's body of {}",
                    path.display()
                )
            })?;
        source.push_str(&format!(", on the follower's body of {}", path.display()));
    }
    if args.keep_model_height {
        source.push_str(", at the network's own height");
    } else {
        follower = on_floor_of(follower.view(), leader.view())
            .context("putting the follower on the leader's floor")?;
        source.push_str(", on the leader's floor");
    }
    let out = Interaction::new(predictor.layout(), fps, action, source, leader, follower)?;
    interchange::write(&args.output, &out)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "wrote {} ({})",
        args.output.display(),
        super::count(out.frames(), "frame")
    );
    Ok(())
}

/// The bone lengths of the follower in `path`: its second person, or the one person of a
/// one-person BVH file. `input_second_person` is `Some(--second-person)` when `path` is the
/// input itself: then the person who is not the leader.
fn follower_body(
    path: &Path,
    format: Option<Format>,
    input_second_person: Option<bool>,
    options: &ReadOptions,
    predictor: &Predictor,
) -> Result<Vec<f32>> {
    let take = datasets::read_people(path, format, options)?;
    super::note_reading_people(path, format, &take);
    let take = in_models_layout(take, path, predictor)?;
    let person = match (input_second_person, take.people.len()) {
        (Some(_), 1) => bail!(
            "--follower-body {}: the input holds one person, the leader; give the follower's \
             own file (a one-person BVH of the follower is fine)",
            path.display()
        ),
        (Some(true), _) | (None, 1) => &take.people[0],
        _ => &take.people[1],
    };
    bone_lengths(take.layout.layout(), person.view())
        .with_context(|| format!("measuring the follower's body in {}", path.display()))
}

/// `take` in the model's layout: as it is, or retargeted (with a note) where a map exists.
fn in_models_layout(take: People, path: &Path, predictor: &Predictor) -> Result<People> {
    let (from, to) = (take.layout, predictor.layout());
    if from == to {
        return Ok(take);
    }
    if !retarget::can_retarget(from, to) {
        bail!(
            "{} is in layout {from}, the model expects {to} (and {from} cannot be retargeted \
             to it): use a checkpoint trained on {from}",
            path.display()
        );
    }
    eprintln!(
        "note: retargeting {} from {from} to the model's {to}",
        path.display()
    );
    let people = take
        .people
        .iter()
        .map(|p| retarget::motion(p.view(), from, to))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(People::new(to, take.fps, take.action, take.source, people)?)
}

/// A progress bar over the prediction's windows on a terminal's stderr (a 10,000-frame take
/// decoded autoregressively is a minute): drawn only for a prediction of several windows,
/// and not at all where stderr is not a terminal (indicatif hides it).
#[derive(Default)]
struct WindowBar(std::cell::OnceCell<indicatif::ProgressBar>);

impl WindowBar {
    fn tell(&self, done: usize, total: usize) -> bool {
        if total > 1 {
            let bar = self.0.get_or_init(|| {
                let bar = indicatif::ProgressBar::new(total as u64);
                bar.set_style(
                    indicatif::ProgressStyle::with_template(
                        "{elapsed_precise} [{bar:30}] {pos}/{len} windows  ETA {eta_precise}",
                    )
                    .expect("static template")
                    .progress_chars("=> "),
                );
                bar
            });
            bar.set_position(done as u64);
        }
        true
    }

    fn finish(&self) {
        if let Some(bar) = self.0.get() {
            bar.finish_and_clear();
        }
    }
}
