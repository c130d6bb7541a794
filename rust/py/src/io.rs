//! Layouts and files: the built-in layouts, the readers (any format, BVH pairs), format
//! detection, layout and frame-rate conversion, and the writers (interchange JSON, BVH,
//! GLB).

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::types::PyDict;

use topoformer_core::datasets::{self, bvh, bvh_writer, Format};
use topoformer_core::skeleton::{Axis, CHAIN_NAMES, INTRA_PAIR_INDEX};
use topoformer_core::{features, retarget, Error, LayoutId};
use topoformer_gltf::ExportOptions;

use crate::convert::{bool3, interaction_arg, interaction_dict, layout_arg};
use crate::errors::{core_err, heavy, Fail, TopoformerError};

// ---------------------------------------------------------------------------------------
// Layouts and readers
// ---------------------------------------------------------------------------------------

/// Names of the built-in layouts.
#[pyfunction]
pub(crate) fn layouts() -> Vec<&'static str> {
    LayoutId::ALL.iter().map(|id| id.as_str()).collect()
}

/// A layout as a dict: name, title, joints, bones, parents, chains, chain_names, mirror,
/// root, fps (native), intra_pairs.
#[pyfunction]
pub(crate) fn layout<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
    let l = layout_arg(name)?;
    let d = PyDict::new(py);
    d.set_item("name", l.id.as_str())?;
    d.set_item("title", l.name)?;
    d.set_item("joints", l.joints.to_vec())?;
    d.set_item("bones", l.bones.to_vec())?;
    d.set_item("limb_chains", l.limb_chains())?;
    d.set_item("parents", l.parents())?;
    d.set_item(
        "chains",
        l.chains.iter().map(|c| c.to_vec()).collect::<Vec<_>>(),
    )?;
    d.set_item("chain_names", CHAIN_NAMES.to_vec())?;
    d.set_item("mirror", l.mirror.to_vec())?;
    d.set_item("root", l.root)?;
    d.set_item("fps", crate::convert::decimal(l.native_fps))?;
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
pub(crate) fn read<'py>(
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
        let mut notes = datasets::reading_notes(&path, format);
        // Positions are metres; a take in millimetres would otherwise go in silently.
        notes.extend(datasets::scale_note(
            it.layout,
            &[it.leader.view(), it.follower.view()],
        ));
        Ok((it, notes))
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
pub(crate) fn detect_format(py: Python<'_>, path: PathBuf) -> PyResult<&'static str> {
    heavy(py, move || {
        // Named by its extension alone, a missing file would still get a format.
        std::fs::metadata(&path).map_err(|e| Error::io(&path, e))?;
        Ok(Format::detect(&path)?.as_str())
    })
}

/// The id `"<dataset>/<sequence id>"` of a dataset file, from its path alone (no file is
/// read): `"sbu/s01s02/05/001"` for `…/s01s02/05/001/skeleton_pos.txt`, `"expi/acro1/a-frame1"`,
/// `"chi3d/s02/Hug 1"`; `None` for a path without its dataset's folder structure. What
/// names a take without a path of this machine (the add-on's GLB extras).
#[pyfunction]
pub(crate) fn dataset_take_id(path: PathBuf) -> Option<String> {
    topoformer_core::datasets::dataset_take_id(&path)
}

/// Reads two one-person BVH files of one capture (leader, follower).
#[pyfunction]
#[pyo3(signature = (leader, follower, layout="kinect15", unit_to_metres=0.01, up="y", *, check_height=true))]
pub(crate) fn read_bvh_pair<'py>(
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
pub(crate) fn match_joint_names(layout: &str, names: Vec<String>) -> PyResult<Vec<Option<String>>> {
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
pub(crate) fn convert<'py>(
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
pub(crate) fn write_interaction(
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
pub(crate) fn write_bvh(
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
pub(crate) fn synthetic_sample(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let it = heavy(py, || Ok(datasets::synthetic::handshake()?))?;
    interaction_dict(py, it)
}

// ---------------------------------------------------------------------------------------
// glTF
// ---------------------------------------------------------------------------------------

/// Writes an interaction as one GLB (atomic; missing parent folders are created). `flags`
/// `[T-1, 6, 6]` bool colour the limbs (e.g. `aif(...)["flags"]` or
/// `interpenetration_flags(...)["flags"]`); None = no colour animation. `aif` is stored in
/// the file's extras when given, and so is `frame_start` (the scene frame of time 0).
/// `names` (leader's, follower's; e.g. their objects' names in Blender) name the two
/// people's nodes, skins, materials and meshes; None = `leader` and `follower`.
#[pyfunction]
// The default radius spelt out for help() (pyo3 renders a constant as `...`); a test
// checks it equals `LIMB_RADIUS`.
#[pyo3(
    signature = (path, interaction, flags=None, aif=None, limb_radius=topoformer_gltf::LIMB_RADIUS, frame_start=None, names=None),
    text_signature = "(path, interaction, flags=None, aif=None, limb_radius=0.045, frame_start=None, names=None)"
)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn export_gltf(
    py: Python<'_>,
    path: PathBuf,
    interaction: &Bound<'_, PyAny>,
    flags: Option<&Bound<'_, PyAny>>,
    aif: Option<f64>,
    limb_radius: f32,
    frame_start: Option<i64>,
    names: Option<&Bound<'_, PyAny>>,
) -> PyResult<()> {
    let it = interaction_arg(interaction)?;
    let flags = match flags {
        Some(f) if !f.is_none() => Some(bool3(f, "flags")?),
        _ => None,
    };
    let names = match names {
        Some(n) if !n.is_none() => Some(person_names(n)?),
        _ => None,
    };
    let opts = ExportOptions {
        limb_radius,
        aif,
        frame_start,
        names,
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

/// `names` of `export_gltf`: two strings (the leader's, then the follower's), in a tuple,
/// a list or any other sequence but a string (whose characters would be the names).
fn person_names(names: &Bound<'_, PyAny>) -> PyResult<[String; 2]> {
    let wrong = |got: String| {
        pyo3::exceptions::PyTypeError::new_err(format!(
            "names must be two strings, the leader's and the follower's name, got {got}"
        ))
    };
    if names.is_instance_of::<pyo3::types::PyString>() {
        return Err(wrong(format!("the string {}", names.repr()?)));
    }
    let items: Vec<Bound<'_, PyAny>> = match names.try_iter() {
        Ok(iter) => iter.collect::<PyResult<_>>()?,
        Err(_) => return Err(wrong(format!("a {}", names.get_type().name()?))),
    };
    if items.len() != 2 {
        return Err(wrong(format!("{} items", items.len())));
    }
    let text = |item: &Bound<'_, PyAny>| -> PyResult<String> {
        item.extract::<String>().map_err(|_| {
            wrong(format!(
                "an item of type {}",
                item.get_type()
                    .name()
                    .map(|n| n.to_string())
                    .unwrap_or_default()
            ))
        })
    };
    Ok([text(&items[0])?, text(&items[1])?])
}
