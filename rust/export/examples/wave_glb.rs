//! Writes a procedural two-person GLB (both people swinging their limbs, flags on a few
//! transitions) for manual checks: `cargo run -p topoformer-gltf --example wave_glb -- OUT.glb [LAYOUT] [FRAMES]`.

use ndarray::Array3;
use topoformer_core::{Interaction, LayoutId};
use topoformer_gltf::{write_glb, ExportOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = args
        .next()
        .ok_or("usage: wave_glb OUT.glb [LAYOUT] [FRAMES]")?;
    let id = LayoutId::parse(&args.next().unwrap_or_else(|| "kinect15".into()))?;
    let frames: usize = args.next().unwrap_or_else(|| "60".into()).parse()?;
    let layout = id.layout();
    let n = layout.joint_count();
    let make = |shift: f32| {
        let mut m = Array3::<f32>::zeros((frames, n, 3));
        for t in 0..frames {
            let ph = t as f32 * 0.1;
            m[[t, layout.root, 0]] = shift;
            m[[t, layout.root, 1]] = 0.1 * ph.sin();
            m[[t, layout.root, 2]] = 1.0;
            for (k, &(p, c)) in layout.bones.iter().enumerate() {
                let a = ph + k as f32;
                let dz = if k % 2 == 0 { 1.0 } else { -1.0 };
                let len = 0.2 + 0.02 * (2.0 * a).sin();
                let d = [0.3 * a.sin(), 0.3 * a.cos(), dz];
                let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                for x in 0..3 {
                    m[[t, c, x]] = m[[t, p, x]] + d[x] / norm * len;
                }
            }
        }
        m
    };
    let it = Interaction::new(id, 25.0, "wave", "procedural", make(0.0), make(0.8))?;
    let flags = Array3::from_shape_fn((frames.saturating_sub(1), 6, 6), |(t, i, j)| {
        (t / 5) % 3 == 0 && i == 2 && j == 3
    });
    write_glb(
        std::path::Path::new(&out),
        &it,
        Some(flags.view()),
        &ExportOptions::default(),
    )?;
    println!("{out}");
    Ok(())
}
