//! Gauss Linking Integral between polylines: the analytic segment–segment writhe of
//! Levitt (1983) with the sign convention of Klenin & Langowski (2000), appendix A.1 of the
//! paper. `GLI(S1, S2) = (1/4π) Σ_i Σ_j Ω_ij`.
//!
//! Reference implementation: clear, scalar, generic over f32/f64.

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

/// GLI of two polylines given as point lists (each at least two points).
pub fn gli_polylines<F: Float>(p: &[V3<F>], q: &[V3<F>]) -> F {
    let mut total = F::zero();
    for s in p.windows(2) {
        for t in q.windows(2) {
            total = total + segment_pair(s[0], s[1], t[0], t[1]);
        }
    }
    total
}

fn point<F: Float>(motion: &ArrayView3<F>, t: usize, j: usize) -> V3<F> {
    [motion[[t, j, 0]], motion[[t, j, 1]], motion[[t, j, 2]]]
}

fn chain_points<F: Float>(motion: &ArrayView3<F>, t: usize, chain: &[usize]) -> Vec<V3<F>> {
    chain.iter().map(|&j| point(motion, t, j)).collect()
}

fn check<F: Float>(layout: &Layout, motion: &ArrayView3<F>, what: &str) -> Result<()> {
    let shape = motion.shape();
    if shape[1] != layout.joint_count() || shape[2] != 3 {
        return Err(Error::Shape(format!(
            "{what} must be [T, {}, 3] for layout {}, got {shape:?}",
            layout.joint_count(),
            layout.id
        )));
    }
    if let Some(pos) = motion.iter().position(|v| !v.is_finite()) {
        let per_frame = 3 * layout.joint_count();
        return Err(Error::NonFinite(format!(
            "{what} at frame {}, joint {}",
            pos / per_frame,
            (pos % per_frame) / 3
        )));
    }
    Ok(())
}

/// The 15 intra-person chain-pair GLIs per frame: `[T, 15]`, columns in
/// [`INTRA_PAIR_INDEX`] order.
pub fn intra_gli<F: Float>(layout: &Layout, motion: ArrayView3<F>) -> Result<Array2<F>> {
    check(layout, &motion, "motion")?;
    let frames = motion.shape()[0];
    let mut out = Array2::zeros((frames, INTRA_PAIRS));
    for t in 0..frames {
        let chains: Vec<Vec<V3<F>>> = layout
            .chains
            .iter()
            .map(|c| chain_points(&motion, t, c))
            .collect();
        for (k, &(a, b)) in INTRA_PAIR_INDEX.iter().enumerate() {
            out[[t, k]] = gli_polylines(&chains[a], &chains[b]);
        }
    }
    Ok(out)
}

/// The 6 × 6 cross-person GLI matrix per frame: `[T, 6, 6]`, entry `[t, i, j]` is chain `i`
/// of person `a` against chain `j` of person `b`.
pub fn cross_gli<F: Float>(
    layout: &Layout,
    a: ArrayView3<F>,
    b: ArrayView3<F>,
) -> Result<Array3<F>> {
    check(layout, &a, "first person")?;
    check(layout, &b, "second person")?;
    if a.shape()[0] != b.shape()[0] {
        return Err(Error::Shape(format!(
            "the two people have {} and {} frames",
            a.shape()[0],
            b.shape()[0]
        )));
    }
    let frames = a.shape()[0];
    let mut out = Array3::zeros((frames, CHAINS, CHAINS));
    for t in 0..frames {
        let ca: Vec<Vec<V3<F>>> = layout.chains.iter().map(|c| chain_points(&a, t, c)).collect();
        let cb: Vec<Vec<V3<F>>> = layout.chains.iter().map(|c| chain_points(&b, t, c)).collect();
        for i in 0..CHAINS {
            for j in 0..CHAINS {
                out[[t, i, j]] = gli_polylines(&ca[i], &cb[j]);
            }
        }
    }
    Ok(out)
}
