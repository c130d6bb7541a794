//! Metrics: AME, JME, AIF, ground-truth-free interpenetration flags and the per-frame limb
//! flags they colour.

use ndarray::Array1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use topoformer_core::metrics;
use topoformer_core::skeleton::CHAIN_NAMES;

use crate::convert::{array3, bool3, layout_arg, np};
use crate::errors::{core_err, heavy};

fn per_frame_dict<'py>(py: Python<'py>, v: Array1<f32>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let mean = if v.is_empty() {
        f64::NAN
    } else {
        v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64
    };
    d.set_item("mean", mean)?;
    d.set_item("per_frame", np(py, v)?)?;
    Ok(d)
}

/// AME: per-frame MPJPE after the best rigid alignment of each frame. Returns
/// `{per_frame [T], mean}` (metres).
#[pyfunction]
pub(crate) fn ame<'py>(
    py: Python<'py>,
    pred: &Bound<'py, PyAny>,
    gt: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let p = array3(pred, "pred")?;
    let g = array3(gt, "gt")?;
    let v = heavy(py, move || Ok(metrics::ame_per_frame(p.view(), g.view())?))?;
    per_frame_dict(py, v)
}

/// JME: per-frame plain MPJPE. Returns `{per_frame [T], mean}` (metres).
#[pyfunction]
pub(crate) fn jme<'py>(
    py: Python<'py>,
    pred: &Bound<'py, PyAny>,
    gt: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let p = array3(pred, "pred")?;
    let g = array3(gt, "gt")?;
    let v = heavy(py, move || {
        Ok(metrics::mpjpe_per_frame(p.view(), g.view())?)
    })?;
    per_frame_dict(py, v)
}

fn aif_dict<'py>(py: Python<'py>, a: metrics::Aif) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("mean", a.mean)?;
    d.set_item("threshold", crate::convert::decimal(a.threshold))?;
    d.set_item("per_frame", np(py, a.counts)?)?;
    d.set_item("flags", np(py, a.flags)?)?;
    Ok(d)
}

/// AIF of a predicted interaction against ground truth. Returns `{mean, threshold,
/// per_frame [T-1] (flagged pairs per transition), flags [T-1, 6, 6] bool}`.
#[pyfunction]
// pyo3 renders a default that is not a literal as `...`: spell the signature out so that
// help() and inspect.signature show `threshold=0.5` (a test checks it equals the constant).
#[pyo3(
    signature = (layout, pred_leader, pred_follower, gt_leader, gt_follower, threshold=metrics::DEFAULT_AIF_THRESHOLD),
    text_signature = "(layout, pred_leader, pred_follower, gt_leader, gt_follower, threshold=0.5)"
)]
pub(crate) fn aif<'py>(
    py: Python<'py>,
    layout: &str,
    pred_leader: &Bound<'py, PyAny>,
    pred_follower: &Bound<'py, PyAny>,
    gt_leader: &Bound<'py, PyAny>,
    gt_follower: &Bound<'py, PyAny>,
    threshold: f32,
) -> PyResult<Bound<'py, PyDict>> {
    let l = layout_arg(layout)?;
    let pa = array3(pred_leader, "pred_leader")?;
    let pb = array3(pred_follower, "pred_follower")?;
    let ga = array3(gt_leader, "gt_leader")?;
    let gb = array3(gt_follower, "gt_follower")?;
    let a = heavy(py, move || {
        Ok(metrics::aif(
            l,
            pa.view(),
            pb.view(),
            ga.view(),
            gb.view(),
            threshold,
        )?)
    })?;
    aif_dict(py, a)
}

/// Ground-truth-free interpenetration flags of a two-person motion. Returns `{mean,
/// threshold, per_frame [T-1], flags [T-1, 6, 6] bool}`.
#[pyfunction]
// See `aif` for why the text signature is spelt out.
#[pyo3(
    signature = (layout, a, b, threshold=metrics::DEFAULT_AIF_THRESHOLD),
    text_signature = "(layout, a, b, threshold=0.5)"
)]
pub(crate) fn interpenetration_flags<'py>(
    py: Python<'py>,
    layout: &str,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    threshold: f32,
) -> PyResult<Bound<'py, PyDict>> {
    let l = layout_arg(layout)?;
    let a = array3(a, "a")?;
    let b = array3(b, "b")?;
    let r = heavy(py, move || {
        Ok(metrics::interpenetration_flags(
            l,
            a.view(),
            b.view(),
            threshold,
        )?)
    })?;
    aif_dict(py, r)
}

/// Per-frame colouring flags from pair flags `[T-1, 6, 6]`: `{leader [T, 6], follower
/// [T, 6]}` bool; frame `t+1` of a chain is flagged when the transition `t → t+1` flags any
/// pair with that chain. Frame 0 is never flagged.
#[pyfunction]
pub(crate) fn limb_flags<'py>(
    py: Python<'py>,
    layout: &str,
    flags: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    layout_arg(layout)?;
    let f = bool3(flags, "flags")?;
    let frames = f.shape()[0] + 1;
    let (l, fo) = topoformer_gltf::limb_flags(f.view(), frames).map_err(core_err)?;
    let d = PyDict::new(py);
    d.set_item("leader", np(py, l)?)?;
    d.set_item("follower", np(py, fo)?)?;
    d.set_item("chain_names", CHAIN_NAMES.to_vec())?;
    Ok(d)
}
