//! The bilinear summation splat on the CPU, one channel plane per task, and its gradients.

use rayon::prelude::*;

/// The four taps of one source pixel: target index in the plane ([`DROPPED`] for a tap outside
/// the frame) and weight.
type Taps = [(usize, f32); 4];

/// The index of a tap that lands outside the frame.
const DROPPED: usize = usize::MAX;

/// The taps of every source pixel of one `[2, H, W]` flow, with the same f32 arithmetic as
/// [`crate::splat_sum`]: `X = x + u`, `x0 = floor(X)`, `NW = (x0 + 1 - X)(y0 + 1 - Y)`, ...;
/// taps outside the frame (and every tap of a non-finite target) are dropped.
fn taps(flow: &[f32], h: usize, w: usize) -> Vec<Taps> {
    sloped_taps(flow, h, w)
        .into_iter()
        .map(|t| t.map(|(index, weight, _, _)| (index, weight)))
        .collect()
}

/// `values [B, C, H, W]` splatted by `flow [B, 2, H, W]` (pixels), row-major in and out.
pub fn splat_sum(values: &[f32], flow: &[f32], [b, c, h, w]: [usize; 4]) -> Vec<f32> {
    let plane = h * w;
    let mut out = crate::scratch::zeroed(b * c * plane);
    for (batch, out) in out.chunks_mut(c * plane).enumerate() {
        let taps = taps(&flow[batch * 2 * plane..(batch + 1) * 2 * plane], h, w);
        let src = &values[batch * c * plane..(batch + 1) * c * plane];
        out.par_chunks_mut(plane)
            .zip(src.par_chunks(plane))
            .for_each(|(dst, src)| {
                for (value, taps) in src.iter().zip(&taps) {
                    for &(index, weight) in taps {
                        if index != DROPPED {
                            dst[index] += value * weight;
                        }
                    }
                }
            });
    }
    out
}

/// The taps of every source pixel with the derivatives of their weights with respect to the
/// target position: `(index, weight, d weight / dX, d weight / dY)` (dropped taps have zeros).
fn sloped_taps(flow: &[f32], h: usize, w: usize) -> Vec<[(usize, f32, f32, f32); 4]> {
    let (u, v) = flow.split_at(h * w);
    (0..h * w)
        .into_par_iter()
        .map(|i| {
            let fx = u[i] + (i % w) as f32;
            let fy = v[i] + (i / w) as f32;
            let (x0, y0) = (fx.floor(), fy.floor());
            let (x1, y1) = (x0 + 1.0, y0 + 1.0);
            let corners = [
                (x0, y0, (x1 - fx) * (y1 - fy), -(y1 - fy), -(x1 - fx)),
                (x1, y0, (fx - x0) * (y1 - fy), y1 - fy, -(fx - x0)),
                (x0, y1, (x1 - fx) * (fy - y0), -(fy - y0), x1 - fx),
                (x1, y1, (fx - x0) * (fy - y0), fy - y0, fx - x0),
            ];
            corners.map(|(tx, ty, weight, dx, dy)| {
                let inside = tx >= 0.0 && tx < w as f32 && ty >= 0.0 && ty < h as f32;
                if inside {
                    (ty as usize * w + tx as usize, weight, dx, dy)
                } else {
                    (DROPPED, 0.0, 0.0, 0.0)
                }
            })
        })
        .collect()
}

/// The gradients of [`splat_sum`] from the output gradient `grad`: with respect to `values`
/// (each source pixel gathers the gradient at its taps, weighted) when `values_grad`, and with
/// respect to `flow` (through the taps' weights, summed over the channels in order) when
/// `flow_grad`. Dropped taps contribute nothing.
///
/// # Shapes
/// `values, grad [B, C, H, W]`, `flow [B, 2, H, W]` `-> ([B, C, H, W], [B, 2, H, W])`
/// (empty when not asked for).
pub fn splat_sum_backward(
    values: &[f32],
    flow: &[f32],
    grad: &[f32],
    [b, c, h, w]: [usize; 4],
    values_grad: bool,
    flow_grad: bool,
) -> (Vec<f32>, Vec<f32>) {
    let plane = h * w;
    let mut d_values = crate::scratch::zeroed(if values_grad { b * c * plane } else { 0 });
    let mut d_flow = crate::scratch::zeroed(if flow_grad { b * 2 * plane } else { 0 });
    for batch in 0..b {
        let taps = sloped_taps(&flow[batch * 2 * plane..(batch + 1) * 2 * plane], h, w);
        let src = &values[batch * c * plane..(batch + 1) * c * plane];
        let g = &grad[batch * c * plane..(batch + 1) * c * plane];
        if values_grad {
            d_values[batch * c * plane..(batch + 1) * c * plane]
                .par_chunks_mut(plane)
                .zip(g.par_chunks(plane))
                .for_each(|(dst, g)| {
                    for (d, taps) in dst.iter_mut().zip(&taps) {
                        *d = taps
                            .iter()
                            .filter(|t| t.0 != DROPPED)
                            .map(|&(index, weight, _, _)| g[index] * weight)
                            .sum();
                    }
                });
        }
        if flow_grad {
            const CHUNK: usize = 1024;
            let (du, dv) = d_flow[batch * 2 * plane..(batch + 1) * 2 * plane].split_at_mut(plane);
            du.par_chunks_mut(CHUNK)
                .zip(dv.par_chunks_mut(CHUNK))
                .enumerate()
                .for_each(|(k, (du, dv))| {
                    let p0 = k * CHUNK;
                    let taps = &taps[p0..p0 + du.len()];
                    for ch in 0..c {
                        let s = &src[ch * plane + p0..ch * plane + p0 + du.len()];
                        let g = &g[ch * plane..(ch + 1) * plane];
                        for (((du, dv), taps), &s) in
                            du.iter_mut().zip(dv.iter_mut()).zip(taps).zip(s)
                        {
                            let (mut gx, mut gy) = (0.0f32, 0.0f32);
                            for &(index, _, dx, dy) in taps {
                                if index != DROPPED {
                                    gx += g[index] * dx;
                                    gy += g[index] * dy;
                                }
                            }
                            *du += s * gx;
                            *dv += s * gy;
                        }
                    }
                });
        }
    }
    (d_values, d_flow)
}
