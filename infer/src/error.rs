//! The one error type of the `infer` crate.

use std::path::PathBuf;

/// Everything that can go wrong while animating or evaluating.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A network could not be loaded.
    #[error(transparent)]
    Model(#[from] model::Error),
    /// Motion, masks or flow files.
    #[error(transparent)]
    Sim(#[from] sim::Error),
    /// Images, `.npy` arrays, atomic writes.
    #[error(transparent)]
    Format(#[from] formats::Error),
    /// Videos, datasets, external tools.
    #[error(transparent)]
    Data(#[from] data::Error),
    /// An input file is unusable.
    #[error("{}: {reason}", path.display())]
    Input {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// An output cannot be written.
    #[error("{}: {reason}", path.display())]
    Output {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// Options that do not fit together.
    #[error("{0}")]
    Options(String),
    /// Two images that must have the same size do not.
    #[error("{a} is {aw}x{ah} but {b} is {bw}x{bh}")]
    SizeMismatch {
        /// The first image.
        a: String,
        /// Its width.
        aw: u32,
        /// Its height.
        ah: u32,
        /// The second image.
        b: String,
        /// Its width.
        bw: u32,
        /// Its height.
        bh: u32,
    },
}

/// `Result` with the crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
