//! The batched GLI kernel: structure-of-arrays over `L` frames so that the compiler turns
//! every lane loop into SIMD code, with runtime selection of AVX-512 / AVX2+FMA paths.
//!
//! Per segment pair the kernel evaluates the signed solid angle of the spherical
//! quadrilateral spanned by the four unit vectors `c−a`, `d−a`, `d−b`, `c−b` (the image of
//! the Gauss map of the two segments), split into two triangles whose solid angles
//! (Van Oosterom & Strackee 1983, `tan(Ω/2) = det / (1 + Σ dots)`) are added as complex
//! arguments, so that one `atan2` per pair remains. This is the same quantity as the
//! four-arcsine formula of appendix A.1 (see `docs/gli.md`), but well conditioned where the
//! arcsine arguments approach ±1, and cheaper: the unit vectors are shared between the
//! segment pairs of a chain pair.

use num_traits::Float;

/// Which instruction-set path evaluates the kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// The best path this CPU supports (AVX-512, then AVX2+FMA, then portable).
    Auto,
    /// Plain Rust, compiled for the crate's target (SSE2 on x86-64).
    Portable,
    /// AVX2 + FMA, chosen at run time.
    Avx2,
    /// AVX-512 (F, VL, DQ) + FMA, chosen at run time.
    Avx512,
}

impl Backend {
    /// Whether this CPU can run the path.
    pub fn is_available(self) -> bool {
        match self {
            Backend::Auto | Backend::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Backend::Avx2 => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            #[cfg(target_arch = "x86_64")]
            Backend::Avx512 => {
                is_x86_feature_detected!("avx512f")
                    && is_x86_feature_detected!("avx512vl")
                    && is_x86_feature_detected!("avx512dq")
                    && is_x86_feature_detected!("fma")
            }
            #[cfg(not(target_arch = "x86_64"))]
            Backend::Avx2 | Backend::Avx512 => false,
        }
    }

    /// `Auto` resolved to the concrete path it runs on this CPU.
    pub fn resolve(self) -> Backend {
        match self {
            Backend::Auto => {
                if Backend::Avx512.is_available() {
                    Backend::Avx512
                } else if Backend::Avx2.is_available() {
                    Backend::Avx2
                } else {
                    Backend::Portable
                }
            }
            other => other,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Backend::Auto => "auto",
            Backend::Portable => "portable",
            Backend::Avx2 => "avx2+fma",
            Backend::Avx512 => "avx512",
        }
    }
}

/// Chain pairs to evaluate: for each output column, the joint polyline of the chain in the
/// first motion and the one in the second motion.
#[derive(Debug, Clone)]
pub(crate) struct Pairs {
    pub joints: usize,
    pub pairs: Vec<(Vec<usize>, Vec<usize>)>,
    pub max_a: usize,
    pub max_b: usize,
}

/// Constants converted once per call (so that no `F::from` sits in a lane loop).
#[derive(Clone, Copy)]
struct Consts<F> {
    zero: F,
    one: F,
    tiny: F,
    tan_pi_8: F,
    pi_4: F,
    pi_2: F,
    pi: F,
    /// `-1 / (2π)`: GLI contribution per unit of `atan2` (Ω = −2·atan2, GLI = Ω / 4π).
    scale: F,
    /// `POLY_F32` (first 4 entries) for 4-byte floats, `POLY_F64` otherwise.
    poly: [F; 9],
}

/// Coefficients of `atan(q) = q + q·z·P(z)`, `z = q²`, `|q| ≤ tan(π/8)`: least squares on
/// Chebyshev nodes (max abs error 7.7e-9 for the f32 set, 4.4e-16 for the f64 set).
const POLY_F32: [f64; 4] = [
    -0.333_329_314_686_616_4,
    0.199_771_406_275_261_83,
    -0.138_722_619_421_876_5,
    0.080_378_803_773_471_98,
];
const POLY_F64: [f64; 9] = [
    -0.333_333_333_332_544_3,
    0.199_999_999_817_321_64,
    -0.142_857_128_179_143_17,
    0.111_110_528_321_274_47,
    -0.090_895_895_337_166_5,
    0.076_740_745_154_535_34,
    -0.065_088_796_366_732_8,
    0.050_332_662_911_004_016,
    -0.025_421_509_999_516_066,
];

fn cast<F: Float>(x: f64) -> F {
    // f64 → f32/f64 (or any Float a caller brings) never fails for these finite constants.
    F::from(x).unwrap_or_else(F::zero)
}

impl<F: Float> Consts<F> {
    fn new() -> Self {
        let mut poly = [F::zero(); 9];
        let source: &[f64] = if std::mem::size_of::<F>() <= 4 {
            &POLY_F32
        } else {
            &POLY_F64
        };
        for (p, &c) in poly.iter_mut().zip(source) {
            *p = cast(c);
        }
        Consts {
            zero: F::zero(),
            one: F::one(),
            tiny: F::min_positive_value(),
            tan_pi_8: cast(std::f64::consts::FRAC_PI_8.tan()),
            pi_4: cast(std::f64::consts::FRAC_PI_4),
            pi_2: cast(std::f64::consts::FRAC_PI_2),
            pi: cast(std::f64::consts::PI),
            scale: cast(-0.5 / std::f64::consts::PI),
            poly,
        }
    }
}

#[inline(always)]
fn madd<F: Float, const FMA: bool>(a: F, b: F, c: F) -> F {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

#[inline(always)]
fn dot<F: Float, const FMA: bool>(a: [F; 3], b: [F; 3]) -> F {
    madd::<F, FMA>(a[0], b[0], madd::<F, FMA>(a[1], b[1], a[2] * b[2]))
}

#[inline(always)]
fn cross<F: Float, const FMA: bool>(a: [F; 3], b: [F; 3]) -> [F; 3] {
    [
        madd::<F, FMA>(a[1], b[2], -(a[2] * b[1])),
        madd::<F, FMA>(a[2], b[0], -(a[0] * b[2])),
        madd::<F, FMA>(a[0], b[1], -(a[1] * b[0])),
    ]
}

#[inline(always)]
fn select<F: Float>(c: bool, a: F, b: F) -> F {
    if c {
        a
    } else {
        b
    }
}

/// Branch-free `atan2(y, x)` with one division; `atan2(0, x) = 0` for every `x` (the
/// degenerate-pair policy, see `docs/gli.md`).
#[inline(always)]
fn atan2<F: Float, const FMA: bool>(y: F, x: F, k: &Consts<F>) -> F {
    let ax = x.abs();
    let ay = y.abs();
    let swap = ay > ax;
    let mx = select(swap, ay, ax);
    let mn = select(swap, ax, ay);
    let big = mn > k.tan_pi_8 * mx;
    let num = select(big, mn - mx, mn);
    let den = select(big, mn + mx, mx);
    let den = select(den > k.zero, den, k.one);
    let q = num / den;
    let z = q * q;
    // Horner; the branch is on the type (a constant after monomorphisation).
    let c = &k.poly;
    let p = if std::mem::size_of::<F>() <= 4 {
        madd::<F, FMA>(
            madd::<F, FMA>(madd::<F, FMA>(c[3], z, c[2]), z, c[1]),
            z,
            c[0],
        )
    } else {
        let mut p = c[8];
        p = madd::<F, FMA>(p, z, c[7]);
        p = madd::<F, FMA>(p, z, c[6]);
        p = madd::<F, FMA>(p, z, c[5]);
        p = madd::<F, FMA>(p, z, c[4]);
        p = madd::<F, FMA>(p, z, c[3]);
        p = madd::<F, FMA>(p, z, c[2]);
        p = madd::<F, FMA>(p, z, c[1]);
        madd::<F, FMA>(p, z, c[0])
    };
    let mut r = madd::<F, FMA>(q * z, p, q);
    r = r + select(big, k.pi_4, k.zero);
    r = select(swap, k.pi_2 - r, r);
    r = select(x < k.zero, k.pi - r, r);
    r = select(y < k.zero, -r, r);
    select(y == k.zero, k.zero, r)
}

/// Unit vector from `p` to `q`, or zero when the points coincide.
#[inline(always)]
fn unit_dir<F: Float, const FMA: bool>(p: [F; 3], q: [F; 3], k: &Consts<F>) -> [F; 3] {
    let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
    let r2 = dot::<F, FMA>(d, d);
    let inv = select(r2 > k.tiny, k.one / r2.sqrt(), k.zero);
    [d[0] * inv, d[1] * inv, d[2] * inv]
}

/// `atan2` of the half solid angle of the quadrilateral `u1 u2 u3 u4` (unit or zero
/// vectors): the two triangles `u1 u2 u3` and `u1 u3 u4` combined as complex arguments.
#[inline(always)]
fn quad_angle<F: Float, const FMA: bool>(
    u1: [F; 3],
    u2: [F; 3],
    u3: [F; 3],
    u4: [F; 3],
    k: &Consts<F>,
) -> F {
    let d12 = dot::<F, FMA>(u1, u2);
    let d13 = dot::<F, FMA>(u1, u3);
    let d23 = dot::<F, FMA>(u2, u3);
    let d14 = dot::<F, FMA>(u1, u4);
    let d34 = dot::<F, FMA>(u3, u4);
    let n1 = dot::<F, FMA>(u1, cross::<F, FMA>(u2, u3));
    let n2 = dot::<F, FMA>(u1, cross::<F, FMA>(u3, u4));
    let e1 = k.one + d12 + d13 + d23;
    let e2 = k.one + d13 + d14 + d34;
    let y = madd::<F, FMA>(n1, e2, n2 * e1);
    let x = madd::<F, FMA>(e1, e2, -(n1 * n2));
    atan2::<F, FMA>(y, x, k)
}

/// Scalar GLI of segment `a→b` against `c→d` with the kernel's formula.
pub(crate) fn segment_pair_scalar<F: Float>(a: [F; 3], b: [F; 3], c: [F; 3], d: [F; 3]) -> F {
    let k = Consts::<F>::new();
    let u1 = unit_dir::<F, false>(a, c, &k);
    let u2 = unit_dir::<F, false>(a, d, &k);
    let u3 = unit_dir::<F, false>(b, d, &k);
    let u4 = unit_dir::<F, false>(b, c, &k);
    quad_angle::<F, false>(u1, u2, u3, u4, &k) * k.scale
}

/// Sum of the GLIs of the segment pairs `start..end` of two polylines, numbered row by row
/// (segment `i` of `p` against segment `j` of `q` is `i · (q.len() − 1) + j`), in that order:
/// each term is [`segment_pair_scalar`]'s value bit for bit, but the unit vectors from a
/// point of `p` to the points of `q` are computed once per row instead of four times per
/// pair, and those of a row's end point serve again as the next row's start.
pub(crate) fn polyline_pairs_sum<F: Float>(
    p: &[[F; 3]],
    q: &[[F; 3]],
    start: usize,
    end: usize,
) -> F {
    let k = Consts::<F>::new();
    let m = q.len() - 1;
    // `ua[j - j0]`: unit vector from the row's start point to `q[j]`; `ub`: from its end.
    let mut ua: Vec<[F; 3]> = Vec::new();
    let mut ub: Vec<[F; 3]> = Vec::new();
    let mut previous: Option<(usize, usize, usize)> = None;
    let mut total = F::zero();
    let mut pos = start;
    while pos < end {
        let (i, j0) = (pos / m, pos % m);
        let j1 = m.min(j0 + (end - pos));
        let (a, b) = (p[i], p[i + 1]);
        if previous == Some((i.wrapping_sub(1), j0, j1)) {
            // The previous row's end point is this row's start point.
            std::mem::swap(&mut ua, &mut ub);
        } else {
            ua.clear();
            ua.extend(q[j0..=j1].iter().map(|&c| unit_dir::<F, false>(a, c, &k)));
        }
        ub.clear();
        ub.extend(q[j0..=j1].iter().map(|&c| unit_dir::<F, false>(b, c, &k)));
        for t in 0..j1 - j0 {
            // Segment pair (a→b, q[j]→q[j+1]): u1 = a→c, u2 = a→d, u3 = b→d, u4 = b→c.
            let term = quad_angle::<F, false>(ua[t], ua[t + 1], ub[t + 1], ub[t], &k) * k.scale;
            total = total + term;
        }
        previous = Some((i, j0, j1));
        pos += j1 - j0;
    }
    total
}

/// Evaluates every chain pair for every frame. `a`, `b`: `[frames, joints, 3]` row-major;
/// `out`: `[frames, pairs]` row-major. Returns whether every coordinate was finite and within
/// `limit` (the results are meaningless otherwise, but the kernel never panics).
#[inline(always)]
fn run_blocks<F: Float, const L: usize, const FMA: bool>(
    plan: &Pairs,
    a: &[F],
    b: &[F],
    frames: usize,
    out: &mut [F],
) -> bool {
    let k = Consts::<F>::new();
    let limit = super::max_coordinate::<F>();
    let mut valid = [true; L];
    let j3 = plan.joints * 3;
    let np = plan.pairs.len();
    let mut pa = vec![[F::zero(); L]; j3];
    let mut pb = vec![[F::zero(); L]; j3];
    let mut u = vec![[F::zero(); L]; plan.max_a * plan.max_b * 3];
    let mut t0 = 0;
    while t0 < frames {
        let n = L.min(frames - t0);
        // Transpose the block to structure-of-arrays; the lanes past the end repeat the last
        // frame and are not written back.
        for l in 0..L {
            let t = t0 + l.min(n - 1);
            let fa = &a[t * j3..(t + 1) * j3];
            let fb = &b[t * j3..(t + 1) * j3];
            for (dst, &v) in pa.iter_mut().zip(fa) {
                dst[l] = v;
            }
            for (dst, &v) in pb.iter_mut().zip(fb) {
                dst[l] = v;
            }
        }
        for lanes in pa.iter().chain(pb.iter()) {
            for l in 0..L {
                valid[l] &= lanes[l].abs() <= limit;
            }
        }
        for (col, (ca, cb)) in plan.pairs.iter().enumerate() {
            let nb = cb.len();
            // Unit vectors between every joint of chain a and every joint of chain b.
            for (p, &ja) in ca.iter().enumerate() {
                let (ax, ay, az) = (&pa[3 * ja], &pa[3 * ja + 1], &pa[3 * ja + 2]);
                for (q, &jb) in cb.iter().enumerate() {
                    let (bx, by, bz) = (&pb[3 * jb], &pb[3 * jb + 1], &pb[3 * jb + 2]);
                    let base = (p * nb + q) * 3;
                    let (ux, rest) = u[base..base + 3].split_at_mut(1);
                    let (uy, uz) = rest.split_at_mut(1);
                    let (ux, uy, uz) = (&mut ux[0], &mut uy[0], &mut uz[0]);
                    for l in 0..L {
                        let v =
                            unit_dir::<F, FMA>([ax[l], ay[l], az[l]], [bx[l], by[l], bz[l]], &k);
                        ux[l] = v[0];
                        uy[l] = v[1];
                        uz[l] = v[2];
                    }
                }
            }
            let mut acc = [F::zero(); L];
            for p in 0..ca.len().saturating_sub(1) {
                for q in 0..nb.saturating_sub(1) {
                    let i1 = (p * nb + q) * 3;
                    let i2 = (p * nb + q + 1) * 3;
                    let i3 = ((p + 1) * nb + q + 1) * 3;
                    let i4 = ((p + 1) * nb + q) * 3;
                    let (u1x, u1y, u1z) = (&u[i1], &u[i1 + 1], &u[i1 + 2]);
                    let (u2x, u2y, u2z) = (&u[i2], &u[i2 + 1], &u[i2 + 2]);
                    let (u3x, u3y, u3z) = (&u[i3], &u[i3 + 1], &u[i3 + 2]);
                    let (u4x, u4y, u4z) = (&u[i4], &u[i4 + 1], &u[i4 + 2]);
                    for l in 0..L {
                        acc[l] = acc[l]
                            + quad_angle::<F, FMA>(
                                [u1x[l], u1y[l], u1z[l]],
                                [u2x[l], u2y[l], u2z[l]],
                                [u3x[l], u3y[l], u3z[l]],
                                [u4x[l], u4y[l], u4z[l]],
                                &k,
                            );
                    }
                }
            }
            for (l, &v) in acc.iter().enumerate().take(n) {
                out[(t0 + l) * np + col] = v * k.scale;
            }
        }
        t0 += L;
    }
    valid.iter().all(|&v| v)
}

fn run_portable<F: Float>(plan: &Pairs, a: &[F], b: &[F], frames: usize, out: &mut [F]) -> bool {
    if std::mem::size_of::<F>() <= 4 {
        run_blocks::<F, 8, false>(plan, a, b, frames, out)
    } else {
        run_blocks::<F, 4, false>(plan, a, b, frames, out)
    }
}

/// # Safety
/// The CPU must support AVX2 and FMA ([`Backend::Avx2`]`.is_available()`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_avx2<F: Float>(plan: &Pairs, a: &[F], b: &[F], frames: usize, out: &mut [F]) -> bool {
    // 16 lanes in both precisions: one zmm of f32 or two of f64 (with 8 f64 lanes the
    // unit-vector loop is unrolled instead of vectorised).
    run_blocks::<F, 16, true>(plan, a, b, frames, out)
}

/// # Safety
/// The CPU must support AVX-512 F/VL/DQ and FMA ([`Backend::Avx512`]`.is_available()`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
unsafe fn run_avx512<F: Float>(
    plan: &Pairs,
    a: &[F],
    b: &[F],
    frames: usize,
    out: &mut [F],
) -> bool {
    // 16 lanes in both precisions: one zmm of f32 or two of f64 (with 8 f64 lanes the
    // unit-vector loop is unrolled instead of vectorised).
    run_blocks::<F, 16, true>(plan, a, b, frames, out)
}

/// Runs the kernel on an available backend (checked by the caller). Returns `false` when
/// some coordinate is NaN, infinite or beyond [`super::max_coordinate`].
pub(crate) fn run<F: Float>(
    backend: Backend,
    plan: &Pairs,
    a: &[F],
    b: &[F],
    frames: usize,
    out: &mut [F],
) -> bool {
    debug_assert!(a.len() >= frames * plan.joints * 3 && b.len() >= frames * plan.joints * 3);
    debug_assert!(out.len() >= frames * plan.pairs.len());
    match backend.resolve() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the guard checked at run time that the CPU has AVX-512 F/VL/DQ and FMA,
        // every feature `run_avx512` enables.
        Backend::Avx512 if Backend::Avx512.is_available() => unsafe {
            run_avx512(plan, a, b, frames, out)
        },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the guard checked at run time that the CPU has AVX2 and FMA.
        Backend::Avx2 if Backend::Avx2.is_available() => unsafe {
            run_avx2(plan, a, b, frames, out)
        },
        // Public entry points reject unavailable backends before reaching this point.
        _ => run_portable(plan, a, b, frames, out),
    }
}
