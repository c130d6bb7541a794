//! A small procedural two-person sample on the Kinect-15 layout: an approach and a
//! handshake. Two people start 3.2 m apart facing each other, walk toward each other (the
//! leader first, the follower reacting a little later), reach out with their right hands,
//! which meet between them and shake, then let go. 3.6 s at 15 fps, deterministic, with
//! constant, plausible bone lengths (arms and legs solved by two-bone inverse kinematics).
//!
//! It is labelled like the SBU class it resembles (`05-shaking-hands`), source `synthetic`.

use ndarray::Array3;

use crate::error::Result;
use crate::interaction::Interaction;
use crate::skeleton::LayoutId;

/// Frame rate of the sample.
pub const FPS: f32 = 15.0;
/// Duration in seconds.
pub const DURATION: f32 = 3.6;
/// The action label (the SBU class label).
pub const ACTION: &str = "05-shaking-hands";

// Body proportions (metres).
const UPPER_ARM: f64 = 0.30;
const FOREARM: f64 = 0.27;
const THIGH: f64 = 0.44;
const SHIN: f64 = 0.44;
const SHOULDER_HALF: f64 = 0.18;
const HIP_HALF: f64 = 0.10;
const SHOULDER_Z: f64 = 1.42;
const HIP_Z: f64 = 0.95;
const FOOT_Z: f64 = 0.08;
const STOP: f64 = 0.33; // distance of each person's body axis from the meeting plane x = 0
const MEET_Z: f64 = 1.02;

type V = [f64; 3];

fn add(a: V, b: V) -> V {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn mul(a: V, s: f64) -> V {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn unit(a: V) -> V {
    let n = dot(a, a).sqrt();
    if n > 1e-12 {
        mul(a, 1.0 / n)
    } else {
        [0.0, 0.0, 1.0]
    }
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Progress of a transition that runs from `start` to `end` seconds.
fn ramp(t: f64, start: f64, end: f64) -> f64 {
    smoothstep((t - start) / (end - start))
}

/// Two-bone IK: the middle joint and the (reachable) end point for a chain from `root`
/// toward `target`, bending toward `pole`.
fn two_bone(root: V, target: V, l1: f64, l2: f64, pole: V) -> (V, V) {
    let to = sub(target, root);
    let dist = dot(to, to).sqrt();
    let d = dist.clamp((l1 - l2).abs() + 1e-3, l1 + l2 - 1e-3);
    let u = if dist > 1e-9 {
        mul(to, 1.0 / dist)
    } else {
        [0.0, 0.0, -1.0]
    };
    let end = add(root, mul(u, d));
    let cos_a = ((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)).clamp(-1.0, 1.0);
    let sin_a = (1.0 - cos_a * cos_a).sqrt();
    let w = unit(sub(pole, mul(u, dot(pole, u))));
    let mid = add(root, add(mul(u, l1 * cos_a), mul(w, l1 * sin_a)));
    (mid, end)
}

/// One person's script: where they walk and when they reach.
struct Script {
    start_x: f64,
    facing: f64, // +1 faces +X, -1 faces -X
    walk: (f64, f64),
    reach: (f64, f64),
    release: (f64, f64),
}

fn pose(s: &Script, t: f64, shake: f64) -> [V; 15] {
    let f: V = [s.facing, 0.0, 0.0];
    let l: V = [0.0, s.facing, 0.0]; // up × forward
    let up: V = [0.0, 0.0, 1.0];
    let end_x = -s.facing * STOP;
    let progress = ramp(t, s.walk.0, s.walk.1);
    let x = s.start_x + (end_x - s.start_x) * progress;
    let walked = (x - s.start_x).abs();
    let phase = std::f64::consts::TAU * walked / 1.2;
    let amp = (std::f64::consts::PI * progress).sin();
    let bob = -0.02 * amp * (1.0 - (2.0 * phase).cos()) * 0.5;
    let base: V = [x, 0.0, bob];
    let at = |a: f64, b: f64, c: f64| add(base, add(mul(f, a), add(mul(l, b), mul(up, c))));

    let head = at(0.0, 0.0, 1.62);
    let neck = at(0.0, 0.0, 1.45);
    let torso = at(0.0, 0.0, 1.15);
    let lsh = at(0.0, SHOULDER_HALF, SHOULDER_Z);
    let rsh = at(0.0, -SHOULDER_HALF, SHOULDER_Z);
    let lhip = at(0.0, HIP_HALF, HIP_Z);
    let rhip = at(0.0, -HIP_HALF, HIP_Z);

    // Legs: feet swing in opposite phase while walking, knees bend forward.
    let swing = 0.22 * amp * phase.sin();
    let lift = 0.06 * amp;
    let lfoot_t = add(
        [x, 0.0, 0.0],
        add(
            mul(f, swing),
            add(
                mul(l, HIP_HALF),
                mul(up, FOOT_Z + lift * phase.cos().max(0.0)),
            ),
        ),
    );
    let rfoot_t = add(
        [x, 0.0, 0.0],
        add(
            mul(f, -swing),
            add(
                mul(l, -HIP_HALF),
                mul(up, FOOT_Z + lift * (-phase.cos()).max(0.0)),
            ),
        ),
    );
    let (lknee, lfoot) = two_bone(lhip, lfoot_t, THIGH, SHIN, f);
    let (rknee, rfoot) = two_bone(rhip, rfoot_t, THIGH, SHIN, f);

    // Arms: hanging and swinging against the legs; the right hand reaches to the meeting
    // point, shakes, and returns.
    let hang = |sh: V, side: f64, sw: f64| {
        add(
            sh,
            add(mul(f, sw), add(mul(l, 0.04 * side), mul(up, -0.55))),
        )
    };
    let lhand_t = hang(lsh, 1.0, -0.12 * amp * phase.sin());
    let hang_r = hang(rsh, -1.0, 0.12 * amp * phase.sin());
    let meet: V = [-s.facing * 0.02, 0.0, MEET_Z + shake];
    let w = ramp(t, s.reach.0, s.reach.1) * (1.0 - ramp(t, s.release.0, s.release.1));
    let rhand_t = add(mul(hang_r, 1.0 - w), mul(meet, w));
    let arm_pole = |side: f64| add(mul(f, -1.0), add(mul(l, 0.4 * side), mul(up, -0.5)));
    let (lelb, lhand) = two_bone(lsh, lhand_t, UPPER_ARM, FOREARM, arm_pole(1.0));
    let (relb, rhand) = two_bone(rsh, rhand_t, UPPER_ARM, FOREARM, arm_pole(-1.0));

    [
        head, neck, torso, lsh, lelb, lhand, rsh, relb, rhand, lhip, lknee, lfoot, rhip, rknee,
        rfoot,
    ]
}

/// The approach-and-handshake sample (Kinect-15, 15 fps, metres, Z up).
pub fn handshake() -> Result<Interaction> {
    let frames = (DURATION * FPS).round() as usize;
    let leader = Script {
        start_x: -1.6,
        facing: 1.0,
        walk: (0.0, 1.8),
        reach: (1.5, 2.1),
        release: (3.0, 3.5),
    };
    let follower = Script {
        start_x: 1.6,
        facing: -1.0,
        walk: (0.25, 1.95),
        reach: (1.7, 2.2),
        release: (3.05, 3.55),
    };
    let mut a = Array3::<f32>::zeros((frames, 15, 3));
    let mut b = Array3::<f32>::zeros((frames, 15, 3));
    for k in 0..frames {
        let t = k as f64 / f64::from(FPS);
        // Both hands move together while clasped: 2.5 Hz, 4 cm, between 2.2 s and 3.0 s.
        let shake = 0.04
            * (std::f64::consts::TAU * 2.5 * (t - 2.2)).sin()
            * ramp(t, 2.2, 2.35)
            * (1.0 - ramp(t, 2.85, 3.0));
        for (arr, script) in [(&mut a, &leader), (&mut b, &follower)] {
            for (j, p) in pose(script, t, shake).iter().enumerate() {
                for c in 0..3 {
                    arr[[k, j, c]] = p[c] as f32;
                }
            }
        }
    }
    Interaction::new(LayoutId::Kinect15, FPS, ACTION, "synthetic", a, b)
}

/// A long, cheap, deterministic motion for benchmarks of any layout: the root swaying at
/// `shift` metres along x, every bone swinging with its own phase and a slightly varying
/// length (so rigs and exports see changing bone lengths). Not a plausible body motion.
pub fn swinging_motion(layout: &crate::skeleton::Layout, frames: usize, shift: f32) -> Array3<f32> {
    let n = layout.joint_count();
    let mut m = Array3::<f32>::zeros((frames, n, 3));
    for t in 0..frames {
        let phase = t as f32 * 0.05;
        m[[t, layout.root, 0]] = shift + 0.3 * phase.sin();
        m[[t, layout.root, 2]] = 1.0;
        for (k, &(parent, child)) in layout.bones.iter().enumerate() {
            let a = phase + k as f32;
            let dz = if k % 2 == 0 { 1.0 } else { -1.0 };
            let direction = [0.3 * a.sin(), 0.3 * a.cos(), dz];
            let length = 0.25 * (1.0 + 0.05 * (2.0 * a).sin()) / (0.09 + 1.0f32).sqrt();
            for x in 0..3 {
                m[[t, child, x]] = m[[t, parent, x]] + direction[x] * length;
            }
        }
    }
    m
}
