//! The forward bilinear summation splat on the CPU, one channel plane per task.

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
    let (u, v) = flow.split_at(h * w);
    (0..h * w)
        .into_par_iter()
        .map(|i| {
            let fx = u[i] + (i % w) as f32;
            let fy = v[i] + (i / w) as f32;
            let (x0, y0) = (fx.floor(), fy.floor());
            let (x1, y1) = (x0 + 1.0, y0 + 1.0);
            let corners = [
                (x0, y0, (x1 - fx) * (y1 - fy)),
                (x1, y0, (fx - x0) * (y1 - fy)),
                (x0, y1, (x1 - fx) * (fy - y0)),
                (x1, y1, (fx - x0) * (fy - y0)),
            ];
            corners.map(|(tx, ty, weight)| {
                let inside = tx >= 0.0 && tx < w as f32 && ty >= 0.0 && ty < h as f32;
                if inside {
                    (ty as usize * w + tx as usize, weight)
                } else {
                    (DROPPED, 0.0)
                }
            })
        })
        .collect()
}

/// `values [B, C, H, W]` splatted by `flow [B, 2, H, W]` (pixels), row-major in and out.
pub fn splat_sum(values: &[f32], flow: &[f32], [b, c, h, w]: [usize; 4]) -> Vec<f32> {
    let plane = h * w;
    let mut out = vec![0.0f32; b * c * plane];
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
