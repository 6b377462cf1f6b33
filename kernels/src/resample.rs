//! Bilinear x2 upsampling (`align_corners = False`) on the CPU, one channel plane per task: a
//! horizontal pass, then a vertical pass over whole rows. The weights and the order of the
//! float operations are those of [`crate::layers::bilinear_up2`] (`0.25 prev + 0.75 x`,
//! `0.75 x + 0.25 next`, edges clamped), so the results are bit-identical to it.

use std::mem::MaybeUninit;

use rayon::prelude::*;

/// `x [B, C, H, W]` row-major `-> [B, C, 2H, 2W]` row-major.
pub fn bilinear_up2(x: &[f32], [_, _, h, w]: [usize; 4]) -> Vec<f32> {
    let write = |out: &mut [MaybeUninit<f32>]| {
        out.par_chunks_mut((4 * h * w).max(1))
            .zip(x.par_chunks((h * w).max(1)))
            .for_each_init(crate::scratch::scratch, |rows, (dst, plane)| {
                bilinear_up2_plane(plane, [h, w], rows.get(2 * h * w), dst, false)
            })
    };
    // SAFETY: each plane's `2H` rows of `2W` are written, and the planes pair up one to one
    // with those of `x`.
    unsafe { crate::scratch::written_by(x.len() * 4, write) }
}

/// One plane `[H, W]` upsampled into `dst [2H, 2W]` (every value written), each output value
/// through a ReLU when `relu`; `rows` is scratch of `2 H W` values.
pub fn bilinear_up2_plane(
    plane: &[f32],
    size: [usize; 2],
    rows: &mut [f32],
    dst: &mut [MaybeUninit<f32>],
    relu: bool,
) {
    if relu {
        up2_plane_relu(plane, size, rows, dst)
    } else {
        up2_plane(plane, size, rows, dst)
    }
}

widest! {
    /// [`bilinear_up2_plane`] without the ReLU.
    fn up2_plane(plane: &[f32], size: [usize; 2], rows: &mut [f32], dst: &mut [MaybeUninit<f32>]) {
        up2_plane_then(plane, size, rows, dst, |v| v)
    }
}

widest! {
    /// [`bilinear_up2_plane`] with the ReLU.
    fn up2_plane_relu(
        plane: &[f32],
        size: [usize; 2],
        rows: &mut [f32],
        dst: &mut [MaybeUninit<f32>],
    ) {
        up2_plane_then(plane, size, rows, dst, |v: f32| v.max(0.0))
    }
}

/// [`bilinear_up2_plane`] with each output value passed through `then`.
#[inline(always)]
fn up2_plane_then(
    plane: &[f32],
    [h, w]: [usize; 2],
    rows: &mut [f32],
    dst: &mut [MaybeUninit<f32>],
    then: impl Fn(f32) -> f32,
) {
    // Horizontal: rows [H, 2W]; the two edge columns clamped, the columns between them
    // without clamps, so that their loop vectorises.
    for (src, row) in plane.chunks_exact(w).zip(rows.chunks_exact_mut(2 * w)) {
        let (pairs, _) = row.as_chunks_mut::<2>();
        let edge = |j: usize| {
            let (prev, next) = (src[j.saturating_sub(1)], src[(j + 1).min(w - 1)]);
            [prev * 0.25 + src[j] * 0.75, src[j] * 0.75 + next * 0.25]
        };
        pairs[0] = edge(0);
        if w > 1 {
            pairs[w - 1] = edge(w - 1);
        }
        if w > 2 {
            let inner = &mut pairs[1..w - 1];
            let (prev, cur, next) = (&src[..w - 2], &src[1..w - 1], &src[2..]);
            for j in 0..w - 2 {
                inner[j] = [
                    prev[j] * 0.25 + cur[j] * 0.75,
                    cur[j] * 0.75 + next[j] * 0.25,
                ];
            }
        }
    }
    // Vertical: output rows 2i and 2i + 1 from rows i - 1, i, i + 1 (clamped).
    let row = |i: usize| &rows[i * 2 * w..(i + 1) * 2 * w];
    for i in 0..h {
        let (prev, cur, next) = (row(i.saturating_sub(1)), row(i), row((i + 1).min(h - 1)));
        let (even, odd) = dst[2 * i * 2 * w..(2 * i + 2) * 2 * w].split_at_mut(2 * w);
        for k in 0..2 * w {
            even[k] = MaybeUninit::new(then(prev[k] * 0.25 + cur[k] * 0.75));
            odd[k] = MaybeUninit::new(then(cur[k] * 0.75 + next[k] * 0.25));
        }
    }
}

/// The gradient of [`bilinear_up2`] with respect to its input: the adjoints of its two passes
/// (vertical, then horizontal), each output gradient sent back to the two values it mixed.
///
/// `grad [B, C, 2H, 2W]` row-major `-> [B, C, H, W]` row-major.
pub fn bilinear_up2_backward(grad: &[f32], [_, _, h, w]: [usize; 4]) -> Vec<f32> {
    let write = |gx: &mut [MaybeUninit<f32>]| {
        gx.par_chunks_mut((h * w).max(1))
            .zip(grad.par_chunks((4 * h * w).max(1)))
            .for_each_init(crate::scratch::scratch, |rows, (dst, g)| {
                // Vertical: rows [H, 2W].
                let rows = rows.get(2 * h * w);
                rows.fill(0.0);
                let w2 = 2 * w;
                for i in 0..h {
                    let (even, odd) = (
                        &g[2 * i * w2..(2 * i + 1) * w2],
                        &g[(2 * i + 1) * w2..(2 * i + 2) * w2],
                    );
                    let (prev, next) = (i.saturating_sub(1), (i + 1).min(h - 1));
                    for k in 0..w2 {
                        rows[i * w2 + k] += (even[k] + odd[k]) * 0.75;
                        rows[prev * w2 + k] += even[k] * 0.25;
                        rows[next * w2 + k] += odd[k] * 0.25;
                    }
                }
                // Horizontal.
                for (row, out) in rows.chunks_exact(w2).zip(dst.chunks_exact_mut(w)) {
                    let out = crate::scratch::filled(out, 0.0);
                    for j in 0..w {
                        let (even, odd) = (row[2 * j], row[2 * j + 1]);
                        out[j] += (even + odd) * 0.75;
                        out[j.saturating_sub(1)] += even * 0.25;
                        out[(j + 1).min(w - 1)] += odd * 0.25;
                    }
                }
            })
    };
    // SAFETY: every row of every plane is filled before it is added into, and the planes pair
    // up one to one with those of `grad`.
    unsafe { crate::scratch::written_by(grad.len() / 4, write) }
}
