//! Matching BVH joint names onto the project's skeleton layouts.

use std::path::Path;

use crate::error::{Error, Result};
use crate::skeleton::LayoutId;

use super::Bvh;

/// The BVH joint names that can stand for each joint of a layout, in priority order
/// (CMU / Mixamo names first, then Kinect SDK and OpenNI names). Names are compared after
/// [`normalise_name`]. Only layouts whose every joint has a motion-capture analogue have a
/// table: Kinect-15. (ExPI's head markers and CHI3D's heels have no standard BVH joint.)
pub fn name_table(layout: LayoutId) -> Option<&'static [(&'static str, &'static [&'static str])]> {
    match layout {
        LayoutId::Kinect15 => Some(KINECT15_NAMES),
        _ => None,
    }
}

static KINECT15_NAMES: &[(&str, &[&str])] = &[
    ("HEAD", &["Head", "HEAD"]),
    ("NECK", &["Neck", "ShoulderCenter", "SpineShoulder", "NECK"]),
    ("TORSO", &["Spine", "SpineMid", "TORSO", "Spine1", "Chest"]),
    (
        "LEFT_SHOULDER",
        &["LeftArm", "LeftUpperArm", "ShoulderLeft", "LEFT_SHOULDER"],
    ),
    (
        "LEFT_ELBOW",
        &["LeftForeArm", "LeftLowerArm", "ElbowLeft", "LEFT_ELBOW"],
    ),
    (
        "LEFT_HAND",
        &["LeftHand", "HandLeft", "LEFT_HAND", "WristLeft"],
    ),
    (
        "RIGHT_SHOULDER",
        &[
            "RightArm",
            "RightUpperArm",
            "ShoulderRight",
            "RIGHT_SHOULDER",
        ],
    ),
    (
        "RIGHT_ELBOW",
        &["RightForeArm", "RightLowerArm", "ElbowRight", "RIGHT_ELBOW"],
    ),
    (
        "RIGHT_HAND",
        &["RightHand", "HandRight", "RIGHT_HAND", "WristRight"],
    ),
    (
        "LEFT_HIP",
        &[
            "LeftUpLeg",
            "LeftUpperLeg",
            "LeftThigh",
            "HipLeft",
            "LEFT_HIP",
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
        ],
    ),
    (
        "LEFT_FOOT",
        &["LeftFoot", "LEFT_FOOT", "AnkleLeft", "FootLeft"],
    ),
    (
        "RIGHT_HIP",
        &[
            "RightUpLeg",
            "RightUpperLeg",
            "RightThigh",
            "HipRight",
            "RIGHT_HIP",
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
        ],
    ),
    (
        "RIGHT_FOOT",
        &["RightFoot", "RIGHT_FOOT", "AnkleRight", "FootRight"],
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
