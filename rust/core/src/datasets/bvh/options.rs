//! The reader's options and the length units BVH files come in.

use serde::{Deserialize, Serialize};

use crate::skeleton::{Axis, LayoutId};

/// Options of the BVH reader.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BvhOptions {
    /// Target layout (must have a name table, see [`name_table`](super::name_table)).
    pub layout: LayoutId,
    /// Metres per BVH length unit (0.01 for centimetres, 1 for metres as Blender's BVH
    /// exporter writes, 0.0254 for inches, [`CMU_UNIT_M`] for CMU files, …).
    pub unit_to_metres: f64,
    /// The up axis of the file (BVH convention: Y; Blender's BVH exporter: Z).
    pub up: Axis,
    /// Refuse a person whose standing height is outside [`MIN_STANDING_HEIGHT_M`]–
    /// [`MAX_STANDING_HEIGHT_M`] (a unit or up-axis mistake); on by default.
    ///
    /// [`MIN_STANDING_HEIGHT_M`]: super::MIN_STANDING_HEIGHT_M
    /// [`MAX_STANDING_HEIGHT_M`]: super::MAX_STANDING_HEIGHT_M
    pub check_height: bool,
}

impl Default for BvhOptions {
    fn default() -> Self {
        BvhOptions {
            layout: LayoutId::Kinect15,
            unit_to_metres: 0.01,
            up: Axis::Y,
            check_height: true,
        }
    }
}

/// Metres per length unit of the CMU motion-capture database's BVH files (1 unit ≈ 5.64 cm).
pub const CMU_UNIT_M: f64 = 0.056444;

/// A length unit BVH files come in: what the readers take (`metres`, metres per file unit),
/// how messages name it and which files use it. The one list of the product: the CLI's
/// messages, the Python module's `BVH_UNITS` and the Blender import dialog come from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BvhUnit {
    pub metres: f64,
    pub name: &'static str,
    pub used_by: &'static str,
}

/// The common BVH units, the default first; the height check tries them, in this order,
/// when a reading gives no person-sized height.
pub const BVH_UNITS: [BvhUnit; 5] = [
    BvhUnit {
        metres: 0.01,
        name: "centimetres",
        used_by: "Mixamo and most BVH files",
    },
    BvhUnit {
        metres: 1.0,
        name: "metres",
        used_by: "Blender's own BVH exporter",
    },
    BvhUnit {
        metres: 0.0254,
        name: "inches",
        used_by: "some older motion-capture libraries",
    },
    BvhUnit {
        metres: CMU_UNIT_M,
        name: "CMU units",
        used_by: "the CMU motion-capture database",
    },
    BvhUnit {
        metres: 0.001,
        name: "millimetres",
        used_by: "some motion-capture exports",
    },
];

/// The units as a message lists them: "0.01 centimetres, 1 metres, …".
pub fn bvh_units_listed() -> String {
    BVH_UNITS
        .iter()
        .map(|u| format!("{} {}", u.metres, u.name))
        .collect::<Vec<_>>()
        .join(", ")
}
