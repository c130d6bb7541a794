//! The project's own interchange format (specified in `docs/formats.md`), version 1:
//!
//! ```json
//! {"format": "topoformer-interaction", "version": 1, "layout": "kinect15", "fps": 15.0,
//!  "action": "05-shaking-hands", "source": "synthetic",
//!  "leader": [[[x, y, z], ...], ...], "follower": [[[x, y, z], ...], ...]}
//! ```
//!
//! `leader` and `follower` are `[T][J][3]` in metres, canonical right-handed Z-up frame.

use std::path::Path;

use ndarray::Array3;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::interaction::Interaction;
use crate::skeleton::LayoutId;

use super::{check_label_characters, fps_f32, parse_json, read_text, to_f32};
use crate::files::write_atomic;

/// The value of the `format` key.
pub const FORMAT_NAME: &str = "topoformer-interaction";
/// The message of a JSON document that has no "format" key (see [`is_not_a_take`]).
pub const NOT_A_TAKE: &str =
    "is not an interchange take (no \"format\": \"topoformer-interaction\" key)";

/// Whether `err` is the error of reading a JSON document that is no interchange take at all
/// (no "format" key), e.g. a report saved in a takes folder.
pub fn is_not_a_take(err: &Error) -> bool {
    matches!(err, Error::Format { location, message, .. }
        if location == "top level" && message == NOT_A_TAKE)
}

/// The version this code writes and the only one it reads.
pub const VERSION: u64 = 1;

/// Reads an interchange file.
pub fn read(path: &Path) -> Result<Interaction> {
    let text = read_text(path)?;
    from_str(path, &text)
}

/// Parses interchange JSON text (`path` is used in error messages only).
pub fn from_str(path: &Path, text: &str) -> Result<Interaction> {
    from_value(path, &parse_json(path, text)?)
}

/// Reads an interchange document from parsed JSON (`path` is used in error messages only).
pub fn from_value(path: &Path, value: &serde_json::Value) -> Result<Interaction> {
    let obj = value
        .as_object()
        .ok_or_else(|| Error::format(path, "top level", "expected a JSON object"))?;
    let get = |key: &str| {
        obj.get(key)
            .ok_or_else(|| Error::format(path, format!("key {key}"), "missing"))
    };
    // Another JSON document (an `eval --json` report, a config) has no "format" at all:
    // say what the file is not, rather than only that a key is missing.
    let Some(format) = obj.get("format") else {
        return Err(Error::format(path, "top level", NOT_A_TAKE));
    };
    if format.as_str() != Some(FORMAT_NAME) {
        return Err(Error::format(
            path,
            "key format",
            format!("expected \"{FORMAT_NAME}\", got {format}"),
        ));
    }
    let version = get("version")?;
    match version.as_u64() {
        Some(VERSION) => {}
        Some(v) => {
            return Err(Error::format(
                path,
                "key version",
                format!("unsupported version {v}: this build reads version {VERSION} only"),
            ))
        }
        None => {
            return Err(Error::format(
                path,
                "key version",
                format!("expected an integer, got {version}"),
            ))
        }
    }
    let layout_value = get("layout")?;
    let layout_name = layout_value.as_str().ok_or_else(|| {
        Error::format(
            path,
            "key layout",
            format!("expected a string, got {layout_value}"),
        )
    })?;
    let layout = LayoutId::parse(layout_name)
        .map_err(|e| Error::format(path, "key layout", e.to_string()))?;
    let fps_value = get("fps")?;
    let fps = fps_value.as_f64().and_then(fps_f32).ok_or_else(|| {
        Error::format(
            path,
            "key fps",
            format!(
                "expected a frame rate of at least {} and at most {} fps, got {fps_value}",
                crate::interaction::MIN_FPS,
                crate::interaction::MAX_FPS
            ),
        )
    })?;
    let string = |key: &str| -> Result<String> {
        match obj.get(key) {
            None => Ok(String::new()),
            Some(serde_json::Value::String(s)) => Ok(s.clone()),
            Some(other) => Err(Error::format(
                path,
                format!("key {key}"),
                format!("expected a string, got {other}"),
            )),
        }
    };
    let action = string("action")?;
    check_label_characters(&action)
        .map_err(|e| Error::format(path, "key action", e.to_string()))?;
    let source = string("source")?;
    let joints = layout.layout().joint_count();
    let leader = motion(path, "leader", get("leader")?, joints)?;
    let follower = motion(path, "follower", get("follower")?, joints)?;
    if leader.dim().0 != follower.dim().0 {
        return Err(Error::format(
            path,
            "key follower",
            format!(
                "leader has {} frames, follower {}",
                leader.dim().0,
                follower.dim().0
            ),
        ));
    }
    // What `Interaction` itself refuses (a coordinate beyond ±1e6 m, …) names the array,
    // frame and joint but no file: a takes folder lists such a take among hundreds.
    Interaction::new(layout, fps, action, source, leader, follower).map_err(|e| e.in_file(path))
}

fn motion(path: &Path, key: &str, value: &serde_json::Value, joints: usize) -> Result<Array3<f32>> {
    let frames = value
        .as_array()
        .ok_or_else(|| Error::format(path, format!("key {key}"), "expected an array [T][J][3]"))?;
    if frames.is_empty() {
        return Err(Error::format(path, format!("key {key}"), "no frames"));
    }
    let mut data = Vec::with_capacity(frames.len() * joints * 3);
    for (t, frame) in frames.iter().enumerate() {
        let points = frame
            .as_array()
            .filter(|a| a.len() == joints)
            .ok_or_else(|| {
                Error::format(
                    path,
                    format!("key {key}[{t}]"),
                    format!(
                        "expected an array of {joints} joints (the layout's count), got {}",
                        match frame.as_array() {
                            Some(a) => format!("{} entries", a.len()),
                            None => "a non-array".to_string(),
                        }
                    ),
                )
            })?;
        for (j, p) in points.iter().enumerate() {
            let xyz = p.as_array().filter(|a| a.len() == 3).ok_or_else(|| {
                Error::format(path, format!("key {key}[{t}][{j}]"), "expected [x, y, z]")
            })?;
            for (c, v) in xyz.iter().enumerate() {
                let v = v.as_f64().and_then(to_f32).ok_or_else(|| {
                    Error::format(
                        path,
                        format!("key {key}[{t}][{j}][{c}]"),
                        format!("expected a finite number within the f32 range, got {v}"),
                    )
                })?;
                data.push(v);
            }
        }
    }
    Array3::from_shape_vec((frames.len(), joints, 3), data).map_err(|e| Error::Shape(e.to_string()))
}

#[derive(Serialize)]
struct Document<'a> {
    format: &'static str,
    version: u64,
    layout: LayoutId,
    fps: f32,
    action: &'a str,
    source: &'a str,
    leader: Vec<Vec<[f32; 3]>>,
    follower: Vec<Vec<[f32; 3]>>,
}

fn nested(a: &Array3<f32>) -> Vec<Vec<[f32; 3]>> {
    a.outer_iter()
        .map(|frame| frame.outer_iter().map(|p| [p[0], p[1], p[2]]).collect())
        .collect()
}

/// Serialises an interaction as interchange JSON text (compact, one line).
pub fn to_string(interaction: &Interaction) -> Result<String> {
    interaction.validate()?;
    // Refused on the way out as on the way in: a take written with such a label could not
    // be read back.
    check_label_characters(&interaction.action)?;
    let doc = Document {
        format: FORMAT_NAME,
        version: VERSION,
        layout: interaction.layout,
        fps: interaction.fps,
        action: &interaction.action,
        source: &interaction.source,
        leader: nested(&interaction.leader),
        follower: nested(&interaction.follower),
    };
    serde_json::to_string(&doc).map_err(|e| Error::InvalidInput(format!("serialising: {e}")))
}

/// Writes an interaction to `path` atomically (temporary file in the same folder, then
/// rename).
pub fn write(path: &Path, interaction: &Interaction) -> Result<()> {
    let mut text = to_string(interaction)?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}
