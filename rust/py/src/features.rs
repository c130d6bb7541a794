//! GLI and srRPE: Gauss linking integrals of polylines and of a motion's chains (intra- and
//! cross-person), and the srRPE chain distances.

use ndarray::Array2;
use pyo3::prelude::*;

use topoformer_core::{features, gli as core_gli};

use crate::convert::{array2, array3, check_same_layout, layout_arg, np};
use crate::errors::{heavy, TopoformerError};

fn points(a: &Array2<f32>, what: &str) -> PyResult<Vec<[f64; 3]>> {
    if a.shape()[1] != 3 {
        return Err(TopoformerError::new_err(format!(
            "{what} must be [N, 3], got {:?}",
            a.shape()
        )));
    }
    if a.shape()[0] < 2 {
        return Err(TopoformerError::new_err(format!(
            "{what} must have at least 2 points (one segment), got {}",
            a.shape()[0]
        )));
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(TopoformerError::new_err(format!(
            "non-finite value in {what}"
        )));
    }
    let limit = topoformer_core::interaction::MAX_COORDINATE_M;
    if let Some(v) = a.iter().find(|v| v.abs() > limit) {
        return Err(TopoformerError::new_err(format!(
            "{what}: coordinate {v:e} m is beyond ±{limit:e} m"
        )));
    }
    Ok(a.outer_iter()
        .map(|r| [r[0] as f64, r[1] as f64, r[2] as f64])
        .collect())
}

/// Gauss linking integral of two polylines `[N, 3]`, `[M, 3]` (f64 arithmetic).
#[pyfunction]
pub(crate) fn gli(
    py: Python<'_>,
    chain1: &Bound<'_, PyAny>,
    chain2: &Bound<'_, PyAny>,
) -> PyResult<f64> {
    let p = points(&array2(chain1, "chain1")?, "chain1")?;
    let q = points(&array2(chain2, "chain2")?, "chain2")?;
    // O(N·M) segment pairs: long polylines take a while, which other Python threads must not
    // wait, so the GIL is released throughout; from 32,768 pairs on the core spreads them
    // over its own compute threads (fork-safe: docs/gli.md, "Long polylines").
    heavy(py, move || Ok(core_gli::gli_polylines(&p, &q)))
}

/// The 15 intra-person chain-pair GLIs per frame, `[T, 15]` float64.
#[pyfunction]
pub(crate) fn intra_gli<'py>(
    py: Python<'py>,
    layout: &str,
    motion: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let l = layout_arg(layout)?;
    let m = array3(motion, "motion")?;
    let out = heavy(py, move || {
        check_same_layout(l, &m, "motion")?;
        Ok(core_gli::intra_gli(l, m.mapv(|v| v as f64).view())?)
    })?;
    np(py, out)
}

/// The cross-person 6 × 6 GLI matrix per frame, `[T, 6, 6]` float64 (`[t, i, j]`: chain i
/// of `a` against chain j of `b`).
#[pyfunction]
pub(crate) fn cross_gli<'py>(
    py: Python<'py>,
    layout: &str,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let l = layout_arg(layout)?;
    let a = array3(a, "a")?;
    let b = array3(b, "b")?;
    let out = heavy(py, move || {
        check_same_layout(l, &a, "a")?;
        check_same_layout(l, &b, "b")?;
        Ok(core_gli::cross_gli(
            l,
            a.mapv(|v| v as f64).view(),
            b.mapv(|v| v as f64).view(),
        )?)
    })?;
    np(py, out)
}

/// srRPE per frame and intra-person chain pair, `[T, 15]`: the minimum joint distances in
/// metres (float32), or with `buckets=True` the integer buckets g(x) (int64).
#[pyfunction]
#[pyo3(signature = (layout, motion, buckets=false))]
pub(crate) fn srrpe<'py>(
    py: Python<'py>,
    layout: &str,
    motion: &Bound<'py, PyAny>,
    buckets: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let l = layout_arg(layout)?;
    let m = array3(motion, "motion")?;
    let d = heavy(py, move || Ok(features::min_chain_distances(l, m.view())?))?;
    if buckets {
        let params = features::SrRpeParams::default();
        let b = d.mapv(|x| features::srrpe_bucket(x, &params));
        np(py, b)
    } else {
        np(py, d)
    }
}
