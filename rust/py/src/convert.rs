//! Argument conversion: layout names, numpy arrays and interaction dicts to the core's
//! types and back.

use ndarray::{Array2, Array3};
use numpy::{PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use topoformer_core::skeleton::Layout;
use topoformer_core::{Interaction, LayoutId};

use crate::errors::{core_err, Fail, TopoformerError};

pub(crate) fn layout_arg(name: &str) -> PyResult<&'static Layout> {
    LayoutId::parse(name)
        .map(LayoutId::layout)
        .map_err(core_err)
}

/// numpy's kind letter of `obj` as an array (`f` float, `i`/`u` integer, `b` bool, `c`
/// complex, `U`/`S` text, `O` object, …) and its dtype's name, for the checks below.
fn dtype_of(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(String, String)> {
    let np = obj.py().import("numpy")?;
    let arr = np
        .call_method1("asarray", (obj,))
        .map_err(|e| TopoformerError::new_err(format!("{what}: not an array ({e})")))?;
    let dtype = arr.getattr("dtype")?;
    Ok((
        dtype.getattr("kind")?.extract()?,
        dtype.getattr("name")?.extract()?,
    ))
}

/// Refuses what numpy would turn into numbers silently: bool (True as 1 m), text ("1.5"),
/// object and complex arrays (the imaginary part dropped). Coordinates are float or
/// integer.
fn check_numeric(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<()> {
    let (kind, name) = dtype_of(obj, what)?;
    if !matches!(kind.as_str(), "f" | "i" | "u") {
        return Err(TopoformerError::new_err(format!(
            "{what}: not a numeric array (dtype {name}; float or integer needed)"
        )));
    }
    Ok(())
}

fn as_f32_array<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    check_numeric(obj, what)?;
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

pub(crate) fn array3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Array3<f32>> {
    let arr = as_f32_array(obj, what)?;
    let (shape, data) = dyn_vec(&arr.readonly())?;
    if shape.len() != 3 {
        return Err(shape_err(what, "[T, J, 3]", &shape));
    }
    Array3::from_shape_vec((shape[0], shape[1], shape[2]), data)
        .map_err(|_| shape_err(what, "[T, J, 3]", &shape))
}

pub(crate) fn array2(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Array2<f32>> {
    let arr = as_f32_array(obj, what)?;
    let (shape, data) = dyn_vec(&arr.readonly())?;
    if shape.len() != 2 {
        return Err(shape_err(what, "2-D", &shape));
    }
    Array2::from_shape_vec((shape[0], shape[1]), data).map_err(|_| shape_err(what, "2-D", &shape))
}

/// A `[T-1, 6, 6]` flag array: bool, or integers 0 and 1. A float array is refused, since
/// numpy's truthiness would flag 0.3, -1 and NaN alike (GLI jumps passed for flags).
pub(crate) fn bool3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Array3<bool>> {
    if let Ok(d) = obj.cast::<PyDict>() {
        let hint = if d.contains("flags")? {
            format!(": pass its [\"flags\"] ({what}=result[\"flags\"])")
        } else {
            String::new()
        };
        return Err(TopoformerError::new_err(format!(
            "{what} must be a [T-1, 6, 6] bool array, got a dict{hint}"
        )));
    }
    let (kind, name) = dtype_of(obj, what)?;
    match kind.as_str() {
        "b" => {}
        "i" | "u" => {
            let np = obj.py().import("numpy")?;
            let arr = np.call_method1("asarray", (obj,))?;
            let binary: bool = np
                .call_method1("isin", (&arr, (0, 1)))?
                .call_method0("all")?
                .extract()?;
            if !binary {
                return Err(TopoformerError::new_err(format!(
                    "{what} must be a bool array (or integers 0 and 1), got {name} values \
                     other than 0 and 1"
                )));
            }
        }
        _ => {
            return Err(TopoformerError::new_err(format!(
                "{what} must be a bool array (or integers 0 and 1), got dtype {name}"
            )))
        }
    }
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
pub(crate) fn np<'py, T, D>(py: Python<'py>, a: ndarray::Array<T, D>) -> PyResult<Bound<'py, PyAny>>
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

pub(crate) fn interaction_arg(obj: &Bound<'_, PyAny>) -> PyResult<Interaction> {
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

/// An `f32` setting (a frame rate, a threshold) as the Python float of its shortest
/// decimal: 29.97 rather than 29.969999313354492, the same number to f32 precision, so that
/// a rate read back compares equal to the one written.
pub(crate) fn decimal(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(f64::from(v))
}

pub(crate) fn interaction_dict<'py>(
    py: Python<'py>,
    it: Interaction,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("layout", it.layout.as_str())?;
    d.set_item("fps", decimal(it.fps))?;
    d.set_item("action", it.action)?;
    d.set_item("source", it.source)?;
    d.set_item("leader", np(py, it.leader)?)?;
    d.set_item("follower", np(py, it.follower)?)?;
    d.set_item("notes", PyList::empty(py))?;
    Ok(d)
}

pub(crate) fn check_same_layout(layout: &Layout, m: &Array3<f32>, what: &str) -> Result<(), Fail> {
    topoformer_core::interaction::check_motion(m.view(), layout.joint_count(), what)?;
    Ok(())
}
