//! Softmax splatting, "summation" mode (Niklaus & Liu, CVPR 2020; `softsplat.py`), and the
//! SLR composite.

use burn::prelude::*;
use burn::tensor::{IndexingUpdateOp, Int};

/// Forward bilinear splat: every source pixel `(x, y)` adds `values[:, :, y, x]` to the four
/// integer neighbours of `(x + u, y + v)` with the weights
/// `NW = (x0+1-X)(y0+1-Y)`, `NE = (X-x0)(y0+1-Y)`, `SW = (x0+1-X)(Y-y0)`, `SE = (X-x0)(Y-y0)`
/// (f32, `X = x + u`, `x0 = floor(X)`); taps outside the frame are dropped. Differentiable in
/// `values` and `flow` (through the weights).
///
/// # Shapes
/// `values [batch, C, H, W]`, `flow [batch, 2, H, W]` (pixels) `-> [batch, C, H, W]`
pub fn splat_sum(values: Tensor<4>, flow: Tensor<4>) -> Tensor<4> {
    match crate::cpu::splat_sum(&values, &flow) {
        Some(out) => out,
        None => splat_sum_tensor(values, flow),
    }
}

/// [`splat_sum`] written with Burn's tensor operators (what runs off the CPU kernels).
pub(crate) fn splat_sum_tensor(values: Tensor<4>, flow: Tensor<4>) -> Tensor<4> {
    let [b, c, h, w] = values.dims();
    let device = values.device();
    let xs = Tensor::<1, Int>::arange(0..w as i64, &device)
        .float()
        .reshape([1, 1, 1, w]);
    let ys = Tensor::<1, Int>::arange(0..h as i64, &device)
        .float()
        .reshape([1, 1, h, 1]);
    let fx = flow.clone().narrow(1, 0, 1) + xs;
    let fy = flow.narrow(1, 1, 1) + ys;
    let x0 = fx.clone().floor();
    let y0 = fy.clone().floor();
    let (x1, y1) = (x0.clone() + 1.0, y0.clone() + 1.0);
    let corners = [
        (
            x0.clone(),
            y0.clone(),
            (x1.clone() - fx.clone()) * (y1.clone() - fy.clone()),
        ),
        (
            x1.clone(),
            y0.clone(),
            (fx.clone() - x0.clone()) * (y1.clone() - fy.clone()),
        ),
        (
            x0.clone(),
            y1.clone(),
            (x1.clone() - fx.clone()) * (fy.clone() - y0.clone()),
        ),
        (x1, y1, (fx - x0) * (fy - y0)),
    ];
    let flat = values.reshape([b, c, h * w]);
    let mut out = Tensor::<3>::zeros([b, c, h * w], &device);
    for (tx, ty, weight) in corners {
        let inside = tx
            .clone()
            .greater_equal_elem(0.0)
            .bool_and(tx.clone().lower_elem(w as f32))
            .bool_and(ty.clone().greater_equal_elem(0.0))
            .bool_and(ty.clone().lower_elem(h as f32));
        let weight = weight.mask_fill(inside.clone().bool_not(), 0.0);
        let index = (ty * w as f32 + tx)
            .mask_fill(inside.bool_not(), 0.0)
            .int()
            .reshape([b, 1, h * w])
            .expand([b, c, h * w]);
        let contribution = flat.clone() * weight.reshape([b, 1, h * w]);
        out = out.scatter(2, index, contribution, IndexingUpdateOp::Add);
    }
    out.reshape([b, c, h, w])
}

/// The SLR composite `I = (alpha_f I_f + alpha_b I_b) / max(alpha_f + alpha_b, 1e-8)` and the
/// composite fluid alpha `alpha_f / max(alpha_f + alpha_b, 1e-8)`.
///
/// # Shapes
/// `fluid [B, 3, H, W]`, `alpha_f [B, 1, H, W]`, `background [B, 3, H, W]`, `alpha_b [B, 1, H, W]`
/// `-> ([B, 3, H, W], [B, 1, H, W])`
pub fn composite(
    fluid: Tensor<4>,
    alpha_f: Tensor<4>,
    background: Tensor<4>,
    alpha_b: Tensor<4>,
) -> (Tensor<4>, Tensor<4>) {
    let denom = (alpha_f.clone() + alpha_b.clone()).clamp_min(1e-8);
    let image = (fluid * alpha_f.clone() + background * alpha_b) / denom.clone();
    (image, alpha_f / denom)
}
