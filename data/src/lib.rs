//! Reading the world for slr: real training videos and their labels, in the layouts the
//! community has on disk.
//!
//! - videos through the `ffmpeg`/`ffprobe` executables ([`Video`], [`VideoWriter`]) and frame
//!   folders in pure Rust ([`FrameSource`]); averaged backgrounds;
//! - motion files ([`read_motion`]: Holynski `_motion.pth` = LZ4 frame + a numpy-only
//!   pickle reader (`formats::pickle`), `.flo`, `.npy`);
//! - layouts ([`Dataset`]: Holynski train/validation, CLAW test, plain folders), rock polygons
//!   ([`RockLabels`]) and the official alpha labels ([`alpha_labels`]);
//! - training items ([`make_sample`]: `(s, t, e)` triplets from per-item RNGs, the official
//!   crop/resize/flip, the motion translator's [`online_hints`]) and batches of Burn tensors from worker threads ([`Loader`]);
//! - [`prepare`] (validation, backgrounds, index) and [`synthesize`] (clips with ground truth);
//! - the shared reference folder (`../shared`) of fixtures, weights and sample datasets.
#![warn(missing_docs)]

mod dataset;
mod error;
mod frames;
mod labels;
mod motion;
mod online_hints;
mod prepare;
mod prepared;
mod sampling;
mod shared;
mod synth;
pub mod video;

pub use dataset::{Clip, Dataset, DatasetKind, Frames, Split, read_align, read_string_list};
pub use error::{Error, Result};
pub use frames::{FrameSource, mean_image, read_image};
pub use labels::{ALPHA_IGNORED, RockLabels, alpha_labels, moving_mask};
pub use motion::{parse_motion_pth, read_motion, read_motion_pth};
pub use online_hints::{MAX_HINTS, MOVING_SPEED, online_hints};
pub use prepare::{
    ClipOutcome, Index, IndexEntry, PrepareOptions, PrepareSummary, all_clips, index_path, prepare,
};
pub use prepared::{
    ClipCheck, MIN_CLIP_FRAMES, PreparedIndex, check_clip_header, check_clip_quickly,
};
pub use sampling::{
    Augment, Sample, SampleOptions, clip_motion, item_rng, make_sample, make_sample_with, triplet,
};
pub use shared::{repo_root, shared_dir, shared_path};
pub use synth::{SynthClip, SynthOptions, synthesize};
pub use video::{RgbFrame, Video, VideoInfo, VideoWriter};
