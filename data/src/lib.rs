//! Reading the world for slr: videos through ffmpeg ([`Video`], [`VideoWriter`]), motion
//! files ([`read_motion`]: Holynski `_motion.pth`, `.flo`, `.npy`), and the
//! shared reference folder (`../shared`) that holds the official fixtures, weights and sample
//! datasets.
#![warn(missing_docs)]

mod error;
mod motion;
pub mod pickle;
mod shared;
pub mod video;

pub use error::{Error, Result};
pub use motion::{parse_motion_pth, read_motion, read_motion_pth};
pub use shared::{shared_dir, shared_for_test, shared_path};
pub use video::{RgbFrame, Video, VideoInfo, VideoWriter};
