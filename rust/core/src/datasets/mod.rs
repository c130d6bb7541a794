//! Dataset readers and protocols.
//!
//! Every reader returns an [`Interaction`]: leader and follower `[T, J, 3]` in metres, in the
//! canonical right-handed Z-up frame, converted from each source's native axes and units.
//! Readers build everything first and return only complete results; a malformed file gives an
//! [`Error::Format`] naming the file and the line/field (or JSON key) and what was expected.
//!
//! - [`expi`]: ExPI `acro{1,2}/<action><n>/mocap_cleaned.tsv`.
//! - [`chi3d`]: CHI3D `train/<sXX>/joints3d_25/<Action N>.json`.
//! - [`sbu`]: SBU Kinect Interaction `sXXsYY/<class>/<take>/skeleton_pos.txt`.
//! - [`bvh`]: BVH (one or two files of one capture), forward kinematics + name mapping.
//! - [`bvh_writer`]: one person's motion as a BVH file (the rig's local TRS).
//! - [`interchange`]: the project's own versioned JSON format (`docs/formats.md`).
//! - [`synthetic`]: a small procedural approach-and-handshake sample.
//! - [`protocol`]: dataset enumeration, train/test splits and [`describe`].

pub mod bvh;
pub mod bvh_writer;
pub mod chi3d;
pub mod expi;
pub mod interchange;
pub mod protocol;
pub mod sbu;
pub mod synthetic;

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::interaction::Interaction;

pub use protocol::{
    check_label, check_label_characters, dataset_take_id, describe, describe_as, detect_dataset,
    enumerate, group_of, labels, labels_of, load_all, load_split, load_split_with, Dataset,
    Description, LoadOptions, Protocol, ProtocolSummary, Sequence, SequenceRef, Split,
};

/// A file format the readers understand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// ExPI `mocap_cleaned.tsv` (comma-separated, header line, millimetres, Z up).
    Expi,
    /// CHI3D `joints3d_25/<Action N>.json` (metres, up axis detected from the data).
    Chi3d,
    /// SBU Kinect `skeleton_pos.txt` (normalised Kinect coordinates).
    Sbu,
    /// BVH motion capture (a file holding two skeletons; one-person files via
    /// [`read_bvh_pair`]).
    Bvh,
    /// The project's own JSON interchange format.
    Interchange,
}

impl Format {
    pub const ALL: [Format; 5] = [
        Format::Expi,
        Format::Chi3d,
        Format::Sbu,
        Format::Bvh,
        Format::Interchange,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Format::Expi => "expi",
            Format::Chi3d => "chi3d",
            Format::Sbu => "sbu",
            Format::Bvh => "bvh",
            Format::Interchange => "interchange",
        }
    }

    /// Parses a format name (case-insensitive; `json` and `topoformer` mean interchange).
    pub fn parse(name: &str) -> Result<Format> {
        match name.to_ascii_lowercase().as_str() {
            "expi" => Ok(Format::Expi),
            "chi3d" => Ok(Format::Chi3d),
            "sbu" | "kinect" => Ok(Format::Sbu),
            "bvh" => Ok(Format::Bvh),
            "interchange" | "json" | "topoformer" => Ok(Format::Interchange),
            other => Err(Error::InvalidInput(format!(
                "unknown format '{other}' (expected expi, chi3d, sbu, bvh or interchange)"
            ))),
        }
    }

    /// Detects the format of one file from its name and, for JSON, its top-level keys.
    pub fn detect(path: &Path) -> Result<Format> {
        if path.is_dir() {
            return Err(Error::InvalidInput(format!(
                "{} is a folder, not a file (`topoformer info` describes a dataset folder; \
                 `train` and `eval` take one with --data)",
                path.display()
            )));
        }
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "tsv" => return Ok(Format::Expi),
            "bvh" => return Ok(Format::Bvh),
            "txt" if name == "skeleton_pos.txt" => return Ok(Format::Sbu),
            "json" => return json_format_of_text(path, &read_text(path)?),
            _ => {}
        }
        // Unknown extension: sniff the first bytes.
        let text = read_text(path)?;
        let trimmed = text.trim_start();
        if trimmed.starts_with("HIERARCHY") {
            Ok(Format::Bvh)
        } else if trimmed.starts_with('{') {
            json_format_of_text(path, &text)
        } else if let Some(first) = trimmed.lines().next() {
            let fields = first.split(',').count();
            if fields == sbu::FIELDS {
                Ok(Format::Sbu)
            } else if fields == expi::COLUMNS {
                Ok(Format::Expi)
            } else {
                // Tabs where commas belong: say so, or the count (1) explains nothing.
                let tabs = first.split('\t').count();
                let found = if tabs > fields {
                    format!(
                        "{tabs} tab-separated values (SBU and ExPI files are comma-separated, \
                         with {} and {} fields)",
                        sbu::FIELDS,
                        expi::COLUMNS
                    )
                } else {
                    format!(
                        "{fields} comma-separated fields (SBU has {}, ExPI {})",
                        sbu::FIELDS,
                        expi::COLUMNS
                    )
                };
                Err(Error::format(
                    path,
                    "line 1",
                    format!(
                        "cannot tell the format: not BVH, not JSON, and {found}; name the format \
                         (the CLI's --input-format, --ground-truth-format, …; `format=` in \
                         Python)"
                    ),
                ))
            }
        } else {
            Err(Error::format(path, "line 1", "empty file"))
        }
    }
}

/// The format a file's content has, whatever its name says (`None`: none recognised), for a
/// hint where the format given to read it does not fit.
fn content_format(path: &Path) -> Option<Format> {
    let text = read_text(path).ok()?;
    let trimmed = text.trim_start();
    if trimmed.starts_with("HIERARCHY") {
        return Some(Format::Bvh);
    }
    if trimmed.starts_with('{') {
        return json_format_of_text(path, &text).ok();
    }
    match trimmed.lines().next()?.split(',').count() {
        sbu::FIELDS => Some(Format::Sbu),
        expi::COLUMNS => Some(Format::Expi),
        _ => None,
    }
}

/// A file read as one of `tried` that does not parse as it: where its content is another
/// format, the message says which (an SBU file read as CHI3D was only "invalid JSON").
pub(crate) fn hint_other_format<T>(result: Result<T>, path: &Path, tried: &[Format]) -> Result<T> {
    result.map_err(|e| match e {
        Error::Format {
            path: p,
            location,
            mut message,
        } if !message.contains("read it as format") => {
            if let Some(found) = content_format(path).filter(|f| !tried.contains(f)) {
                message.push_str(&format!(
                    " (the file's content is {found}: read it as format `{found}`)"
                ));
            }
            Error::Format {
                path: p,
                location,
                message,
            }
        }
        other => other,
    })
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// [`json_format`] of a file's text without building its JSON tree: detection comes before
/// the reading, which builds it, and a tree of a long take costs seconds and many times the
/// file's size (the values are skipped unparsed into numbers, but the syntax is checked all
/// the same, with the reader's message).
fn json_format_of_text(path: &Path, text: &str) -> Result<Format> {
    use serde::de::IgnoredAny;
    if !text.trim_start().starts_with('{') {
        // The reader's message for a JSON array or scalar, or its syntax error.
        return json_format(path, &parse_json(path, text)?);
    }
    let keys: std::collections::HashMap<String, IgnoredAny> =
        serde_json::from_str(text).map_err(|_| match parse_json(path, text) {
            Err(e) => e,
            Ok(_) => Error::format(path, "top level", "expected a JSON object"),
        })?;
    format_of_keys(path, |k| keys.contains_key(k))
}

fn json_format(path: &Path, value: &serde_json::Value) -> Result<Format> {
    let obj = value
        .as_object()
        .ok_or_else(|| Error::format(path, "top level", "expected a JSON object"))?;
    format_of_keys(path, |k| obj.contains_key(k))
}

fn format_of_keys(path: &Path, has: impl Fn(&str) -> bool) -> Result<Format> {
    if has("format") {
        Ok(Format::Interchange)
    } else if has(chi3d::KEY) {
        Ok(Format::Chi3d)
    } else {
        Err(Error::format(
            path,
            "top level",
            format!(
                "a JSON object with neither \"format\" (interchange) nor \"{}\" (CHI3D)",
                chi3d::KEY
            ),
        ))
    }
}

/// How files are read where a format has choices: for BVH input, its unit, up axis, target
/// layout and height check ([`bvh::BvhOptions`]). Other formats state theirs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadOptions {
    pub bvh: bvh::BvhOptions,
}

/// Reads one file into an [`Interaction`]; `format` `None` detects it ([`Format::detect`]).
/// BVH files are read with the default [`bvh::BvhOptions`] (centimetres, Y up): see
/// [`read_with`].
///
/// BVH files must hold two skeletons here; for one skeleton per file use [`read_bvh_pair`].
pub fn read(path: impl AsRef<Path>, format: Option<Format>) -> Result<Interaction> {
    read_with(path, format, &ReadOptions::default())
}

/// [`read`] with options (a BVH file's unit and up axis).
pub fn read_with(
    path: impl AsRef<Path>,
    format: Option<Format>,
    options: &ReadOptions,
) -> Result<Interaction> {
    let path = path.as_ref();
    let is_json = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"));
    if is_json && matches!(format, None | Some(Format::Chi3d | Format::Interchange)) {
        // Parse JSON once for detection and reading.
        let text = read_text(path)?;
        let tried = format.map_or(vec![Format::Chi3d, Format::Interchange], |f| vec![f]);
        let value = hint_other_format(parse_json(path, &text), path, &tried)?;
        let format = match format {
            Some(f) => f,
            None => json_format(path, &value)?,
        };
        let read = match format {
            Format::Chi3d => chi3d::from_value(
                path,
                &value,
                &chi3d::action_of(path),
                &path.display().to_string(),
            )
            .map(|(i, _)| i),
            _ => interchange::from_value(path, &value),
        };
        return hint_other_format(read, path, &[format]).map_err(|e| e.in_file(path));
    }
    let format = match format {
        Some(f) => f,
        None => Format::detect(path)?,
    };
    let read = match format {
        Format::Expi => expi::read(path),
        Format::Chi3d => chi3d::read(path),
        Format::Sbu => sbu::read(path),
        Format::Bvh => bvh::read(path, &options.bvh),
        Format::Interchange => interchange::read(path),
    };
    hint_other_format(read, path, &[format])
        // What `Interaction::validate` finds (a coordinate out of range, …) names the file too.
        .map_err(|e| e.in_file(path))
}

/// The tallest standing height ([`crate::features::measured_height`]) a person read from
/// a file may have before [`scale_note`] says the coordinates are probably not metres: the
/// readers refuse only coordinates beyond ±1e6 m, and a take in millimetres (1.7 km tall
/// people) or centimetres otherwise trains and predicts without a word.
///
/// The height is the one a take is scaled with (most upright frame, head above the feet:
/// [`crate::body::upright_height`]), not the median one the BVH reader refuses beyond
/// [`bvh::MAX_STANDING_HEIGHT_M`] (2.6 m, [`crate::body::median_height`]): a maximum over
/// frames reads higher than a median, and this only adds a note, for every format, so it
/// leaves more room.
pub const MAX_PLAUSIBLE_HEIGHT_M: f32 = 3.0;

/// Units a take's coordinates may be in by mistake, as (metres per unit, name), tried in
/// this order for the one that gives a person's height.
const MISTAKEN_UNITS: [(f32, &str); 3] = [
    (0.001, "millimetres"),
    (0.01, "centimetres"),
    (0.0254, "inches"),
];

/// A note when a person of a take stands taller than [`MAX_PLAUSIBLE_HEIGHT_M`] (the first
/// person "the leader", the second "the follower"), naming the unit that fits, if one does:
/// coordinates must be in metres. `None` when every person's height is plausible or cannot
/// be measured.
pub fn scale_note(layout: crate::LayoutId, people: &[ndarray::ArrayView3<f32>]) -> Option<String> {
    let layout = layout.layout();
    people.iter().enumerate().find_map(|(k, motion)| {
        let height = crate::features::measured_height(layout, *motion).ok()?;
        if height.is_nan() || height <= MAX_PLAUSIBLE_HEIGHT_M {
            return None;
        }
        let who = if k == 0 { "the leader" } else { "the follower" };
        let unit = MISTAKEN_UNITS
            .iter()
            .find(|(metres, _)| (1.0..=2.3).contains(&(height * metres)))
            .map_or(String::new(), |(metres, name)| {
                format!(
                    "; in {name} {who} would be {:.2} m tall: multiply the coordinates by \
                     {metres}",
                    height * metres
                )
            });
        Some(format!(
            "{who} stands {height:.1} m tall (head above the feet, most upright frame): \
             coordinates must be in metres{unit}"
        ))
    })
}

/// [`scale_note`] over the takes of a folder, each named by its id: one note for them all,
/// naming the first and how many more there are (a folder converted in the wrong unit has
/// every take too tall).
pub fn takes_scale_note<'a>(
    takes: impl IntoIterator<Item = (&'a str, &'a Interaction)>,
) -> Option<String> {
    let mut found = takes.into_iter().filter_map(|(id, it)| {
        scale_note(it.layout, &[it.leader.view(), it.follower.view()]).map(|n| (id, n))
    });
    let (id, note) = found.next()?;
    let more = found.count();
    Some(match more {
        0 => format!("{id}: {note}"),
        _ => format!(
            "{id}: {note} (and {more} more {} too tall for metres)",
            if more == 1 { "take" } else { "takes" }
        ),
    })
}

/// What a user should know about how [`read`] casts the people of `path` where the file
/// itself does not say (an SBU take outside its dataset folder: the leader is guessed,
/// [`sbu::leader_note`]). Empty for every other format, whose files name their roles.
pub fn reading_notes(path: impl AsRef<Path>, format: Option<Format>) -> Vec<String> {
    let path = path.as_ref();
    let format = format.or_else(|| Format::detect(path).ok());
    match format {
        Some(Format::Sbu) => sbu::leader_note(path).into_iter().collect(),
        _ => Vec::new(),
    }
}

/// Reads two one-person BVH files of one capture (leader, follower) with default options
/// (Kinect-15 target layout, centimetre offsets); see [`bvh::read_pair`] for options.
pub fn read_bvh_pair(leader: impl AsRef<Path>, follower: impl AsRef<Path>) -> Result<Interaction> {
    bvh::read_pair(
        leader.as_ref(),
        follower.as_ref(),
        &bvh::BvhOptions::default(),
    )
}

/// The people of one motion file, for what needs no second person (`predict`'s leader,
/// `info`): two for every format, one or two for a BVH file (a one-person BVH has only the
/// leader). Same layout, frame rate and frame count for all.
#[derive(Debug, Clone, PartialEq)]
pub struct People {
    pub layout: crate::LayoutId,
    pub fps: f32,
    pub action: String,
    pub source: String,
    /// `[T, J, 3]` per person, metres, canonical Z up; the first leads.
    pub people: Vec<ndarray::Array3<f32>>,
}

impl People {
    /// Validated as an [`Interaction`] is: 1 or 2 people of the layout's joints, the same
    /// frames, coordinates and rate in range.
    pub fn new(
        layout: crate::LayoutId,
        fps: f32,
        action: impl Into<String>,
        source: impl Into<String>,
        people: Vec<ndarray::Array3<f32>>,
    ) -> Result<People> {
        if !(1..=2).contains(&people.len()) {
            return Err(Error::Shape(format!(
                "a motion file holds 1 or 2 people, got {}",
                people.len()
            )));
        }
        let joints = layout.layout().joint_count();
        for (k, p) in people.iter().enumerate() {
            let what = if k == 0 { "leader" } else { "follower" };
            crate::interaction::check_motion(p.view(), joints, what)?;
            if p.shape()[0] != people[0].shape()[0] {
                return Err(Error::Shape(format!(
                    "leader has {} frames, follower {}",
                    people[0].shape()[0],
                    p.shape()[0]
                )));
            }
        }
        crate::interaction::check_fps(fps, "the motion's")?;
        Ok(People {
            layout,
            fps,
            action: action.into(),
            source: source.into(),
            people,
        })
    }

    pub fn frames(&self) -> usize {
        self.people[0].shape()[0]
    }
}

impl From<Interaction> for People {
    fn from(i: Interaction) -> People {
        People {
            layout: i.layout,
            fps: i.fps,
            action: i.action,
            source: i.source,
            people: vec![i.leader, i.follower],
        }
    }
}

/// The people of one motion file ([`People`]): a BVH file's one or two skeletons, every
/// other format's leader and follower. `format` `None` detects it.
pub fn read_people(
    path: impl AsRef<Path>,
    format: Option<Format>,
    options: &ReadOptions,
) -> Result<People> {
    let path = path.as_ref();
    let format = match format {
        Some(f) => f,
        None => Format::detect(path)?,
    };
    match format {
        Format::Bvh => hint_other_format(bvh::read_people(path, &options.bvh), path, &[format])
            .map_err(|e| e.in_file(path)),
        other => read_with(path, Some(other), options).map(People::from),
    }
}

// ---------------------------------------------------------------------------------------
// Shared helpers.

/// The text of a file. A leading UTF-8 byte-order mark (U+FEFF, which Windows editors and
/// spreadsheet exports write) is dropped: it is not part of the first field, header or JSON
/// value, and every reader would otherwise reject it as an invisible character.
pub(crate) fn read_text(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let mut text = String::from_utf8(bytes).map_err(|e| {
        let upto = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let line = upto.iter().filter(|&&b| b == b'\n').count() + 1;
        Error::format(path, format!("line {line}"), "not valid UTF-8 text")
    })?;
    if text.starts_with('\u{feff}') {
        text.drain(..'\u{feff}'.len_utf8());
    }
    Ok(text)
}

/// The median of `values` (the mean of the middle two for an even count; NaN for none).
pub(crate) fn median(mut values: Vec<f64>) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// `v` as the `f32` every motion array holds, or `None` where it does not fit (finite as
/// `f64` but beyond `f32::MAX`, e.g. `1e300`): checked at the field, so that the error can
/// name the file and the place rather than surface later as an anonymous non-finite value.
pub(crate) fn to_f32(v: f64) -> Option<f32> {
    let x = v as f32;
    x.is_finite().then_some(x)
}

/// A frame rate `1 / seconds` or `fps` as `f32`, when it is usable after the conversion
/// ([`crate::interaction::is_usable_fps`]: `Interaction` refuses any other, so readers
/// refuse it where the file says it and name the place).
pub(crate) fn fps_f32(fps: f64) -> Option<f32> {
    to_f32(fps).filter(|f| crate::interaction::is_usable_fps(*f))
}

pub(crate) fn parse_json(path: &Path, text: &str) -> Result<serde_json::Value> {
    serde_json::from_str(text).map_err(|e| {
        Error::format(
            path,
            format!("line {}, column {}", e.line(), e.column()),
            format!(
                "invalid JSON: {e}{}",
                non_json_number(text, e.line(), e.column())
            ),
        )
    })
}

/// What Python's `json.dump` writes for a missing or infinite value (`NaN`, `Infinity`,
/// `-Infinity`), when a JSON error is at one of them: JSON has no such number, and "expected
/// value" alone does not say so.
fn non_json_number(text: &str, line: usize, column: usize) -> String {
    let Some(at) = text.lines().nth(line.saturating_sub(1)) else {
        return String::new();
    };
    // serde_json's column points at, or just past, the offending character: the token
    // around it is the letters and sign before it and the letters after.
    let end = at
        .char_indices()
        .nth(column.saturating_sub(1))
        .map_or(at.len(), |(i, _)| i);
    let word = |c: char| c.is_ascii_alphabetic() || c == '-';
    let start = at[..end].trim_end_matches(word).len();
    let token: String = at[start..].chars().take_while(|c| word(*c)).collect();
    match token.trim_start_matches('-') {
        "NaN" | "Infinity" => format!(
            " ({token} is not a JSON number: the file holds NaN or infinite coordinates, and \
             every coordinate must be a finite number)"
        ),
        _ => String::new(),
    }
}

/// Parses one finite number of a text field.
pub(crate) fn parse_number(path: &Path, line: usize, field: usize, text: &str) -> Result<f64> {
    let t = text.trim();
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(Error::format(
            path,
            format!("line {line}, field {field}"),
            format!("expected a finite number, got '{t}'"),
        )),
        // A tab inside a field: the whole line is one field of a tab-separated file.
        Err(_) if t.contains('\t') => Err(Error::format(
            path,
            format!("line {line}, field {field}"),
            format!(
                "expected a number, got tab-separated values ('{}…'): this format is \
                 comma-separated",
                t.chars().take(40).collect::<String>()
            ),
        )),
        Err(_) => Err(Error::format(
            path,
            format!("line {line}, field {field}"),
            format!("expected a number, got '{t}'"),
        )),
    }
}

/// A proper rotation that takes a native frame with the given up axis (`axis` 0/1/2 = X/Y/Z,
/// `positive` its sign) to the canonical Z-up frame. Rows are the canonical axes.
pub(crate) fn up_to_z(axis: usize, positive: bool) -> [[f64; 3]; 3] {
    match (axis, positive) {
        (2, true) => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        (2, false) => [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
        // Y up: (x, y, z) -> (x, -z, y), the usual Y-up to Z-up rotation about X.
        (1, true) => [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
        (1, false) => [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]],
        // X up: (x, y, z) -> (-z, y, x).
        (0, true) => [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
        _ => [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]],
    }
}

pub(crate) fn apply(m: &[[f64; 3]; 3], p: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * p[0] + m[0][1] * p[1] + m[0][2] * p[2],
        m[1][0] * p[0] + m[1][1] * p[1] + m[1][2] * p[2],
        m[2][0] * p[0] + m[2][1] * p[1] + m[2][2] * p[2],
    ]
}

/// Sum over frames and joints of the distance each joint travels (`[T, J, 3]`).
pub(crate) fn travel(motion: &ndarray::Array3<f32>) -> f64 {
    let (t, j, _) = motion.dim();
    let mut total = 0.0f64;
    for f in 1..t {
        for k in 0..j {
            let mut d2 = 0.0f64;
            for c in 0..3 {
                let d = f64::from(motion[[f, k, c]] - motion[[f - 1, k, c]]);
                d2 += d * d;
            }
            total += d2.sqrt();
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "topoformer-core-datasets-{}-{name}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// An SBU `skeleton_pos.txt` of `frames` lines; `cell` replaces field 5 of line 2.
    fn sbu_text(frames: usize, cell: Option<&str>) -> String {
        let mut text = String::new();
        for f in 0..frames {
            let mut fields = vec![(f + 1).to_string()];
            for k in 0..sbu::FIELDS - 1 {
                fields.push(format!("{:.3}", 0.3 + 0.004 * k as f64 + 0.001 * f as f64));
            }
            if f == 1 {
                if let Some(c) = cell {
                    fields[4] = c.to_string();
                }
            }
            text.push_str(&fields.join(","));
            text.push('\n');
        }
        text
    }

    fn interchange_value() -> serde_json::Value {
        let text = interchange::to_string(&synthetic::handshake().unwrap()).unwrap();
        serde_json::from_str(&text).unwrap()
    }

    #[test]
    fn a_leading_byte_order_mark_is_not_part_of_the_text() {
        let dir = scratch("bom");
        let sbu_dir = dir.join("sbu");
        std::fs::create_dir_all(&sbu_dir).unwrap();
        let sbu_path = sbu_dir.join(sbu::FILE_NAME);
        std::fs::write(&sbu_path, format!("\u{feff}{}", sbu_text(3, None))).unwrap();
        assert_eq!(read(&sbu_path, None).unwrap().frames(), 3);

        let json_path = dir.join("take.json");
        std::fs::write(&json_path, format!("\u{feff}{}", interchange_value())).unwrap();
        assert!(read(&json_path, None).is_ok());
        // An unknown extension is sniffed after the mark too.
        let sniffed = dir.join("take.data");
        std::fs::write(&sniffed, format!("\u{feff}{}", interchange_value())).unwrap();
        assert_eq!(Format::detect(&sniffed).unwrap(), Format::Interchange);
        // Only a leading mark is dropped.
        assert_eq!(read_text(&json_path).unwrap().chars().next(), Some('{'));
    }

    #[test]
    fn numbers_beyond_f32_are_refused_at_their_field() {
        let path = Path::new("s01s02/05/001/skeleton_pos.txt");
        let err = sbu::parse(path, &sbu_text(3, Some("1e300")), None, "", "")
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("s01s02/05/001/skeleton_pos.txt: line 2, fields "),
            "{err}"
        );
        assert!(err.contains("1e300"), "{err}");

        let path = Path::new("big.json");
        let mut value = interchange_value();
        value["leader"][3][4][1] = serde_json::json!(1e39);
        let err = interchange::from_value(path, &value)
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("big.json: key leader[3][4][1]: "), "{err}");
        for fps in [1e300, 1e-50] {
            let mut value = interchange_value();
            value["fps"] = serde_json::json!(fps);
            let err = interchange::from_value(path, &value)
                .unwrap_err()
                .to_string();
            assert!(err.starts_with("big.json: key fps: "), "{fps}: {err}");
        }

        let path = Path::new("Grab 7.json");
        let person: Vec<Vec<[f64; 3]>> = (0..3)
            .map(|t| {
                (0..25)
                    .map(|j| [0.01 * j as f64, 0.02 * t as f64, 1.0 + 0.03 * j as f64])
                    .collect()
            })
            .collect();
        let mut value = serde_json::json!({ chi3d::KEY: [person.clone(), person] });
        value[chi3d::KEY][0][2][7][0] = serde_json::json!(1e300);
        let err = chi3d::from_value(path, &value, "Grab", "")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            err.starts_with(&format!("Grab 7.json: key {}[0][2][7][0]: ", chi3d::KEY)),
            "{err}"
        );
    }
}
