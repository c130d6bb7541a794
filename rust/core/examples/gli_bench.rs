//! Times the batched 6 × 6 cross-person GLI kernel on the seeded synthetic ExPI-layout
//! sequence and prints one JSON object. `scripts/bench_gli_numpy.py` runs it so that the Rust
//! and NumPy figures come from the same run (and, with `--dump`, the same data). Reports the
//! best wall time and the best thread CPU time of `--reps` runs (the machine may be shared).
//!
//! ```text
//! cargo run --release -p topoformer-core --example gli_bench -- \
//!     [--frames 10000] [--reps 20] [--backend auto|portable|avx2|avx512] [--dump DIR]
//! ```
//! `--dump DIR` writes `leader.f32`, `follower.f32` (`[frames, 18, 3]` little-endian f32),
//! `gli_f32.f32` (the kernel's `[frames, 6, 6]` f32 result) and `meta.json` (frames, joints,
//! the six ExPI chains) into DIR.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use topoformer_core::gli::{synthetic, Backend, GliPlan};
use topoformer_core::skeleton::EXPI;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

struct Opts {
    frames: usize,
    reps: usize,
    backend: Backend,
    dump: Option<PathBuf>,
}

fn parse() -> Res<Opts> {
    let mut o = Opts {
        frames: 10_000,
        reps: 20,
        backend: Backend::Auto,
        dump: None,
    };
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--frames" => o.frames = value()?.parse()?,
            "--reps" => o.reps = value()?.parse()?,
            "--backend" => {
                o.backend = match value()?.as_str() {
                    "auto" => Backend::Auto,
                    "portable" => Backend::Portable,
                    "avx2" => Backend::Avx2,
                    "avx512" => Backend::Avx512,
                    other => return Err(format!("unknown backend {other}").into()),
                }
            }
            "--dump" => o.dump = Some(PathBuf::from(value()?)),
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    if o.frames == 0 || o.reps == 0 {
        return Err("--frames and --reps must be positive".into());
    }
    Ok(o)
}

/// CPU time of the calling thread, in seconds.
fn thread_cpu_time() -> Res<f64> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec and CLOCK_THREAD_CPUTIME_ID is supported by
    // Linux; clock_gettime writes only into `ts`.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return Err("clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed".into());
    }
    Ok(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
}

/// Best (minimum) wall time and best thread CPU time of `reps` runs, in seconds.
fn best_time(reps: usize, mut f: impl FnMut() -> Res<()>) -> Res<(f64, f64)> {
    f()?; // warm-up
    let mut best_wall = f64::INFINITY;
    let mut best_cpu = f64::INFINITY;
    for _ in 0..reps {
        let cpu = thread_cpu_time()?;
        let start = Instant::now();
        f()?;
        best_wall = best_wall.min(start.elapsed().as_secs_f64());
        best_cpu = best_cpu.min(thread_cpu_time()? - cpu);
    }
    Ok((best_wall, best_cpu))
}

/// Writes little-endian f32 values atomically (temporary file, then rename).
fn write_f32(path: &Path, data: &[f32]) -> Res<()> {
    let tmp = path.with_extension("tmp");
    let mut file = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
    for v in data {
        file.write_all(&v.to_le_bytes())?;
    }
    file.flush()?;
    drop(file);
    std::fs::rename(&tmp, path)?;
    Ok(())
}

fn main() -> Res<()> {
    let o = parse()?;
    if !o.backend.is_available() {
        return Err(format!("backend {} not available on this CPU", o.backend.name()).into());
    }
    let (a, b) = synthetic::random_walk_pair(&EXPI, o.frames, 7, 0.4);
    let a32: Vec<f32> = a.iter().map(|&v| v as f32).collect();
    let b32: Vec<f32> = b.iter().map(|&v| v as f32).collect();
    let a64: Vec<f64> = a.iter().copied().collect();
    let b64: Vec<f64> = b.iter().copied().collect();
    let plan = GliPlan::cross(&EXPI);
    let mut out32 = vec![0f32; o.frames * plan.outputs()];
    let mut out64 = vec![0f64; o.frames * plan.outputs()];
    let t32 = best_time(o.reps, || {
        Ok(plan.compute_into_with(o.backend, &a32, &b32, &mut out32)?)
    })?;
    let t64 = best_time(o.reps, || {
        Ok(plan.compute_into_with(o.backend, &a64, &b64, &mut out64)?)
    })?;
    if let Some(dir) = &o.dump {
        std::fs::create_dir_all(dir)?;
        write_f32(&dir.join("leader.f32"), &a32)?;
        write_f32(&dir.join("follower.f32"), &b32)?;
        write_f32(&dir.join("gli_f32.f32"), &out32)?;
        let meta = serde_json::json!({
            "frames": o.frames,
            "joints": EXPI.joint_count(),
            "chains": EXPI.chains,
        });
        let tmp = dir.join("meta.json.tmp");
        std::fs::write(&tmp, meta.to_string())?;
        std::fs::rename(&tmp, dir.join("meta.json"))?;
    }
    let report = serde_json::json!({
        "backend": o.backend.resolve().name(),
        "frames": o.frames,
        "segment_pairs_per_frame": plan.segment_pairs(),
        "f32_wall_seconds": t32.0,
        "f32_cpu_seconds": t32.1,
        "f32_frames_per_s": o.frames as f64 / t32.0,
        "f32_frames_per_cpu_s": o.frames as f64 / t32.1,
        "f64_wall_seconds": t64.0,
        "f64_cpu_seconds": t64.1,
        "f64_frames_per_s": o.frames as f64 / t64.0,
        "f64_frames_per_cpu_s": o.frames as f64 / t64.1,
    });
    println!("{report}");
    Ok(())
}
