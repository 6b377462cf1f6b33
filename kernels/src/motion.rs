//! Fused eval passes of the motion translator (SPADE U-Net) on the CPU, one channel plane per
//! task:
//! - [`up_cat_relu`]: the decoder's `relu(cat[up(a), up(b)])` (the official upsampling: bilinear
//!   x2 with `align_corners = False` on every channel but channel 3 of each part, nearest on it)
//!   written once, instead of four narrowed copies, two upsamplings, two concatenations and a
//!   ReLU pass; bit-identical to those (the same float operations in the same order).
//! - [`modulate`]: SPADE's `instance_norm(h) * (1 + gamma) + beta` from the fused gamma/beta
//!   convolution's `[B, 2C, H, W]` output: statistics and output in two passes over each plane
//!   while it is in cache, instead of Burn's nine broadcast passes.

use std::mem::MaybeUninit;

use rayon::prelude::*;

/// `relu(cat[up(p) for p in parts])` along the channels: each part `[B, C_i, H, W]` row-major
/// (the same B, H, W), output `[B, sum C_i, 2H, 2W]` row-major.
pub fn up_cat_relu(parts: &[(&[f32], usize)], [b, h, w]: [usize; 3]) -> Vec<f32> {
    let channels: usize = parts.iter().map(|p| p.1).sum();
    let plane = h * w;
    // The source plane and whether it is upsampled nearest, for output plane `k`.
    let source = |k: usize| {
        let (batch, mut c) = (k / channels, k % channels);
        for &(values, ci) in parts {
            if c < ci {
                let start = (batch * ci + c) * plane;
                return (&values[start..start + plane], c == 3);
            }
            c -= ci;
        }
        unreachable!("the output has as many planes as the parts")
    };
    let write = |out: &mut [MaybeUninit<f32>]| {
        out.par_chunks_mut((4 * plane).max(1))
            .enumerate()
            .for_each_init(crate::scratch::scratch, |rows, (k, dst)| {
                let (src, nearest) = source(k);
                if nearest {
                    for i in 0..h {
                        let row = &src[i * w..(i + 1) * w];
                        for half in 0..2 {
                            let o = &mut dst[(2 * i + half) * 2 * w..(2 * i + half + 1) * 2 * w];
                            for j in 0..w {
                                let v = row[j].max(0.0);
                                o[2 * j] = MaybeUninit::new(v);
                                o[2 * j + 1] = MaybeUninit::new(v);
                            }
                        }
                    }
                    return;
                }
                // As `resample::bilinear_up2`, each value then through the ReLU.
                crate::resample::bilinear_up2_plane(src, [h, w], rows.get(2 * plane), dst, true);
            })
    };
    // SAFETY: every output plane's 2H rows of 2W values are written (both branches).
    unsafe { crate::scratch::written_by(b * channels * 4 * plane, write) }
}

/// `instance_norm(h) * (1 + gamma) + beta` (eps 1e-5, biased variance, as
/// `torch.nn.InstanceNorm2d(affine=False)`): `h [B, C, H, W]`, `gamma_beta [B, 2C, H, W]`
/// (gamma in channels `0..C`, beta in `C..2C`), row-major; output `[B, C, H, W]`.
pub fn modulate(h: &[f32], gamma_beta: &[f32], [_, c, hh, ww]: [usize; 4]) -> Vec<f32> {
    let plane = hh * ww;
    let write = |out: &mut [MaybeUninit<f32>]| {
        out.par_chunks_mut(plane.max(1))
            .zip(h.par_chunks(plane.max(1)))
            .enumerate()
            .for_each(|(k, (dst, x))| {
                let (batch, ch) = (k / c, k % c);
                let g = &gamma_beta[(batch * 2 * c + ch) * plane..][..plane];
                let bt = &gamma_beta[(batch * 2 * c + c + ch) * plane..][..plane];
                let (mean, inv) = crate::instance_norm::plane_stats(x, 1e-5);
                for i in 0..plane {
                    dst[i] = MaybeUninit::new((x[i] - mean) * inv * (g[i] + 1.0) + bt[i]);
                }
            })
    };
    // SAFETY: every output plane is written in full.
    unsafe { crate::scratch::written_by(h.len(), write) }
}
