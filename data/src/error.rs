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
}

/// `Result` with the crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
