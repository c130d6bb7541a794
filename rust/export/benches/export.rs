//! Speed of the rig and of the GLB export on a 2 × 10,000-frame interaction.
//! `cargo bench -p topoformer-gltf --bench export`

use criterion::{criterion_group, criterion_main, Criterion};
use ndarray::Array3;
use topoformer_core::datasets::synthetic::swinging_motion;
use topoformer_core::rig;
use topoformer_core::{Interaction, LayoutId};
use topoformer_gltf::{glb_bytes, ExportOptions};

const FRAMES: usize = 10_000;

fn bench(c: &mut Criterion) {
    let id = LayoutId::Chi3d;
    let layout = id.layout();
    let it = Interaction::new(
        id,
        50.0,
        "bench",
        "bench",
        swinging_motion(layout, FRAMES, 0.0),
        swinging_motion(layout, FRAMES, 1.0),
    )
    .expect("valid bench interaction");
    let flags = Array3::from_shape_fn((FRAMES - 1, 6, 6), |(t, i, j)| (t + i + j) % 17 == 0);
    let mut g = c.benchmark_group("chi3d_2x10000_frames");
    g.sample_size(10);
    g.bench_function("rig_local_trs_both_people", |b| {
        b.iter(|| {
            for m in [&it.leader, &it.follower] {
                let rest = rig::rest_pose(layout, m.view()).expect("rest");
                let trs = rig::local_trs(layout, &rest, m.view(), it.fps).expect("trs");
                std::hint::black_box(trs);
            }
        })
    });
    g.bench_function("rig_pose_basis_both_people", |b| {
        b.iter(|| {
            for m in [&it.leader, &it.follower] {
                let rest = rig::rest_pose(layout, m.view()).expect("rest");
                let basis = rig::pose_basis(layout, &rest, m.view(), it.fps).expect("basis");
                std::hint::black_box(basis);
            }
        })
    });
    g.bench_function("export_glb_bytes", |b| {
        b.iter(|| {
            let bytes =
                glb_bytes(&it, Some(flags.view()), &ExportOptions::default()).expect("export");
            std::hint::black_box(bytes);
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
