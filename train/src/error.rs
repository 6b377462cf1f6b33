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
    /// A motion field problem.
    #[error(transparent)]
    Sim(#[from] sim::Error),
    /// Images, `.npy` arrays, atomic writes.
    #[error(transparent)]
    Format(#[from] formats::Error),
    /// The loader ended before the run did (its workers stopped).
    #[error("the loader stopped at iteration {iteration} of {end}")]
    LoaderStopped {
        /// The last iteration done.
        iteration: usize,
        /// The iteration the run was to reach.
        end: usize,
    },
    /// A data-parallel worker thread panicked (a bug, reported instead of propagated).
    #[error("iteration {iteration}: a data-parallel worker panicked")]
    WorkerPanicked {
        /// The iteration (1-based).
        iteration: usize,
    },
    /// The config is invalid (see [`crate::TrainConfig::check`]).
    #[error("{0}")]
    Config(String),
    /// Training was given a device without autodiff.
    #[error("training needs autodiff devices (e.g. Device::flex().autodiff())")]
    NotAutodiff,
    /// A stage that trains against the averaged background met a clip without one.
    #[error(
        "clip '{clip}' has no averaged background (the {stage} stage trains against it): {hint}"
    )]
    NoBackground {
        /// The clip.
        clip: String,
        /// The stage's name.
        stage: &'static str,
        /// How to make the backgrounds.
        hint: String,
    },
    /// The finetune stage was started without a trained motion translator.
    #[error(
        "the finetune stage needs a trained motion translator: pass its checkpoint (official motion .pth or an `slr train --stage motion` generator.safetensors) in --init, beside the stage-1 checkpoint"
    )]
    NoMotionTranslator,
    /// `--resume` met a run of another stage.
    #[error("{} holds a '{found}' run, not '{expected}'", path.display())]
    StageMismatch {
        /// The run directory.
        path: PathBuf,
        /// The stage of the run it holds.
        found: String,
        /// The stage of the config.
        expected: &'static str,
    },
    /// A stage gave no loss term (a bug).
    #[error("the stage gave no loss term")]
    NoLossTerm,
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
