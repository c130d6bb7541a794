//! The core's typed errors. Every message names the file and the place where it can.

use std::path::PathBuf;

use crate::skeleton::Axis;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file whose content does not follow its format. `location` is e.g. `line 12, field 7`
    /// or `key joints3d_25`.
    #[error("{}: {location}: {message}", path.display())]
    Format {
        path: PathBuf,
        location: String,
        message: String,
    },
    /// An output whose folder cannot be created because `file`, on its way, is a file (one
    /// message for every writer and front end).
    #[error("cannot create the folder of {}: {} is a file", path.display(), file.display())]
    UnderFile { path: PathBuf, file: PathBuf },
    /// A BVH person whose standing height, as read, is not a person's: a unit or up-axis
    /// mistake (`datasets::bvh`). `message` says what was found and which reading fits, in
    /// words; `fits` is that reading as values, so that each front end can add how to set
    /// it in its own terms (CLI flags, Python keywords, the import dialog's settings).
    #[error("{}: skeleton {}: {message}", path.display(), skeleton + 1)]
    BvhHeight {
        path: PathBuf,
        /// 0-based, in the file's order of ROOTs.
        skeleton: usize,
        message: String,
        fits: BvhFit,
    },
    /// Arrays whose shapes do not fit together.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// NaN or infinity where a finite number is required.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// Any other invalid argument.
    #[error("{0}")]
    InvalidInput(String),
    /// A problem with what a file holds that is found only once it is read (by
    /// `Interaction::validate`: shapes, non-finite or out-of-range coordinates, the frame
    /// rate), with the file named: the inner message names the array, frame and joint.
    #[error("{}: {source}", path.display())]
    InFile {
        path: PathBuf,
        #[source]
        source: Box<Error>,
    },
    /// A resampling whose output would be degenerate (under 2 frames) or too large to
    /// allocate safely (`features::resample`). `resulting` is the frame count it would give.
    #[error(
        "resampling {frames} frames from {from_fps} to {to_fps} fps would give {} {}: {reason}",
        frame_count(*.resulting),
        if *.resulting == 1.0 { "frame" } else { "frames" }
    )]
    Resample {
        frames: usize,
        from_fps: f32,
        to_fps: f32,
        resulting: f64,
        reason: String,
    },
}

/// A BVH reading under which a person read with the wrong one would have a person's
/// height ([`Error::BvhHeight`]): the up axis, and the unit (metres per file unit) when one
/// of the common units fits (`None`: none does; the axis is then the one the body is
/// longest along).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BvhFit {
    pub up: Axis,
    pub unit_to_metres: Option<f64>,
}

/// A frame count for a message: exact while it reads easily, then in scientific notation
/// (`8.1e9`) so an absurd count stays short.
pub(crate) fn frame_count(n: f64) -> String {
    if n < 1e9 {
        format!("{n:.0}")
    } else {
        format!("{n:.2e}")
    }
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// The reading that fits, if this is (or wraps) a BVH height error.
    pub fn bvh_fit(&self) -> Option<BvhFit> {
        match self {
            Error::BvhHeight { fits, .. } => Some(*fits),
            Error::InFile { source, .. } => source.bvh_fit(),
            _ => None,
        }
    }

    /// This error with `path` named, unless it names a file already.
    pub fn in_file(self, path: impl Into<PathBuf>) -> Self {
        match self {
            Error::Io { .. }
            | Error::Format { .. }
            | Error::InFile { .. }
            | Error::BvhHeight { .. }
            | Error::UnderFile { .. } => self,
            other => Error::InFile {
                path: path.into(),
                source: Box::new(other),
            },
        }
    }

    pub fn format(
        path: impl Into<PathBuf>,
        location: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::Format {
            path: path.into(),
            location: location.into(),
            message: message.into(),
        }
    }
}
