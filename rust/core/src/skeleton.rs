//! Skeleton layouts as data: joint names, bones, the six serial chains used for GLI, the
//! left/right mirror map and the native conventions of each source.
//!
//! Every position inside the project is in metres in one canonical frame: right-handed,
//! Z up (Blender's frame). Readers convert from the native axes listed here. The chain
//! choice of each layout is explained in `docs/chains.md`.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Number of serial chains per person (Figure 3 of the paper).
pub const CHAINS: usize = 6;
/// Number of unordered intra-person chain pairs: C(6, 2).
pub const INTRA_PAIRS: usize = 15;

/// The 15 intra-person chain pairs `(a, b)`, `a < b`, in lexicographic order. This order is
/// the column order of every `[T, 15]` array in the project (GLI features, srRPE).
pub const INTRA_PAIR_INDEX: [(usize, usize); INTRA_PAIRS] = [
    (0, 1),
    (0, 2),
    (0, 3),
    (0, 4),
    (0, 5),
    (1, 2),
    (1, 3),
    (1, 4),
    (1, 5),
    (2, 3),
    (2, 4),
    (2, 5),
    (3, 4),
    (3, 5),
    (4, 5),
];

/// Names of the six chains, in chain order, shared by every layout.
pub const CHAIN_NAMES: [&str; CHAINS] = [
    "torso",
    "pelvis",
    "left_arm",
    "right_arm",
    "left_leg",
    "right_leg",
];

/// The index of each chain in [`Layout::chains`] (and in [`CHAIN_NAMES`]): the chain order
/// is the column order of every GLI and srRPE array, so code that needs one particular chain
/// names it here rather than by its number.
pub mod chain {
    /// Head down the spine (ExPI: front head → back; CHI3D: head → pelvis; Kinect-15: head
    /// → torso). Its first joint is the head ([`super::Layout::head`]).
    pub const TORSO: usize = 0;
    /// Left hip → centre → right hip ([`super::Layout::hips`]).
    pub const PELVIS: usize = 1;
    /// From the spine top ([`super::Layout::spine_top`]) down the left arm.
    pub const LEFT_ARM: usize = 2;
    /// From the spine top down the right arm.
    pub const RIGHT_ARM: usize = 3;
    /// Left hip down to the foot.
    pub const LEFT_LEG: usize = 4;
    /// Right hip down to the foot.
    pub const RIGHT_LEG: usize = 5;
    /// The left/right chain pairs that mirror onto each other.
    pub const MIRRORED: [(usize, usize); 2] = [(LEFT_ARM, RIGHT_ARM), (LEFT_LEG, RIGHT_LEG)];
}

/// Identifies a built-in layout. Serialised as `"expi"`, `"chi3d"`, `"kinect15"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LayoutId {
    Expi,
    Chi3d,
    Kinect15,
}

impl LayoutId {
    pub const ALL: [LayoutId; 3] = [LayoutId::Expi, LayoutId::Chi3d, LayoutId::Kinect15];

    pub fn layout(self) -> &'static Layout {
        match self {
            LayoutId::Expi => &EXPI,
            LayoutId::Chi3d => &CHI3D,
            LayoutId::Kinect15 => &KINECT15,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            LayoutId::Expi => "expi",
            LayoutId::Chi3d => "chi3d",
            LayoutId::Kinect15 => "kinect15",
        }
    }

    /// Parses a layout name (case-insensitive; `kinect`, `kinect-15` and `sbu` are accepted
    /// for Kinect-15).
    pub fn parse(name: &str) -> Result<LayoutId> {
        match name.to_ascii_lowercase().as_str() {
            "expi" => Ok(LayoutId::Expi),
            "chi3d" => Ok(LayoutId::Chi3d),
            "kinect15" | "kinect-15" | "kinect" | "sbu" => Ok(LayoutId::Kinect15),
            other => Err(Error::InvalidInput(format!(
                "unknown skeleton layout '{other}' (expected expi, chi3d or kinect15)"
            ))),
        }
    }
}

impl std::fmt::Display for LayoutId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An axis of the native coordinate frame of a source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    /// Its lowercase name, as the CLI and the Python module spell it (`"z"`).
    pub fn name(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
        }
    }
}

/// A skeleton layout. All fields are static data; nothing downstream special-cases a layout.
#[derive(Debug, Clone, Serialize)]
pub struct Layout {
    pub id: LayoutId,
    /// Human-readable name.
    pub name: &'static str,
    /// Joint names, in the order of the `J` axis of every `[T, J, 3]` array.
    pub joints: &'static [&'static str],
    /// Bones as `(parent, child)` joint indices; parents come before children in this list.
    pub bones: &'static [(usize, usize)],
    /// The root joint (no parent) of the bone tree.
    pub root: usize,
    /// The six serial chains (joint index polylines), in [`CHAIN_NAMES`] order.
    pub chains: [&'static [usize]; CHAINS],
    /// `mirror[j]` is the joint that `j` becomes under a left/right mirror.
    pub mirror: &'static [usize],
    /// Native frame rate in frames per second.
    pub native_fps: f32,
}

impl Layout {
    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }

    /// Index of a joint by its exact name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| *j == name)
    }

    /// Parent of each joint (`None` for the root).
    pub fn parents(&self) -> Vec<Option<usize>> {
        let mut parents = vec![None; self.joints.len()];
        for &(p, c) in self.bones {
            parents[c] = Some(p);
        }
        parents
    }

    /// The chain each bone's limb is drawn and coloured with, in [`Layout::bones`] order: the
    /// chain in which its two joints are consecutive. A bone in no chain (ExPI's two
    /// head-marker bones, docs/chains.md) is drawn with the first chain holding its parent
    /// joint — it hangs off that joint — else with the torso. The one rule of the GLB
    /// writer and the Blender add-on (through the Python module's `layout()`).
    pub fn limb_chains(&self) -> Vec<usize> {
        let holds_bone = |chain: &[usize], p: usize, c: usize| {
            chain
                .windows(2)
                .any(|w| (w[0], w[1]) == (p, c) || (w[0], w[1]) == (c, p))
        };
        self.bones
            .iter()
            .map(|&(p, c)| {
                (self.chains.iter().position(|chain| holds_bone(chain, p, c)))
                    .or_else(|| self.chains.iter().position(|chain| chain.contains(&p)))
                    .unwrap_or(0)
            })
            .collect()
    }

    /// The head joint: the first joint of the torso chain in every layout (ExPI `fhead`,
    /// CHI3D `head`, Kinect-15 `HEAD`), the top of a person's height.
    pub fn head(&self) -> usize {
        self.chains[chain::TORSO][0]
    }

    /// `(left hip, right hip)`: the two ends of the pelvis chain. The body's right direction
    /// (left hip → right hip) of every normalisation frame comes from them.
    pub fn hips(&self) -> (usize, usize) {
        let pelvis = self.chains[chain::PELVIS];
        (pelvis[0], pelvis[pelvis.len() - 1])
    }

    /// The spine top (where the arms attach): the first joint of the left-arm chain.
    pub fn spine_top(&self) -> usize {
        self.chains[chain::LEFT_ARM][0]
    }

    /// The joints of the left leg chain, then of the right one (hip to foot): what a height
    /// is measured down to ([`crate::features::measured_height`]).
    pub fn leg_joints(&self) -> impl Iterator<Item = usize> + '_ {
        self.chains[chain::LEFT_LEG]
            .iter()
            .chain(self.chains[chain::RIGHT_LEG])
            .copied()
    }

    /// The chain pairs of the 15 intra-person pairs as joint polylines.
    pub fn intra_pairs(&self) -> impl Iterator<Item = (&'static [usize], &'static [usize])> + '_ {
        INTRA_PAIR_INDEX
            .iter()
            .map(move |&(a, b)| (self.chains[a], self.chains[b]))
    }
}

/// ExPI, 18 joints, in file order.
pub static EXPI: Layout = Layout {
    id: LayoutId::Expi,
    name: "ExPI (18 joints)",
    joints: &[
        "fhead",
        "lhead",
        "rhead",
        "back",
        "lshoulder",
        "rshoulder",
        "lelbow",
        "relbow",
        "lwrist",
        "rwrist",
        "lhip",
        "rhip",
        "lknee",
        "rknee",
        "lheel",
        "rheel",
        "ltoes",
        "rtoes",
    ],
    // I = [0,0,0,3,4,6,3,5,7,3,10,12,14,3,11,13,15], J = [1,2,3,4,6,8,5,7,9,10,12,14,16,11,13,15,17]
    bones: &[
        (0, 1),
        (0, 2),
        (0, 3),
        (3, 4),
        (4, 6),
        (6, 8),
        (3, 5),
        (5, 7),
        (7, 9),
        (3, 10),
        (10, 12),
        (12, 14),
        (14, 16),
        (3, 11),
        (11, 13),
        (13, 15),
        (15, 17),
    ],
    root: 0,
    chains: [
        &[0, 3],           // torso: fhead → back
        &[10, 3, 11],      // pelvis: lhip → back → rhip
        &[3, 4, 6, 8],     // left arm: back → lshoulder → lelbow → lwrist
        &[3, 5, 7, 9],     // right arm
        &[10, 12, 14, 16], // left leg: lhip → lknee → lheel → ltoes
        &[11, 13, 15, 17], // right leg
    ],
    mirror: &[0, 2, 1, 3, 5, 4, 7, 6, 9, 8, 11, 10, 13, 12, 15, 14, 17, 16],
    native_fps: 25.0,
};

/// CHI3D, 19 joints: Human3.6M-17 plus one foot point per foot, the heel (the toe points and
/// the four wrist points of the 25-joint files are dropped; the reader tells heel from toe
/// by the distance to the ankle). Sides follow the Human3.6M
/// convention (1–3 right leg, 4–6 left leg, 11–13 left arm, 14–16 right arm); the reader
/// checks them against the geometry (see `docs/chains.md`).
pub static CHI3D: Layout = Layout {
    id: LayoutId::Chi3d,
    name: "CHI3D (19 joints)",
    joints: &[
        "pelvis",
        "rhip",
        "rknee",
        "rankle",
        "lhip",
        "lknee",
        "lankle",
        "spine",
        "thorax",
        "neck",
        "head",
        "lshoulder",
        "lelbow",
        "lwrist",
        "rshoulder",
        "relbow",
        "rwrist",
        "rheel",
        "lheel",
    ],
    bones: &[
        (0, 7),
        (7, 8),
        (8, 9),
        (9, 10),
        (8, 11),
        (11, 12),
        (12, 13),
        (8, 14),
        (14, 15),
        (15, 16),
        (0, 1),
        (1, 2),
        (2, 3),
        (3, 17),
        (0, 4),
        (4, 5),
        (5, 6),
        (6, 18),
    ],
    root: 0,
    chains: [
        &[10, 9, 8, 7, 0], // torso: head → neck → thorax → spine → pelvis
        &[4, 0, 1],        // pelvis: lhip → pelvis → rhip
        &[8, 11, 12, 13],  // left arm: thorax → lshoulder → lelbow → lwrist
        &[8, 14, 15, 16],  // right arm
        &[4, 5, 6, 18],    // left leg: lhip → lknee → lankle → lheel
        &[1, 2, 3, 17],    // right leg
    ],
    mirror: &[
        0, 4, 5, 6, 1, 2, 3, 7, 8, 9, 10, 14, 15, 16, 11, 12, 13, 18, 17,
    ],
    native_fps: 50.0,
};

/// Kinect-15 (SBU Kinect Interaction, K3HI).
pub static KINECT15: Layout = Layout {
    id: LayoutId::Kinect15,
    name: "Kinect (15 joints)",
    joints: &[
        "HEAD",
        "NECK",
        "TORSO",
        "LEFT_SHOULDER",
        "LEFT_ELBOW",
        "LEFT_HAND",
        "RIGHT_SHOULDER",
        "RIGHT_ELBOW",
        "RIGHT_HAND",
        "LEFT_HIP",
        "LEFT_KNEE",
        "LEFT_FOOT",
        "RIGHT_HIP",
        "RIGHT_KNEE",
        "RIGHT_FOOT",
    ],
    bones: &[
        (2, 1),
        (1, 0),
        (1, 3),
        (3, 4),
        (4, 5),
        (1, 6),
        (6, 7),
        (7, 8),
        (2, 9),
        (9, 10),
        (10, 11),
        (2, 12),
        (12, 13),
        (13, 14),
    ],
    root: 2,
    chains: [
        &[0, 1, 2],    // torso: head → neck → torso
        &[9, 2, 12],   // pelvis: left hip → torso → right hip
        &[1, 3, 4, 5], // left arm: neck → shoulder → elbow → hand
        &[1, 6, 7, 8], // right arm
        &[9, 10, 11],  // left leg: hip → knee → foot
        &[12, 13, 14], // right leg
    ],
    mirror: &[0, 1, 2, 6, 7, 8, 3, 4, 5, 12, 13, 14, 9, 10, 11],
    native_fps: 15.0,
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_are_consistent() {
        for id in LayoutId::ALL {
            let layout = id.layout();
            let n = layout.joint_count();
            assert_eq!(layout.mirror.len(), n, "{id}: mirror map length");
            assert_eq!(layout.bones.len(), n - 1, "{id}: a tree has J-1 bones");
            let parents = layout.parents();
            assert_eq!(parents[layout.root], None, "{id}: root has no parent");
            assert_eq!(
                parents.iter().filter(|p| p.is_none()).count(),
                1,
                "{id}: exactly one root"
            );
            // Parents are listed before their children.
            let mut seen = vec![false; n];
            seen[layout.root] = true;
            for &(p, c) in layout.bones {
                assert!(seen[p], "{id}: bone ({p},{c}) before its parent");
                seen[c] = true;
            }
            for (j, &m) in layout.mirror.iter().enumerate() {
                assert_eq!(layout.mirror[m], j, "{id}: mirror is an involution");
            }
            // Every chain step is a bone, so chains are serial chains of the skeleton.
            for chain in layout.chains {
                assert!(chain.len() >= 2);
                for w in chain.windows(2) {
                    let is_bone = layout
                        .bones
                        .iter()
                        .any(|&(p, c)| (p, c) == (w[0], w[1]) || (c, p) == (w[0], w[1]));
                    assert!(is_bone, "{id}: chain step {w:?} is not a bone");
                }
            }
            // Left and right chains mirror onto each other.
            for (l, r) in chain::MIRRORED {
                let mirrored: Vec<usize> =
                    layout.chains[l].iter().map(|&j| layout.mirror[j]).collect();
                assert_eq!(
                    mirrored, layout.chains[r],
                    "{id}: chains {l} and {r} mirror"
                );
            }
            for (j, name) in layout.joints.iter().enumerate() {
                assert_eq!(layout.joint_index(name), Some(j));
            }
        }
    }

    #[test]
    fn expi_matches_official_bone_lists() {
        let i = [0, 0, 0, 3, 4, 6, 3, 5, 7, 3, 10, 12, 14, 3, 11, 13, 15];
        let j = [1, 2, 3, 4, 6, 8, 5, 7, 9, 10, 12, 14, 16, 11, 13, 15, 17];
        let bones: Vec<(usize, usize)> = i.into_iter().zip(j).collect();
        assert_eq!(EXPI.bones, bones.as_slice());
        assert_eq!(EXPI.joint_count(), 18);
        assert_eq!(CHI3D.joint_count(), 19);
        assert_eq!(KINECT15.joint_count(), 15);
    }

    #[test]
    fn intra_pairs_are_all_unordered_pairs() {
        let mut expected = Vec::new();
        for a in 0..CHAINS {
            for b in a + 1..CHAINS {
                expected.push((a, b));
            }
        }
        assert_eq!(INTRA_PAIR_INDEX.to_vec(), expected);
    }

    /// The named chains and joints are what their names say, in every layout.
    #[test]
    fn named_chains_and_joints_are_what_they_say() {
        let named = [
            (chain::TORSO, "torso"),
            (chain::PELVIS, "pelvis"),
            (chain::LEFT_ARM, "left_arm"),
            (chain::RIGHT_ARM, "right_arm"),
            (chain::LEFT_LEG, "left_leg"),
            (chain::RIGHT_LEG, "right_leg"),
        ];
        for (k, name) in named {
            assert_eq!(CHAIN_NAMES[k], name);
        }
        let name = |layout: &Layout, j: usize| layout.joints[j].to_ascii_lowercase();
        for id in LayoutId::ALL {
            let layout = id.layout();
            assert!(name(layout, layout.head()).contains("head"), "{id}");
            let (left, right) = layout.hips();
            assert!(name(layout, left).contains("hip") && name(layout, right).contains("hip"));
            assert_eq!(layout.mirror[left], right, "{id}: the hips mirror");
            // The arms hang from the spine top, on both sides.
            assert_eq!(
                layout.chains[chain::RIGHT_ARM][0],
                layout.spine_top(),
                "{id}"
            );
            let legs: Vec<usize> = layout.leg_joints().collect();
            assert_eq!(legs[0], left, "{id}: the left leg starts at the left hip");
            assert!(legs.contains(&right), "{id}");
            assert!(!legs.contains(&layout.head()), "{id}");
        }
        assert_eq!(
            KINECT15.leg_joints().collect::<Vec<_>>(),
            [9, 10, 11, 12, 13, 14]
        );
    }

    #[test]
    fn parse_names() {
        assert_eq!(LayoutId::parse("SBU").unwrap(), LayoutId::Kinect15);
        assert!(LayoutId::parse("smpl").is_err());
    }
}
