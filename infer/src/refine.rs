//! Refining a hint-derived motion with the motion translator (the official hint pipeline:
//! `x = [RGB in [-1, 1], mask, dense hint]` at `W x W` in, flow at `W x W` out).

use burn::prelude::*;
use model::{MotionTranslator, tensor_from_vec, tensor_to_vec};
use sim::{Mask, MotionField};

use crate::{Error, Result, Still};

/// Runs the translator at `size x size` (a multiple of 256) on the photo, its fluid mask and
/// the dense hint `hint` (pixels per frame at the photo's size). Mask and hint are resized
/// nearest; the hint is scaled per axis to `size` (as the official training feeds it) unless
/// `official_hint_scale`, which keeps the photo's pixel units (as the official test script
/// does). Returns the flow at `size x size`, pixels per frame at that size.
pub fn refine_motion(
    net: &MotionTranslator,
    still: &Still,
    fluid: &Mask,
    hint: &MotionField,
    size: usize,
    official_hint_scale: bool,
    device: &Device,
) -> Result<MotionField> {
    if size == 0 || !size.is_multiple_of(256) {
        return Err(Error::Options(format!(
            "the motion translator needs a working size divisible by 256, got {size}"
        )));
    }
    let (w, h) = (still.width, still.height);
    if (fluid.width(), fluid.height()) != (w, h) || (hint.width(), hint.height()) != (w, h) {
        return Err(Error::Options(format!(
            "mask and hint must be {w}x{h} like the photo"
        )));
    }
    let rgb = still.resized(size, size).tensor(device);
    let mask = fluid.resize_nearest(size, size);
    let mask = tensor_from_vec(
        mask.as_slice()
            .iter()
            .map(|&b| if b { 1.0 } else { 0.0 })
            .collect(),
        [1, 1, size, size],
        device,
    );
    let mut dense = hint.resize_nearest(size, size);
    if official_hint_scale {
        dense.scale(w as f32 / size as f32, h as f32 / size as f32);
    }
    let dense = tensor_from_vec(dense.into_planar(), [1, 2, size, size], device);
    let flow = net.forward(Tensor::cat(vec![rgb, mask, dense], 1))?;
    Ok(MotionField::from_planar(size, size, tensor_to_vec(flow))?)
}
