//! The `topoformer` Python module: the Rust core (layouts, readers, GLI, srRPE, metrics,
//! rig, glTF) and the model, for the Blender add-on, the scripts and users' own code.
//!
//! Conventions: motions are numpy arrays `[T, J, 3]` (float32, metres, right-handed Z up);
//! interactions are dicts `{layout, fps, action, source, leader, follower}`. The GIL is
//! released during heavy work. Errors: `OSError` for files that cannot be read or written,
//! `topoformer.TopoformerError` (a `ValueError`) for everything else, with the CLI's
//! message; a Rust panic is caught and raised as `TopoformerError`, never an abort.
//! The API is documented in `topoformer.pyi` and `docs/python.md`.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use ndarray::{Array1, Array2, Array3};
use numpy::{PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use topoformer_core::datasets::{self, bvh, bvh_writer, Format};
use topoformer_core::skeleton::{Axis, Layout, CHAINS, CHAIN_NAMES, INTRA_PAIR_INDEX};
use topoformer_core::{
    body, features, floor, gli as core_gli, metrics, retarget, rig, Error, Interaction, LayoutId,
};
use topoformer_gltf::ExportOptions;

pyo3::create_exception!(
    topoformer,
    TopoformerError,
    PyValueError,
    "Invalid input or data for TopoFormer (bad file content, shapes, values or arguments)."
);

/// A failure inside a computation, converted to a Python exception after the GIL is back.
#[cfg_attr(not(feature = "model"), allow(dead_code))]
enum Fail {
    Core(Error),
    /// A file-system failure outside the core (raised as `OSError`).
    Io(String),
    Other(String),
}

impl From<Error> for Fail {
    fn from(e: Error) -> Self {
        Fail::Core(e)
    }
}

fn core_err(e: Error) -> PyErr {
    match e {
        Error::Io { .. } => PyOSError::new_err(e.to_string()),
        other => TopoformerError::new_err(other.to_string()),
    }
}

fn fail_err(f: Fail) -> PyErr {
    match f {
        Fail::Core(e) => core_err(e),
        Fail::Io(msg) => PyOSError::new_err(msg),
        Fail::Other(msg) => TopoformerError::new_err(msg),
    }
}

fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

/// Runs `f` without the GIL, catching panics.
fn heavy<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> Result<T, Fail> + Send,
{
    py.detach(|| catch_unwind(AssertUnwindSafe(f)))
        .map_err(|p| {
            TopoformerError::new_err(format!(
                "internal error in topoformer (please report): {}",
                panic_message(p)
            ))
        })?
        .map_err(fail_err)
}

// ---------------------------------------------------------------------------------------
// Argument conversion
// ---------------------------------------------------------------------------------------

fn layout_arg(name: &str) -> PyResult<&'static Layout> {
    LayoutId::parse(name)
        .map(LayoutId::layout)
        .map_err(core_err)
}

fn as_f32_array<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let py = obj.py();
    let np = py.import("numpy")?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", "float32")?;
    let arr = np
        .call_method("ascontiguousarray", (obj,), Some(&kwargs))
        .map_err(|e| TopoformerError::new_err(format!("{what}: not a numeric array ({e})")))?;
    arr.cast_into::<PyArrayDyn<f32>>()
        .map_err(|e| TopoformerError::new_err(format!("{what}: {e}")))
}

fn shape_err(what: &str, want: &str, shape: &[usize]) -> PyErr {
    TopoformerError::new_err(format!(
        "{what} must be a {want} array, got shape {shape:?}"
    ))
}

/// Copies a contiguous numpy array into the core's ndarray (numpy's ndarray crate version
/// may differ from the core's, so data moves through a `Vec`).
fn dyn_vec<T: numpy::Element + Copy>(
    ro: &PyReadonlyArrayDyn<'_, T>,
) -> PyResult<(Vec<usize>, Vec<T>)> {
    let shape = ro.shape().to_vec();
    let data = ro
        .as_slice()
        .map_err(|e| TopoformerError::new_err(format!("array is not contiguous: {e}")))?
        .to_vec();
    Ok((shape, data))
}

fn array3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Array3<f32>> {
    let arr = as_f32_array(obj, what)?;
    let (shape, data) = dyn_vec(&arr.readonly())?;
    if shape.len() != 3 {
        return Err(shape_err(what, "[T, J, 3]", &shape));
    }
    Array3::from_shape_vec((shape[0], shape[1], shape[2]), data)
        .map_err(|_| shape_err(what, "[T, J, 3]", &shape))
}

fn array2(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Array2<f32>> {
    let arr = as_f32_array(obj, what)?;
    let (shape, data) = dyn_vec(&arr.readonly())?;
    if shape.len() != 2 {
        return Err(shape_err(what, "2-D", &shape));
    }
    Array2::from_shape_vec((shape[0], shape[1]), data).map_err(|_| shape_err(what, "2-D", &shape))
}

fn bool3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Array3<bool>> {
    let py = obj.py();
    let np = py.import("numpy")?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", "bool")?;
    let arr = np
        .call_method("ascontiguousarray", (obj,), Some(&kwargs))
        .map_err(|e| TopoformerError::new_err(format!("{what}: not a boolean array ({e})")))?;
    let arr = arr
        .cast_into::<PyArrayDyn<bool>>()
        .map_err(|e| TopoformerError::new_err(format!("{what}: {e}")))?;
    let (shape, data) = dyn_vec(&arr.readonly())?;
    if shape.len() != 3 {
        return Err(shape_err(what, "[T-1, 6, 6]", &shape));
    }
    Array3::from_shape_vec((shape[0], shape[1], shape[2]), data)
        .map_err(|_| shape_err(what, "[T-1, 6, 6]", &shape))
}

/// Core ndarray (any dimension) to a numpy array of the same shape.
fn np<'py, T, D>(py: Python<'py>, a: ndarray::Array<T, D>) -> PyResult<Bound<'py, PyAny>>
where
    T: numpy::Element + Clone,
    D: ndarray::Dimension,
{
    let shape = a.shape().to_vec();
    let data: Vec<T> = if a.is_standard_layout() {
        a.into_raw_vec_and_offset().0
    } else {
        a.iter().cloned().collect()
    };
    let flat = numpy::PyArray1::from_vec(py, data);
    Ok(flat.reshape(shape)?.into_any())
}

fn item<'py>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    d.get_item(key)?
        .ok_or_else(|| TopoformerError::new_err(format!("interaction dict has no '{key}' entry")))
}

fn interaction_arg(obj: &Bound<'_, PyAny>) -> PyResult<Interaction> {
    let d = obj.cast::<PyDict>().map_err(|_| {
        TopoformerError::new_err(
            "interaction must be a dict with layout, fps, action, source, leader, follower",
        )
    })?;
    let layout: String = item(d, "layout")?
        .extract()
        .map_err(|_| TopoformerError::new_err("interaction 'layout' must be a layout name"))?;
    let layout = LayoutId::parse(&layout).map_err(core_err)?;
    let fps: f32 = item(d, "fps")?
        .extract()
        .map_err(|_| TopoformerError::new_err("interaction 'fps' must be a number"))?;
    let text = |key: &str| -> PyResult<String> {
        match d.get_item(key)? {
            None => Ok(String::new()),
            Some(v) if v.is_none() => Ok(String::new()),
            Some(v) => v.extract().map_err(|_| {
                TopoformerError::new_err(format!("interaction '{key}' must be a str"))
            }),
        }
    };
    let leader = array3(&item(d, "leader")?, "leader")?;
    let follower = array3(&item(d, "follower")?, "follower")?;
    Interaction::new(
        layout,
        fps,
        text("action")?,
        text("source")?,
        leader,
        follower,
    )
    .map_err(core_err)
}

fn interaction_dict<'py>(py: Python<'py>, it: Interaction) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("layout", it.layout.as_str())?;
    d.set_item("fps", it.fps)?;
    d.set_item("action", it.action)?;
    d.set_item("source", it.source)?;
    d.set_item("leader", np(py, it.leader)?)?;
    d.set_item("follower", np(py, it.follower)?)?;
    d.set_item("notes", PyList::empty(py))?;
    Ok(d)
}

fn check_same_layout(layout: &Layout, m: &Array3<f32>, what: &str) -> Result<(), Fail> {
    topoformer_core::interaction::check_motion(m.view(), layout.joint_count(), what)?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Layouts and readers
// ---------------------------------------------------------------------------------------

/// Names of the built-in layouts.
#[pyfunction]
fn layouts() -> Vec<&'static str> {
    LayoutId::ALL.iter().map(|id| id.as_str()).collect()
}

/// A layout as a dict: name, title, joints, bones, parents, chains, chain_names, mirror,
/// root, fps (native), intra_pairs.
#[pyfunction]
fn layout<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
    let l = layout_arg(name)?;
    let d = PyDict::new(py);
    d.set_item("name", l.id.as_str())?;
    d.set_item("title", l.name)?;
    d.set_item("joints", l.joints.to_vec())?;
    d.set_item("bones", l.bones.to_vec())?;
    d.set_item("parents", l.parents())?;
    d.set_item(
        "chains",
        l.chains.iter().map(|c| c.to_vec()).collect::<Vec<_>>(),
    )?;
    d.set_item("chain_names", CHAIN_NAMES.to_vec())?;
    d.set_item("mirror", l.mirror.to_vec())?;
    d.set_item("root", l.root)?;
    d.set_item("fps", l.native_fps)?;
    d.set_item("intra_pairs", INTRA_PAIR_INDEX.to_vec())?;
    Ok(d)
}

/// A BVH file's up axis: `"x"`, `"y"` or `"z"` (any case).
fn up_arg(up: &str) -> PyResult<Axis> {
    match up.to_ascii_lowercase().as_str() {
        "x" => Ok(Axis::X),
        "y" => Ok(Axis::Y),
        "z" => Ok(Axis::Z),
        other => Err(TopoformerError::new_err(format!(
            "up axis must be x, y or z, got '{other}'"
        ))),
    }
}

/// Reads one interaction file (ExPI .tsv, CHI3D .json, SBU skeleton_pos.txt, two-skeleton
/// BVH, interchange .json). `format` None detects it. For BVH input, `unit_to_metres`
/// (None: 0.01, centimetres), `up` (None: "y") and `check_height` (None: True) as in
/// `read_bvh_pair`; given for another format, they are an error.
#[pyfunction]
#[pyo3(signature = (path, format=None, *, unit_to_metres=None, up=None, check_height=None))]
fn read<'py>(
    py: Python<'py>,
    path: PathBuf,
    format: Option<&str>,
    unit_to_metres: Option<f64>,
    up: Option<&str>,
    check_height: Option<bool>,
) -> PyResult<Bound<'py, PyDict>> {
    let format = format.map(Format::parse).transpose().map_err(core_err)?;
    let mut options = datasets::ReadOptions::default();
    if let Some(unit) = unit_to_metres {
        options.bvh.unit_to_metres = unit;
    }
    if let Some(up) = up {
        options.bvh.up = up_arg(up)?;
    }
    if let Some(check) = check_height {
        options.bvh.check_height = check;
    }
    let bvh_given = unit_to_metres.is_some() || up.is_some() || check_height.is_some();
    let it = heavy(py, move || {
        let format = match format {
            Some(f) => Some(f),
            None if bvh_given => Some(Format::detect(&path)?),
            None => None,
        };
        if let Some(f) = format.filter(|f| bvh_given && *f != Format::Bvh) {
            return Err(Fail::Other(format!(
                "{}: unit_to_metres, up and check_height apply to BVH files; this is {f}",
                path.display()
            )));
        }
        let it = datasets::read_with(&path, format, &options)?;
        Ok((it, datasets::reading_notes(&path, format)))
    })?;
    let (it, notes) = it;
    let d = interaction_dict(py, it)?;
    d.set_item("notes", notes)?;
    Ok(d)
}

/// The format of one motion file as `read` would detect it (the core's `Format::detect`):
/// `"expi"`, `"chi3d"`, `"sbu"`, `"bvh"` or `"interchange"`, from the name (`.tsv`, `.bvh`,
/// `skeleton_pos.txt`), a JSON file's top-level keys, or else the content (a `HIERARCHY`
/// header is BVH whatever the name). A missing or unreadable file raises OSError, a folder or
/// a file of no known format TopoformerError, each naming the file.
#[pyfunction]
fn detect_format(py: Python<'_>, path: PathBuf) -> PyResult<&'static str> {
    heavy(py, move || {
        // Named by its extension alone, a missing file would still get a format.
        std::fs::metadata(&path).map_err(|e| Error::io(&path, e))?;
        Ok(Format::detect(&path)?.as_str())
    })
}

/// Reads two one-person BVH files of one capture (leader, follower).
#[pyfunction]
#[pyo3(signature = (leader, follower, layout="kinect15", unit_to_metres=0.01, up="y", *, check_height=true))]
fn read_bvh_pair<'py>(
    py: Python<'py>,
    leader: PathBuf,
    follower: PathBuf,
    layout: &str,
    unit_to_metres: f64,
    up: &str,
    check_height: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let layout = LayoutId::parse(layout).map_err(core_err)?;
    let options = bvh::BvhOptions {
        layout,
        unit_to_metres,
        up: up_arg(up)?,
        check_height,
    };
    let it = heavy(py, move || {
        Ok(bvh::read_pair(&leader, &follower, &options)?)
    })?;
    interaction_dict(py, it)
}

/// For each joint of `layout`, the name in `names` that the BVH reader would map to it (the
/// core's joint-name table and normalisation: `mixamorig:` prefixes dropped, CMU's
/// `LeftShoulder` clavicle not taken for the shoulder), or None.
#[pyfunction]
fn match_joint_names(layout: &str, names: Vec<String>) -> PyResult<Vec<Option<String>>> {
    let layout = LayoutId::parse(layout).map_err(core_err)?;
    let found = bvh::match_names(layout, &names).map_err(core_err)?;
    Ok(found
        .into_iter()
        .map(|k| k.map(|k| names[k].clone()))
        .collect())
}

/// An interaction dict in another layout and/or frame rate: `layout` retargets both people
/// (ExPI and CHI3D to kinect15, e.g. for the shipped model), `fps` resamples them.
#[pyfunction]
#[pyo3(signature = (interaction, layout=None, fps=None))]
fn convert<'py>(
    py: Python<'py>,
    interaction: &Bound<'py, PyAny>,
    layout: Option<&str>,
    fps: Option<f32>,
) -> PyResult<Bound<'py, PyDict>> {
    let it = interaction_arg(interaction)?;
    let to = layout.map(LayoutId::parse).transpose().map_err(core_err)?;
    let out = heavy(py, move || {
        let mut it = match to {
            Some(to) => retarget::interaction(&it, to)?,
            None => it,
        };
        if let Some(fps) = fps {
            if fps != it.fps {
                it = features::resample_interaction(&it, fps)?;
            }
        }
        Ok(it)
    })?;
    interaction_dict(py, out)
}

/// Writes an interaction dict in the project's interchange format (atomic; missing parent
/// folders are created).
#[pyfunction]
fn write_interaction(
    py: Python<'_>,
    path: PathBuf,
    interaction: &Bound<'_, PyAny>,
) -> PyResult<()> {
    let it = interaction_arg(interaction)?;
    heavy(py, move || Ok(datasets::interchange::write(&path, &it)?))
}

/// Writes one person of an interaction dict as a BVH file (atomic), with position channels on
/// every joint so that readers get the joints back exactly (docs/formats.md, "BVH output").
#[pyfunction]
#[pyo3(signature = (path, interaction, person="follower", unit_to_metres=0.01, up="y"))]
fn write_bvh(
    py: Python<'_>,
    path: PathBuf,
    interaction: &Bound<'_, PyAny>,
    person: &str,
    unit_to_metres: f64,
    up: &str,
) -> PyResult<()> {
    let it = interaction_arg(interaction)?;
    let options = bvh_writer::BvhWriteOptions {
        unit_to_metres,
        up: up_arg(up)?,
    };
    let leader = match person {
        "leader" => true,
        "follower" => false,
        other => {
            return Err(TopoformerError::new_err(format!(
                "person must be 'leader' or 'follower', got '{other}'"
            )))
        }
    };
    heavy(py, move || {
        let motion = if leader { &it.leader } else { &it.follower };
        Ok(bvh_writer::write(
            &path,
            it.layout,
            motion.view(),
            it.fps,
            &options,
        )?)
    })
}

/// The built-in procedural (synthetic, not real data) approach-and-handshake sample.
#[pyfunction]
fn synthetic_sample(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let it = heavy(py, || Ok(datasets::synthetic::handshake()?))?;
    interaction_dict(py, it)
}

// ---------------------------------------------------------------------------------------
// GLI and features
// ---------------------------------------------------------------------------------------

fn points(a: &Array2<f32>, what: &str) -> PyResult<Vec<[f64; 3]>> {
    if a.shape()[1] != 3 {
        return Err(TopoformerError::new_err(format!(
            "{what} must be [N, 3], got {:?}",
            a.shape()
        )));
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(TopoformerError::new_err(format!(
            "non-finite value in {what}"
        )));
    }
    Ok(a.outer_iter()
        .map(|r| [r[0] as f64, r[1] as f64, r[2] as f64])
        .collect())
}

/// Gauss linking integral of two polylines `[N, 3]`, `[M, 3]` (f64 arithmetic).
#[pyfunction]
fn gli(chain1: &Bound<'_, PyAny>, chain2: &Bound<'_, PyAny>) -> PyResult<f64> {
    let p = points(&array2(chain1, "chain1")?, "chain1")?;
    let q = points(&array2(chain2, "chain2")?, "chain2")?;
    Ok(core_gli::gli_polylines(&p, &q))
}

/// The 15 intra-person chain-pair GLIs per frame, `[T, 15]` float64.
#[pyfunction]
fn intra_gli<'py>(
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
fn cross_gli<'py>(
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
fn srrpe<'py>(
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

// ---------------------------------------------------------------------------------------
// Metrics
// ---------------------------------------------------------------------------------------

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
fn ame<'py>(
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
fn jme<'py>(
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
    d.set_item("threshold", a.threshold)?;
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
fn aif<'py>(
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
fn interpenetration_flags<'py>(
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
fn limb_flags<'py>(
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

// ---------------------------------------------------------------------------------------
// Body
// ---------------------------------------------------------------------------------------

/// A body measured from a motion: each bone's median length over the frames, `[B]` in the
/// layout's bone order (`layout(name)["bones"]`), metres.
#[pyfunction]
fn bone_lengths<'py>(
    py: Python<'py>,
    layout: &str,
    motion: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let l = layout_arg(layout)?;
    let m = array3(motion, "motion")?;
    let lengths = heavy(py, move || Ok(body::bone_lengths(l, m.view())?))?;
    np(py, Array1::from(lengths))
}

/// `motion` carried over to another body: every bone keeps its direction on every frame and
/// gets `lengths[b]` (`[B]`, the layout's bone order); the root joint stays in place.
#[pyfunction]
fn with_bone_lengths<'py>(
    py: Python<'py>,
    layout: &str,
    motion: &Bound<'py, PyAny>,
    lengths: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let l = layout_arg(layout)?;
    let m = array3(motion, "motion")?;
    let lengths: Vec<f32> = lengths.extract().map_err(|_| {
        TopoformerError::new_err("lengths must be a sequence of numbers (one per bone)")
    })?;
    let out = heavy(py, move || {
        Ok(body::with_bone_lengths(l, m.view(), &lengths)?)
    })?;
    np(py, out)
}

/// The floor under a motion `[T, J, 3]`: the median over the frames of the height (z) of its
/// lowest joint, metres.
#[pyfunction]
fn floor_height(motion: &Bound<'_, PyAny>) -> PyResult<f32> {
    let m = array3(motion, "motion")?;
    floor::floor_height(m.view()).map_err(core_err)
}

/// `motion` shifted vertically (one shift for every joint and frame) so that its
/// `floor_height` is `reference`'s: e.g. a follower put on its leader's floor after
/// `with_bone_lengths` (which keeps the root, so moves the feet).
#[pyfunction]
fn on_floor_of<'py>(
    py: Python<'py>,
    motion: &Bound<'py, PyAny>,
    reference: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let m = array3(motion, "motion")?;
    let r = array3(reference, "reference")?;
    let out = heavy(py, move || Ok(floor::on_floor_of(m.view(), r.view())?))?;
    np(py, out)
}

// ---------------------------------------------------------------------------------------
// Rig
// ---------------------------------------------------------------------------------------

fn vec3s(v: &[glam::Vec3]) -> Array2<f32> {
    Array2::from_shape_fn((v.len(), 3), |(j, k)| v[j][k])
}

/// The rest armature of a motion (see `docs/rig.md`): `{names, parents (None for the
/// root), heads [J,3], tails [J,3], rolls [J] (all 0), matrices [J,4,4] (Blender's
/// bone.matrix_local, row-major), directions [J,3], lengths [J]}`.
#[pyfunction]
fn rest_armature<'py>(
    py: Python<'py>,
    layout: &str,
    motion: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let l = layout_arg(layout)?;
    let m = array3(motion, "motion")?;
    let rest = heavy(py, move || Ok(rig::rest_pose(l, m.view())?))?;
    let n = rest.joint_count();
    let mats = rest.matrices();
    let matrices =
        Array3::from_shape_fn((n, 4, 4), |(j, r, c)| glam::Mat4::from(mats[j]).col(c)[r]);
    let d = PyDict::new(py);
    d.set_item("names", rest.names.clone())?;
    d.set_item("parents", rest.parents.clone())?;
    d.set_item("heads", np(py, vec3s(&rest.heads))?)?;
    d.set_item("tails", np(py, vec3s(&rest.tails))?)?;
    d.set_item("rolls", np(py, Array1::from(rest.rolls()))?)?;
    d.set_item("matrices", np(py, matrices)?)?;
    d.set_item("directions", np(py, vec3s(&rest.directions))?)?;
    d.set_item("lengths", np(py, Array1::from(rest.lengths.clone()))?)?;
    Ok(d)
}

/// The arguments `pose_basis` and `local_trs` share: the layout, the motion and the
/// optional motion whose rest pose to use (default: the motion itself).
type RigArgs = (&'static Layout, Array3<f32>, Option<Array3<f32>>);

fn rig_args(
    layout: &str,
    motion: &Bound<'_, PyAny>,
    rest_motion: Option<&Bound<'_, PyAny>>,
) -> PyResult<RigArgs> {
    Ok((
        layout_arg(layout)?,
        array3(motion, "motion")?,
        rest_motion.map(|r| array3(r, "rest_motion")).transpose()?,
    ))
}

/// Blender pose-bone basis per frame for the armature of `rest_armature(layout,
/// rest_motion or motion)`: `{location [T,J,3], rotation [T,J,4] (w, x, y, z)}`. `fps` is
/// the motion's frame rate (a twist taken on where a bone's swing flips unwinds in time).
#[pyfunction]
#[pyo3(signature = (layout, motion, fps, rest_motion=None))]
fn pose_basis<'py>(
    py: Python<'py>,
    layout: &str,
    motion: &Bound<'py, PyAny>,
    fps: f32,
    rest_motion: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (l, m, r) = rig_args(layout, motion, rest_motion)?;
    let basis = heavy(py, move || {
        if let Some(r) = &r {
            // Checked here so that a bad rest motion is named as such, not as `motion`.
            check_same_layout(l, r, "rest_motion")?;
        }
        let rest = rig::rest_pose(l, r.as_ref().unwrap_or(&m).view())?;
        Ok(rig::pose_basis(l, &rest, m.view(), fps)?)
    })?;
    let d = PyDict::new(py);
    d.set_item("location", np(py, basis.location)?)?;
    d.set_item("rotation", np(py, basis.rotation)?)?;
    Ok(d)
}

/// glTF-style local node TRS per frame (the numbers the GLB export writes):
/// `{translation [T,J,3], rotation [T,J,4] (x, y, z, w)}`; `fps` as for `pose_basis`.
#[pyfunction]
#[pyo3(signature = (layout, motion, fps, rest_motion=None))]
fn local_trs<'py>(
    py: Python<'py>,
    layout: &str,
    motion: &Bound<'py, PyAny>,
    fps: f32,
    rest_motion: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (l, m, r) = rig_args(layout, motion, rest_motion)?;
    let trs = heavy(py, move || {
        if let Some(r) = &r {
            // Checked here so that a bad rest motion is named as such, not as `motion`.
            check_same_layout(l, r, "rest_motion")?;
        }
        let rest = rig::rest_pose(l, r.as_ref().unwrap_or(&m).view())?;
        Ok(rig::local_trs(l, &rest, m.view(), fps)?)
    })?;
    let d = PyDict::new(py);
    d.set_item("translation", np(py, trs.translation)?)?;
    d.set_item("rotation", np(py, trs.rotation)?)?;
    Ok(d)
}

// ---------------------------------------------------------------------------------------
// glTF
// ---------------------------------------------------------------------------------------

/// Writes an interaction as one GLB (atomic; missing parent folders are created). `flags`
/// `[T-1, 6, 6]` bool colour the limbs (e.g. `aif(...)["flags"]` or
/// `interpenetration_flags(...)["flags"]`); None = no colour animation. `aif` is stored in
/// the file's extras when given, and so is `frame_start` (the scene frame of time 0).
#[pyfunction]
// The default radius spelt out for help() (pyo3 renders a constant as `...`); a test
// checks it equals `LIMB_RADIUS`.
#[pyo3(
    signature = (path, interaction, flags=None, aif=None, limb_radius=topoformer_gltf::LIMB_RADIUS, frame_start=None),
    text_signature = "(path, interaction, flags=None, aif=None, limb_radius=0.045, frame_start=None)"
)]
fn export_gltf(
    py: Python<'_>,
    path: PathBuf,
    interaction: &Bound<'_, PyAny>,
    flags: Option<&Bound<'_, PyAny>>,
    aif: Option<f64>,
    limb_radius: f32,
    frame_start: Option<i64>,
) -> PyResult<()> {
    let it = interaction_arg(interaction)?;
    let flags = match flags {
        Some(f) if !f.is_none() => Some(bool3(f, "flags")?),
        _ => None,
    };
    let opts = ExportOptions {
        limb_radius,
        aif,
        frame_start,
        ..ExportOptions::default()
    };
    heavy(py, move || {
        Ok(topoformer_gltf::write_glb(
            &path,
            &it,
            flags.as_ref().map(|f| f.view()),
            &opts,
        )?)
    })
}

// ---------------------------------------------------------------------------------------
// Model
// ---------------------------------------------------------------------------------------

/// First `*.safetensors` (sorted by name) in `dir`, if any.
fn first_checkpoint(dir: &std::path::Path) -> Option<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "safetensors"))
        .collect();
    found.sort();
    found.into_iter().next()
}

/// `path` absolute, with symbolic links and `..` resolved: the form users see in reports and
/// that the add-on stores in a `.blend`. `OSError` naming the path if it cannot be resolved.
fn clean_path(path: &std::path::Path) -> PyResult<String> {
    std::fs::canonicalize(path)
        .map(|p| p.to_string_lossy().into_owned())
        .map_err(|e| PyOSError::new_err(format!("{}: {e}", path.display())))
}

/// The default checkpoint: `$TOPOFORMER_CHECKPOINT` if set; else the first `*.safetensors`
/// in `checkpoints/` inside the installed package; else, for a build from a source checkout,
/// the first in that checkout's `models/`. The path is absolute and clean ([`clean_path`]).
/// `OSError` naming the places searched otherwise.
#[pyfunction]
fn default_checkpoint(py: Python<'_>) -> PyResult<String> {
    if let Ok(p) = std::env::var("TOPOFORMER_CHECKPOINT") {
        let path = std::path::Path::new(&p);
        if path.is_file() {
            return clean_path(path);
        }
        return Err(PyOSError::new_err(format!(
            "TOPOFORMER_CHECKPOINT is set to {p}, which is not a file"
        )));
    }
    let module = py.import("topoformer")?;
    let file: String = module.getattr("__file__")?.extract()?;
    let package = std::path::Path::new(&file)
        .parent()
        .map(|d| d.join("checkpoints"))
        .unwrap_or_else(|| PathBuf::from("checkpoints"));
    // The checkout's root is two levels above this crate (rust/py), an absolute path.
    let manifest = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let checkout = manifest
        .ancestors()
        .nth(2)
        .unwrap_or(manifest)
        .join("models");
    for dir in [&package, &checkout] {
        if let Some(p) = first_checkpoint(dir) {
            return clean_path(&p);
        }
    }
    Err(PyOSError::new_err(format!(
        "no default checkpoint: TOPOFORMER_CHECKPOINT is not set and neither {} nor {} holds a \
         *.safetensors file",
        package.display(),
        checkout.display()
    )))
}

#[cfg(feature = "model")]
mod model;

/// Whether this build includes the model (`Model`, prediction).
#[pyfunction]
fn has_model() -> bool {
    cfg!(feature = "model")
}

// ---------------------------------------------------------------------------------------

/// TopoFormer: reactive two-person motion prediction, Gauss linking integrals, rig and glTF
/// export (the Rust core). See `topoformer.pyi` / `docs/python.md`.
#[pymodule]
fn topoformer(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("TopoformerError", m.py().get_type::<TopoformerError>())?;
    m.add("CHAINS", CHAINS)?;
    m.add("CHAIN_NAMES", PyList::new(m.py(), CHAIN_NAMES)?)?;
    m.add("DEFAULT_AIF_THRESHOLD", metrics::DEFAULT_AIF_THRESHOLD)?;
    m.add(
        "PREDICTED_SOURCE",
        topoformer_core::interaction::PREDICTED_SOURCE,
    )?;
    let palette = PyDict::new(m.py());
    for (person, colors) in topoformer_gltf::PERSONS
        .iter()
        .zip(topoformer_gltf::PALETTE.iter())
    {
        // Each colour an RGBA tuple, as the stub says (constants are not to be edited).
        let colors = colors
            .iter()
            .map(|c| PyTuple::new(m.py(), c))
            .collect::<PyResult<Vec<_>>>()?;
        palette.set_item(*person, colors)?;
    }
    m.add("CHAIN_COLORS", palette)?;
    m.add(
        "FLAG_COLOR",
        PyTuple::new(m.py(), topoformer_gltf::FLAG_COLOR)?,
    )?;
    m.add("LIMB_RADIUS", topoformer_gltf::LIMB_RADIUS)?;
    // (metres per file unit, name, which files use it), the default first.
    let units = bvh::BVH_UNITS.map(|u| (u.metres, u.name, u.used_by));
    m.add("BVH_UNITS", PyTuple::new(m.py(), units)?)?;
    m.add_function(wrap_pyfunction!(layouts, m)?)?;
    m.add_function(wrap_pyfunction!(layout, m)?)?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(detect_format, m)?)?;
    m.add_function(wrap_pyfunction!(read_bvh_pair, m)?)?;
    m.add_function(wrap_pyfunction!(match_joint_names, m)?)?;
    m.add_function(wrap_pyfunction!(write_interaction, m)?)?;
    m.add_function(wrap_pyfunction!(convert, m)?)?;
    m.add_function(wrap_pyfunction!(write_bvh, m)?)?;
    m.add_function(wrap_pyfunction!(synthetic_sample, m)?)?;
    m.add_function(wrap_pyfunction!(gli, m)?)?;
    m.add_function(wrap_pyfunction!(intra_gli, m)?)?;
    m.add_function(wrap_pyfunction!(cross_gli, m)?)?;
    m.add_function(wrap_pyfunction!(srrpe, m)?)?;
    m.add_function(wrap_pyfunction!(ame, m)?)?;
    m.add_function(wrap_pyfunction!(jme, m)?)?;
    m.add_function(wrap_pyfunction!(aif, m)?)?;
    m.add_function(wrap_pyfunction!(interpenetration_flags, m)?)?;
    m.add_function(wrap_pyfunction!(limb_flags, m)?)?;
    m.add_function(wrap_pyfunction!(bone_lengths, m)?)?;
    m.add_function(wrap_pyfunction!(with_bone_lengths, m)?)?;
    m.add_function(wrap_pyfunction!(floor_height, m)?)?;
    m.add_function(wrap_pyfunction!(on_floor_of, m)?)?;
    m.add_function(wrap_pyfunction!(rest_armature, m)?)?;
    m.add_function(wrap_pyfunction!(pose_basis, m)?)?;
    m.add_function(wrap_pyfunction!(local_trs, m)?)?;
    m.add_function(wrap_pyfunction!(export_gltf, m)?)?;
    m.add_function(wrap_pyfunction!(default_checkpoint, m)?)?;
    m.add_function(wrap_pyfunction!(has_model, m)?)?;
    #[cfg(feature = "model")]
    model::register(m)?;
    add_typed_dicts(m)?;
    Ok(())
}

/// Python source of the TypedDicts describing the returned dicts (`Interaction`, …).
const TYPED_DICTS: &std::ffi::CStr = pyo3::ffi::c_str!(include_str!("typed_dicts.py"));

/// Defines the stub's TypedDicts at run time too, so `from topoformer import Interaction`
/// works (not only under `if TYPE_CHECKING:`). They are written in Python because that is
/// what a TypedDict is; executing the file in the module's namespace gives them
/// `__module__ == "topoformer"`.
/// Every public name the file defines joins `__all__`, like the module's other names (its
/// helpers are `_`-prefixed; the tests compare the names with the stub's TypedDicts).
fn add_typed_dicts(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let namespace = m.dict();
    let before: std::collections::HashSet<String> = namespace
        .keys()
        .iter()
        .map(|k| k.extract::<String>())
        .collect::<PyResult<_>>()?;
    m.py().run(TYPED_DICTS, Some(&namespace), None)?;
    let all = m.index()?;
    for key in namespace.keys().iter() {
        let name: String = key.extract()?;
        if !name.starts_with('_') && !before.contains(&name) {
            all.append(name)?;
        }
    }
    Ok(())
}
