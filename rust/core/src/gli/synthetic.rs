//! Seeded synthetic two-person motion for GLI benchmarks and tests (no external data).
//!
//! Each person is the layout's bone tree with fixed bone lengths; every bone direction does
//! a small random walk on the unit sphere and the root drifts, so limbs of the two people
//! (whose roots start `separation` metres apart) keep passing close to each other. This is
//! skeleton-like geometry, not human motion: it exists to exercise and time the GLI code.

use ndarray::Array3;

use crate::skeleton::Layout;

/// SplitMix64: a tiny, seedable, portable generator (enough for synthetic data).
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// A random unit vector.
    pub fn unit(&mut self) -> [f64; 3] {
        loop {
            let v = [self.normal(), self.normal(), self.normal()];
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if n > 1e-9 {
                return [v[0] / n, v[1] / n, v[2] / n];
            }
        }
    }
}

fn random_walk(
    layout: &Layout,
    frames: usize,
    origin: [f64; 3],
    rng: &mut SplitMix64,
) -> Array3<f64> {
    let joints = layout.joint_count();
    let mut dirs: Vec<[f64; 3]> = layout.bones.iter().map(|_| rng.unit()).collect();
    let lengths: Vec<f64> = layout
        .bones
        .iter()
        .map(|_| 0.15 + 0.25 * rng.uniform())
        .collect();
    let mut root = origin;
    let mut out = Array3::zeros((frames, joints, 3));
    for t in 0..frames {
        for dir in dirs.iter_mut() {
            let mut v = [0.0; 3];
            for (k, vk) in v.iter_mut().enumerate() {
                *vk = dir[k] + 0.08 * rng.normal();
            }
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-9);
            *dir = [v[0] / n, v[1] / n, v[2] / n];
        }
        for (k, r) in root.iter_mut().enumerate() {
            // Drift, pulled back toward the origin so the two people stay close.
            *r += 0.01 * rng.normal() - 0.02 * (*r - origin[k]);
        }
        for k in 0..3 {
            out[[t, layout.root, k]] = root[k];
        }
        // Bones are listed parents-first, so one pass places every joint.
        for (bone, &(parent, child)) in layout.bones.iter().enumerate() {
            for k in 0..3 {
                out[[t, child, k]] = out[[t, parent, k]] + lengths[bone] * dirs[bone][k];
            }
        }
    }
    out
}

/// Two seeded random-walk skeletons of `layout`, `[frames, J, 3]` each, in metres, roots
/// `separation` metres apart along x.
pub fn random_walk_pair(
    layout: &Layout,
    frames: usize,
    seed: u64,
    separation: f64,
) -> (Array3<f64>, Array3<f64>) {
    let mut rng = SplitMix64::new(seed);
    let a = random_walk(layout, frames, [0.0, 0.0, 1.0], &mut rng);
    let b = random_walk(layout, frames, [separation, 0.0, 1.0], &mut rng);
    (a, b)
}
