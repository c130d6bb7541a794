//! Speed of the paper configuration on the CPU backends (issue 3, section 8).
//!
//! `cargo run --release -p topoformer-model --example bench -- [iters] [only]`
//!
//! `only` keeps the measurements whose `backend/what` contains it (e.g. `flex/inference_p`,
//! for a profiler).
//!
//! Times, per compiled backend: one training step (forward + backward + Adam) at batch 6 for
//! T = 50 and T = 100 with the default training loss — as `train` runs it (`train_step`:
//! the batch in two concurrent shards) and in one pass (`one_shard_train_step`) —, and
//! inference at batch 1, T = 100:
//! parallel, autoregressive (the key/value-cached decoder) and autoregressive through Burn's
//! own decoder cache (the path it replaced); parallel through the fused path (`fused.rs`, what
//! `Predictor` runs) and from a thread outside the backends' pool.
//! Prints one JSON object per measurement (median seconds over `iters` runs after one
//! warm-up run). Shapes: Kinect-15 (J = 15, 60 features), 7 classes, the paper's config.

use std::time::Instant;

use burn::optim::AdamConfig;
use burn::tensor::{Bool, Device, Distribution, Int, Tensor};
use topoformer_model::batch::Batch;
use topoformer_model::config::TopoFormerConfig;
use topoformer_model::fused::FusedParallel;
use topoformer_model::network::ModelInput;
use topoformer_model::train::{batch_gradients, TrainOptions, BATCH_SHARDS};
use topoformer_model::{on_compute_thread, CpuBackend, Decoding, TopoFormer};

fn input(b: usize, t: usize, c: &TopoFormerConfig, device: &Device) -> (ModelInput, Tensor<3>) {
    let d = c.frame_features();
    let k = c.encoder.srrpe.buckets() as i64;
    let mut class = vec![0f32; b * c.classes];
    for i in 0..b {
        class[i * c.classes + i % c.classes] = 1.0;
    }
    let buckets: Vec<i64> = (0..b * t * t).map(|i| (i as i64 * 7919) % k).collect();
    (
        ModelInput {
            features: Tensor::random([b, t, d], Distribution::Normal(0.0, 0.5), device),
            class: Tensor::from_data(burn::tensor::TensorData::new(class, [b, c.classes]), device),
            buckets: Tensor::<3, Int>::from_data(
                burn::tensor::TensorData::new(buckets, [b, t, t]),
                device,
            ),
            padding: Tensor::<2, Bool>::from_data(
                burn::tensor::TensorData::new(vec![false; b * t], [b, t]),
                device,
            ),
        },
        Tensor::random([b, t, c.joints * 3], Distribution::Normal(0.0, 0.5), device),
    )
}

/// A training batch of `b` random sequences of `t` frames, in `shards` shards.
fn batch(b: usize, t: usize, c: &TopoFormerConfig, device: &Device, shards: usize) -> Vec<Batch> {
    let per = b.div_ceil(shards);
    (0..b)
        .step_by(per)
        .map(|first| {
            let n = per.min(b - first);
            let (input, follower) = input(n, t, c, device);
            Batch {
                input,
                follower,
                valid: Tensor::ones([n, t], device),
                lengths: vec![t; n],
            }
        })
        .collect()
}

/// The batch-1 input as the host buffers the fused path reads.
fn host_input(input: &ModelInput) -> (Vec<f32>, Vec<i64>, usize) {
    let features = input.features.clone().into_data().convert::<f32>();
    let buckets = input.buckets.clone().into_data().convert::<i64>();
    let class = input.class.clone().into_data().convert::<f32>();
    let class = class
        .as_slice::<f32>()
        .expect("f32")
        .iter()
        .position(|&v| v == 1.0)
        .expect("one-hot class");
    (
        features.try_to_vec::<f32>().expect("f32"),
        buckets.try_to_vec::<i64>().expect("i64"),
        class,
    )
}

/// The median time of `iters` runs of `run` after one warm-up run.
fn median_time(iters: usize, mut run: impl FnMut()) -> f64 {
    let mut times = Vec::with_capacity(iters);
    for i in 0..=iters {
        let start = Instant::now();
        run();
        if i > 0 {
            times.push(start.elapsed().as_secs_f64());
        }
    }
    median(times)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn sync(t: Tensor<3>) {
    let _ = t.into_data();
}

fn main() {
    let iters: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let only = std::env::args().nth(2).unwrap_or_default();
    let c = TopoFormerConfig::paper(15, 7);
    let loss_fn = TrainOptions::default().loss;
    for backend in CpuBackend::available() {
        if backend == CpuBackend::Wgpu {
            continue;
        }
        let wanted = |what: &str| format!("{}/{what}", backend.as_str()).contains(only.as_str());
        let device = backend.device().expect("backend");
        let ad = device.clone().autodiff();
        ad.seed(0);
        let mut model = TopoFormer::new(&c, &ad);
        // `train_step` is what `train::train` runs (the batch in `BATCH_SHARDS` concurrent
        // shards); `one_shard_train_step` the whole batch in one pass, for the ratio.
        for (what, shards) in [("train_step", BATCH_SHARDS), ("one_shard_train_step", 1)] {
            let mut optim = AdamConfig::new().init();
            for t in [50usize, 100] {
                if !wanted(what) {
                    continue;
                }
                let batches = batch(6, t, &c, &ad, shards);
                // On a pool thread, as `train::train` runs.
                let (trained, times) = on_compute_thread(|| {
                    let mut model = model;
                    let mut times = Vec::new();
                    for i in 0..=iters {
                        let start = Instant::now();
                        let (grads, _) =
                            batch_gradients(&model, &batches, false, &loss_fn, i as u64);
                        model = optim.step(1e-4, model, grads);
                        let _ = model.start_token().into_data();
                        if i > 0 {
                            times.push(start.elapsed().as_secs_f64());
                        }
                    }
                    (model, times)
                });
                model = trained;
                println!(
                    "{{\"backend\":\"{}\",\"what\":\"{what}\",\"batch\":6,\"frames\":{t},\"median_s\":{:.4}}}",
                    backend.as_str(),
                    median(times)
                );
            }
        }
        let inference = TopoFormer::new(&c, &device);
        let (inp, _) = input(1, 100, &c, &device);
        let report = |what: &str, seconds: f64| {
            println!(
                "{{\"backend\":\"{}\",\"what\":\"{what}\",\"batch\":1,\"frames\":100,\"median_s\":{seconds:.4}}}",
                backend.as_str()
            );
        };
        for mode in [Decoding::Parallel, Decoding::Autoregressive] {
            let what = format!("inference_{}", mode.as_str());
            if wanted(&what) {
                report(
                    &what,
                    median_time(iters, || {
                        on_compute_thread(|| sync(inference.infer(&inp, mode)))
                    }),
                );
            }
        }
        if wanted("inference_parallel_fused") {
            // The fused path `Predictor` takes for parallel decoding (`fused.rs`).
            let fused = FusedParallel::new(&inference).expect("the paper config is covered");
            let (features, buckets, class) = host_input(&inp);
            report(
                "inference_parallel_fused",
                median_time(iters, || {
                    let out = on_compute_thread(|| fused.predict(&features, 100, &buckets, class));
                    assert_eq!(out.len(), 100 * c.joints * 3);
                }),
            );
        }
        if wanted("inference_parallel_from_caller_thread") {
            // The same pass called from outside the backends' thread pool (how it ran before
            // `on_compute_thread`), for the side-by-side ratio.
            report(
                "inference_parallel_from_caller_thread",
                median_time(iters, || sync(inference.infer(&inp, Decoding::Parallel))),
            );
        }
        if wanted("inference_autoregressive_burn_cache") {
            report(
                "inference_autoregressive_burn_cache",
                median_time(iters.min(3), || {
                    sync(inference.infer_autoregressive_burn_cache(&inp))
                }),
            );
        }
    }
}
