//! `gli::gli_polylines` (what `topoformer.gli` runs) on long polylines: the one-thread
//! pair-by-pair sum it replaced (`gli_polylines_sequential`), the blocked sum on a pool of
//! one thread (the cost of the blocking alone) and on the core's compute pool (every
//! core), side by side in one run; and the small calls, which must not have become slower.
//!
//! `cargo bench -p topoformer-core --bench gli_polylines`
//!
//! Wall-clock time (criterion's default measurement), unlike the `gli` bench: the point is
//! the time several threads take together, which the calling thread's CPU time does not
//! show. `RAYON_NUM_THREADS` sets the size of the compute pool.

use std::time::Duration;

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use topoformer_core::gli::synthetic::SplitMix64;
use topoformer_core::gli::{gli_polylines, gli_polylines_sequential};

type V = [f64; 3];

/// A seeded random walk of `segments` steps of up to 0.4 m per axis from `start`.
fn walk(rng: &mut SplitMix64, segments: usize, start: V) -> Vec<V> {
    let mut p = vec![start];
    for _ in 0..segments {
        let last = p[p.len() - 1];
        let step = [
            (rng.uniform() - 0.5) * 0.8,
            (rng.uniform() - 0.5) * 0.8,
            (rng.uniform() - 0.5) * 0.8,
        ];
        p.push([last[0] + step[0], last[1] + step[1], last[2] + step[2]]);
    }
    p
}

fn long(c: &mut Criterion) {
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    let mut group = c.benchmark_group("gli_polylines");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(2))
        .measurement_time(Duration::from_secs(10));
    for (n, m) in [(2_000usize, 2_000usize), (500, 500), (182, 181)] {
        let mut rng = SplitMix64::new(7);
        let p = walk(&mut rng, n, [0.0; 3]);
        let q = walk(&mut rng, m, [0.2, 0.0, 0.0]);
        let size = format!("{n}x{m}");
        group.throughput(Throughput::Elements((n * m) as u64));
        group.bench_function(BenchmarkId::new("sequential (before)", &size), |b| {
            b.iter(|| gli_polylines_sequential(black_box(&p), black_box(&q)))
        });
        group.bench_function(BenchmarkId::new("blocked, 1 thread", &size), |b| {
            b.iter(|| one.install(|| gli_polylines(black_box(&p), black_box(&q))))
        });
        group.bench_function(BenchmarkId::new("blocked, compute pool", &size), |b| {
            b.iter(|| gli_polylines(black_box(&p), black_box(&q)))
        });
    }
    group.finish();
}

/// A chain pair of a skeleton (4 × 3 segments): under the threshold, no pool is touched.
fn small(c: &mut Criterion) {
    let mut rng = SplitMix64::new(11);
    let p = walk(&mut rng, 4, [0.0; 3]);
    let q = walk(&mut rng, 3, [0.2, 0.0, 0.0]);
    let mut group = c.benchmark_group("gli_polylines_chain_pair");
    group.throughput(Throughput::Elements(12));
    group.bench_function("sequential (before)", |b| {
        b.iter(|| gli_polylines_sequential(black_box(&p), black_box(&q)))
    });
    group.bench_function("blocked", |b| {
        b.iter(|| gli_polylines(black_box(&p), black_box(&q)))
    });
    group.finish();
}

criterion_group!(benches, long, small);
criterion_main!(benches);
