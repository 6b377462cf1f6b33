//! The file formats every slr crate reads and writes, at the bottom of the workspace (no slr
//! crate below it):
//!
//! - [`npy`]: NumPy `.npy` arrays (read as f32 from any numeric dtype, written as `<f4`);
//! - [`pickle`]: a pickle reader that never executes code (numpy arrays, PyTorch checkpoint
//!   metadata);
//! - [`image_io`]: PNG/JPEG decoding with truncated files detected and errors naming the file,
//!   and PNG written atomically;
//! - [`jpeg`] (feature `libjpeg`): JPEG through libjpeg, the pixels PIL gives;
//! - [`atomic`]: writes that never leave a half-written file ([`write_atomic`]).
//!
//! Every error names the file ([`Error`]).
#![warn(missing_docs)]

pub mod atomic;
mod error;
pub mod image_io;
#[cfg(feature = "libjpeg")]
pub mod jpeg;
pub mod npy;
pub mod pickle;

pub use atomic::{write_atomic, write_atomic_with};
pub use error::{Error, Result};
