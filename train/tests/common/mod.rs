//! Helpers shared by the training tests.

use std::path::{Path, PathBuf};

use data::{DatasetKind, PrepareOptions, SynthOptions};

/// Synthetic clips of `photo` in `root` (folder layout) with their averaged backgrounds.
pub fn synth_clips(photo: &image::RgbImage, root: &Path, opts: &SynthOptions) -> PathBuf {
    data::synthesize(photo, root, opts).unwrap();
    data::prepare(
        DatasetKind::Folder,
        root,
        &PrepareOptions::default(),
        |_, _, _, _| {},
    )
    .unwrap();
    root.to_path_buf()
}
