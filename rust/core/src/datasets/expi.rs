//! ExPI (Guo et al. 2022): `<root>/acro{1,2}/<action><n>/mocap_cleaned.tsv`.
//!
//! Despite the extension the file is comma-separated. The first line is a header and is
//! skipped without being parsed. Every further line is one frame of 108 numbers: 36 joints ×
//! (x, y, z) in millimetres, Z up; joints 0–17 are the leader (`m-` columns), 18–35 the
//! follower (`f-`), each in the order of [`crate::skeleton::EXPI`]. 25 frames per second.
//! Trailing empty lines are allowed; an empty line between frames is an error.

use std::path::Path;

use ndarray::Array3;

use crate::error::{Error, Result};
use crate::interaction::Interaction;
use crate::skeleton::{LayoutId, EXPI};

use super::{parse_number, read_text, to_f32};

/// Joints per person.
pub const JOINTS: usize = 18;
/// Numbers per frame line: 2 persons × 18 joints × 3.
pub const COLUMNS: usize = 2 * JOINTS * 3;
/// The file name inside each sequence folder.
pub const FILE_NAME: &str = "mocap_cleaned.tsv";

/// The seven actions both couples perform, in the order of the issue / the ExPI paper.
pub const COMMON_ACTIONS: [&str; 7] = [
    "a-frame",
    "around-the-back",
    "coochie",
    "frog-classic",
    "noser",
    "toss-out",
    "cartwheel",
];

/// All 16 ExPI actions: the 7 common ones, then acro1's six and acro2's three own actions.
pub const ACTIONS: [&str; 16] = [
    "a-frame",
    "around-the-back",
    "coochie",
    "frog-classic",
    "noser",
    "toss-out",
    "cartwheel",
    "back-flip",
    "big-ben",
    "chandelle",
    "check-the-change",
    "frog-turn",
    "twisted-toss",
    "crunch-toast",
    "frog-kick",
    "ninja-kick",
];

/// Splits a sequence folder name like `a-frame3` or `around-the-back5` into action and trial.
pub fn parse_folder_name(name: &str) -> Option<(String, u32)> {
    let digits = name.len() - name.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    if digits == 0 || digits == name.len() {
        return None;
    }
    let (action, trial) = name.split_at(name.len() - digits);
    let action = action.trim_end_matches(['-', '_']);
    if action.is_empty() {
        return None;
    }
    Some((action.to_string(), trial.parse().ok()?))
}

/// Reads one `mocap_cleaned.tsv`. The action label comes from the parent folder name
/// (`a-frame3` → `a-frame`) when it has the `<action><n>` form, otherwise it is empty.
pub fn read(path: &Path) -> Result<Interaction> {
    let text = read_text(path)?;
    let action = path
        .parent()
        .and_then(|p| p.file_name())
        .and_then(|n| parse_folder_name(&n.to_string_lossy()))
        .map(|(a, _)| a)
        .unwrap_or_default();
    parse(path, &text, &action, &path.display().to_string())
}

/// Parses the text of a `mocap_cleaned.tsv` (`path` is used in error messages only).
pub fn parse(path: &Path, text: &str, action: &str, source: &str) -> Result<Interaction> {
    let mut lines = text.lines().enumerate();
    if lines.next().is_none() {
        return Err(Error::format(
            path,
            "line 1",
            "empty file (expected a header line)",
        ));
    }
    let body: Vec<(usize, &str)> = lines.collect();
    let last = body
        .iter()
        .rposition(|(_, l)| !l.trim().is_empty())
        .map_or(0, |i| i + 1);
    let body = &body[..last];
    if body.is_empty() {
        return Err(Error::format(
            path,
            "line 2",
            "no frames after the header line",
        ));
    }
    let frames = body.len();
    let mut data = vec![0f32; frames * COLUMNS];
    for (f, (idx, line)) in body.iter().enumerate() {
        let lineno = idx + 1;
        if line.trim().is_empty() {
            return Err(Error::format(
                path,
                format!("line {lineno}"),
                "empty line between frames",
            ));
        }
        // A single trailing comma (some CSV writers add one) is not an extra field.
        let line = line.trim_end();
        let line = line.strip_suffix(',').unwrap_or(line);
        let mut count = 0;
        for (k, field) in line.split(',').enumerate() {
            if k >= COLUMNS {
                count = k + 1;
                continue;
            }
            let v = parse_number(path, lineno, k + 1, field)?;
            // Finite as f64 is not enough: 1e300 mm overflows the f32 arrays.
            data[f * COLUMNS + k] = to_f32(v * 1e-3).ok_or_else(|| {
                Error::format(
                    path,
                    format!("line {lineno}, field {}", k + 1),
                    format!(
                        "expected a coordinate within the f32 range, got '{}'",
                        field.trim()
                    ),
                )
            })?;
            count = k + 1;
        }
        if count != COLUMNS {
            return Err(Error::format(
                path,
                format!("line {lineno}"),
                format!(
                    "expected {COLUMNS} comma-separated numbers (36 joints × x, y, z), got \
                     {count}{}",
                    other_format_hint(count)
                ),
            ));
        }
    }
    let all = Array3::from_shape_vec((frames, 2 * JOINTS, 3), data)
        .map_err(|e| Error::Shape(e.to_string()))?;
    // Native ExPI is already right-handed Z-up; only millimetres → metres (done above).
    let leader = all.slice(ndarray::s![.., ..JOINTS, ..]).to_owned();
    let follower = all.slice(ndarray::s![.., JOINTS.., ..]).to_owned();
    debug_assert_eq!(EXPI.joint_count(), JOINTS);
    Interaction::new(
        LayoutId::Expi,
        EXPI.native_fps,
        action,
        source,
        leader,
        follower,
    )
}

/// Writes an ExPI-layout interaction in the on-disk ExPI format (header line, millimetres).
/// Used by tests and for round trips; the header names follow ExPI's `m-`/`f-` scheme.
pub fn to_text(interaction: &Interaction) -> Result<String> {
    if interaction.layout != LayoutId::Expi {
        return Err(Error::InvalidInput(format!(
            "ExPI files hold the expi layout, not {}",
            interaction.layout
        )));
    }
    let mut out = String::new();
    let mut header = Vec::with_capacity(COLUMNS);
    for prefix in ["m", "f"] {
        for name in EXPI.joints {
            for c in ["x", "y", "z"] {
                header.push(format!("{prefix}-{name}.{c}"));
            }
        }
    }
    out.push_str(&header.join(","));
    out.push('\n');
    for t in 0..interaction.frames() {
        let mut row = Vec::with_capacity(COLUMNS);
        for person in [&interaction.leader, &interaction.follower] {
            for j in 0..JOINTS {
                for c in 0..3 {
                    row.push(format!("{}", f64::from(person[[t, j, c]]) * 1e3));
                }
            }
        }
        out.push_str(&row.join(","));
        out.push('\n');
    }
    Ok(out)
}

/// A row of another dataset's width under an ExPI name (detection goes by the name first):
/// what to ask for instead.
fn other_format_hint(count: usize) -> &'static str {
    if count == super::sbu::FIELDS {
        ": that is an SBU Kinect row; if the file is an SBU take under another name, read it \
         as format `sbu`"
    } else {
        ""
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folder_names() {
        assert_eq!(parse_folder_name("a-frame3"), Some(("a-frame".into(), 3)));
        assert_eq!(
            parse_folder_name("around-the-back15"),
            Some(("around-the-back".into(), 15))
        );
        assert_eq!(parse_folder_name("cartwheel"), None);
        assert_eq!(parse_folder_name("12"), None);
    }
}
