//! Body and rig: bone lengths, the floor, and the armature a motion is played on (rest
//! armature, Blender pose basis, glTF local TRS).

use ndarray::{Array1, Array2, Array3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use topoformer_core::skeleton::Layout;
use topoformer_core::{body, floor, rig};

use crate::convert::{array3, check_same_layout, layout_arg, np};
use crate::errors::{core_err, heavy, Fail, TopoformerError};

// ---------------------------------------------------------------------------------------
// Body
// ---------------------------------------------------------------------------------------

/// A body measured from a motion: each bone's median length over the frames, `[B]` in the
/// layout's bone order (`layout(name)["bones"]`), metres.
#[pyfunction]
pub(crate) fn bone_lengths<'py>(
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
pub(crate) fn with_bone_lengths<'py>(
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
pub(crate) fn floor_height(motion: &Bound<'_, PyAny>) -> PyResult<f32> {
    let m = array3(motion, "motion")?;
    floor::floor_height(m.view()).map_err(core_err)
}

/// `motion` shifted vertically (one shift for every joint and frame) so that its
/// `floor_height` is `reference`'s: e.g. a follower put on its leader's floor after
/// `with_bone_lengths` (which keeps the root, so moves the feet).
#[pyfunction]
pub(crate) fn on_floor_of<'py>(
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
pub(crate) fn rest_armature<'py>(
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

/// The rest pose `pose_basis` and `local_trs` key against: `rest_motion`'s when given
/// (checked first, so that a bad one is named as such, not as `motion`), else the motion's.
fn rest_for(
    layout: &'static Layout,
    motion: &Array3<f32>,
    rest_motion: Option<&Array3<f32>>,
) -> Result<rig::RestPose, Fail> {
    if let Some(r) = rest_motion {
        check_same_layout(layout, r, "rest_motion")?;
    }
    Ok(rig::rest_pose(
        layout,
        rest_motion.unwrap_or(motion).view(),
    )?)
}

/// Blender pose-bone basis per frame for the armature of `rest_armature(layout,
/// rest_motion or motion)`: `{location [T,J,3], rotation [T,J,4] (w, x, y, z)}`. `fps` is
/// the motion's frame rate (a twist taken on where a bone's swing flips unwinds in time).
#[pyfunction]
#[pyo3(signature = (layout, motion, fps, rest_motion=None))]
pub(crate) fn pose_basis<'py>(
    py: Python<'py>,
    layout: &str,
    motion: &Bound<'py, PyAny>,
    fps: f32,
    rest_motion: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (l, m, r) = rig_args(layout, motion, rest_motion)?;
    let basis = heavy(py, move || {
        let rest = rest_for(l, &m, r.as_ref())?;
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
pub(crate) fn local_trs<'py>(
    py: Python<'py>,
    layout: &str,
    motion: &Bound<'py, PyAny>,
    fps: f32,
    rest_motion: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (l, m, r) = rig_args(layout, motion, rest_motion)?;
    let trs = heavy(py, move || {
        let rest = rest_for(l, &m, r.as_ref())?;
        Ok(rig::local_trs(l, &rest, m.view(), fps)?)
    })?;
    let d = PyDict::new(py);
    d.set_item("translation", np(py, trs.translation)?)?;
    d.set_item("rotation", np(py, trs.rotation)?)?;
    Ok(d)
}
