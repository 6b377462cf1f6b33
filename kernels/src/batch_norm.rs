//! The kernels of training-mode NoiseBN (batch statistics, a gain and a bias per sample and
//! channel), optionally followed by a ReLU; `model` makes them one operation of Burn's
//! autodiff graph.
//!
//! `y = relu((x - mean_c) s_c g_bc + beta_bc)` with `s_c = 1 / sqrt(var_c + eps)`,
//! `mean_c = sum x / n_c`, `var_c = sum x^2 / n_c - mean_c^2` (sums over batch and pixels;
//! `n_c` is their count, or the partial batch norm's mask sum). One task per channel reads its
//! planes twice, back to back while they are in cache (forward: statistics, then the output;
//! backward: sums, then the input gradient). Sums are taken in f64 over blocks summed in 32
//! lanes of f32 (the same order whatever the vector width); the per-plane loops are compiled
//! for AVX2 and AVX-512 too (`widest!`), which took the backward of a `[1, 64, 256, 256]` ReLU
//! batch norm from 9.6-11.5 to 4.3-4.4 ms and its forward from 3.7-4.2 to 3.3-3.6 ms. (LLVM
//! vectorises a loop along 32 lanes; it left 8 lanes of one vector's width scalar.)

use std::mem::MaybeUninit;

use rayon::prelude::*;

use crate::gemm::SharedMut;

/// The epsilon of the official batch norm.
pub const EPS: f64 = 1e-5;

/// Geometry and per-channel constants of one batch norm.
#[derive(Clone, Debug)]
pub struct Norm {
    /// `[B, C, H, W]`.
    pub dims: [usize; 4],
    /// `mean_c`.
    pub mean: Vec<f32>,
    /// `s_c = 1 / sqrt(var_c + eps)`.
    pub inv_std: Vec<f32>,
    /// `n_c`.
    pub count: Vec<f64>,
    /// `g_bc`, `[B * C]`.
    pub gain: Vec<f32>,
    /// `beta_bc`, `[B * C]`.
    pub bias: Vec<f32>,
    /// Followed by a ReLU.
    pub relu: bool,
}

impl Norm {
    /// `(a, b)` of plane `i = b C + c`: `y = x a + b` before the ReLU.
    fn affine(&self, i: usize) -> (f32, f32) {
        let c = i % self.dims[1];
        let a = self.inv_std[c] * self.gain[i];
        (a, self.bias[i] - self.mean[c] * a)
    }
}

/// Lanes of the per-plane sums: lane `j` of a block of 1024 values sums its values `j`,
/// `j + LANES`, ... in f32 (a loop along the lanes that vectorises; the order is the same
/// whatever the vector width), and the blocks' lanes are summed in f64.
const LANES: usize = 32;

/// `(sum f(x, y).0, sum f(x, y).1)` over the pairs of `x` and `y` (as long as `x`): per block
/// of 1024 pairs in [`LANES`] lanes of f32, the blocks' lanes summed in f64.
#[inline(always)]
fn lane_sums(x: &[f32], y: &[f32], f: impl Fn(f32, f32) -> (f32, f32)) -> (f64, f64) {
    let y = &y[..x.len()];
    let (mut s1, mut s2) = (0.0f64, 0.0f64);
    for (xb, yb) in x.chunks(1024).zip(y.chunks(1024)) {
        let (mut a, mut b) = ([0.0f32; LANES], [0.0f32; LANES]);
        let (xl, xr) = xb.as_chunks::<LANES>();
        let (yl, yr) = yb.as_chunks::<LANES>();
        for (xv, yv) in xl.iter().zip(yl) {
            for j in 0..LANES {
                let (u, v) = f(xv[j], yv[j]);
                a[j] += u;
                b[j] += v;
            }
        }
        for (&x, &y) in xr.iter().zip(yr) {
            let (u, v) = f(x, y);
            a[0] += u;
            b[0] += v;
        }
        s1 += a.iter().map(|&v| v as f64).sum::<f64>();
        s2 += b.iter().map(|&v| v as f64).sum::<f64>();
    }
    (s1, s2)
}

widest! {
    /// `(sum x, sum x^2)` of a plane, in [`LANES`] lanes per block.
    fn moments(plane: &[f32]) -> (f64, f64) {
        lane_sums(plane, plane, |x, _| (x, x * x))
    }
}

widest! {
    /// `out = x a + s` of a plane, then `max(0)` when `relu`.
    fn affine(x: &[f32], a: f32, s: f32, relu: bool, out: &mut [MaybeUninit<f32>]) {
        let out = &mut out[..x.len()];
        if relu {
            for (y, &x) in out.iter_mut().zip(x) {
                *y = MaybeUninit::new((x * a + s).max(0.0));
            }
        } else {
            for (y, &x) in out.iter_mut().zip(x) {
                *y = MaybeUninit::new(x * a + s);
            }
        }
    }
}

/// The gradient `g` through the ReLU at pre-activation `pre`: `g` where `pre > 0`, else 0
/// (always `g` without the ReLU); a select by bit mask, so that loops of it vectorise.
#[inline(always)]
fn live<const RELU: bool>(pre: f32, g: f32) -> f32 {
    if RELU {
        f32::from_bits(g.to_bits() & u32::from(pre > 0.0).wrapping_neg())
    } else {
        g
    }
}

/// [`grad_sums`] with the ReLU fixed at compile time.
#[inline(always)]
fn grad_sums_of<const RELU: bool>(x: &[f32], dy: &[f32], [a, s, m, r]: [f32; 4]) -> (f64, f64) {
    lane_sums(x, dy, |x, g| {
        let g = live::<RELU>(x * a + s, g);
        (g, g * ((x - m) * r))
    })
}

widest! {
    /// `(sum g', sum g' xhat)` of a plane, the gradients of its bias and gain: `g'` is `dy`
    /// where the pre-activation `x a + s` is positive (everywhere without the ReLU), and
    /// `xhat = (x - m) r`; in [`LANES`] lanes per block.
    fn grad_sums(x: &[f32], dy: &[f32], a: f32, s: f32, m: f32, r: f32, relu: bool) -> (f64, f64) {
        if relu {
            grad_sums_of::<true>(x, dy, [a, s, m, r])
        } else {
            grad_sums_of::<false>(x, dy, [a, s, m, r])
        }
    }
}

/// [`input_grad`] with the ReLU's mask fixed at compile time.
#[inline(always)]
fn input_grad_of<const RELU: bool>(
    x: &[f32],
    dy: &[f32],
    [a, s, m, r]: [f32; 4],
    [gain, k1, k2]: [f32; 3],
    out: &mut [MaybeUninit<f32>],
) {
    let (dy, out) = (&dy[..x.len()], &mut out[..x.len()]);
    for ((dx, &x), &d) in out.iter_mut().zip(x).zip(dy) {
        let g = live::<RELU>(x * a + s, d);
        let xhat = (x - m) * r;
        *dx = MaybeUninit::new(r * (g * gain - k1 - xhat * k2));
    }
}

widest! {
    /// The input gradient of a plane, `r (g' gain - k1 - xhat k2)` (`g'`, `xhat` as in
    /// [`grad_sums`]; `k1`, `k2` the channel's means of `d xhat` and `d xhat xhat`).
    fn input_grad(
        x: &[f32],
        dy: &[f32],
        a: f32,
        s: f32,
        m: f32,
        r: f32,
        gain: f32,
        k1: f32,
        k2: f32,
        relu: bool,
        out: &mut [MaybeUninit<f32>],
    ) {
        if relu {
            input_grad_of::<true>(x, dy, [a, s, m, r], [gain, k1, k2], out);
        } else {
            input_grad_of::<false>(x, dy, [a, s, m, r], [gain, k1, k2], out);
        }
    }
}

/// The planes `b C + ch` of channel `ch`, `(b, plane)`.
fn channel_planes(
    x: &[f32],
    [b, c, h, w]: [usize; 4],
    ch: usize,
) -> impl Iterator<Item = (usize, &[f32])> {
    let hw = h * w;
    (0..b).map(move |i| {
        let p = i * c + ch;
        (p, &x[p * hw..(p + 1) * hw])
    })
}

/// Plane `p` of a `[B, C, H, W]` buffer behind `dst` (not yet written), for the one task that
/// writes it.
///
/// # Safety
/// `dst` points at `B C H W` values and no other task touches plane `p` meanwhile.
unsafe fn plane_mut<'a>(dst: SharedMut, p: usize, hw: usize) -> &'a mut [MaybeUninit<f32>] {
    // SAFETY: forwarded from the caller (the values need not be initialised yet).
    unsafe { std::slice::from_raw_parts_mut(dst.get().add(p * hw).cast(), hw) }
}

/// The forward pass: `(y, the constants, biased var [C])`.
///
/// # Shapes
/// `x [B, C, H, W]` row-major, `gain, bias [B, C]`, `count [C]`.
pub fn forward(
    x: &[f32],
    dims: [usize; 4],
    gain: &[f32],
    bias: &[f32],
    count: &[f64],
    relu: bool,
) -> (Vec<f32>, Norm, Vec<f32>) {
    let [_, c, h, w] = dims;
    let hw = h * w;
    let mut stats: Vec<(f32, f32, f32)> = Vec::new();
    let write = |y: &mut [MaybeUninit<f32>]| {
        let dst = SharedMut(y.as_mut_ptr().cast::<f32>());
        stats = (0..c)
            .into_par_iter()
            .map(|ch| {
                let (s1, s2) = channel_planes(x, dims, ch)
                    .map(|(_, plane)| moments(plane))
                    .fold((0.0, 0.0), |(a, q), (s1, s2)| (a + s1, q + s2));
                let m = s1 / count[ch];
                let v = s2 / count[ch] - m * m;
                let (mean, inv_std) = (m as f32, (1.0 / (v + EPS).sqrt()) as f32);
                for (p, plane) in channel_planes(x, dims, ch) {
                    let a = inv_std * gain[p];
                    let s = bias[p] - mean * a;
                    // SAFETY: plane p belongs to channel ch, which only this task writes.
                    affine(plane, a, s, relu, unsafe { plane_mut(dst, p, hw) });
                }
                (mean, v as f32, inv_std)
            })
            .collect();
    };
    // SAFETY: the channels' tasks write every plane of their channel, and the channels are
    // all of `0..c`.
    let y = unsafe { crate::scratch::written_by(x.len(), write) };
    let norm = Norm {
        dims,
        mean: stats.iter().map(|s| s.0).collect(),
        inv_std: stats.iter().map(|s| s.2).collect(),
        count: count.to_vec(),
        gain: gain.to_vec(),
        bias: bias.to_vec(),
        relu,
    };
    (y, norm, stats.iter().map(|s| s.1).collect())
}

/// The backward pass: `(dx, d gain, d bias)` from `dy`.
pub fn backward(x: &[f32], dy: &[f32], n: &Norm) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let dims = n.dims;
    let [b, c, h, w] = dims;
    let hw = h * w;
    let mut sums: Vec<Vec<(f64, f64)>> = Vec::new();
    let write = |dx: &mut [MaybeUninit<f32>]| {
        let dst = SharedMut(dx.as_mut_ptr().cast::<f32>());
        // Per channel: per plane sum g' and sum g' xhat (the gradients of bias and gain), then the
        // input gradient with the channel's means of d xhat and d xhat * xhat (d xhat = g' gain).
        sums = (0..c)
            .into_par_iter()
            .map(|ch| {
                let (m, r) = (n.mean[ch], n.inv_std[ch]);
                let sums: Vec<(f64, f64)> = channel_planes(x, dims, ch)
                    .map(|(p, x)| {
                        let (a, s) = n.affine(p);
                        grad_sums(x, &dy[p * hw..(p + 1) * hw], a, s, m, r, n.relu)
                    })
                    .collect();
                let (k1, k2) =
                    sums.iter()
                        .enumerate()
                        .fold((0.0f64, 0.0f64), |(k1, k2), (i, s)| {
                            let g = n.gain[i * c + ch] as f64;
                            (k1 + g * s.0, k2 + g * s.1)
                        });
                let (k1, k2) = ((k1 / n.count[ch]) as f32, (k2 / n.count[ch]) as f32);
                for (p, x) in channel_planes(x, dims, ch) {
                    let (a, s) = n.affine(p);
                    let g = n.gain[p];
                    let dy = &dy[p * hw..(p + 1) * hw];
                    // SAFETY: plane p belongs to channel ch, which only this task writes.
                    let out = unsafe { plane_mut(dst, p, hw) };
                    input_grad(x, dy, a, s, m, r, g, k1, k2, n.relu, out);
                }
                sums
            })
            .collect();
    };
    // SAFETY: the channels' tasks write every plane of their channel, and the channels are
    // all of `0..c`.
    let dx = unsafe { crate::scratch::written_by(x.len(), write) };
    let mut d_gain = vec![0.0f32; b * c];
    let mut d_bias = vec![0.0f32; b * c];
    for (ch, sums) in sums.iter().enumerate() {
        for (i, &(sg, sgx)) in sums.iter().enumerate() {
            d_bias[i * c + ch] = sg as f32;
            d_gain[i * c + ch] = sgx as f32;
        }
    }
    (dx, d_gain, d_bias)
}
