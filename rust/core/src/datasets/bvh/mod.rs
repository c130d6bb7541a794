//! BVH motion capture: parse `HIERARCHY` / `MOTION`, forward kinematics to joint positions,
//! and map the skeleton onto a built-in layout by joint names.
//!
//! Conventions (see `docs/formats.md`):
//! - rotation channels are Euler angles in degrees, composed in the declared channel order
//!   (`Zrotation Xrotation Yrotation` → `R = Rz · Rx · Ry`, intrinsic);
//! - a joint's translation is its `OFFSET`; position channels, where present (usually only
//!   on the root), replace the corresponding offset components (as Blender's importer does);
//! - child position = parent position + parent global rotation · translation;
//! - lengths are multiplied by [`BvhOptions::unit_to_metres`], then the native up axis
//!   (BVH: Y) is rotated to the canonical Z up with a proper rotation (`(x, y, z) → (x, −z, y)`).
//!
//! A file may hold several `ROOT` skeletons: a two-person capture in one file is read by
//! [`read`]; two one-person files of one capture by [`read_pair`]; one or two people, for what
//! needs no follower (`predict`, `info`), by [`read_people`].
//!
//! Every person read is checked to stand like a person: its standing height (the median over
//! frames of head minus lowest joint along the up axis) must be within
//! [`MIN_STANDING_HEIGHT_M`]–[`MAX_STANDING_HEIGHT_M`], else the error names the unit and up
//! axis that would give one ([`BvhOptions::check_height`] turns this off).

mod height;
mod names;
mod options;
mod parse;

use std::path::Path;

use ndarray::Array3;

use crate::error::{Error, Result};
use crate::interaction::Interaction;

use super::{apply, fps_f32, to_f32, up_to_z, People};
use height::{axis_index, check_height};

pub use height::{standing_height, MAX_STANDING_HEIGHT_M, MIN_STANDING_HEIGHT_M};
pub use names::{map_joints, match_names, name_table, normalise_name};
pub use options::{bvh_units_listed, BvhOptions, BvhUnit, BVH_UNITS, CMU_UNIT_M};
pub use parse::{frame_rate, parse, read_bvh, Bvh, BvhJoint, Channel, MAX_JOINT_DEPTH};

/// Positions of skeleton `skeleton` on the target layout, metres, canonical Z-up frame.
/// `fk` is [`Bvh::forward_kinematics`] of `bvh`.
fn person(
    path: &Path,
    bvh: &Bvh,
    skeleton: usize,
    options: &BvhOptions,
    fk: &[Vec<[f64; 3]>],
) -> Result<Array3<f32>> {
    if !(options.unit_to_metres.is_finite() && options.unit_to_metres > 0.0) {
        return Err(Error::InvalidInput(format!(
            "unit_to_metres must be positive, got {}",
            options.unit_to_metres
        )));
    }
    let map = map_joints(path, bvh, skeleton, options.layout)?;
    let rot = up_to_z(axis_index(options.up), true);
    let mut a = Array3::<f32>::zeros((fk.len(), map.len(), 3));
    for (t, frame) in fk.iter().enumerate() {
        for (j, &k) in map.iter().enumerate() {
            let p = apply(&rot, frame[k]);
            for c in 0..3 {
                // Finite values can still overflow f32 (offsets or positions of 1e300).
                a[[t, j, c]] = to_f32(p[c] * options.unit_to_metres).ok_or_else(|| {
                    Error::format(
                        path,
                        format!("MOTION frame {}", t + 1),
                        format!(
                            "joint {} of skeleton {} is out of range ({} m)",
                            bvh.joints[k].name,
                            skeleton + 1,
                            p[c] * options.unit_to_metres
                        ),
                    )
                })?;
            }
        }
    }
    check_height(path, bvh, skeleton, options, fk, &map)?;
    Ok(a)
}

/// Where to go with a file of the wrong number of skeletons (the add-on shows this too, so it
/// names every route; the CLI's is a command, which works whatever command read the file).
const PAIR_ROUTES: &str = "for one person per file, read both files together (CLI: topoformer \
                           convert A.bvh --second B.bvh -o pair.json; Python: read_bvh_pair; \
                           Blender: select both files or set Follower BVH)";

/// How the message of [`read`] given a one-person file begins. The message is the same
/// whoever reads the file: each front end adds its own way to pair two files (which CLI
/// command has `--second` is the CLI's business), and the add-on's scripts match on "one
/// person". See [`is_one_person`].
pub const ONE_PERSON: &str = "holds 1 skeleton, one person, where a pair is needed";

/// Whether `err` is [`read`]'s error for a one-person BVH file (to add how to pair it).
pub fn is_one_person(err: &Error) -> bool {
    matches!(err, Error::Format { location, message, .. }
        if location == "HIERARCHY" && message.starts_with(ONE_PERSON))
}

fn skeletons_word(n: usize) -> String {
    format!("{n} skeleton{}", if n == 1 { "" } else { "s" })
}

/// Reads one BVH file holding two skeletons (two `ROOT`s): the first leads.
pub fn read(path: &Path, options: &BvhOptions) -> Result<Interaction> {
    let bvh = read_bvh(path)?;
    if bvh.skeletons == 1 {
        return Err(Error::format(
            path,
            "HIERARCHY",
            format!(
                "{ONE_PERSON} (a two-person BVH has 2 ROOTs, the first the leader): read it \
                 together with the follower's own file (Python: read_bvh_pair; Blender: \
                 select both files or set Follower BVH); `topoformer predict` and `info` take \
                 a one-person file as it is"
            ),
        ));
    }
    if bvh.skeletons != 2 {
        return Err(Error::format(
            path,
            "HIERARCHY",
            format!(
                "holds {}; a two-person BVH needs 2 ROOTs, the first the leader — \
                 {PAIR_ROUTES}",
                skeletons_word(bvh.skeletons),
            ),
        ));
    }
    let fk = bvh.forward_kinematics();
    let leader = person(path, &bvh, 0, options, &fk)?;
    let follower = person(path, &bvh, 1, options, &fk)?;
    Interaction::new(
        options.layout,
        fps_of(path, &bvh)?,
        "",
        path.display().to_string(),
        leader,
        follower,
    )
}

/// `bvh.fps` as the `f32` of an interaction (the parser checked that 1 / frame time fits).
fn fps_of(path: &Path, bvh: &Bvh) -> Result<f32> {
    fps_f32(bvh.fps).ok_or_else(|| {
        Error::format(
            path,
            "MOTION",
            format!("frame rate {} fps is out of range", bvh.fps),
        )
    })
}

/// Reads the people of one BVH file holding one or two skeletons, for what needs no
/// follower (`topoformer predict` takes a one-person file as the leader; `info`).
pub fn read_people(path: &Path, options: &BvhOptions) -> Result<People> {
    let bvh = read_bvh(path)?;
    if !(1..=2).contains(&bvh.skeletons) {
        return Err(Error::format(
            path,
            "HIERARCHY",
            format!(
                "holds {}; a BVH file holds one person or two (2 ROOTs, the first the leader)",
                skeletons_word(bvh.skeletons)
            ),
        ));
    }
    let fk = bvh.forward_kinematics();
    let people = (0..bvh.skeletons)
        .map(|k| person(path, &bvh, k, options, &fk))
        .collect::<Result<Vec<_>>>()?;
    People::new(
        options.layout,
        fps_of(path, &bvh)?,
        "",
        path.display().to_string(),
        people,
    )
}

/// Two frame rates as short texts (`30`, `29.97`), with more digits where three decimals
/// would print them alike.
fn rate_texts(a: f64, b: f64) -> (String, String) {
    let short = |x: f64| {
        let t = format!("{x:.3}");
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    let (sa, sb) = (short(a), short(b));
    if sa == sb {
        (a.to_string(), b.to_string())
    } else {
        (sa, sb)
    }
}

/// Reads two one-person BVH files of one capture: `leader` and `follower`. Both must have
/// the same frame count and frame rate ([`Bvh::fps`], the `Frame Time` snapped by
/// [`frame_rate`], equal within [`crate::features::RATE_TOLERANCE`]).
///
/// One file given as both is refused before anything is read: the "pair" would be one
/// person standing inside itself, which no front end should turn into a take or a GLB.
pub fn read_pair(leader: &Path, follower: &Path, options: &BvhOptions) -> Result<Interaction> {
    if crate::files::same_file(leader, follower) {
        return Err(Error::InvalidInput(format!(
            "the follower's file {} is the same file as the leader's, {}: a pair needs the \
             two people's files",
            follower.display(),
            leader.display()
        )));
    }
    // A file of another format given as one of the pair (an SBU take as the follower's
    // BVH) is told what it is, as a file read alone is.
    let bvh_of = |path| super::hint_other_format(read_bvh(path), path, &[super::Format::Bvh]);
    let a = bvh_of(leader)?;
    let b = bvh_of(follower)?;
    for (path, bvh) in [(leader, &a), (follower, &b)] {
        if bvh.skeletons != 1 {
            return Err(Error::format(
                path,
                "HIERARCHY",
                format!(
                    "holds {}; a pair needs one person per file (a two-person BVH is read \
                     alone: CLI without --second, Python read, Blender: select that file only)",
                    skeletons_word(bvh.skeletons)
                ),
            ));
        }
    }
    if a.frames() != b.frames() {
        let (longer, d) = if a.frames() > b.frames() {
            (leader, a.frames() - b.frames())
        } else {
            (follower, b.frames() - a.frames())
        };
        return Err(Error::format(
            follower,
            "MOTION",
            format!(
                "has {} frames but {} has {}: {} is {d} frame{} longer. The two files must be \
                 one capture (the same take, one file per person) with the same frame count: \
                 export both over the same frame range, or delete the last {d} frame line{} \
                 of {} and set its 'Frames:' to {}",
                b.frames(),
                leader.display(),
                a.frames(),
                longer.display(),
                if d == 1 { "" } else { "s" },
                if d == 1 { "" } else { "s" },
                longer.display(),
                a.frames().min(b.frames())
            ),
        ));
    }
    // The rates the frame times stand for, not the tokens: two writers of one capture may
    // print 30 fps as `0.033333` and `0.0333333`, and both are 30 fps.
    if (a.fps - b.fps).abs() > crate::features::RATE_TOLERANCE * a.fps.max(b.fps) {
        let (fa, fb) = rate_texts(a.fps, b.fps);
        return Err(Error::format(
            follower,
            "MOTION",
            format!(
                "the frame rate differs from that of {}: {fa} fps vs {fb} fps (Frame Time {} s \
                 vs {} s); the two files must be one capture at one frame rate",
                leader.display(),
                a.frame_time,
                b.frame_time,
            ),
        ));
    }
    let la = person(leader, &a, 0, options, &a.forward_kinematics())?;
    let fb = person(follower, &b, 0, options, &b.forward_kinematics())?;
    Interaction::new(
        options.layout,
        fps_of(leader, &a)?,
        "",
        format!("{} + {}", leader.display(), follower.display()),
        la,
        fb,
    )
}
