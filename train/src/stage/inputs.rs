//! The networks' inputs made from a batch: the training triplet with its Euler-integrated
//! displacements, the motion translator's input, and the masks of the alpha labels.

use burn::prelude::*;
use model::{Triplet, tensor_from_vec, tensor_to_vec};
use sim::MotionField;

use crate::Result;
use crate::loader::Batch;

/// The batch as a training triplet, with `D_f = Euler(M, t - s)` and `D_b = Euler(-M, e + 1 - t)`
/// per item (`[B, 2, W, W]`, on the batch's device).
pub(crate) fn triplet(batch: &Batch) -> Result<Triplet> {
    triplet_with(batch, tensor_to_vec(batch.flow.clone()))
}

/// [`triplet`] with the motion `flow` (planar `[B, 2, W, W]`) instead of the batch's.
pub(crate) fn triplet_with(batch: &Batch, flow: Vec<f32>) -> Result<Triplet> {
    let device = &batch.flow.device();
    let [b, _, h, w] = batch.flow.dims();
    let (mut fwd, mut bwd) = (
        Vec::with_capacity(flow.len()),
        Vec::with_capacity(flow.len()),
    );
    for (i, &[s, t, e]) in batch.index.iter().enumerate() {
        let planar = flow[i * 2 * h * w..(i + 1) * 2 * h * w].to_vec();
        let m = MotionField::from_planar(w, h, planar.clone())?;
        let neg = MotionField::from_planar(w, h, planar.iter().map(|v| -v).collect())?;
        fwd.extend_from_slice(sim::euler_displacement(&m, t - s).as_planar());
        bwd.extend_from_slice(sim::euler_displacement(&neg, e + 1 - t).as_planar());
    }
    Ok(Triplet {
        start: batch.frames[0].clone(),
        end: batch.frames[2].clone(),
        disp_fwd: tensor_from_vec(fwd, [b, 2, h, w], device),
        disp_bwd: tensor_from_vec(bwd, [b, 2, h, w], device),
        index: batch.index.clone(),
    })
}

/// Where the fluid moves: `|M| >= 0.1 mean |M|` per item, as the official motion model derives
/// its mask input from the ground-truth motion. `[B, 2, W, W] -> [B, 1, W, W]` in {0, 1}.
fn moving_mask(flow: Tensor<4>) -> Tensor<4> {
    let [b, _, h, w] = flow.dims();
    let speed = flow.powi_scalar(2).sum_dim(1).sqrt();
    let mean = speed
        .clone()
        .reshape([b, h * w])
        .mean_dim(1)
        .reshape([b, 1, 1, 1]);
    speed.greater_equal(mean * 0.1).float()
}

/// The motion translator's input `[I_s in [-1, 1], moving mask, hint]`, `[B, 6, W, W]`.
pub(crate) fn motion_input(batch: &Batch) -> Tensor<4> {
    Tensor::cat(
        vec![
            batch.frames[0].clone(),
            moving_mask(batch.flow.clone()),
            batch.hint.clone(),
        ],
        1,
    )
}

/// Where the official labels say: `(moving, rock and moving)` masks from the alpha labels
/// (1 moving fluid, 0.25 moving rock, 0.5 static).
pub(crate) fn label_masks(label: Tensor<4>) -> (Tensor<4>, Tensor<4>) {
    let moving = (label.clone() - 0.5).abs().greater_elem(0.01).float();
    let rock = (label - 0.25).abs().lower_elem(0.01).float();
    (moving, rock)
}
