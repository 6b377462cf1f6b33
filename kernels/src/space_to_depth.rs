//! A strided convolution as a stride-1 one, so that Winograd's forms can take it: with stride
//! `s`, the input's `s x s` phases become channels (`C_in s^2` of them, the image `s` times
//! smaller each way) and the `k x k` kernel a `ceil(k / s)` one over them, zero past `k`. The
//! LPIPS AlexNet's conv1 (11x11, stride 4, 3 channels) becomes a 3x3 convolution of 48
//! channels, which F(4x4, 3x3) computes with 36 multiplications per 16 outputs and channel pair
//! where the strided one needs 121 per output (144 with the kernel's zero rim): ~3.4x fewer.
//!
//! `out[b, co, oy, ox] = sum_{c, ky, kx} w[co, c, ky, kx] xp[b, c, s oy + ky, s ox + kx]` with
//! `ky = s a + r` is `sum_{c, r, q, a, e} w'[co, (c s + r) s + q, a, e] S[b, (c s + r) s + q,
//! oy + a, ox + e]`, where `S[.., (c s + r) s + q, i, j] = xp[.., c, s i + r, s j + q]` (`xp` the
//! zero-padded input) and `w'[.., (c s + r) s + q, a, e] = w[.., c, s a + r, s e + q]`.

use rayon::prelude::*;

use crate::shape::ConvShape;

/// The stride-1 convolution that computes `shape` on its space-to-depth input: kernel
/// `ceil(k / s)` each way, no padding, `C_in s_h s_w` channels; `None` for stride 1, dilation,
/// or a kernel whose reduced form is not 3x3 (the only one this gains on: Winograd's).
pub fn reduced(shape: &ConvShape) -> Option<ConvShape> {
    let [batch, c_in, ..] = shape.input;
    let [sh, sw] = shape.stride;
    let [_, _, oh, ow] = shape.output()?;
    let kernel = [shape.kernel[0].div_ceil(sh), shape.kernel[1].div_ceil(sw)];
    (shape.stride != [1, 1] && shape.dilation == [1, 1] && kernel == [3, 3]).then_some(ConvShape {
        input: [batch, c_in * sh * sw, oh + 2, ow + 2],
        c_out: shape.c_out,
        kernel,
        stride: [1, 1],
        padding: [0, 0],
        dilation: [1, 1],
    })
}

/// `S`, the phases of the zero-padded input as channels, for `reduced = reduced(shape)`.
///
/// # Shapes
/// `x [B, C_in, H, W]` -> `[B, C_in s_h s_w, OH + 2, OW + 2]`, row-major.
pub fn input(x: &[f32], shape: &ConvShape, reduced: &ConvShape) -> Vec<f32> {
    let [_, c_in, h, w] = shape.input;
    let ([sh, sw], [ph, pw]) = (shape.stride, shape.padding);
    let [batch, channels, hs, ws] = reduced.input;
    let mut s = vec![0.0f32; batch * channels * hs * ws];
    s.par_chunks_mut(hs * ws)
        .enumerate()
        .for_each(|(plane, dst)| {
            let (b, ch) = (plane / channels, plane % channels);
            let (c, r, q) = (ch / (sh * sw), ch / sw % sh, ch % sw);
            let src = &x[(b * c_in + c) * h * w..(b * c_in + c + 1) * h * w];
            for (i, row) in dst.chunks_exact_mut(ws).enumerate() {
                // Padded row s_h i + r is input row s_h i + r - p_h.
                let Some(y) = (sh * i + r).checked_sub(ph).filter(|&y| y < h) else {
                    continue;
                };
                let line = &src[y * w..(y + 1) * w];
                // Columns j whose padded column s_w j + q is an input column.
                let lo = pw.saturating_sub(q).div_ceil(sw);
                let hi = (w + pw).saturating_sub(q).div_ceil(sw).min(ws);
                for (j, v) in row.iter_mut().enumerate().take(hi).skip(lo) {
                    *v = line[sw * j + q - pw];
                }
            }
        });
    s
}

/// `w'`, the kernel over the phases, zero where `s a + r` or `s e + q` passes the kernel.
///
/// # Shapes
/// `weight [C_out, C_in, kh, kw]` -> `[C_out, C_in s_h s_w, 3, 3]`, row-major.
pub fn weight(weight: &[f32], shape: &ConvShape, reduced: &ConvShape) -> Vec<f32> {
    let [kh, kw] = shape.kernel;
    let [sh, sw] = shape.stride;
    let [rh, rw] = reduced.kernel;
    let channels = reduced.input[1];
    let mut out = vec![0.0f32; shape.c_out * channels * rh * rw];
    for (i, v) in out.iter_mut().enumerate() {
        let (e, a) = (i % rw, i / rw % rh);
        let ch = i / (rh * rw) % channels;
        let co = i / (rh * rw * channels);
        let (c, r, q) = (ch / (sh * sw), ch / sw % sh, ch % sw);
        let (ky, kx) = (sh * a + r, sw * e + q);
        if ky < kh && kx < kw {
            *v = weight[((co * shape.input[1] + c) * kh + ky) * kw + kx];
        }
    }
    out
}
