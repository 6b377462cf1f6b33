//! Training of the SLR networks on CPU or GPU (Burn, backend chosen by the `Device`): the
//! official stages (1: fluid branch, 2: background, 3: joint with alpha), their losses
//! (L1, perceptual, hinge GAN with feature matching, the alpha terms), two Adam optimisers
//! with PyTorch's arithmetic, atomic checkpoints under the official keys, exact resume,
//! validation on held-out clips, JSONL logs and PNG plots.
#![warn(missing_docs)]

mod adam;
mod batches;
pub mod bench;
mod collective;
mod config;
mod error;
mod init;
pub mod loader;
mod logs;
pub mod losses;
mod memory;
mod options;
pub mod plot;
mod report;
mod run;
pub mod run_dir;
mod setup;
mod stage;
mod step;
mod trainer;
mod validation;

pub use adam::Adam;
pub use collective::{GradientSum, all_reduce};
pub use config::{NetworkSizes, PerceptualNet, RANDOM_PERCEPTUAL, RunInputs, Stage, TrainConfig};
pub use error::{Error, Result};
pub use init::merge_checkpoints;
pub use loader::{Batch, ClipCache, Loader, LoaderOptions, collate, make_item};
pub use memory::{keep_freed_memory, release_freed_memory};
pub use options::{Summary, TrainOptions};
pub use trainer::train;
