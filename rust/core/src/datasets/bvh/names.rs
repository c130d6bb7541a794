//! Matching BVH joint names onto the project's skeleton layouts.

use std::path::Path;

use crate::error::{Error, Result};
use crate::skeleton::LayoutId;

use super::Bvh;

/// The BVH joint names that can stand for each joint of a layout, in priority order
/// (CMU / Mixamo names first, then Kinect SDK and OpenNI names, then Unreal's mannequin
/// and Blender's human metarig and its Rigify deform bones — a bone's head is the joint:
/// `upper_arm.L` the shoulder, `spine.004` the neck, `spine.006` the head). Names are compared after
/// [`normalise_name`]. Only layouts whose every joint has a motion-capture analogue have a
/// table: Kinect-15. (ExPI's head markers and CHI3D's heels have no standard BVH joint.)
pub fn name_table(layout: LayoutId) -> Option<&'static [(&'static str, &'static [&'static str])]> {
    match layout {
        LayoutId::Kinect15 => Some(KINECT15_NAMES),
        _ => None,
    }
}

static KINECT15_NAMES: &[(&str, &[&str])] = &[
    // The metarig's and Rigify's names first: those rigs also have control bones named
    // `head`, `neck` and `spine` (the hips), which the generic names would take.
    ("HEAD", &["DEF-spine.006", "spine.006", "Head", "HEAD"]),
    (
        "NECK",
        &[
            "DEF-spine.004",
            "spine.004",
            "Neck",
            "ShoulderCenter",
            "SpineShoulder",
            "NECK",
            "neck_01",
        ],
    ),
    (
        "TORSO",
        &[
            "DEF-spine.002",
            "spine.002",
            "spine_02",
            "Spine",
            "SpineMid",
            "TORSO",
            "Spine1",
            "Chest",
        ],
    ),
    (
        "LEFT_SHOULDER",
        &[
            "LeftArm",
            "LeftUpperArm",
            "ShoulderLeft",
            "LEFT_SHOULDER",
            "upperarm_l",
            "upper_arm.L",
            "DEF-upper_arm.L",
        ],
    ),
    (
        "LEFT_ELBOW",
        &[
            "LeftForeArm",
            "LeftLowerArm",
            "ElbowLeft",
            "LEFT_ELBOW",
            "lowerarm_l",
            "forearm.L",
            "DEF-forearm.L",
        ],
    ),
    (
        "LEFT_HAND",
        &[
            "LeftHand",
            "HandLeft",
            "LEFT_HAND",
            "WristLeft",
            "hand_l",
            "hand.L",
            "DEF-hand.L",
        ],
    ),
    (
        "RIGHT_SHOULDER",
        &[
            "RightArm",
            "RightUpperArm",
            "ShoulderRight",
            "RIGHT_SHOULDER",
            "upperarm_r",
            "upper_arm.R",
            "DEF-upper_arm.R",
        ],
    ),
    (
        "RIGHT_ELBOW",
        &[
            "RightForeArm",
            "RightLowerArm",
            "ElbowRight",
            "RIGHT_ELBOW",
            "lowerarm_r",
            "forearm.R",
            "DEF-forearm.R",
        ],
    ),
    (
        "RIGHT_HAND",
        &[
            "RightHand",
            "HandRight",
            "RIGHT_HAND",
            "WristRight",
            "hand_r",
            "hand.R",
            "DEF-hand.R",
        ],
    ),
    (
        "LEFT_HIP",
        &[
            "LeftUpLeg",
            "LeftUpperLeg",
            "LeftThigh",
            "HipLeft",
            "LEFT_HIP",
            "thigh_l",
            "thigh.L",
            "DEF-thigh.L",
        ],
    ),
    (
        "LEFT_KNEE",
        &[
            "LeftLeg",
            "LeftLowerLeg",
            "LeftShin",
            "KneeLeft",
            "LEFT_KNEE",
            "calf_l",
            "shin.L",
            "DEF-shin.L",
        ],
    ),
    (
        "LEFT_FOOT",
        &[
            "LeftFoot",
            "LEFT_FOOT",
            "AnkleLeft",
            "FootLeft",
            "foot_l",
            "foot.L",
            "DEF-foot.L",
        ],
    ),
    (
        "RIGHT_HIP",
        &[
            "RightUpLeg",
            "RightUpperLeg",
            "RightThigh",
            "HipRight",
            "RIGHT_HIP",
            "thigh_r",
            "thigh.R",
            "DEF-thigh.R",
        ],
    ),
    (
        "RIGHT_KNEE",
        &[
            "RightLeg",
            "RightLowerLeg",
            "RightShin",
            "KneeRight",
            "RIGHT_KNEE",
            "calf_r",
            "shin.R",
            "DEF-shin.R",
        ],
    ),
    (
        "RIGHT_FOOT",
        &[
            "RightFoot",
            "RIGHT_FOOT",
            "AnkleRight",
            "FootRight",
            "foot_r",
            "foot.R",
            "DEF-foot.R",
        ],
    ),
];

/// Normalises a joint name for matching: drops a namespace prefix up to the last `:`
/// (`mixamorig:LeftArm`), a leading `mixamorig` without colon, and every non-alphanumeric
/// character, then lowercases (`LEFT_SHOULDER` → `leftshoulder`).
pub fn normalise_name(name: &str) -> String {
    let base = name.rsplit(':').next().unwrap_or(name);
    let lower: String = base
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .map(|c| c.to_ascii_lowercase())
        .collect();
    lower
        .strip_prefix("mixamorig")
        .map(|s| {
            s.trim_start_matches(|c: char| c.is_ascii_digit())
                .to_string()
        })
        .filter(|s| !s.is_empty())
        .unwrap_or(lower)
}

/// For each joint of `layout`, the index in `names` of the name that stands for it (the
/// first candidate of [`name_table`] that some name equals after [`normalise_name`]), or
/// `None`. What the BVH reader maps by, for other skeletons too (the add-on's bone mapping).
pub fn match_names<S: AsRef<str>>(layout: LayoutId, names: &[S]) -> Result<Vec<Option<usize>>> {
    let table = name_table(layout).ok_or_else(|| {
        Error::InvalidInput(format!(
            "no BVH joint-name table for layout {layout} (BVH can be mapped onto kinect15)"
        ))
    })?;
    let normalised: Vec<String> = names.iter().map(|n| normalise_name(n.as_ref())).collect();
    Ok(table
        .iter()
        .map(|(_, candidates)| {
            candidates.iter().find_map(|c| {
                let c = normalise_name(c);
                normalised.iter().position(|n| *n == c)
            })
        })
        .collect())
}

/// For skeleton `skeleton` of `bvh`, the BVH joint index of each layout joint.
pub fn map_joints(path: &Path, bvh: &Bvh, skeleton: usize, layout: LayoutId) -> Result<Vec<usize>> {
    let own: Vec<(usize, &str)> = bvh
        .joints
        .iter()
        .enumerate()
        .filter(|(_, j)| j.skeleton == skeleton)
        .map(|(k, j)| (k, j.name.as_str()))
        .collect();
    let names: Vec<&str> = own.iter().map(|(_, n)| *n).collect();
    let mut found = match_names(layout, &names)?;
    // Two characters in one file are told apart by a namespace (`P2:Hips`, dropped by
    // `normalise_name`) or by a suffix every joint of one carries (`Hips_B`, `Hips.001`,
    // as DCC tools number duplicates): without the suffix, if that maps every joint.
    if found.contains(&None) {
        if let Some(suffix) = shared_suffix(&names) {
            let stripped: Vec<&str> = names
                .iter()
                .map(|n| n.strip_suffix(suffix).unwrap_or(n))
                .collect();
            let retry = match_names(layout, &stripped)?;
            if !retry.contains(&None) {
                found = retry;
            }
        }
    }
    let table = name_table(layout).unwrap_or_default();
    let mut out = Vec::with_capacity(found.len());
    let mut missing = Vec::new();
    for ((joint, candidates), f) in table.iter().zip(&found) {
        match f {
            Some(i) => out.push(own[*i].0),
            None => missing.push(format!("{joint} (one of {})", candidates.join("/"))),
        }
    }
    if !missing.is_empty() {
        return Err(Error::format(
            path,
            format!("skeleton {}", skeleton + 1),
            format!(
                "no joint for {}; the file has {}",
                missing.join(", "),
                first_names(&names)
            ),
        ));
    }
    Ok(out)
}

/// How many of a file's joint names a "no joint for" message lists: enough to see how the
/// file names its joints, while a file of thousands of joints still gets a message that
/// fits on a screen (and in Blender's report popup).
const NAMES_SHOWN: usize = 30;

/// `names` joined by commas, the first [`NAMES_SHOWN`] of them and then how many more.
fn first_names(names: &[&str]) -> String {
    if names.len() <= NAMES_SHOWN {
        return names.join(", ");
    }
    format!(
        "{}, … and {} more",
        names[..NAMES_SHOWN].join(", "),
        names.len() - NAMES_SHOWN
    )
}

/// The suffix every name of `names` ends with, from a separator (`_`, `.`, `-`, a space)
/// on, leaving every name something before it: `_B` of `Hips_B`, `Spine_B`, …; `None` when
/// they share none.
fn shared_suffix<'a>(names: &[&'a str]) -> Option<&'a str> {
    let (first, rest) = names.split_first()?;
    let mut common = first.len();
    for name in rest {
        let shared = first
            .bytes()
            .rev()
            .zip(name.bytes().rev())
            .take_while(|(a, b)| a == b)
            .count();
        common = common.min(shared);
    }
    // Counted in bytes: back to a character boundary (`Hüfte_B`'s ü is two bytes).
    while !first.is_char_boundary(first.len() - common) {
        common -= 1;
    }
    let tail = &first[first.len() - common..];
    // The shortest stretch that starts at a separator: `x_B` and `y_B` share `_B`.
    let start = tail.find(['_', '.', '-', ' '])?;
    let suffix = &tail[start..];
    let leaves_a_name = names.iter().all(|n| n.len() > suffix.len());
    (suffix.len() > 1 && leaves_a_name).then_some(suffix)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::datasets::bvh::BvhJoint;

    /// Blender's own rigs (the human metarig, Rigify's deform bones) and Unreal's mannequin
    /// map onto every Kinect-15 joint, beside the control and twist bones they also have.
    #[test]
    fn blenders_and_unreals_rigs_map_every_joint() {
        let metarig = [
            "spine",
            "spine.001",
            "spine.002",
            "spine.003",
            "spine.004",
            "spine.005",
            "spine.006",
            "shoulder.L",
            "upper_arm.L",
            "forearm.L",
            "hand.L",
            "shoulder.R",
            "upper_arm.R",
            "forearm.R",
            "hand.R",
            "thigh.L",
            "shin.L",
            "foot.L",
            "toe.L",
            "thigh.R",
            "shin.R",
            "foot.R",
            "toe.R",
        ];
        let rigify: Vec<String> = metarig
            .iter()
            .flat_map(|n| {
                [
                    format!("DEF-{n}"),
                    format!("ORG-{n}"),
                    format!("DEF-{n}.001"),
                ]
            })
            // Rigify's controls: `spine` is its hips, `head` and `neck` are not deform bones.
            .chain(
                [
                    "torso",
                    "spine",
                    "neck",
                    "head",
                    "upper_arm_fk.L",
                    "MCH-upper_arm_ik.L",
                ]
                .map(String::from),
            )
            .collect();
        let unreal = [
            "root",
            "pelvis",
            "spine_01",
            "spine_02",
            "spine_03",
            "neck_01",
            "head",
            "clavicle_l",
            "upperarm_l",
            "lowerarm_l",
            "hand_l",
            "clavicle_r",
            "upperarm_r",
            "lowerarm_r",
            "hand_r",
            "thigh_l",
            "calf_l",
            "foot_l",
            "thigh_r",
            "calf_r",
            "foot_r",
        ];
        let want = |names: &[&str]| -> Vec<Option<String>> {
            names.iter().map(|n| Some(n.to_string())).collect()
        };
        let got = |names: &[String]| -> Vec<Option<String>> {
            match_names(LayoutId::Kinect15, names)
                .unwrap()
                .into_iter()
                .map(|k| k.map(|k| names[k].clone()))
                .collect()
        };
        let metarig: Vec<String> = metarig.iter().map(|n| n.to_string()).collect();
        let kinect = [
            "spine.006",
            "spine.004",
            "spine.002",
            "upper_arm.L",
            "forearm.L",
            "hand.L",
            "upper_arm.R",
            "forearm.R",
            "hand.R",
            "thigh.L",
            "shin.L",
            "foot.L",
            "thigh.R",
            "shin.R",
            "foot.R",
        ];
        assert_eq!(got(&metarig), want(&kinect));
        let deform: Vec<String> = kinect.iter().map(|n| format!("DEF-{n}")).collect();
        let deform: Vec<&str> = deform.iter().map(String::as_str).collect();
        assert_eq!(got(&rigify), want(&deform));
        let unreal: Vec<String> = unreal.iter().map(|n| n.to_string()).collect();
        assert_eq!(
            got(&unreal),
            want(&[
                "head",
                "neck_01",
                "spine_02",
                "upperarm_l",
                "lowerarm_l",
                "hand_l",
                "upperarm_r",
                "lowerarm_r",
                "hand_r",
                "thigh_l",
                "calf_l",
                "foot_l",
                "thigh_r",
                "calf_r",
                "foot_r",
            ])
        );
    }

    #[test]
    fn a_suffix_shared_by_every_joint_is_found() {
        assert_eq!(shared_suffix(&["Hips_B", "Spine_B", "Head_B"]), Some("_B"));
        assert_eq!(shared_suffix(&["Hips.001", "Spine.001"]), Some(".001"));
        assert_eq!(shared_suffix(&["Hips", "Spine", "Head"]), None);
        // No separator: `Hips2`, `Spine2` could be joint names of their own.
        assert_eq!(shared_suffix(&["Hips2", "Spine2"]), None);
        assert_eq!(shared_suffix(&["_B", "Spine_B"]), None);
        assert_eq!(shared_suffix(&[]), None);
        assert_eq!(shared_suffix(&["Hüfte_B", "Hüfte2_B"]), Some("_B"));
        assert_eq!(shared_suffix(&["aü", "bü"]), None);
    }

    #[test]
    fn names_normalise() {
        assert_eq!(normalise_name("mixamorig:LeftArm"), "leftarm");
        assert_eq!(normalise_name("mixamorig1:Hips"), "hips");
        assert_eq!(normalise_name("LEFT_SHOULDER"), "leftshoulder");
        assert_eq!(normalise_name("Subject1:Head"), "head");
    }

    fn skeleton_with(names: &[&str]) -> Bvh {
        Bvh {
            joints: names
                .iter()
                .enumerate()
                .map(|(k, n)| BvhJoint {
                    name: n.to_string(),
                    parent: k.checked_sub(1),
                    offset: [0.0; 3],
                    channels: Vec::new(),
                    channel_start: 0,
                    skeleton: 0,
                })
                .collect(),
            skeletons: 1,
            frame_time: 0.04,
            fps: 25.0,
            motion: vec![Vec::new()],
        }
    }

    fn mapped(bvh: &Bvh) -> Vec<&str> {
        map_joints(Path::new("t.bvh"), bvh, 0, LayoutId::Kinect15)
            .unwrap()
            .into_iter()
            .map(|k| bvh.joints[k].name.as_str())
            .collect()
    }

    #[test]
    fn cmu_clavicles_are_not_shoulders() {
        let cmu = skeleton_with(&[
            "Hips",
            "LHipJoint",
            "LeftUpLeg",
            "LeftLeg",
            "LeftFoot",
            "LeftToeBase",
            "RHipJoint",
            "RightUpLeg",
            "RightLeg",
            "RightFoot",
            "LowerBack",
            "Spine",
            "Spine1",
            "Neck",
            "Neck1",
            "Head",
            "LeftShoulder",
            "LeftArm",
            "LeftForeArm",
            "LeftHand",
            "RightShoulder",
            "RightArm",
            "RightForeArm",
            "RightHand",
        ]);
        assert_eq!(
            mapped(&cmu),
            [
                "Head",
                "Neck",
                "Spine",
                "LeftArm",
                "LeftForeArm",
                "LeftHand",
                "RightArm",
                "RightForeArm",
                "RightHand",
                "LeftUpLeg",
                "LeftLeg",
                "LeftFoot",
                "RightUpLeg",
                "RightLeg",
                "RightFoot"
            ]
        );
    }

    #[test]
    fn kinect_sdk_and_openni_names_map() {
        let sdk = skeleton_with(&[
            "HipCenter",
            "Spine",
            "ShoulderCenter",
            "Head",
            "ShoulderLeft",
            "ElbowLeft",
            "WristLeft",
            "HandLeft",
            "ShoulderRight",
            "ElbowRight",
            "WristRight",
            "HandRight",
            "HipLeft",
            "KneeLeft",
            "AnkleLeft",
            "FootLeft",
            "HipRight",
            "KneeRight",
            "AnkleRight",
            "FootRight",
        ]);
        let m = mapped(&sdk);
        assert_eq!(m[1], "ShoulderCenter");
        assert_eq!(m[5], "HandLeft");
        assert_eq!(m[11], "AnkleLeft");
        let openni: Vec<&str> = crate::skeleton::KINECT15.joints.to_vec();
        let bvh = skeleton_with(&openni);
        assert_eq!(mapped(&bvh), openni);
    }
}
