//! Minimum wall time over repeated runs (robust on a loaded machine) of the rig and the GLB
//! export on a 2 × 10,000-frame CHI3D interaction:
//! `cargo run --release -p topoformer-gltf --example timing`.

use std::time::{Duration, Instant};

use ndarray::Array3;
use topoformer_core::datasets::synthetic::swinging_motion;
use topoformer_core::rig;
use topoformer_core::{Interaction, LayoutId};
use topoformer_gltf::{glb_bytes, ExportOptions};

fn best(runs: usize, mut f: impl FnMut()) -> Duration {
    (0..runs)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed()
        })
        .min()
        .unwrap_or_default()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let frames = 10_000;
    let id = LayoutId::Chi3d;
    let layout = id.layout();
    let it = Interaction::new(
        id,
        50.0,
        "timing",
        "timing",
        swinging_motion(layout, frames, 0.0),
        swinging_motion(layout, frames, 1.0),
    )?;
    let flags = Array3::from_shape_fn((frames - 1, 6, 6), |(t, i, j)| (t + i + j) % 17 == 0);
    let people = [&it.leader, &it.follower];
    let trs = best(30, || {
        for m in people {
            let rest = rig::rest_pose(layout, m.view()).expect("rest");
            std::hint::black_box(rig::local_trs(layout, &rest, m.view(), it.fps).expect("trs"));
        }
    });
    let basis = best(30, || {
        for m in people {
            let rest = rig::rest_pose(layout, m.view()).expect("rest");
            std::hint::black_box(rig::pose_basis(layout, &rest, m.view(), it.fps).expect("basis"));
        }
    });
    let glb = best(10, || {
        std::hint::black_box(
            glb_bytes(&it, Some(flags.view()), &ExportOptions::default()).expect("export"),
        );
    });
    println!(
        "2 x {frames} frames, {} joints, min of repeated runs:",
        layout.joint_count()
    );
    println!("  rig rest_pose + local_trs (glTF), both people:   {trs:?}");
    println!("  rig rest_pose + pose_basis (Blender), both people: {basis:?}");
    println!("  GLB export (rig + mesh + flags, bytes in memory):  {glb:?}");
    Ok(())
}
