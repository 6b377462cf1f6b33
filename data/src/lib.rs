//! Reading the world for slr: for now, locating the shared reference folder (`../shared`)
//! that holds the official fixtures, weights and sample datasets.
#![warn(missing_docs)]

mod error;
mod shared;

pub use error::{Error, Result};
pub use shared::{shared_dir, shared_for_test, shared_path};
