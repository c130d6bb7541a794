//! How the CPU backend's matrix product scales with rayon's threads at this model's shapes.
//!
//! `cargo build --release -p topoformer-model --example matmul_threads`, then run
//! `target/release/examples/matmul_threads` once as is and once with `RAYON_NUM_THREADS=1`
//! (docs/benchmarks.md, "Session 3 figures", "Why Burn alone stopped at 1.6×"). Shapes: `[T·B, N_d] · [N_d, d_ff]` and
//! `[T·B, N_d] · [N_d, N_d]` for inference (100 rows) and a training batch (600 rows).

use std::time::Instant;

use burn::tensor::{Distribution, Tensor};
use topoformer_model::{on_compute_thread, CpuBackend};

fn main() {
    let device = CpuBackend::default_backend()
        .and_then(|b| b.device())
        .expect("a CPU backend");
    let reps = 200;
    for (m, k, n) in [
        (100, 256, 1024),
        (600, 256, 1024),
        (100, 256, 256),
        (600, 256, 256),
    ] {
        let a = Tensor::<2>::random([m, k], Distribution::Normal(0.0, 1.0), &device);
        let b = Tensor::<2>::random([k, n], Distribution::Normal(0.0, 1.0), &device);
        let seconds = on_compute_thread(|| {
            let _ = a.clone().matmul(b.clone()).into_data();
            let start = Instant::now();
            for _ in 0..reps {
                let _ = a.clone().matmul(b.clone()).into_data();
            }
            start.elapsed().as_secs_f64() / reps as f64
        });
        let gflops = 2.0 * (m * k * n) as f64 / seconds / 1e9;
        println!(
            "{{\"m\":{m},\"k\":{k},\"n\":{n},\"threads\":{},\"us\":{:.1},\"gflops\":{gflops:.1}}}",
            rayon::current_num_threads(),
            seconds * 1e6
        );
    }
}
