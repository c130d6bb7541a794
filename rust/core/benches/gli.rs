//! GLI throughput (issue 2 §8): the 6 × 6 cross-person matrix in f32 and f64, one thread,
//! on a 10,000-frame synthetic ExPI-layout sequence, per backend; and the per-frame feature
//! extraction (pose + 15 intra-person GLIs + srRPE minimum chain distances).
//!
//! `cargo bench -p topoformer-core --bench gli`

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use topoformer_core::gli::{synthetic, Backend, GliPlan};
use topoformer_core::skeleton::EXPI;

const FRAMES: usize = 10_000;

fn cross(c: &mut Criterion) {
    let (a, b) = synthetic::random_walk_pair(&EXPI, FRAMES, 7, 0.4);
    let a32: Vec<f32> = a.iter().map(|&v| v as f32).collect();
    let b32: Vec<f32> = b.iter().map(|&v| v as f32).collect();
    let a64: Vec<f64> = a.iter().copied().collect();
    let b64: Vec<f64> = b.iter().copied().collect();
    let plan = GliPlan::cross(&EXPI);
    let mut out32 = vec![0f32; FRAMES * plan.outputs()];
    let mut out64 = vec![0f64; FRAMES * plan.outputs()];
    let mut group = c.benchmark_group("gli_cross_6x6_expi");
    group.throughput(Throughput::Elements(FRAMES as u64));
    for backend in [Backend::Avx512, Backend::Avx2, Backend::Portable] {
        if !backend.is_available() {
            eprintln!("backend {} not available on this CPU: skipped", backend.name());
            continue;
        }
        group.bench_function(format!("f32/{}", backend.name()), |bench| {
            bench.iter(|| {
                plan.compute_into_with(backend, black_box(&a32), black_box(&b32), &mut out32)
                    .expect("valid synthetic input")
            })
        });
        group.bench_function(format!("f64/{}", backend.name()), |bench| {
            bench.iter(|| {
                plan.compute_into_with(backend, black_box(&a64), black_box(&b64), &mut out64)
                    .expect("valid synthetic input")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, cross);
criterion_main!(benches);
