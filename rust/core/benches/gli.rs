//! GLI throughput (issue 2 §8): the 6 × 6 cross-person matrix in f32 and f64, one thread,
//! on a 10,000-frame synthetic ExPI-layout sequence, per backend; and the per-frame feature
//! extraction (pose + 15 intra-person GLIs + srRPE buckets).
//!
//! `cargo bench -p topoformer-core --bench gli`
//!
//! The machine this project is built on is shared, so the default measurement is the
//! benchmark thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`), which does not count time spent
//! waiting for a core. `GLI_BENCH_WALL=1` switches to criterion's wall-clock measurement.

use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{black_box, criterion_main, Criterion, Throughput};
use topoformer_core::features::{frame_features, srrpe_buckets, SrRpeParams};
use topoformer_core::gli::{cross_gli, intra_gli, synthetic, Backend, GliPlan};
use topoformer_core::skeleton::EXPI;

const FRAMES: usize = 10_000;

/// CPU time of the calling thread.
fn thread_cpu_time() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec and CLOCK_THREAD_CPUTIME_ID is supported by
    // Linux; clock_gettime writes only into `ts`.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// Criterion measurement: thread CPU time.
struct ThreadCpu;

struct NsFormatter;

impl ValueFormatter for NsFormatter {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if typical < 1e3 {
            (1.0, "ns (cpu)")
        } else if typical < 1e6 {
            (1e-3, "µs (cpu)")
        } else if typical < 1e9 {
            (1e-6, "ms (cpu)")
        } else {
            (1e-9, "s (cpu)")
        };
        for v in values {
            *v *= factor;
        }
        unit
    }

    fn scale_throughputs(&self, _typical: f64, t: &Throughput, values: &mut [f64]) -> &'static str {
        let per = match *t {
            Throughput::Bytes(n) | Throughput::BytesDecimal(n) | Throughput::Elements(n) => n,
        } as f64;
        for v in values {
            *v = per * 1e9 / *v / 1e6;
        }
        "M/s (cpu)"
    }

    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

impl Measurement for ThreadCpu {
    type Intermediate = Duration;
    type Value = Duration;

    fn start(&self) -> Duration {
        thread_cpu_time()
    }

    fn end(&self, start: Duration) -> Duration {
        thread_cpu_time().saturating_sub(start)
    }

    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }

    fn zero(&self) -> Duration {
        Duration::ZERO
    }

    fn to_f64(&self, v: &Duration) -> f64 {
        v.as_nanos() as f64
    }

    fn formatter(&self) -> &dyn ValueFormatter {
        &NsFormatter
    }
}

fn cross<M: Measurement>(c: &mut Criterion<M>) {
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
            eprintln!(
                "backend {} not available on this CPU: skipped",
                backend.name()
            );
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

    // Linear in frames: the same kernel on 1,000 and 100,000 frames (compare frames/s).
    let mut group = c.benchmark_group("gli_cross_6x6_expi_scaling");
    for frames in [1_000usize, 100_000] {
        let (a, b) = synthetic::random_walk_pair(&EXPI, frames, 7, 0.4);
        let a32: Vec<f32> = a.iter().map(|&v| v as f32).collect();
        let b32: Vec<f32> = b.iter().map(|&v| v as f32).collect();
        let mut out = vec![0f32; frames * plan.outputs()];
        group.throughput(Throughput::Elements(frames as u64));
        group.bench_function(format!("f32/auto/{frames}"), |bench| {
            bench.iter(|| {
                plan.compute_into(black_box(&a32), black_box(&b32), &mut out)
                    .expect("valid synthetic input")
            })
        });
    }
    group.finish();
}

/// The public allocating API (`cross_gli` on ndarray views, f32), for comparison with the
/// buffer-reusing plan above.
fn cross_api<M: Measurement>(c: &mut Criterion<M>) {
    let (a, b) = synthetic::random_walk_pair(&EXPI, FRAMES, 7, 0.4);
    let a = a.mapv(|v| v as f32);
    let b = b.mapv(|v| v as f32);
    let mut group = c.benchmark_group("gli_cross_api_expi");
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.bench_function("cross_gli/f32", |bench| {
        bench.iter(|| cross_gli(&EXPI, black_box(a.view()), black_box(b.view())).expect("valid"))
    });
    group.finish();
}

/// Per-frame feature extraction of one person: pose + 15 intra-person GLIs
/// (`features::frame_features`) and the srRPE buckets of the 15 chain pairs
/// (`features::srrpe_buckets`, minimum joint–joint distances through g(x)).
fn features<M: Measurement>(c: &mut Criterion<M>) {
    let (a, _) = synthetic::random_walk_pair(&EXPI, FRAMES, 7, 0.4);
    let a = a.mapv(|v| v as f32);
    let params = SrRpeParams::default();
    let mut group = c.benchmark_group("features_expi");
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.bench_function("intra_gli_15/f32", |bench| {
        bench.iter(|| intra_gli(&EXPI, black_box(a.view())).expect("valid"))
    });
    group.bench_function("srrpe_buckets_15/f32", |bench| {
        bench.iter(|| srrpe_buckets(&EXPI, black_box(a.view()), &params).expect("valid"))
    });
    group.bench_function("pose+gli15+srrpe/f32", |bench| {
        bench.iter(|| {
            let f = frame_features(&EXPI, black_box(a.view())).expect("valid");
            let s = srrpe_buckets(&EXPI, black_box(a.view()), &params).expect("valid");
            (f, s)
        })
    });
    group.finish();
}

fn run<M: Measurement>(mut c: Criterion<M>) {
    cross(&mut c);
    cross_api(&mut c);
    features(&mut c);
}

fn benches() {
    if std::env::var_os("GLI_BENCH_WALL").is_some() {
        run(Criterion::default()
            .with_measurement(WallTime)
            .configure_from_args());
    } else {
        run(Criterion::default()
            .with_measurement(ThreadCpu)
            .configure_from_args());
    }
}

criterion_main!(benches);
