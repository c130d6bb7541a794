//! GLI correctness: topology (Hopf link, unlinked rings), symmetries, agreement with a
//! brute-force Gauss–Legendre integration of eq. 1, degenerate and invalid input, backend
//! agreement and f32 accuracy.

use ndarray::{Array3, ArrayView3};
use topoformer_core::error::Error;
use topoformer_core::gli::{
    cross_gli, gli_polylines, gli_polylines_sequential, intra_gli, segment_pair,
    segment_pair_stable,
    synthetic::{random_walk_pair, SplitMix64},
    Backend, GliPlan, POLYLINE_BLOCK_PAIRS, POLYLINE_PARALLEL_MIN_PAIRS,
};
use topoformer_core::skeleton::{LayoutId, CHAINS, EXPI, INTRA_PAIRS, INTRA_PAIR_INDEX};

type V = [f64; 3];

fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: V, b: V) -> V {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn norm(a: V) -> f64 {
    dot(a, a).sqrt()
}

/// Gauss–Legendre nodes and weights on [0, 1] (Newton on the Legendre recurrence).
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-15 {
                break;
            }
        }
        let w = 2.0 / ((1.0 - x * x) * dp * dp);
        out.push(((x + 1.0) / 2.0, w / 2.0));
    }
    out
}

/// Eq. 1 of the paper integrated numerically over one segment pair:
/// `1/4π ∫∫ (dγ1 × dγ2) · (γ1 − γ2) / |γ1 − γ2|³`, γ1 on a→b, γ2 on c→d.
fn numeric_pair(a: V, b: V, c: V, d: V, rule: &[(f64, f64)]) -> f64 {
    let t1 = sub(b, a);
    let t2 = sub(d, c);
    let n = cross(t1, t2);
    let mut total = 0.0;
    for &(s, ws) in rule {
        let p = [a[0] + s * t1[0], a[1] + s * t1[1], a[2] + s * t1[2]];
        for &(t, wt) in rule {
            let q = [c[0] + t * t2[0], c[1] + t * t2[1], c[2] + t * t2[2]];
            let r = sub(p, q);
            total += ws * wt * dot(n, r) / norm(r).powi(3);
        }
    }
    total / (4.0 * std::f64::consts::PI)
}

fn numeric_polylines(p: &[V], q: &[V], rule: &[(f64, f64)]) -> f64 {
    let mut total = 0.0;
    for s in p.windows(2) {
        for t in q.windows(2) {
            total += numeric_pair(s[0], s[1], t[0], t[1], rule);
        }
    }
    total
}

/// Closest distance between segments, sampled finely (only used to reject near-touching
/// random pairs, where a fixed quadrature rule cannot resolve the integrand).
fn segment_distance(a: V, b: V, c: V, d: V) -> f64 {
    let mut best = f64::INFINITY;
    let steps = 200;
    for i in 0..=steps {
        let s = i as f64 / steps as f64;
        let p = [
            a[0] + s * (b[0] - a[0]),
            a[1] + s * (b[1] - a[1]),
            a[2] + s * (b[2] - a[2]),
        ];
        for j in 0..=steps {
            let t = j as f64 / steps as f64;
            let q = [
                c[0] + t * (d[0] - c[0]),
                c[1] + t * (d[1] - c[1]),
                c[2] + t * (d[2] - c[2]),
            ];
            best = best.min(norm(sub(p, q)));
        }
    }
    best
}

fn random_point(rng: &mut SplitMix64, scale: f64) -> V {
    [
        scale * rng.normal(),
        scale * rng.normal(),
        scale * rng.normal(),
    ]
}

fn circle(center: V, e1: V, e2: V, radius: f64, n: usize) -> Vec<V> {
    // Closed polygon: the last point repeats the first.
    (0..=n)
        .map(|k| {
            let t = std::f64::consts::TAU * (k % n) as f64 / n as f64;
            let (s, c) = t.sin_cos();
            [
                center[0] + radius * (c * e1[0] + s * e2[0]),
                center[1] + radius * (c * e1[1] + s * e2[1]),
                center[2] + radius * (c * e1[2] + s * e2[2]),
            ]
        })
        .collect()
}

fn hopf() -> (Vec<V>, Vec<V>) {
    let p = circle([0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 1.0, 24);
    let q = circle([1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], 1.0, 24);
    (p, q)
}

#[test]
fn hopf_link_is_plus_or_minus_one_with_the_sign_of_eq1() {
    let (p, q) = hopf();
    let g = gli_polylines(&p, &q);
    assert!((g.abs() - 1.0).abs() < 1e-9, "Hopf link GLI = {g}");
    // The sign is the one of eq. 1: the numerical double integral decides.
    let rule = gauss_legendre(24);
    let numeric = numeric_polylines(&p, &q, &rule);
    assert!(
        (numeric - g).abs() < 1e-6,
        "numeric {numeric} vs analytic {g}"
    );
    // For this construction (circle in the xy plane, counter-clockwise seen from +z, threaded
    // by a circle in the xz plane through its centre) eq. 1 gives -1.
    assert!((g + 1.0).abs() < 1e-9, "expected -1, got {g}");
    // The reference formula agrees.
    let levitt: f64 = p
        .windows(2)
        .flat_map(|s| {
            q.windows(2)
                .map(move |t| segment_pair(s[0], s[1], t[0], t[1]))
        })
        .sum();
    assert!((levitt - g).abs() < 1e-9, "Levitt {levitt} vs stable {g}");
    // f32 too.
    let p32: Vec<[f32; 3]> = p.iter().map(|v| v.map(|x| x as f32)).collect();
    let q32: Vec<[f32; 3]> = q.iter().map(|v| v.map(|x| x as f32)).collect();
    let g32 = gli_polylines(&p32, &q32);
    assert!((g32 as f64 - g).abs() < 1e-4, "f32 Hopf {g32}");
}

#[test]
fn unlinked_rings_are_zero() {
    let p = circle([0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 1.0, 24);
    let x = [1.0, 0.0, 0.0];
    let y = [0.0, 1.0, 0.0];
    let z = [0.0, 0.0, 1.0];
    let cases = [
        ("far apart", circle([5.0, 0.0, 0.0], x, z, 1.0, 24)),
        (
            "side by side, perpendicular",
            circle([2.5, 0.0, 0.0], x, z, 1.0, 24),
        ),
        ("stacked, parallel", circle([0.0, 0.0, 0.3], x, y, 0.5, 24)),
        (
            "tilted, inside the cylinder",
            circle([0.0, 0.0, 0.5], x, [0.0, 0.6, 0.8], 0.4, 24),
        ),
    ];
    for (name, q) in cases {
        let g = gli_polylines(&p, &q);
        assert!(g.abs() < 1e-9, "{name}: GLI = {g}");
    }
    // Control: moving the perpendicular ring so that it threads the first links them.
    let linked = gli_polylines(&p, &circle([0.9, 0.0, 0.0], x, z, 1.0, 24));
    assert!((linked.abs() - 1.0).abs() < 1e-9, "threaded ring: {linked}");
}

fn mirror(p: &[V]) -> Vec<V> {
    p.iter().map(|v| [-v[0], v[1], v[2]]).collect()
}

fn random_chain(rng: &mut SplitMix64, n: usize, offset: V) -> Vec<V> {
    let mut p = vec![[offset[0], offset[1], offset[2]]];
    for _ in 0..n {
        let last = p[p.len() - 1];
        let step = random_point(rng, 0.4);
        p.push([last[0] + step[0], last[1] + step[1], last[2] + step[2]]);
    }
    p
}

#[test]
fn sign_flips_under_mirroring_and_reversal_and_is_symmetric_under_swap() {
    let mut rng = SplitMix64::new(11);
    let mut nontrivial = 0;
    for _ in 0..200 {
        let p = random_chain(&mut rng, 4, [0.0; 3]);
        let q = random_chain(&mut rng, 4, [0.3, 0.0, 0.0]);
        let g = gli_polylines(&p, &q);
        if g.abs() > 0.05 {
            nontrivial += 1;
        }
        let mirrored = gli_polylines(&mirror(&p), &mirror(&q));
        assert!((mirrored + g).abs() < 1e-12, "mirror: {mirrored} vs {g}");
        let rev: Vec<V> = q.iter().rev().copied().collect();
        let reversed = gli_polylines(&p, &rev);
        assert!((reversed + g).abs() < 1e-12, "reverse: {reversed} vs {g}");
        let swapped = gli_polylines(&q, &p);
        assert!((swapped - g).abs() < 1e-12, "swap: {swapped} vs {g}");
    }
    assert!(
        nontrivial > 20,
        "too few non-trivial random pairs: {nontrivial}"
    );
}

#[test]
fn agrees_with_numerical_integration_of_eq1() {
    let rule = gauss_legendre(80);
    let mut rng = SplitMix64::new(5);
    let mut checked = 0;
    let mut largest: f64 = 0.0;
    while checked < 300 {
        let (a, b, c, d) = (
            random_point(&mut rng, 1.0),
            random_point(&mut rng, 1.0),
            random_point(&mut rng, 1.0),
            random_point(&mut rng, 1.0),
        );
        let longest = norm(sub(b, a)).max(norm(sub(d, c)));
        // Non-degenerate pairs only: the integrand must be smooth for the fixed rule.
        if segment_distance(a, b, c, d) < 0.25 * longest {
            continue;
        }
        let numeric = numeric_pair(a, b, c, d, &rule);
        let stable = segment_pair_stable(a, b, c, d);
        let levitt = segment_pair(a, b, c, d);
        assert!(
            (numeric - stable).abs() < 1e-6,
            "stable {stable} vs numeric {numeric} for {a:?} {b:?} {c:?} {d:?}"
        );
        assert!(
            (numeric - levitt).abs() < 1e-6,
            "Levitt {levitt} vs numeric {numeric}"
        );
        largest = largest.max(numeric.abs());
        checked += 1;
    }
    assert!(
        largest > 0.02,
        "random pairs were all near zero (max {largest})"
    );
}

#[test]
fn stable_and_levitt_formulas_agree_to_rounding() {
    let mut rng = SplitMix64::new(9);
    for _ in 0..10_000 {
        let (a, b, c, d) = (
            random_point(&mut rng, 1.0),
            random_point(&mut rng, 1.0),
            random_point(&mut rng, 1.0),
            random_point(&mut rng, 1.0),
        );
        let s = segment_pair_stable(a, b, c, d);
        let l = segment_pair(a, b, c, d);
        assert!(
            (s - l).abs() < 1e-9,
            "{s} vs {l} for {a:?} {b:?} {c:?} {d:?}"
        );
    }
}

#[test]
fn crossing_segments_jump_by_one_half() {
    // Two perpendicular segments crossing in projection, separated by ±h along z: the GLI
    // tends to ∓1/2 and changes sign with h (the interpenetration signature).
    for h in [1e-3f64, 1e-6] {
        let up = segment_pair_stable(
            [-1.0, 0.0, h],
            [1.0, 0.0, h],
            [0.0, -1.0, 0.0],
            [0.0, 1.0, 0.0],
        );
        let down = segment_pair_stable(
            [-1.0, 0.0, -h],
            [1.0, 0.0, -h],
            [0.0, -1.0, 0.0],
            [0.0, 1.0, 0.0],
        );
        assert!((up.abs() - 0.5).abs() < 2.0 * h, "h = {h}: {up}");
        assert!((up + down).abs() < 1e-12, "h = {h}: {up} vs {down}");
        let rule = gauss_legendre(200);
        if h > 1e-4 {
            // Resolvable by a fine rule at h = 1e-3 only roughly; the sign must match.
            let numeric = numeric_pair(
                [-1.0, 0.0, h],
                [1.0, 0.0, h],
                [0.0, -1.0, 0.0],
                [0.0, 1.0, 0.0],
                &rule,
            );
            assert_eq!(numeric.signum(), up.signum(), "numeric {numeric} vs {up}");
        }
    }
}

#[test]
fn degenerate_segments_are_finite_and_zero() {
    let o = [0.0, 0.0, 0.0];
    let x = [1.0, 0.0, 0.0];
    let y = [0.0, 1.0, 0.0];
    let cases: Vec<(&str, V, V, V, V)> = vec![
        ("touching at an endpoint", o, x, o, y),
        ("touching, end to start", o, x, x, [1.0, 1.0, 1.0]),
        (
            "collinear, disjoint",
            o,
            x,
            [2.0, 0.0, 0.0],
            [3.0, 0.0, 0.0],
        ),
        (
            "collinear, overlapping",
            o,
            [2.0, 0.0, 0.0],
            x,
            [3.0, 0.0, 0.0],
        ),
        ("identical", o, x, o, x),
        ("reversed identical", o, x, x, o),
        ("zero-length first", o, o, y, [0.0, 1.0, 1.0]),
        ("zero-length second", o, x, y, y),
        ("both zero-length", o, o, y, y),
        ("same point", o, o, o, o),
        (
            "coplanar, crossing",
            [-1.0, 0.0, 0.0],
            x,
            [0.0, -1.0, 0.0],
            y,
        ),
        ("coplanar, apart", o, x, [0.0, 1.0, 0.0], [1.0, 2.0, 0.0]),
        ("T-junction", [-1.0, 0.0, 0.0], x, o, [0.0, 0.0, 1.0]),
    ];
    for (name, a, b, c, d) in cases {
        let s = segment_pair_stable(a, b, c, d);
        let l = segment_pair(a, b, c, d);
        assert!(s.is_finite() && l.is_finite(), "{name}: {s} {l}");
        assert!(s.abs() < 1e-12, "{name}: stable {s}");
        assert!(l.abs() < 1e-12, "{name}: Levitt {l}");
        let s32 = segment_pair_stable(
            a.map(|v| v as f32),
            b.map(|v| v as f32),
            c.map(|v| v as f32),
            d.map(|v| v as f32),
        );
        assert!(s32.abs() < 1e-6, "{name}: f32 {s32}");
    }
    // Tiny and huge (but valid) scales stay finite.
    for scale in [1e-30f64, 1e-12, 1e12, 1e30] {
        let a = [0.0, 0.0, 0.0];
        let b = [scale, 0.0, 0.0];
        let c = [0.5 * scale, -scale, 0.5 * scale];
        let d = [0.5 * scale, scale, 0.5 * scale];
        let s = segment_pair_stable(a, b, c, d);
        let reference =
            segment_pair_stable([0.0; 3], [1.0, 0.0, 0.0], [0.5, -1.0, 0.5], [0.5, 1.0, 0.5]);
        assert!(
            (s - reference).abs() < 1e-12,
            "scale {scale}: {s} vs {reference}"
        );
    }
}

fn to_f32(x: &Array3<f64>) -> Array3<f32> {
    x.mapv(|v| v as f32)
}

fn chain_points(m: ArrayView3<f64>, t: usize, chain: &[usize]) -> Vec<V> {
    chain
        .iter()
        .map(|&j| [m[[t, j, 0]], m[[t, j, 1]], m[[t, j, 2]]])
        .collect()
}

#[test]
fn batched_matrices_match_per_polyline_sums_for_every_layout() {
    for id in LayoutId::ALL {
        let layout = id.layout();
        for frames in [1usize, 7, 16, 17, 33] {
            let (a, b) = random_walk_pair(layout, frames, 3, 0.3);
            let cross = cross_gli(layout, a.view(), b.view()).unwrap();
            let intra = intra_gli(layout, a.view()).unwrap();
            assert_eq!(cross.shape(), &[frames, CHAINS, CHAINS]);
            assert_eq!(intra.shape(), &[frames, INTRA_PAIRS]);
            for t in 0..frames {
                for i in 0..CHAINS {
                    for j in 0..CHAINS {
                        let p = chain_points(a.view(), t, layout.chains[i]);
                        let q = chain_points(b.view(), t, layout.chains[j]);
                        let expected = gli_polylines(&p, &q);
                        let got = cross[[t, i, j]];
                        assert!(
                            (got - expected).abs() < 1e-12,
                            "{id} t{t} ({i},{j}): {got} vs {expected}"
                        );
                    }
                }
                for (k, &(i, j)) in INTRA_PAIR_INDEX.iter().enumerate() {
                    let p = chain_points(a.view(), t, layout.chains[i]);
                    let q = chain_points(a.view(), t, layout.chains[j]);
                    let expected = gli_polylines(&p, &q);
                    assert!(
                        (intra[[t, k]] - expected).abs() < 1e-12,
                        "{id} intra t{t} {k}"
                    );
                }
            }
        }
    }
}

#[test]
fn cross_matrix_swaps_to_its_transpose_and_mirrors_to_its_negative() {
    let (a, b) = random_walk_pair(&EXPI, 40, 21, 0.3);
    let ab = cross_gli(&EXPI, a.view(), b.view()).unwrap();
    let ba = cross_gli(&EXPI, b.view(), a.view()).unwrap();
    let mut ma = a.clone();
    let mut mb = b.clone();
    ma.slice_mut(ndarray::s![.., .., 0]).mapv_inplace(|v| -v);
    mb.slice_mut(ndarray::s![.., .., 0]).mapv_inplace(|v| -v);
    let mirrored = cross_gli(&EXPI, ma.view(), mb.view()).unwrap();
    let mut nontrivial = 0;
    for t in 0..40 {
        for i in 0..CHAINS {
            for j in 0..CHAINS {
                assert!((ab[[t, i, j]] - ba[[t, j, i]]).abs() < 1e-12);
                assert!((ab[[t, i, j]] + mirrored[[t, i, j]]).abs() < 1e-12);
                if ab[[t, i, j]].abs() > 0.05 {
                    nontrivial += 1;
                }
            }
        }
    }
    assert!(
        nontrivial > 10,
        "synthetic sequence too tame: {nontrivial} non-trivial entries"
    );
}

#[test]
fn every_backend_agrees_in_f32_and_f64() {
    let (a, b) = random_walk_pair(&EXPI, 101, 4, 0.3);
    let plan = GliPlan::cross(&EXPI);
    let a64: Vec<f64> = a.iter().copied().collect();
    let b64: Vec<f64> = b.iter().copied().collect();
    let a32: Vec<f32> = a.iter().map(|&v| v as f32).collect();
    let b32: Vec<f32> = b.iter().map(|&v| v as f32).collect();
    let mut reference64 = vec![0.0; 101 * 36];
    plan.compute_into_with(Backend::Portable, &a64, &b64, &mut reference64)
        .unwrap();
    let mut reference32 = vec![0.0f32; 101 * 36];
    plan.compute_into_with(Backend::Portable, &a32, &b32, &mut reference32)
        .unwrap();
    for backend in [Backend::Auto, Backend::Avx2, Backend::Avx512] {
        let mut out64 = vec![0.0; 101 * 36];
        let mut out32 = vec![0.0f32; 101 * 36];
        let r64 = plan.compute_into_with(backend, &a64, &b64, &mut out64);
        let r32 = plan.compute_into_with(backend, &a32, &b32, &mut out32);
        if !backend.is_available() {
            assert!(matches!(r64, Err(Error::InvalidInput(_))), "{r64:?}");
            assert!(matches!(r32, Err(Error::InvalidInput(_))), "{r32:?}");
            eprintln!(
                "backend {} not available here: only its error was checked",
                backend.name()
            );
            continue;
        }
        r64.unwrap();
        r32.unwrap();
        for (x, y) in out64.iter().zip(&reference64) {
            assert!((x - y).abs() < 1e-12, "{}: {x} vs {y}", backend.name());
        }
        for (x, y) in out32.iter().zip(&reference32) {
            assert!((x - y).abs() < 1e-5, "{} f32: {x} vs {y}", backend.name());
        }
    }
}

#[test]
fn f32_error_against_f64_is_well_below_1e4() {
    // f64 on the very same (f32-rounded) coordinates is the reference.
    let (a, b) = random_walk_pair(&EXPI, 5000, 8, 0.3);
    let a32 = to_f32(&a);
    let b32 = to_f32(&b);
    let a_back = a32.mapv(|v| v as f64);
    let b_back = b32.mapv(|v| v as f64);
    let c32 = cross_gli(&EXPI, a32.view(), b32.view()).unwrap();
    let c64 = cross_gli(&EXPI, a_back.view(), b_back.view()).unwrap();
    let i32_ = intra_gli(&EXPI, a32.view()).unwrap();
    let i64_ = intra_gli(&EXPI, a_back.view()).unwrap();
    let cross_err = c32
        .iter()
        .zip(c64.iter())
        .map(|(x, y)| (*x as f64 - y).abs())
        .fold(0.0, f64::max);
    let intra_err = i32_
        .iter()
        .zip(i64_.iter())
        .map(|(x, y)| (*x as f64 - y).abs())
        .fold(0.0, f64::max);
    eprintln!("max |f32 - f64|: cross {cross_err:e}, intra {intra_err:e}");
    assert!(cross_err < 1e-5, "cross f32 error {cross_err}");
    assert!(intra_err < 1e-5, "intra f32 error {intra_err}");
}

#[test]
fn invalid_input_is_a_typed_error() {
    let (a, b) = random_walk_pair(&EXPI, 5, 1, 0.3);
    let mut bad = a.clone();
    bad[[3, 7, 1]] = f64::NAN;
    match cross_gli(&EXPI, bad.view(), b.view()) {
        Err(Error::NonFinite(msg)) => {
            assert!(msg.contains("frame 3") && msg.contains("joint 7"), "{msg}")
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
    // Only the second person bad, late in a longer sequence (past the first SIMD blocks).
    let (long_a, mut long_b) = random_walk_pair(&EXPI, 1000, 1, 0.3);
    long_b[[777, 12, 2]] = f64::NEG_INFINITY;
    match cross_gli(&EXPI, long_a.view(), long_b.view()) {
        Err(Error::NonFinite(msg)) => assert!(
            msg.contains("second person") && msg.contains("frame 777") && msg.contains("joint 12"),
            "{msg}"
        ),
        other => panic!("expected NonFinite, got {other:?}"),
    }
    bad[[3, 7, 1]] = f64::INFINITY;
    assert!(matches!(
        intra_gli(&EXPI, bad.view()),
        Err(Error::NonFinite(_))
    ));
    let mut huge = a.mapv(|v| v as f32);
    huge[[2, 0, 0]] = 1e30;
    match intra_gli(&EXPI, huge.view()) {
        Err(Error::InvalidInput(msg)) => assert!(msg.contains("frame 2"), "{msg}"),
        other => panic!("expected InvalidInput, got {other:?}"),
    }
    let short = b.slice(ndarray::s![..4, .., ..]);
    assert!(matches!(
        cross_gli(&EXPI, a.view(), short),
        Err(Error::Shape(_))
    ));
    let wrong_joints = Array3::<f64>::zeros((5, 17, 3));
    assert!(matches!(
        intra_gli(&EXPI, wrong_joints.view()),
        Err(Error::Shape(_))
    ));
    let plan = GliPlan::cross(&EXPI);
    let flat: Vec<f64> = a.iter().copied().collect();
    let mut out = vec![0.0; 4 * 36];
    assert!(matches!(
        plan.compute_into(&flat, &flat, &mut out),
        Err(Error::Shape(_))
    ));
    assert!(matches!(
        GliPlan::new(3, vec![(vec![0, 1], vec![2, 3])]),
        Err(Error::InvalidInput(_))
    ));
    // All joints at one point: valid, and every GLI is 0.
    let collapsed = Array3::<f64>::ones((3, 18, 3));
    let g = cross_gli(&EXPI, collapsed.view(), collapsed.view()).unwrap();
    assert!(g.iter().all(|v| *v == 0.0));
    // Zero frames: empty output.
    let empty = Array3::<f32>::zeros((0, 18, 3));
    assert_eq!(
        cross_gli(&EXPI, empty.view(), empty.view())
            .unwrap()
            .shape(),
        &[0, 6, 6]
    );
}

#[test]
fn non_contiguous_views_are_accepted() {
    let (a, b) = random_walk_pair(&EXPI, 20, 2, 0.3);
    let every_other = a.slice(ndarray::s![..;2, .., ..]);
    let b_every_other = b.slice(ndarray::s![..;2, .., ..]);
    let g = cross_gli(&EXPI, every_other, b_every_other).unwrap();
    let owned = cross_gli(
        &EXPI,
        every_other.to_owned().view(),
        b_every_other.to_owned().view(),
    )
    .unwrap();
    assert_eq!(g, owned);
}

#[test]
fn custom_plan_on_closed_rings_gives_the_linking_number_every_frame() {
    // 48 joints: two 24-gons of the Hopf link; each chain closes by repeating its first joint.
    let (p, q) = hopf();
    let ring_a: Vec<usize> = (0..24).chain([0]).collect();
    let ring_b: Vec<usize> = (24..48).chain([24]).collect();
    let plan = GliPlan::new(
        48,
        vec![
            (ring_a.clone(), ring_b.clone()),
            (ring_b.clone(), ring_a.clone()),
            (ring_a.clone(), ring_a.clone()),
        ],
    )
    .unwrap();
    assert_eq!((plan.joints(), plan.outputs()), (48, 3));
    assert_eq!(plan.segment_pairs(), 3 * 24 * 24);
    // 37 frames of rigid motions (rotation about a tilted axis + translation), plus a mirror
    // on odd frames: the linking number is invariant under the rotation, flips under the
    // mirror.
    let frames = 37;
    let mut motion = vec![0.0f64; frames * 48 * 3];
    for t in 0..frames {
        let angle = 0.3 * t as f64;
        let (s, c) = angle.sin_cos();
        let mirror = if t % 2 == 1 { -1.0 } else { 1.0 };
        for (j, v) in p[..24].iter().chain(&q[..24]).enumerate() {
            // Rotation about z, then a translation.
            let x = c * v[0] - s * v[1] + 0.1 * t as f64;
            let y = s * v[0] + c * v[1] - 2.0;
            let z = v[2] + 0.5;
            let base = (t * 48 + j) * 3;
            motion[base] = mirror * x;
            motion[base + 1] = y;
            motion[base + 2] = z;
        }
    }
    let mut out = vec![0.0; frames * 3];
    plan.compute_into(&motion, &motion, &mut out).unwrap();
    for t in 0..frames {
        let expected = if t % 2 == 1 { 1.0 } else { -1.0 };
        assert!(
            (out[t * 3] - expected).abs() < 1e-9,
            "frame {t}: {}",
            out[t * 3]
        );
        assert!(
            (out[t * 3 + 1] - expected).abs() < 1e-9,
            "frame {t} swapped"
        );
        // A closed curve against itself: every pair is touching, identical or generic, and
        // the self-linking sum is finite (the writhe of the polygon).
        assert!(out[t * 3 + 2].is_finite());
    }
    // The same in f32 through every available backend.
    let motion32: Vec<f32> = motion.iter().map(|&v| v as f32).collect();
    for backend in [Backend::Portable, Backend::Avx2, Backend::Avx512] {
        if !backend.is_available() {
            continue;
        }
        let mut out32 = vec![0.0f32; frames * 3];
        plan.compute_into_with(backend, &motion32, &motion32, &mut out32)
            .unwrap();
        for t in 0..frames {
            let expected = if t % 2 == 1 { 1.0 } else { -1.0 };
            assert!(
                (out32[t * 3] - expected).abs() < 1e-4,
                "{} frame {t}: {}",
                backend.name(),
                out32[t * 3]
            );
        }
    }
}

#[test]
fn kernel_is_finite_and_matches_scalar_on_degenerate_skeletons() {
    // Random skeleton frames where joints are snapped onto other joints (of either person),
    // segments collapse to points, and chains are flattened into one plane: the SIMD kernel
    // must stay finite and equal to the scalar per-polyline sum.
    let mut rng = SplitMix64::new(77);
    let (mut a, mut b) = random_walk_pair(&EXPI, 64, 13, 0.2);
    for t in 0..64 {
        for _ in 0..6 {
            let j = (rng.next_u64() % 18) as usize;
            let k = (rng.next_u64() % 18) as usize;
            let from_b = rng.uniform() < 0.5;
            for c in 0..3 {
                let v = if from_b { b[[t, k, c]] } else { a[[t, k, c]] };
                a[[t, j, c]] = v;
            }
        }
        if t % 4 == 0 {
            // Everything in the plane z = 1.
            for j in 0..18 {
                a[[t, j, 2]] = 1.0;
                b[[t, j, 2]] = 1.0;
            }
        }
        if t % 7 == 0 {
            // One person collapsed onto a single point.
            for j in 0..18 {
                for c in 0..3 {
                    b[[t, j, c]] = 0.5;
                }
            }
        }
    }
    for (x, y) in [(&a, &b), (&b, &a), (&a, &a)] {
        let cross = cross_gli(&EXPI, x.view(), y.view()).unwrap();
        assert!(cross.iter().all(|v| v.is_finite()));
        let cross32 = cross_gli(&EXPI, to_f32(x).view(), to_f32(y).view()).unwrap();
        assert!(cross32.iter().all(|v| v.is_finite()));
        for t in 0..64 {
            for i in 0..CHAINS {
                for j in 0..CHAINS {
                    let p = chain_points(x.view(), t, EXPI.chains[i]);
                    let q = chain_points(y.view(), t, EXPI.chains[j]);
                    let expected = gli_polylines(&p, &q);
                    let got = cross[[t, i, j]];
                    assert!(
                        (got - expected).abs() < 1e-12,
                        "t{t} ({i},{j}): {got} vs {expected}"
                    );
                    if t % 4 == 0 {
                        assert!(got.abs() < 1e-12, "coplanar frame {t} ({i},{j}): {got}");
                    }
                }
            }
        }
        let intra = intra_gli(&EXPI, x.view()).unwrap();
        assert!(intra.iter().all(|v| v.is_finite()));
    }
}

/// Σ |term| over the segment pairs: the scale of the rounding error of any order of the sum.
fn abs_sum<F: num_traits::Float>(p: &[[F; 3]], q: &[[F; 3]]) -> f64 {
    let mut total = 0.0;
    for s in p.windows(2) {
        for t in q.windows(2) {
            let x = segment_pair_stable(s[0], s[1], t[0], t[1]);
            total += x.to_f64().unwrap().abs();
        }
    }
    total
}

/// Long polylines are summed in fixed blocks, on several threads: the result is the same bit
/// for bit on every pool size (the blocks never depend on it), and differs from the
/// pair-by-pair sum by rounding only. Shapes: blocks that end inside a row (500 segments
/// per row, 16,384 pairs per block), one long row, one long column, one block, and sizes
/// either side of the threshold.
#[test]
fn long_polylines_are_reproducible_on_any_pool_and_within_rounding_of_the_sequential_sum() {
    let mut rng = SplitMix64::new(2026);
    // Two tangled random walks: many pairs with sizeable terms of both signs.
    let shapes = [
        (600, 500),
        (1, 70_000),
        (70_000, 1),
        (100, 150),
        (128, 128),
        (180, 182),
        (182, 181),
    ];
    let pools: Vec<rayon::ThreadPool> = [1, 2, 3]
        .iter()
        .map(|&k| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(k)
                .build()
                .unwrap()
        })
        .collect();
    for (n, m) in shapes {
        let p = random_chain(&mut rng, n, [0.0; 3]);
        let q = random_chain(&mut rng, m, [0.2, 0.0, 0.0]);
        let pairs = n * m;
        let blocked = gli_polylines(&p, &q);
        for (k, pool) in pools.iter().enumerate() {
            let on_pool = pool.install(|| gli_polylines(&p, &q));
            assert_eq!(
                on_pool.to_bits(),
                blocked.to_bits(),
                "{n}×{m}: {} threads gave {on_pool:e}, the process pool {blocked:e}",
                k + 1
            );
        }
        assert_eq!(
            gli_polylines(&p, &q).to_bits(),
            blocked.to_bits(),
            "run to run"
        );
        // Tolerance against the sequential sum: both are within (N − 1)·u·Σ|x| of the exact
        // sum (Higham, recursive summation; u = ε/2), so within N·ε·Σ|x| of each other. Also
        // asserted: 1e-10 absolute (observed: at most 1.2e-14 on these shapes, 2.7e-13 on
        // 2,000 × 2,000 segments, against bounds of 4e-12 to 3e-9).
        let sequential = gli_polylines_sequential(&p, &q);
        let bound = (pairs as f64) * f64::EPSILON * abs_sum(&p, &q);
        let diff = (blocked - sequential).abs();
        assert!(
            diff <= bound && diff < 1e-10,
            "{n}×{m}: blocked {blocked:e} vs sequential {sequential:e} (Δ {diff:e}, bound {bound:e})"
        );
        // One block (15,000 and 16,384 pairs): the pair-by-pair sum exactly, so the block's
        // shared unit vectors give each term bit for bit.
        if pairs <= POLYLINE_BLOCK_PAIRS {
            assert_eq!(
                blocked.to_bits(),
                sequential.to_bits(),
                "{n}×{m}: one block"
            );
        }
        // f32 (what tf.gli never uses, but the function is generic): the same bound in f32.
        let p32: Vec<[f32; 3]> = p.iter().map(|v| v.map(|x| x as f32)).collect();
        let q32: Vec<[f32; 3]> = q.iter().map(|v| v.map(|x| x as f32)).collect();
        let b32 = gli_polylines(&p32, &q32);
        let s32 = gli_polylines_sequential(&p32, &q32);
        let bound32 = (pairs as f64) * f32::EPSILON as f64 * abs_sum(&p32, &q32);
        assert!(
            ((b32 - s32) as f64).abs() <= bound32,
            "{n}×{m} f32: blocked {b32} vs sequential {s32} (bound {bound32:e})"
        );
        assert_eq!(
            pools[1].install(|| gli_polylines(&p32, &q32)).to_bits(),
            b32.to_bits(),
            "{n}×{m} f32 on 2 threads"
        );
    }
    // The last two shapes straddle the threshold (32,760 pairs below it, 32,942 above).
    const {
        assert!(180 * 182 < POLYLINE_PARALLEL_MIN_PAIRS && 182 * 181 >= POLYLINE_PARALLEL_MIN_PAIRS)
    };
}

/// Too few points for a segment on either side: no pair, GLI 0 (and no block to sum).
#[test]
fn polylines_without_a_segment_have_zero_gli() {
    let long: Vec<V> = (0..50_000).map(|k| [k as f64, 0.0, 1.0]).collect();
    for short in [vec![], vec![[0.0, 0.0, 0.0]]] {
        assert_eq!(gli_polylines(&short, &long), 0.0);
        assert_eq!(gli_polylines(&long, &short), 0.0);
    }
}
