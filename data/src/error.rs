//! The one error type of the `data` crate.

use std::path::PathBuf;

/// Everything that can go wrong while locating or reading data.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The shared reference folder is not where it should be.
    #[error("shared folder not found at {} (set SLR_SHARED to its location)", path.display())]
    SharedMissing {
        /// Where it was looked for.
        path: PathBuf,
    },
    /// A file inside the shared folder is missing.
    #[error("{} is missing from the shared folder", path.display())]
    SharedFileMissing {
        /// The missing file.
        path: PathBuf,
    },
    /// An external program is not installed.
    #[error("{tool} not found: {hint}")]
    ToolMissing {
        /// The program.
        tool: String,
        /// How to get it.
        hint: String,
    },
    /// A video cannot be read or written.
    #[error("{}: {reason}", path.display())]
    Video {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// A data file (motion, flow, labels, list, image) is missing or malformed.
    #[error("{}: {reason}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A dataset folder does not have the expected layout.
    #[error("{}: {reason}", path.display())]
    Layout {
        /// The folder.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
}

impl Error {
    /// A [`Error::File`] error.
    pub fn file(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Self::File {
            path: path.into(),
            reason: reason.into(),
        }
    }
}

/// A file that could not be read or written ([`formats`]) is an [`Error::File`] naming it.
impl From<formats::Error> for Error {
    fn from(e: formats::Error) -> Self {
        let path = match &e {
            formats::Error::Io { path, .. }
            | formats::Error::Format { path, .. }
            | formats::Error::Image { path, .. } => path.clone(),
            formats::Error::Invalid { what, .. } => PathBuf::from(what),
        };
        Self::file(path, e.reason())
    }
}

/// `Result` with the crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
