//! The standing-height check: does a person read stand like one in the declared unit and up
//! axis, and which reading would fit.

use std::path::Path;

use crate::body::head_above_lowest;
use crate::datasets::median;
use crate::error::{BvhFit, Error, Result};
use crate::skeleton::{Axis, LayoutId};

use super::{Bvh, BvhOptions, BVH_UNITS, CMU_UNIT_M};

/// The shortest standing height (median over frames of head minus lowest joint along the
/// up axis) a person read from BVH may have: a small child, or an adult sitting or kneeling;
/// less is a unit or axis mistake (an adult in inches read as centimetres is 0.6–0.75 m, one
/// lying along the wrong up axis a few centimetres).
pub const MIN_STANDING_HEIGHT_M: f64 = 0.8;

/// The tallest standing height a person read from BVH may have.
pub const MAX_STANDING_HEIGHT_M: f64 = 2.6;

/// The index of an axis in a point (`Axis::Y` → 1).
pub(super) fn axis_index(axis: Axis) -> usize {
    match axis {
        Axis::X => 0,
        Axis::Y => 1,
        Axis::Z => 2,
    }
}

/// A person's standing height: the median over frames of head minus lowest joint along Z,
/// in metres (`motion` `[T, J, 3]` in `layout`, canonical Z up): what the reader's height
/// check tests (there in the file's own axes and units, before they are converted), so
/// `info` reports the figure the check used.
/// [`crate::body::median_height`], whose documentation says why it is not the
/// [`crate::features::measured_height`] a take is scaled with. `None` when `motion` is not
/// `[T ≥ 1, J, 3]` of the layout.
pub fn standing_height(layout: LayoutId, motion: ndarray::ArrayView3<f32>) -> Option<f64> {
    crate::body::median_height(layout.layout(), motion)
}

/// A length in metres for a message: two decimals, more when it is small.
fn metres(h: f64) -> String {
    if h.abs() >= 0.1 {
        format!("{h:.2}")
    } else if h.abs() >= 0.001 || h == 0.0 {
        format!("{h:.3}")
    } else {
        format!("{h:.1e}")
    }
}

fn unit_words(unit: f64) -> String {
    BVH_UNITS
        .iter()
        .find(|u| (u.metres - unit).abs() <= 1e-9 * u.metres)
        .map_or_else(
            || format!("units of {unit} m"),
            // "CMU units" alone does not say how long one is.
            |u| match u.metres == CMU_UNIT_M {
                true => format!("{} ({} m)", u.name, u.metres),
                false => u.name.to_string(),
            },
        )
}

/// Refuses a person who does not stand like one as read (a unit or up-axis mistake), naming
/// the reading that would give a person-sized, upright body. `fk` is the file's forward
/// kinematics (file units and axes), `map` the person's BVH joint of each layout joint.
pub(super) fn check_height(
    path: &Path,
    bvh: &Bvh,
    skeleton: usize,
    options: &BvhOptions,
    fk: &[Vec<[f64; 3]>],
    map: &[usize],
) -> Result<()> {
    if !options.check_height {
        return Ok(());
    }
    let head = options.layout.layout().head();
    // `standing_height` (`body::median_height`) along a file axis, in file units: the
    // reading is not known to be right yet, so the axes and the unit are the file's.
    let extent = |axis: usize| {
        median(
            fk.iter()
                .map(|frame| head_above_lowest(head, 0..map.len(), |j| frame[map[j]][axis]))
                .collect(),
        )
    };
    let range = MIN_STANDING_HEIGHT_M..=MAX_STANDING_HEIGHT_M;
    let height = options.unit_to_metres * extent(axis_index(options.up));
    if range.contains(&height) {
        return Ok(());
    }
    // An upright body is longest along its up axis: try that axis first, and the unit that
    // gives the height nearest an adult's.
    let mut axes = [(Axis::Y, extent(1)), (Axis::Z, extent(2))];
    axes.sort_by(|a, b| b.1.total_cmp(&a.1));
    let suggestion = axes.iter().find_map(|&(axis, ext)| {
        BVH_UNITS
            .iter()
            .map(|u| (axis, u.metres, u.metres * ext))
            .filter(|(_, _, h)| range.contains(h))
            .min_by(|a, b| (a.2 / 1.7).ln().abs().total_cmp(&(b.2 / 1.7).ln().abs()))
    });
    let root = bvh
        .joints
        .iter()
        .find(|j| j.skeleton == skeleton)
        .map_or("", |j| j.name.as_str());
    let found = format!(
        "the person (ROOT {root}) is {} m tall (median head to lowest joint) read as {} up \
         in {}, outside a person's {MIN_STANDING_HEIGHT_M}–{MAX_STANDING_HEIGHT_M} m",
        metres(height),
        options.up.name().to_uppercase(),
        unit_words(options.unit_to_metres)
    );
    // In words only: each front end adds how to set the reading (`Error::BvhHeight`).
    let escape = "if the take is right as read (a small child, lying down throughout), turn \
                  the height check off";
    let (message, fits) = match suggestion {
        Some((axis, unit, h)) => (
            format!(
                "{found}; read as {} up in {} it is {} m tall{}: set the up axis to {} and the \
                 unit to {}; {escape}",
                axis.name().to_uppercase(),
                unit_words(unit),
                metres(h),
                if axis == Axis::Z && unit == 1.0 {
                    ", as Blender's own BVH exporter writes"
                } else {
                    ""
                },
                axis.name().to_uppercase(),
                unit_words(unit),
            ),
            BvhFit {
                up: axis,
                unit_to_metres: Some(unit),
            },
        ),
        None => {
            let (axis, ext) = axes[0];
            (
                format!(
                    "{found}, and no common unit (centimetres, metres, inches, CMU units, \
                     millimetres) with Y or Z up gives a person's height; along {} it is \
                     {ext:.4} file units tall: set the up axis to {} and the unit to the \
                     file's metres per unit; {escape}",
                    axis.name().to_uppercase(),
                    axis.name().to_uppercase()
                ),
                BvhFit {
                    up: axis,
                    unit_to_metres: None,
                },
            )
        }
    };
    Err(Error::BvhHeight {
        path: path.to_path_buf(),
        skeleton,
        message,
        fits,
    })
}
