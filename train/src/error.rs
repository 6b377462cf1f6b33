//! The one error type of the `train` crate.

use std::path::{Path, PathBuf};

/// Everything that can stop a run.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file (config, checkpoint, run directory) is missing, unreadable or invalid.
    #[error("{}: {reason}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A checkpoint or network problem.
    #[error(transparent)]
    Model(#[from] model::Error),
    /// A dataset problem.
    #[error(transparent)]
    Data(#[from] data::Error),
    /// A loss became NaN or infinite; the last good checkpoint is kept.
    #[error(
        "iteration {iteration}: the loss term '{term}' is {value} (stopped; the last good checkpoint is kept)"
    )]
    NonFinite {
        /// The iteration (1-based).
        iteration: usize,
        /// The loss term.
        term: String,
        /// Its value.
        value: f32,
    },
    /// The options do not fit together.
    #[error("{0}")]
    Usage(String),
}

impl Error {
    /// A [`Error::File`].
    pub fn file(path: &Path, reason: impl std::fmt::Display) -> Self {
        Self::File {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        }
    }
}

/// `Result` with the crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
