//! Optical flow between two frames with RAFT ([`model::flow`]), as a [`sim::MotionField`]
//! (forward, pixels, u then v).

use burn::prelude::*;
use image::RgbImage;
use model::flow::Raft;
use sim::MotionField;

use crate::{Error, Result};

/// The forward flow from `a` to `b` after `iters` updates (torchvision's default is 12).
pub fn estimate_flow(
    raft: &Raft,
    a: &RgbImage,
    b: &RgbImage,
    iters: usize,
    device: &Device,
) -> Result<MotionField> {
    if a.dimensions() != b.dimensions() {
        return Err(Error::SizeMismatch {
            a: "the first frame".into(),
            aw: a.width(),
            ah: a.height(),
            b: "the second frame".into(),
            bw: b.width(),
            bh: b.height(),
        });
    }
    let (w, h) = (a.width() as usize, a.height() as usize);
    let data = raft.predict(a.as_raw(), b.as_raw(), [h, w], iters, device)?;
    Ok(MotionField::from_planar(w, h, data)?)
}
