//! RAFT's correlation lookup: for every pixel, the `(2r + 1)^2` window of each pyramid level
//! around its current match, sampled bilinearly with zeros outside the level
//! (`grid_sample(bilinear, align_corners = True, padding_mode = zeros)` at integer offsets).

use rayon::prelude::*;

/// One level of the pyramid: `[n, h_l w_l]` row-major (each pixel's correlation with every
/// pixel of the level), and `[h_l, w_l]`.
pub type Level<'a> = (&'a [f32], [usize; 2]);

/// The features around `(x, y)` (each of the `n = b h w` pixels' match, in level-0 pixels):
/// `[b, levels (2r + 1)^2, h, w]` row-major, where channel `l (2r + 1)^2 + i (2r + 1) + j` of a
/// pixel is level `l` sampled at `(x / 2^l + i - r, y / 2^l + j - r)`.
///
/// # Panics
/// If `x` or `y` does not hold `b h w` values, or a level not `b h w` rows.
pub fn lookup(
    levels: &[Level],
    x: &[f32],
    y: &[f32],
    radius: usize,
    [b, h, w]: [usize; 3],
) -> Vec<f32> {
    let n = b * h * w;
    assert!(x.len() == n && y.len() == n, "lookup: {n} coordinates");
    let side = 2 * radius + 1;
    let per_level = side * side;
    let k = levels.len() * per_level;
    for (l, (volume, [hl, wl])) in levels.iter().enumerate() {
        assert_eq!(volume.len(), n * hl * wl, "lookup: level {l}");
    }
    // Pixel-major first (each task writes its own row), then to channel-major. (Blocks of 16
    // pixels written out channel-major from each task instead came out 7% slower.)
    let patch_side = side + 1;
    let mut rows = vec![0f32; n * k];
    rows.par_chunks_mut(k.max(1)).enumerate().for_each_init(
        || vec![0f32; patch_side * patch_side],
        |patch, (p, row)| sample_pixel(levels, [x[p], y[p]], p, radius, patch, row),
    );
    let hw = h * w;
    let mut out = vec![0f32; n * k];
    out.par_chunks_mut(hw.max(1))
        .enumerate()
        .for_each(|(bc, dst)| {
            let (bi, ch) = (bc / k, bc % k);
            for (q, d) in dst.iter_mut().enumerate() {
                *d = rows[(bi * hw + q) * k + ch];
            }
        });
    out
}

/// Pixel `p`'s `levels (2r + 1)^2` samples around its match `(x, y)` into `row`; `patch` is
/// scratch of `(2r + 2)^2` values.
fn sample_pixel(
    levels: &[Level],
    [x, y]: [f32; 2],
    p: usize,
    radius: usize,
    patch: &mut [f32],
    row: &mut [f32],
) {
    let side = 2 * radius + 1;
    let (patch_side, per_level) = (side + 1, side * side);
    for (l, (volume, [hl, wl])) in levels.iter().enumerate() {
        let plane = &volume[p * hl * wl..(p + 1) * hl * wl];
        let scale = 1.0 / (1u64 << l) as f32;
        let (cx, cy) = (x * scale, y * scale);
        let (x0, y0) = (cx.floor(), cy.floor());
        let (fx, fy) = (cx - x0, cy - y0);
        // The (2r + 2)^2 values the window's samples mix, x-major (`patch[a (2r + 2) + c]` at
        // column x0 - r + a, row y0 - r + c), zeros outside: each read once, not four times
        // behind a bounds check.
        let (px0, py0) = (x0 as i64 - radius as i64, y0 as i64 - radius as i64);
        for c in 0..patch_side {
            let py = py0 + c as i64;
            let inside_row = py >= 0 && (py as usize) < *hl;
            for a in 0..patch_side {
                let px = px0 + a as i64;
                patch[a * patch_side + c] = if inside_row && px >= 0 && (px as usize) < *wl {
                    plane[py as usize * wl + px as usize]
                } else {
                    0.0
                };
            }
        }
        mix_window(
            patch,
            side,
            [fx, fy],
            &mut row[l * per_level..(l + 1) * per_level],
        );
    }
}

widest! {
    /// `out [side, side]` (x offset major) = the bilinear samples at fractions `(fx, fy)` of
    /// the window in `patch [side + 1, side + 1]` (x-major), each a mix of its four neighbours.
    fn mix_window(patch: &[f32], side: usize, frac: [f32; 2], out: &mut [f32]) {
        let ([fx, fy], n) = (frac, side + 1);
        let (gx, gy) = (1.0 - fx, 1.0 - fy);
        let weights = [gx * gy, fx * gy, gx * fy, fx * fy];
        for (i, dst) in out.chunks_exact_mut(side).enumerate() {
            let (a, b) = (&patch[i * n..(i + 1) * n], &patch[(i + 1) * n..(i + 2) * n]);
            for (j, d) in dst.iter_mut().enumerate() {
                *d = a[j] * weights[0] + b[j] * weights[1] + a[j + 1] * weights[2]
                    + b[j + 1] * weights[3];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::values;

    #[test]
    fn a_sample_is_the_bilinear_mix_of_its_four_neighbours_with_zeros_outside() {
        let (b, h, w, r) = (1, 3, 4, 1);
        let n = b * h * w;
        let l0 = values(n * h * w, 5);
        let (hl, wl) = (1, 2);
        let l1 = values(n * hl * wl, 6);
        let levels: Vec<Level> = vec![(&l0, [h, w]), (&l1, [hl, wl])];
        let x: Vec<f32> = (0..n)
            .map(|p| (p % w) as f32 + 0.25 * (p % 3) as f32 - 0.6)
            .collect();
        let y: Vec<f32> = (0..n).map(|p| (p / w) as f32 + 0.3).collect();
        let out = lookup(&levels, &x, &y, r, [b, h, w]);
        let k = 2 * 9;
        for p in 0..n {
            for (l, (vol, [lh, lw])) in levels.iter().enumerate() {
                let s = 1.0 / (1u64 << l) as f64;
                let (cx, cy) = (x[p] as f64 * s, y[p] as f64 * s);
                let v = |px: f64, py: f64| -> f64 {
                    if px < 0.0 || py < 0.0 || px >= *lw as f64 || py >= *lh as f64 {
                        0.0
                    } else {
                        vol[p * lh * lw + py as usize * lw + px as usize] as f64
                    }
                };
                for i in 0..3 {
                    for j in 0..3 {
                        let (sx, sy) = (cx + i as f64 - 1.0, cy + j as f64 - 1.0);
                        let (x0, y0) = (sx.floor(), sy.floor());
                        let (fx, fy) = (sx - x0, sy - y0);
                        let want = v(x0, y0) * (1.0 - fx) * (1.0 - fy)
                            + v(x0 + 1.0, y0) * fx * (1.0 - fy)
                            + v(x0, y0 + 1.0) * (1.0 - fx) * fy
                            + v(x0 + 1.0, y0 + 1.0) * fx * fy;
                        let ch = l * 9 + i * 3 + j;
                        let got = out[ch * h * w + p] as f64;
                        assert!(
                            (got - want).abs() < 1e-6,
                            "{p} {l} {i} {j}: {got} vs {want}"
                        );
                    }
                }
            }
        }
        assert_eq!(out.len(), n * k);
    }
}
