//! The one error type of the `sim` crate.

use std::path::PathBuf;

/// Everything that can go wrong while reading inputs or simulating motion.
///
/// Each variant names the file or argument at fault, so that a caller can print it as one line.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read, decoded or written ([`formats::Error`]: it names the file).
    #[error(transparent)]
    File(#[from] formats::Error),
    /// Two inputs that must have the same size do not.
    #[error("{what} is {got_w}x{got_h} but must be {want_w}x{want_h}")]
    SizeMismatch {
        /// The input at fault (usually its file name).
        what: String,
        /// Its width in pixels.
        got_w: usize,
        /// Its height in pixels.
        got_h: usize,
        /// The expected width in pixels.
        want_w: usize,
        /// The expected height in pixels.
        want_h: usize,
    },
    /// An input has the right format but a value the computation cannot use.
    #[error("{what}: {reason}")]
    Invalid {
        /// The input at fault (a file name or an option).
        what: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The mesh could not be built from the fluid region.
    #[error("mesh: {0}")]
    Mesh(String),
    /// The sparse pressure system could not be factorised.
    #[error("pressure solve: {0}")]
    Solver(String),
}

impl Error {
    /// What went wrong without the file name the message starts with (see
    /// [`formats::Error::reason`]), for callers that name the file themselves; the whole
    /// message otherwise.
    pub fn reason(&self) -> String {
        match self {
            Error::File(e) => e.reason(),
            other => other.to_string(),
        }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::File(formats::Error::io(path, source))
    }

    pub(crate) fn format(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Error::File(formats::Error::format(path, reason))
    }

    pub(crate) fn invalid(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            reason: reason.into(),
        }
    }
}

/// `Result` with the crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
