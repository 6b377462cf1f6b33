//! The one error type of the `model` crate.

use std::path::PathBuf;

/// Everything that can go wrong while loading or running a network.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file is not a readable checkpoint.
    #[error("{}: {reason}", path.display())]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A network's configuration file is missing or describes something else.
    #[error("{}: {reason}", path.display())]
    Config {
        /// The file (or folder).
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A network's configuration (widths, layer counts) cannot be built.
    #[error("{network}: {reason}")]
    Architecture {
        /// The network.
        network: String,
        /// What is wrong with its configuration.
        reason: String,
    },
    /// A key the network needs is not in the checkpoint.
    #[error("{}: missing key '{key}'", path.display())]
    MissingKey {
        /// The checkpoint.
        path: PathBuf,
        /// The key, as written in the official checkpoint (without `model.module.`).
        key: String,
    },
    /// A key has another shape than the network's layer.
    #[error("{}: key '{key}' has shape {got:?}, the network expects {expected:?}", path.display())]
    Shape {
        /// The checkpoint.
        path: PathBuf,
        /// The key.
        key: String,
        /// The shape in the checkpoint.
        got: Vec<usize>,
        /// The shape the layer needs.
        expected: Vec<usize>,
    },
    /// An input tensor has the wrong shape.
    #[error("{what}: shape {got:?}, expected {expected}")]
    Input {
        /// Which input.
        what: String,
        /// Its shape.
        got: Vec<usize>,
        /// What was expected, in words.
        expected: String,
    },
    /// The device cannot be used.
    #[error("device '{name}': {reason}")]
    Device {
        /// The name asked for.
        name: String,
        /// Why not.
        reason: String,
    },
}

/// `Result` with the crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
