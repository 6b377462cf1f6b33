//! The one error type of the `formats` crate.

use std::path::PathBuf;

/// A file that could not be read, decoded, encoded or written; every variant names it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file was read but its content is not what its format requires.
    #[error("{}: {reason}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// An image could not be decoded or encoded.
    #[error("{}: {source}", path.display())]
    Image {
        /// The file.
        path: PathBuf,
        /// What the image codec said.
        source: image::ImageError,
    },
    /// A path or value the format cannot use (e.g. a path with no file name).
    #[error("{what}: {reason}")]
    Invalid {
        /// The input at fault.
        what: String,
        /// What is wrong with it.
        reason: String,
    },
}

impl Error {
    /// What went wrong without the file name the message starts with (`Io`, `Format`,
    /// `Image`), for callers that name the file themselves; the whole message otherwise.
    pub fn reason(&self) -> String {
        match self {
            Error::Io { source, .. } => source.to_string(),
            Error::Format { reason, .. } => reason.clone(),
            Error::Image { source, .. } => source.to_string(),
            other => other.to_string(),
        }
    }

    /// An [`Error::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// An [`Error::Format`].
    pub fn format(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            reason: reason.into(),
        }
    }

    /// An [`Error::Invalid`].
    pub fn invalid(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            reason: reason.into(),
        }
    }
}

/// `Result` with the crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
