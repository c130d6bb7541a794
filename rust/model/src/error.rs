//! Errors of the model crate.

use std::path::PathBuf;

/// Everything that can go wrong in the model crate.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// An error from the core (I/O, formats, shapes).
    #[error(transparent)]
    Core(#[from] topoformer_core::Error),
    /// Invalid input data.
    #[error("invalid input: {0}")]
    Input(String),
    /// Invalid model or training configuration.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A checkpoint that cannot be used.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A training run's resume state (`<stem>.state/`, what `--resume` continues from)
    /// that cannot be used: no checkpoint, so not called one.
    #[error("resume state {path}: {message}")]
    ResumeState {
        /// The file (`state.json`, or a weights file it names).
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// File-system failure.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A prediction stopped by its progress callback ([`crate::predictor::Progress`]).
    #[error("prediction stopped after {done} of {total} windows")]
    Stopped {
        /// Windows predicted before the stop.
        done: usize,
        /// Windows in all.
        total: usize,
    },
    /// A class label the model does not know.
    #[error("unknown action {action:?}; the model knows {known:?}")]
    UnknownAction {
        /// What was asked for.
        action: String,
        /// The model's labels.
        known: Vec<String>,
    },
}

impl ModelError {
    /// A checkpoint error.
    pub fn checkpoint(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        ModelError::Checkpoint {
            path: path.into(),
            message: message.into(),
        }
    }

    /// A resume-state error.
    pub fn resume_state(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        ModelError::ResumeState {
            path: path.into(),
            message: message.into(),
        }
    }

    /// An I/O error.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        ModelError::Io {
            path: path.into(),
            source,
        }
    }
}

/// Result alias.
pub type Result<T> = std::result::Result<T, ModelError>;
