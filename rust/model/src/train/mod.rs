//! The training loop (section 4.2): Adam, learning rate 1e-4, batch 6, 50 epochs, windows of
//! up to `window` frames, the configured loss ([`Loss`]; the paper's MPJPE among them),
//! per-epoch validation, a JSONL log, atomic checkpoints and resumable state.
//!
//! Reproducibility: the shuffling RNG (SplitMix64) and Burn's device RNG (initialisation;
//! reseeded with `seed + epoch` at every epoch) are seeded from `seed`, and every step draws
//! its dropout seed from the shuffling RNG ([`batch_gradients`]), so a CPU run and a resumed
//! run give the same weights.

mod batches;
mod options;
mod resume;
mod state;
mod validation;

pub use batches::{
    batch_gradients, jitter_leader, prediction_window_around, shard_batches, Item, Loss, SplitMix,
    BATCH_SHARDS,
};
pub use options::{EpochRecord, Event, Outputs, TrainOptions, TrainReport, TrainRun};
pub use resume::{content_fingerprint, TrainedOn};
pub use state::{saved_options, saved_progress, SavedProgress};
pub use validation::{validate, Validation};

use std::time::Instant;

use burn::module::Module;
use burn::optim::AdamConfig;
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device};
use ndarray::Array2;

use crate::backend::on_compute_thread;
use crate::checkpoint;
use crate::error::{ModelError, Result};
use crate::evaluate::ClassPose;
use crate::network::TopoFormer;
use crate::soup::WeightAverage;
use batches::windows;
use resume::{
    backend_of, config_differences, flagged, json_differences, started_from,
    trained_on_differences, OPTIONS_A_RESUME_MAY_CHANGE,
};
use state::{
    append_jsonl, remove_stale_temporaries, save_state, training_meta, write_jsonl, AverageFile,
    PartialEpoch, ResumeState,
};

/// Trains a network on `device`, reporting progress to `on_event`. The run's `meta` is
/// written into every checkpoint (its `training` field is completed with the options,
/// epochs and time). With `resume`, continues from `outputs.state` when it exists, refusing
/// a state written for another config, other options that change what is learnt, or other
/// data ([`TrainedOn`]); the log is then cut back to the state's epochs. A fresh run
/// replaces the log and the state of an earlier run of `outputs` at its first commit (the
/// end of its first epoch, or its stop by `max_steps`); refusing to start over a resumable
/// run is the caller's choice (`topoformer train` refuses without `--overwrite`).
pub fn train(
    run: &TrainRun<'_>,
    device: &Device,
    on_event: impl FnMut(&Event) + Send,
) -> Result<TrainReport> {
    on_compute_thread(|| train_on_this_thread(run, device, on_event))
}

fn train_on_this_thread(
    run: &TrainRun<'_>,
    device: &Device,
    mut on_event: impl FnMut(&Event),
) -> Result<TrainReport> {
    let TrainRun {
        config,
        options,
        train_items,
        val_items,
        meta,
        outputs,
        resume,
    } = *run;
    config.validate().map_err(ModelError::Config)?;
    if train_items.is_empty() {
        return Err(ModelError::Input("no training sequences".into()));
    }
    if options.batch_size == 0 || options.window < 2 || options.epochs == 0 {
        return Err(ModelError::Config(
            "batch size and epochs must be > 0 and the window at least 2 frames".into(),
        ));
    }
    if options.window > config.max_frames {
        return Err(ModelError::Config(format!(
            "window {} exceeds the model's max_frames {}",
            options.window, config.max_frames
        )));
    }
    for it in train_items.iter().chain(val_items) {
        if it.class >= config.classes {
            return Err(ModelError::Input(format!(
                "{}: class {} out of range (config has {})",
                it.id, it.class, config.classes
            )));
        }
        if it.prepared.follower.is_none() {
            return Err(ModelError::Input(format!("{}: no follower motion", it.id)));
        }
    }
    remove_stale_temporaries(outputs);
    let layout = meta.layout.layout();
    let ad = device.clone().autodiff();
    ad.seed(options.seed);
    let mut model = TopoFormer::new(config, &ad);
    model = if config.class_prior {
        model.with_class_poses(&class_followers(
            train_items,
            config.classes,
            config.joints,
            options.prior_start,
        )?)?
    } else {
        model.with_output_bias(&mean_follower(train_items))
    };
    let mut optim = AdamConfig::new().with_epsilon(options.adam_epsilon).init();
    let mut rng = SplitMix(options.seed);
    let mut epochs_done = 0;
    let mut steps_done = 0;
    let mut elapsed_before = 0.0;
    let mut history = Vec::new();
    let mut average: Option<WeightAverage> = None;
    let mut partial: Option<PartialEpoch> = None;

    let trained_on = TrainedOn::of(meta, train_items, val_items);
    let state_file = outputs.state.join("state.json");
    let resumed = resume && state_file.exists();
    if resumed {
        let text =
            std::fs::read_to_string(&state_file).map_err(|e| ModelError::io(&state_file, e))?;
        let st: ResumeState = serde_json::from_str(&text)
            .map_err(|e| ModelError::resume_state(&state_file, format!("does not parse: {e}")))?;
        let mut refusals = Vec::new();
        if st.config != *config {
            refusals.push(format!(
                "for a different model config ({})",
                config_differences(&st.config, config)
            ));
        }
        let mut option_changes = flagged(json_differences(
            &st.options,
            options,
            &OPTIONS_A_RESUME_MAY_CHANGE,
        ));
        if let (Some(was), Some(now)) = (&st.backend, backend_of(meta)) {
            if *was != now {
                option_changes.push(format!("--backend: {was} → {now}"));
            }
        }
        if !option_changes.is_empty() {
            refusals.push(format!(
                "with other training options ({})",
                option_changes.join(", ")
            ));
        }
        match &st.trained_on {
            Some(was) => {
                let data_changes = trained_on_differences(was, &trained_on);
                if !data_changes.is_empty() {
                    refusals.push(format!(
                        "for other training data ({})",
                        data_changes.join(", ")
                    ));
                }
            }
            None => {
                return Err(ModelError::resume_state(
                    &state_file,
                    "predates the record of what a run trains on (classes, data \
                     folder, protocol, training sequences), so --resume cannot check that this \
                     run continues on the same: start over with --overwrite instead of --resume",
                ))
            }
        }
        if !refusals.is_empty() {
            return Err(ModelError::resume_state(
                &state_file,
                format!(
                    "was written {}; pass the options and data of the killed run, \
                     or start over with --overwrite instead of --resume",
                    refusals.join("; ")
                ),
            ));
        }
        let read = |name: &str| -> Result<Bytes> {
            let p = outputs.state.join(name);
            let v = std::fs::read(&p).map_err(|e| ModelError::io(&p, e))?;
            Ok(Bytes::from_bytes_vec(v))
        };
        let record = ModuleRecord::from_bytes(read(&st.model_file)?).map_err(|e| {
            ModelError::resume_state(outputs.state.join(&st.model_file), e.to_string())
        })?;
        model = model.try_load_record(record).map_err(|e| {
            ModelError::resume_state(outputs.state.join(&st.model_file), e.to_string())
        })?;
        optim = optim.from_bytes(read(&st.optim_file)?).map_err(|e| {
            ModelError::resume_state(outputs.state.join(&st.optim_file), e.to_string())
        })?;
        if let Some(saved) = &st.average {
            let path = outputs.state.join(&saved.file);
            let bytes = std::fs::read(&path).map_err(|e| ModelError::io(&path, e))?;
            average = Some(
                WeightAverage::from_bytes(&bytes, saved.epochs, &model.valid()).ok_or_else(
                    || ModelError::resume_state(&path, "the weight average does not fit the model"),
                )?,
            );
        }
        if let Some(p) = &st.partial {
            if p.epoch != st.epochs_done || p.order.iter().any(|&(i, _)| i >= train_items.len()) {
                return Err(ModelError::resume_state(
                    &state_file,
                    "its unfinished epoch does not follow its finished ones",
                ));
            }
        }
        partial = st.partial;
        epochs_done = st.epochs_done;
        steps_done = st.steps_done;
        rng = st.rng;
        elapsed_before = st.elapsed_s;
        history = st.history;
        // The log gets its line of an epoch before the state commits that epoch, so a run
        // killed in between has logged an epoch it will run again: the log is cut back to the
        // committed epochs (written whole, then renamed, so a kill now loses no line).
        write_jsonl(&outputs.log, &history)?;
    } else {
        if let Some(start) = &options.init_from {
            model = started_from(model, start, config, &meta.labels, &ad)?;
        }
    }
    // A fresh run (also `resume` with nothing to resume) starts a fresh log, but only at
    // its first commit: until then the state of an earlier run of these outputs is still
    // there, and its log with it (a run killed while loading or in its first epoch used to
    // leave that state without its log).
    let mut log_replaced = resumed;

    let steps_per_epoch = train_items.len().div_ceil(options.batch_size);
    on_event(&Event::Start {
        epoch: epochs_done,
        epochs: options.epochs,
        steps_per_epoch,
        steps_done,
    });
    let started = Instant::now();
    let reached = |steps: usize| options.max_steps.is_some_and(|m| steps >= m);
    for epoch in epochs_done..options.epochs {
        if reached(steps_done) {
            break;
        }
        // Not dead although dropout no longer draws from the device RNG: Burn initialises
        // most parameters lazily, on first use, so the first epoch's reseed decides their
        // values (removing it changes the weights of a seeded run).
        ad.seed(options.seed.wrapping_add(epoch as u64 + 1));
        // An epoch a stopped run began continues with its batches (their windows and order
        // were drawn from the RNG then); any other draws its own.
        let (order, first_step, mut loss_sum) = match partial.take() {
            Some(p) => (p.order, p.steps, p.loss_sum),
            None => {
                let mut order = windows(train_items, options.window, &mut rng);
                rng.shuffle(&mut order);
                (order, 0, 0f64)
            }
        };
        let mut loss_n = first_step;
        let mut stopped_at = None;
        for (step, chunk) in order
            .chunks(options.batch_size)
            .enumerate()
            .skip(first_step)
        {
            if reached(steps_done) {
                stopped_at = Some(step);
                break;
            }
            let crops = chunk
                .iter()
                .map(|&(i, (start, len))| {
                    let item = &train_items[i];
                    let frames = (start, start + len);
                    let t = item.prepared.features.nrows();
                    let reference = prediction_window_around(frames, t, config.max_frames);
                    let crop = item.prepared.crop(layout, config, frames, reference);
                    crop.map(|p| (p, item.class, len))
                })
                .collect::<Result<Vec<_>>>()?;
            let refs: Vec<_> = crops
                .iter()
                .map(|(p, class, len)| (p, *class, (0, *len)))
                .collect();
            let mut shards = shard_batches(&refs, config.classes, &ad);
            if options.leader_noise > 0.0 {
                // Drawn only with noise on, so that the batches of a run without it stay
                // those of the runs before the option.
                let mut noise = SplitMix(rng.next_u64());
                for shard in &mut shards {
                    jitter_leader(shard, options.leader_noise, &mut noise);
                }
            }
            let parallel = rng.unit() < options.parallel_prob;
            let (grads, value) =
                batch_gradients(&model, &shards, parallel, &options.loss, rng.next_u64());
            if !value.is_finite() {
                return Err(ModelError::Input(format!(
                    "training diverged: non-finite loss at epoch {} step {step}",
                    epoch + 1
                )));
            }
            let lr = if options.warmup_steps > 0 {
                options.learning_rate
                    * ((steps_done + 1) as f64 / options.warmup_steps as f64).min(1.0)
            } else {
                options.learning_rate
            };
            model = optim.step(lr, model, grads);
            loss_sum += value as f64;
            loss_n += 1;
            steps_done += 1;
            on_event(&Event::Step {
                epoch,
                step,
                loss: value,
            });
        }
        let mut valid_model = model.valid();
        if options.average_from.is_some_and(|first| epoch + 1 >= first) {
            // What is validated and written is the average: the network this run yields.
            // A stopped epoch's weights join it in what is written only, not in the sums
            // the state keeps: the resumed epoch adds its finished weights.
            let mut with_this = if stopped_at.is_some() {
                average.clone()
            } else {
                average.take()
            };
            WeightAverage::add(&mut with_this, &valid_model);
            if let Some(avg) = &with_this {
                valid_model = avg.model(valid_model, device)?;
            }
            if stopped_at.is_none() {
                average = with_this;
            }
        }
        let val = validate(
            &valid_model,
            val_items,
            layout,
            config,
            options.batch_size,
            device,
        )?;
        // Weights gone non-finite (e.g. by a step with a huge learning rate) show here
        // first: stop before they are written as a checkpoint that cannot be used.
        let train_loss = (loss_sum / loss_n.max(1) as f64) as f32;
        let figures = [
            ("training loss", Some(train_loss)),
            ("teacher-forced validation MPJPE", val.teacher_forced),
            ("parallel validation MPJPE", val.parallel),
            ("autoregressive validation MPJPE", val.autoregressive),
            ("autoregressive validation AME", val.ame_autoregressive),
            ("parallel validation AME", val.ame_parallel),
        ];
        if let Some((what, _)) = figures
            .iter()
            .find(|(_, v)| v.is_some_and(|v| !v.is_finite()))
        {
            return Err(ModelError::Input(format!(
                "training diverged: the {what} of epoch {} is not finite; no checkpoint \
                 written for it (try a lower --lr)",
                epoch + 1
            )));
        }
        let elapsed = elapsed_before + started.elapsed().as_secs_f64();
        let record = EpochRecord {
            epoch: epoch + 1,
            train_loss,
            val_teacher_forced: val.teacher_forced,
            val_parallel: val.parallel,
            val_autoregressive: val.autoregressive,
            val_ame_autoregressive: val.ame_autoregressive,
            val_ame_parallel: val.ame_parallel,
            elapsed_s: elapsed,
        };
        let stopped = stopped_at.map(|step| PartialEpoch {
            epoch,
            order: order.clone(),
            steps: step,
            loss_sum,
        });
        match &stopped {
            Some(p) => on_event(&Event::Stopped {
                record: record.clone(),
                steps: p.steps,
                steps_per_epoch,
            }),
            None => {
                history.push(record.clone());
                if log_replaced {
                    append_jsonl(&outputs.log, &record)?;
                } else {
                    write_jsonl(&outputs.log, &history)?;
                    log_replaced = true;
                }
                on_event(&Event::Epoch(record.clone()));
            }
        }
        if !log_replaced {
            // Stopped inside the first epoch of a fresh run: no line yet, and an earlier
            // run's log must not pass for this one's once its state is replaced below.
            if outputs.log.exists() {
                std::fs::remove_file(&outputs.log).map_err(|e| ModelError::io(&outputs.log, e))?;
            }
            log_replaced = true;
        }

        // Checkpoint (weights + metadata), then the resume state; the state file is the
        // commit point, so a kill at any moment leaves the previous consistent state.
        let mut meta = meta.clone();
        meta.config = config.clone();
        meta.training = training_meta(&meta.training, options, &history, steps_done, elapsed);
        if let (Some(p), Some(fields)) = (&stopped, meta.training.as_object_mut()) {
            fields.insert(
                "stopped_in_epoch".into(),
                serde_json::json!({
                    "epoch": epoch + 1,
                    "steps": p.steps,
                    "of": steps_per_epoch,
                    // The figures of the network written (`last_epoch`'s are an earlier one's).
                    "figures": record,
                }),
            );
        }
        checkpoint::save(&outputs.checkpoint, &valid_model, &meta, options.precision)?;
        // A stopped epoch's files are named by the step, its average (of the finished
        // epochs only) by the last finished epoch.
        let (files, done) = match &stopped {
            Some(_) => (format!("{:04}-step{steps_done:06}", epoch + 1), epoch),
            None => (format!("{:04}", epoch + 1), epoch + 1),
        };
        save_state(
            outputs,
            &model,
            &optim,
            ResumeState {
                config: config.clone(),
                options: options.clone(),
                trained_on: Some(trained_on.clone()),
                epochs_done: done,
                steps_done,
                rng,
                elapsed_s: elapsed,
                model_file: format!("model-{files}.bpk"),
                optim_file: format!("optim-{files}.bpk"),
                history: history.clone(),
                average: average.as_ref().map(|avg| AverageFile {
                    file: format!("average-{done:04}.f64"),
                    epochs: avg.epochs,
                }),
                partial: stopped.clone(),
                backend: backend_of(&meta),
            },
            average.as_ref(),
        )?;
        on_event(&Event::Saved { epochs_done: done });
        if stopped.is_some() {
            break;
        }
    }
    let elapsed = elapsed_before + started.elapsed().as_secs_f64();
    let model = match &average {
        Some(avg) => avg.model(model.valid(), device)?,
        None => model.valid(),
    };
    Ok(TrainReport {
        history,
        elapsed_s: elapsed,
        steps: steps_done,
        model,
    })
}

/// Per class, the Procrustes mean or median (core `metrics::procrustes_mean`,
/// `procrustes_median`) of the normalised follower frames of the training windows, `J·3`
/// values; a class without training frames gets the pose of all classes' frames.
pub fn class_followers(
    items: &[Item],
    classes: usize,
    joints: usize,
    kind: ClassPose,
) -> Result<Vec<Vec<f32>>> {
    let mut frames: Vec<Vec<Array2<f32>>> = vec![Vec::new(); classes];
    for it in items {
        if it.class >= classes {
            return Err(ModelError::Input(format!(
                "{}: class {} out of range ({classes} classes)",
                it.id, it.class
            )));
        }
        if let Some(f) = &it.prepared.follower {
            for row in f.rows() {
                let pose = Array2::from_shape_vec((joints, 3), row.to_vec())
                    .map_err(|e| ModelError::Input(format!("{}: {e}", it.id)))?;
                frames[it.class].push(pose);
            }
        }
    }
    let centre = |frames: &[&Array2<f32>]| -> Result<Vec<f32>> {
        let views: Vec<_> = frames.iter().map(|f| f.view()).collect();
        let pose = kind
            .of(&views)
            .map_err(|e| ModelError::Input(format!("class follower pose ({kind:?}): {e}")))?;
        Ok(pose.into_iter().collect())
    };
    let all: Vec<&Array2<f32>> = frames.iter().flatten().collect();
    if all.is_empty() {
        return Err(ModelError::Input(
            "no follower frames in the training data".into(),
        ));
    }
    let overall = centre(&all)?;
    frames
        .iter()
        .map(|class| {
            if class.is_empty() {
                Ok(overall.clone())
            } else {
                centre(&class.iter().collect::<Vec<_>>())
            }
        })
        .collect()
}

/// The mean normalised follower pose `[J·3]` over every training frame.
pub fn mean_follower(items: &[Item]) -> Vec<f32> {
    let mut sum: Vec<f64> = Vec::new();
    let mut n = 0f64;
    for it in items {
        if let Some(f) = &it.prepared.follower {
            if sum.is_empty() {
                sum = vec![0.0; f.ncols()];
            }
            for row in f.rows() {
                for (s, v) in sum.iter_mut().zip(row.iter()) {
                    *s += *v as f64;
                }
                n += 1.0;
            }
        }
    }
    sum.iter().map(|s| (s / n.max(1.0)) as f32).collect()
}
