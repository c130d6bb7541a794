//! Errors: `TopoformerError`, the mapping of core and other failures to Python exceptions,
//! and [`heavy`], which runs work without the GIL and turns a panic into an exception.

use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;

use topoformer_core::{BvhFit, Error};

pyo3::create_exception!(
    topoformer,
    TopoformerError,
    PyValueError,
    "Invalid input or data for TopoFormer (bad file content, shapes, values or arguments)."
);

pyo3::create_exception!(
    topoformer,
    BvhHeightError,
    TopoformerError,
    "A BVH person whose standing height, as read, is not a person's: a unit or up-axis \
     mistake. `up` (\"x\", \"y\", \"z\") and `unit_to_metres` (float, or None when no common \
     unit fits) are the reading that gives a person's height; `reason` is the message \
     without this module's keywords, for a front end that names its own settings."
);

/// A failure inside a computation, converted to a Python exception after the GIL is back.
#[cfg_attr(not(feature = "model"), allow(dead_code))]
pub(crate) enum Fail {
    Core(Error),
    /// A file-system failure outside the core (raised as `OSError`).
    Io(String),
    Other(String),
    /// An exception raised by Python code the computation called back (a progress
    /// callback), raised again as it was.
    #[cfg_attr(not(feature = "model"), allow(dead_code))]
    Python(PyErr),
}

impl From<Error> for Fail {
    fn from(e: Error) -> Self {
        Fail::Core(e)
    }
}

pub(crate) fn core_err(e: Error) -> PyErr {
    if let Some(fit) = e.bvh_fit() {
        return bvh_height_err(e.to_string(), fit);
    }
    match e {
        Error::Io { .. } | Error::UnderFile { .. } => PyOSError::new_err(e.to_string()),
        other => TopoformerError::new_err(other.to_string()),
    }
}

/// The core says the reading that fits in words; this adds the keywords that set it here.
fn bvh_height_err(reason: String, fit: BvhFit) -> PyErr {
    let unit = fit
        .unit_to_metres
        .map_or("<metres per file unit>".to_string(), |u| format!("{u:?}"));
    let err = BvhHeightError::new_err(format!(
        "{reason} (Python: up='{}', unit_to_metres={unit}, or check_height=False)",
        fit.up.name()
    ));
    Python::attach(|py| {
        let value = err.value(py);
        // Setting attributes on a fresh exception instance cannot fail short of memory.
        let _ = value.setattr("up", fit.up.name());
        let _ = value.setattr("unit_to_metres", fit.unit_to_metres);
        let _ = value.setattr("reason", reason);
    });
    err
}

fn fail_err(f: Fail) -> PyErr {
    match f {
        Fail::Core(e) => core_err(e),
        Fail::Io(msg) => PyOSError::new_err(msg),
        Fail::Other(msg) => TopoformerError::new_err(msg),
        Fail::Python(err) => err,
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
pub(crate) fn heavy<T, F>(py: Python<'_>, f: F) -> PyResult<T>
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
