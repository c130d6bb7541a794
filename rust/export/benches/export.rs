//! Speed of the rig and of the GLB export on a 2 × 10,000-frame interaction.
//! `cargo bench -p topoformer-gltf --bench export`

use criterion::{criterion_group, criterion_main, Criterion};
use ndarray::Array3;
use topoformer_core::rig;
use topoformer_core::skeleton::Layout;
use topoformer_core::{Interaction, LayoutId};
use topoformer_gltf::{glb_bytes, ExportOptions};

const FRAMES: usize = 10_000;

fn motion(layout: &Layout, frames: usize, shift: f32) -> Array3<f32> {
    let n = layout.joint_count();
    let mut m = Array3::<f32>::zeros((frames, n, 3));
    for t in 0..frames {
        let ph = t as f32 * 0.05;
        m[[t, layout.root, 0]] = shift + 0.3 * ph.sin();
        m[[t, layout.root, 2]] = 1.0;
        for (k, &(p, c)) in layout.bones.iter().enumerate() {
            let a = ph + k as f32;
            let dz = if k % 2 == 0 { 1.0 } else { -1.0 };
            let d = [0.3 * a.sin(), 0.3 * a.cos(), dz];
            let len = 0.25 * (1.0 + 0.05 * (2.0 * a).sin()) / (0.09 + 1.0f32).sqrt();
            for x in 0..3 {
                m[[t, c, x]] = m[[t, p, x]] + d[x] * len;
            }
        }
    }
    m
}

fn bench(c: &mut Criterion) {
    let id = LayoutId::Chi3d;
    let layout = id.layout();
    let it = Interaction::new(
        id,
        50.0,
        "bench",
        "bench",
        motion(layout, FRAMES, 0.0),
        motion(layout, FRAMES, 1.0),
    )
    .expect("valid bench interaction");
    let flags = Array3::from_shape_fn((FRAMES - 1, 6, 6), |(t, i, j)| (t + i + j) % 17 == 0);
    let mut g = c.benchmark_group("chi3d_2x10000_frames");
    g.sample_size(10);
    g.bench_function("rig_local_trs_both_people", |b| {
        b.iter(|| {
            for m in [&it.leader, &it.follower] {
                let rest = rig::rest_pose(layout, m.view()).expect("rest");
                let trs = rig::local_trs(layout, &rest, m.view()).expect("trs");
                std::hint::black_box(trs);
            }
        })
    });
    g.bench_function("rig_pose_basis_both_people", |b| {
        b.iter(|| {
            for m in [&it.leader, &it.follower] {
                let rest = rig::rest_pose(layout, m.view()).expect("rest");
                let basis = rig::pose_basis(layout, &rest, m.view()).expect("basis");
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
