//! The `topoformer` Python module: the Rust core (layouts, readers, GLI, srRPE, metrics,
//! rig, glTF) and the model, for the Blender add-on, the scripts and users' own code.
//!
//! Conventions: motions are numpy arrays `[T, J, 3]` (float32, metres, right-handed Z up);
//! interactions are dicts `{layout, fps, action, source, leader, follower}`. The GIL is
//! released during heavy work. Errors: `OSError` for files that cannot be read or written,
//! `topoformer.TopoformerError` (a `ValueError`) for everything else, with the CLI's
//! message (its subclass `BvhHeightError` for a BVH read in the wrong unit or up axis, with
//! the reading that fits as attributes); a Rust panic is caught and raised as
//! `TopoformerError`, never an abort.
//! The API is documented in `topoformer.pyi` and `docs/python.md`.

mod convert;
mod errors;
mod features;
mod io;
mod metrics;
#[cfg(feature = "model")]
mod model;
mod rig;

use std::path::PathBuf;

use pyo3::exceptions::PyOSError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use topoformer_core::datasets::bvh;
use topoformer_core::skeleton::{CHAINS, CHAIN_NAMES};

use crate::errors::{BvhHeightError, TopoformerError};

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
    // A value naming no file is an OSError, as a missing file is everywhere in the module.
    match topoformer_core::files::checkpoint_from_env() {
        Ok(Some(path)) => return clean_path(&path),
        Ok(None) => {}
        Err(e) => return Err(PyOSError::new_err(e.to_string())),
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
    m.add("BvhHeightError", m.py().get_type::<BvhHeightError>())?;
    m.add("CHAINS", CHAINS)?;
    m.add("CHAIN_NAMES", PyList::new(m.py(), CHAIN_NAMES)?)?;
    m.add(
        "DEFAULT_AIF_THRESHOLD",
        topoformer_core::metrics::DEFAULT_AIF_THRESHOLD,
    )?;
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
    m.add_function(wrap_pyfunction!(io::layouts, m)?)?;
    m.add_function(wrap_pyfunction!(io::layout, m)?)?;
    m.add_function(wrap_pyfunction!(io::read, m)?)?;
    m.add_function(wrap_pyfunction!(io::detect_format, m)?)?;
    m.add_function(wrap_pyfunction!(io::dataset_take_id, m)?)?;
    m.add_function(wrap_pyfunction!(io::read_bvh_pair, m)?)?;
    m.add_function(wrap_pyfunction!(io::match_joint_names, m)?)?;
    m.add_function(wrap_pyfunction!(io::write_interaction, m)?)?;
    m.add_function(wrap_pyfunction!(io::convert, m)?)?;
    m.add_function(wrap_pyfunction!(io::write_bvh, m)?)?;
    m.add_function(wrap_pyfunction!(io::synthetic_sample, m)?)?;
    m.add_function(wrap_pyfunction!(features::gli, m)?)?;
    m.add_function(wrap_pyfunction!(features::intra_gli, m)?)?;
    m.add_function(wrap_pyfunction!(features::cross_gli, m)?)?;
    m.add_function(wrap_pyfunction!(features::srrpe, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::ame, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::jme, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::aif, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::interpenetration_flags, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::limb_flags, m)?)?;
    m.add_function(wrap_pyfunction!(rig::bone_lengths, m)?)?;
    m.add_function(wrap_pyfunction!(rig::with_bone_lengths, m)?)?;
    m.add_function(wrap_pyfunction!(rig::floor_height, m)?)?;
    m.add_function(wrap_pyfunction!(rig::on_floor_of, m)?)?;
    m.add_function(wrap_pyfunction!(rig::rest_armature, m)?)?;
    m.add_function(wrap_pyfunction!(rig::pose_basis, m)?)?;
    m.add_function(wrap_pyfunction!(rig::local_trs, m)?)?;
    m.add_function(wrap_pyfunction!(io::export_gltf, m)?)?;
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
