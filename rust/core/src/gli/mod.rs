//! Gauss Linking Integral (GLI) between polylines, eq. 1 of the paper:
//! `G(γ1, γ2) = 1/4π ∫∫ (dγ1 × dγ2) · (γ1 − γ2) / |γ1 − γ2|³`, discretised over segment
//! pairs as in appendix A.1: `GLI(S1, S2) = Σ_i Σ_j Ω_ij / 4π`.
//!
//! Two formulations of the segment-pair term are provided:
//! - [`segment_pair`]: the four-arcsine formula of appendix A.1 (Levitt 1983; sign from
//!   Klenin & Langowski 2000), kept as the paper's reference.
//! - [`segment_pair_stable`]: the same solid angle as the signed area of the spherical
//!   quadrilateral `c−a, d−a, d−b, c−b` split into two triangles (Van Oosterom & Strackee),
//!   one `atan2` per pair. It is well conditioned where the arcsine arguments reach ±1, so it
//!   is what every batched function ([`GliPlan`], [`intra_gli`], [`cross_gli`],
//!   [`gli_polylines`]) uses.
//!
//! [`gli_polylines`] spreads long polylines (thousands of segments) over threads in fixed
//! blocks, so that its result does not depend on how many there are.
//!
//! Sign convention: the one of eq. 1 (checked against a numerical double integral in
//! `tests/gli.rs`); a right-handed Hopf link of two closed polygons gives +1. Degenerate
//! pairs (touching, collinear, coplanar, zero-length) contribute 0; non-finite or absurdly
//! large coordinates are a typed error. See `docs/gli.md`.

mod kernel;
pub mod synthetic;

pub use kernel::Backend;

use ndarray::{Array2, Array3, ArrayView3};
use num_traits::Float;

use crate::error::{Error, Result};
use crate::skeleton::{Layout, CHAINS, INTRA_PAIRS, INTRA_PAIR_INDEX};

type V3<F> = [F; 3];

fn sub<F: Float>(a: V3<F>, b: V3<F>) -> V3<F> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross<F: Float>(a: V3<F>, b: V3<F>) -> V3<F> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot<F: Float>(a: V3<F>, b: V3<F>) -> F {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Normalises `v`, or returns `None` when it is (numerically) zero: the four points are then
/// coplanar and the segment pair contributes nothing.
fn unit<F: Float>(v: V3<F>) -> Option<V3<F>> {
    let n = dot(v, v).sqrt();
    if n > F::epsilon() * F::epsilon() && n.is_finite() {
        Some([v[0] / n, v[1] / n, v[2] / n])
    } else {
        None
    }
}

fn asin_clamped<F: Float>(x: F) -> F {
    x.max(-F::one()).min(F::one()).asin()
}

/// Signed solid-angle writhe of segment `a→b` against segment `c→d`, divided by 4π, so that
/// summing it over all segment pairs of two closed curves gives their linking number.
/// This is the four-arcsine formula of appendix A.1, the paper's reference; the batched
/// functions use [`segment_pair_stable`], which agrees with it to rounding.
/// Degenerate pairs (touching, collinear, coplanar or zero-length) give 0.
pub fn segment_pair<F: Float>(a: V3<F>, b: V3<F>, c: V3<F>, d: V3<F>) -> F {
    let r_ac = sub(c, a);
    let r_ad = sub(d, a);
    let r_bc = sub(c, b);
    let r_bd = sub(d, b);
    let (Some(na), Some(nb), Some(nc), Some(nd)) = (
        unit(cross(r_ac, r_ad)),
        unit(cross(r_ad, r_bd)),
        unit(cross(r_bd, r_bc)),
        unit(cross(r_bc, r_ac)),
    ) else {
        return F::zero();
    };
    let omega = asin_clamped(dot(na, nb))
        + asin_clamped(dot(nb, nc))
        + asin_clamped(dot(nc, nd))
        + asin_clamped(dot(nd, na));
    let r_ab = sub(b, a);
    let r_cd = sub(d, c);
    let orientation = dot(cross(r_cd, r_ab), r_ac);
    let signed = if orientation > F::zero() {
        omega
    } else if orientation < F::zero() {
        -omega
    } else {
        F::zero()
    };
    let four_pi = F::from(4.0 * std::f64::consts::PI).unwrap_or_else(F::one);
    signed / four_pi
}

/// The same quantity as [`segment_pair`], computed as the signed area of the spherical
/// quadrilateral spanned by the unit vectors `c−a, d−a, d−b, c−b` (one `atan2`). Finite for
/// every finite input; degenerate pairs give 0.
pub fn segment_pair_stable<F: Float>(a: V3<F>, b: V3<F>, c: V3<F>, d: V3<F>) -> F {
    kernel::segment_pair_scalar(a, b, c, d)
}

/// Segment pairs per block of [`gli_polylines`]: the pairs, numbered row by row (segment `i`
/// of the first polyline against segment `j` of the second is pair `i · m + j`), are cut
/// into blocks of this many, each summed in order, and the block sums are added in block
/// order. The cut depends on the polyline lengths only, never on the number of threads, so
/// the result is the same bit for bit on any machine load and pool size. About half a
/// millisecond of work per block: enough to dwarf the cost of handing a block to a thread,
/// and a few hundred blocks for thousands × thousands of segments, so that two or more
/// cores finish together.
pub const POLYLINE_BLOCK_PAIRS: usize = 1 << 14;

/// Segment pairs from which [`gli_polylines`] spreads its blocks over the core's compute
/// threads (`crate::parallel`). Below it everything runs on the calling thread and no
/// thread pool is touched, so the small calls made everywhere (a chain pair has at most a
/// few dozen segment pairs) pay nothing. At the threshold a call is about 1 ms of work,
/// well above a pool wake-up on an idle machine (tens of microseconds); on a loaded one
/// the wake-up measured 0.4 ms (`docs/benchmarks.md`, "Long polylines").
pub const POLYLINE_PARALLEL_MIN_PAIRS: usize = 2 * POLYLINE_BLOCK_PAIRS;

/// GLI of two polylines given as point lists (fewer than two points: no segment, GLI 0).
///
/// The segment pairs are summed in fixed blocks of [`POLYLINE_BLOCK_PAIRS`] (the blocks on
/// several threads from [`POLYLINE_PARALLEL_MIN_PAIRS`] pairs on), then the block sums in
/// order: reproducible run to run whatever the threads. With at most one block (every
/// chain pair of a skeleton) this is exactly [`gli_polylines_sequential`]; above, it
/// differs from it by rounding only (the blocked sum is, if anything, the more accurate;
/// `tests/gli.rs` states the tolerance).
pub fn gli_polylines<F: Float + Send + Sync>(p: &[V3<F>], q: &[V3<F>]) -> F {
    let (n, m) = (p.len().saturating_sub(1), q.len().saturating_sub(1));
    let pairs = n * m;
    let blocks = pairs.div_ceil(POLYLINE_BLOCK_PAIRS);
    let block = |k: usize| {
        let start = k * POLYLINE_BLOCK_PAIRS;
        kernel::polyline_pairs_sum(p, q, start, pairs.min(start + POLYLINE_BLOCK_PAIRS))
    };
    if pairs < POLYLINE_PARALLEL_MIN_PAIRS {
        return (0..blocks).map(block).fold(F::zero(), |acc, s| acc + s);
    }
    crate::parallel::map_indexed(blocks, block)
        .into_iter()
        .fold(F::zero(), |acc, s| acc + s)
}

/// [`gli_polylines`] on one thread, summing pair after pair (row by row) into one total: the
/// reference the blocked sum is tested and benchmarked against.
pub fn gli_polylines_sequential<F: Float>(p: &[V3<F>], q: &[V3<F>]) -> F {
    let mut total = F::zero();
    for s in p.windows(2) {
        for t in q.windows(2) {
            total = total + segment_pair_stable(s[0], s[1], t[0], t[1]);
        }
    }
    total
}

/// Largest coordinate magnitude accepted by the batched functions: squared distances must
/// stay finite in `F` (about 2.3e18 in f32).
pub fn max_coordinate<F: Float>() -> F {
    F::max_value().sqrt() / F::from(8.0).unwrap_or_else(F::one)
}

/// A fixed list of chain pairs, evaluated for many frames at once by the SIMD kernel.
///
/// Build it once ([`GliPlan::cross`], [`GliPlan::intra`] or [`GliPlan::new`]) and call
/// [`GliPlan::compute_into`] with caller-owned buffers; nothing is allocated per frame.
#[derive(Debug, Clone)]
pub struct GliPlan {
    inner: kernel::Pairs,
}

impl GliPlan {
    /// Evaluates `pairs[k] = (chain_in_first, chain_in_second)`, each a joint-index polyline
    /// into motions of `joints` joints. Output column `k` is pair `k`.
    pub fn new(joints: usize, pairs: Vec<(Vec<usize>, Vec<usize>)>) -> Result<Self> {
        for (k, (ca, cb)) in pairs.iter().enumerate() {
            if let Some(&j) = ca.iter().chain(cb).find(|&&j| j >= joints) {
                return Err(Error::InvalidInput(format!(
                    "GLI chain pair {k} uses joint {j}, but the motion has {joints} joints"
                )));
            }
        }
        let max_a = pairs.iter().map(|p| p.0.len()).max().unwrap_or(0);
        let max_b = pairs.iter().map(|p| p.1.len()).max().unwrap_or(0);
        Ok(GliPlan {
            inner: kernel::Pairs {
                joints,
                pairs,
                max_a,
                max_b,
            },
        })
    }

    /// The 6 × 6 cross-person matrix: column `i * 6 + j` is chain `i` of the first motion
    /// against chain `j` of the second.
    pub fn cross(layout: &Layout) -> Self {
        let mut pairs = Vec::with_capacity(CHAINS * CHAINS);
        for ca in layout.chains {
            for cb in layout.chains {
                pairs.push((ca.to_vec(), cb.to_vec()));
            }
        }
        Self::from_layout(layout, pairs)
    }

    /// The 15 intra-person chain pairs in [`INTRA_PAIR_INDEX`] order (pass the same motion
    /// twice to [`GliPlan::compute_into`]).
    pub fn intra(layout: &Layout) -> Self {
        let pairs = INTRA_PAIR_INDEX
            .iter()
            .map(|&(a, b)| (layout.chains[a].to_vec(), layout.chains[b].to_vec()))
            .collect();
        Self::from_layout(layout, pairs)
    }

    fn from_layout(layout: &Layout, pairs: Vec<(Vec<usize>, Vec<usize>)>) -> Self {
        let max_a = pairs.iter().map(|p| p.0.len()).max().unwrap_or(0);
        let max_b = pairs.iter().map(|p| p.1.len()).max().unwrap_or(0);
        GliPlan {
            inner: kernel::Pairs {
                joints: layout.joint_count(),
                pairs,
                max_a,
                max_b,
            },
        }
    }

    /// Joints per frame of the motions this plan expects.
    pub fn joints(&self) -> usize {
        self.inner.joints
    }

    /// Output values per frame (number of chain pairs).
    pub fn outputs(&self) -> usize {
        self.inner.pairs.len()
    }

    /// Segment pairs evaluated per frame.
    pub fn segment_pairs(&self) -> usize {
        self.inner
            .pairs
            .iter()
            .map(|(a, b)| a.len().saturating_sub(1) * b.len().saturating_sub(1))
            .sum()
    }

    /// GLI of every chain pair for every frame. `a` and `b` are `[frames, joints, 3]`
    /// row-major (the same slice twice for intra-person pairs); `out` is `[frames, outputs]`
    /// row-major. Uses the fastest backend of this CPU. On error the content of `out` is
    /// unspecified (frames before the offending chunk may have been written).
    pub fn compute_into<F: Float>(&self, a: &[F], b: &[F], out: &mut [F]) -> Result<()> {
        self.compute_into_with(Backend::Auto, a, b, out)
    }

    /// [`GliPlan::compute_into`] on a chosen backend; an unavailable backend is an error.
    pub fn compute_into_with<F: Float>(
        &self,
        backend: Backend,
        a: &[F],
        b: &[F],
        out: &mut [F],
    ) -> Result<()> {
        self.compute_named(backend, a, b, out, ["first motion", "second motion"])
    }

    /// The checks and the kernel; `names` label the two inputs in error messages.
    fn compute_named<F: Float>(
        &self,
        backend: Backend,
        a: &[F],
        b: &[F],
        out: &mut [F],
        names: [&str; 2],
    ) -> Result<()> {
        if !backend.is_available() {
            return Err(Error::InvalidInput(format!(
                "GLI backend {} is not supported by this CPU",
                backend.name()
            )));
        }
        let per_frame = self.inner.joints * 3;
        if per_frame == 0 {
            return Err(Error::Shape("GLI plan over motions with 0 joints".into()));
        }
        if a.len() != b.len() || a.len() % per_frame != 0 {
            return Err(Error::Shape(format!(
                "GLI inputs must both be [frames, {}, 3]: got {} and {} values",
                self.inner.joints,
                a.len(),
                b.len()
            )));
        }
        let frames = a.len() / per_frame;
        if out.len() != frames * self.outputs() {
            return Err(Error::Shape(format!(
                "GLI output must hold [{frames}, {}] values, got {}",
                self.outputs(),
                out.len()
            )));
        }
        // The kernel checks every coordinate it loads (|x| <= max_coordinate, false for NaN)
        // while the data is in registers; only when that fails does the slow pass below run
        // to name the first offending frame and joint.
        if !kernel::run(backend, &self.inner, a, b, frames, out) {
            validate(a, self.inner.joints, names[0])?;
            validate(b, self.inner.joints, names[1])?;
            return Err(Error::InvalidInput(
                "GLI input has a non-finite or out-of-range coordinate".into(),
            ));
        }
        Ok(())
    }
}

/// Rejects NaN, infinities and coordinates beyond [`max_coordinate`], naming frame and joint.
fn validate<F: Float>(x: &[F], joints: usize, what: &str) -> Result<()> {
    let limit = max_coordinate::<F>();
    let Some(pos) = x.iter().position(|v| v.is_nan() || v.abs() > limit) else {
        return Ok(());
    };
    let (frame, joint) = (pos / (3 * joints), (pos % (3 * joints)) / 3);
    if x[pos].is_finite() {
        Err(Error::InvalidInput(format!(
            "{what} at frame {frame}, joint {joint}: coordinate {} exceeds the GLI limit {}",
            x[pos].to_f64().unwrap_or(f64::NAN),
            limit.to_f64().unwrap_or(f64::NAN)
        )))
    } else {
        Err(Error::NonFinite(format!(
            "{what} at frame {frame}, joint {joint}"
        )))
    }
}

fn check_shape<F: Float>(layout: &Layout, motion: &ArrayView3<F>, what: &str) -> Result<()> {
    let shape = motion.shape();
    if shape[1] != layout.joint_count() || shape[2] != 3 {
        return Err(Error::Shape(format!(
            "{what} must be [T, {}, 3] for layout {}, got {shape:?}",
            layout.joint_count(),
            layout.id
        )));
    }
    Ok(())
}

/// The 15 intra-person chain-pair GLIs per frame: `[T, 15]`, columns in
/// [`INTRA_PAIR_INDEX`] order.
pub fn intra_gli<F: Float>(layout: &Layout, motion: ArrayView3<F>) -> Result<Array2<F>> {
    check_shape(layout, &motion, "motion")?;
    let frames = motion.shape()[0];
    let motion = motion.as_standard_layout();
    let m = motion
        .as_slice()
        .ok_or_else(|| Error::Shape("motion is not contiguous".into()))?;
    let mut out = Array2::zeros((frames, INTRA_PAIRS));
    let o = out
        .as_slice_mut()
        .ok_or_else(|| Error::Shape("output is not contiguous".into()))?;
    GliPlan::intra(layout).compute_named(Backend::Auto, m, m, o, ["motion", "motion"])?;
    Ok(out)
}

/// The 6 × 6 cross-person GLI matrix per frame: `[T, 6, 6]`, entry `[t, i, j]` is chain `i`
/// of person `a` against chain `j` of person `b`.
pub fn cross_gli<F: Float>(
    layout: &Layout,
    a: ArrayView3<F>,
    b: ArrayView3<F>,
) -> Result<Array3<F>> {
    check_shape(layout, &a, "first person")?;
    check_shape(layout, &b, "second person")?;
    if a.shape()[0] != b.shape()[0] {
        return Err(Error::Shape(format!(
            "the two people have {} and {} frames",
            a.shape()[0],
            b.shape()[0]
        )));
    }
    let frames = a.shape()[0];
    let a = a.as_standard_layout();
    let b = b.as_standard_layout();
    let sa = a
        .as_slice()
        .ok_or_else(|| Error::Shape("first person is not contiguous".into()))?;
    let sb = b
        .as_slice()
        .ok_or_else(|| Error::Shape("second person is not contiguous".into()))?;
    let mut out = Array3::zeros((frames, CHAINS, CHAINS));
    let o = out
        .as_slice_mut()
        .ok_or_else(|| Error::Shape("output is not contiguous".into()))?;
    GliPlan::cross(layout).compute_named(
        Backend::Auto,
        sa,
        sb,
        o,
        ["first person", "second person"],
    )?;
    Ok(out)
}
