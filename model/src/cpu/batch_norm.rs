//! Training-mode NoiseBN (batch statistics, a gain and a bias per sample and channel),
//! optionally followed by a ReLU, as one native operation of Burn's autodiff graph on flex.
//!
//! `y = relu((x - mean_c) s_c g_bc + beta_bc)` with `s_c = 1 / sqrt(var_c + eps)`,
//! `mean_c = sum x / n_c`, `var_c = sum x^2 / n_c - mean_c^2` (sums over batch and pixels;
//! `n_c` is their count, or the partial batch norm's mask sum). Written with Burn's operators
//! this is six passes over the tensor forward and about ten backward, each with a temporary of
//! its own; here one task per channel reads its planes twice, back to back while they are in
//! cache (forward: statistics, then the output; backward: sums, then the input gradient).
//! Sums are taken in f64 over blocks summed in 32 lanes of f32 (the same order whatever the
//! vector width); the per-plane loops are compiled for AVX2 and AVX-512 too (`widest!`), which
//! took the backward of a `[1, 64, 256, 256]` ReLU batch norm from 9.6-11.5 to 4.3-4.4 ms here
//! and its forward from 3.7-4.2 to 3.3-3.6 ms. (LLVM vectorises a loop along 32 lanes; it left
//! 8 lanes of one vector's width scalar.)

use std::mem::MaybeUninit;

use burn::backend::Flex;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::NoCheckpointing;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::prelude::*;
use rayon::prelude::*;

use super::conv::SharedMut;
use super::tracked::{Tracked, contiguous, flex_tensor, values};

/// The epsilon of the official batch norm.
const EPS: f64 = 1e-5;

/// Geometry and per-channel constants of one batch norm.
#[derive(Clone, Debug)]
struct Norm {
    /// `[B, C, H, W]`.
    dims: [usize; 4],
    /// `mean_c`.
    mean: Vec<f32>,
    /// `s_c = 1 / sqrt(var_c + eps)`.
    inv_std: Vec<f32>,
    /// `n_c`.
    count: Vec<f64>,
    /// `g_bc`, `[B * C]`.
    gain: Vec<f32>,
    /// `beta_bc`, `[B * C]`.
    bias: Vec<f32>,
    relu: bool,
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
fn forward(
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
    let y = unsafe { super::scratch::written_by(x.len(), write) };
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
fn backward(x: &[f32], dy: &[f32], n: &Norm) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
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
    let dx = unsafe { super::scratch::written_by(x.len(), write) };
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

/// The backward step of [`noise_bn`].
#[derive(Debug)]
struct NoiseBnBackward;

/// What the backward step keeps: the input (shared with its producer) and the constants.
#[derive(Clone, Debug)]
struct Saved {
    x: FlexTensor,
    norm: Norm,
}

impl Backward<Flex, 3> for NoiseBnBackward {
    type State = Saved;

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_gain, node_bias] = ops.parents;
        let dy = contiguous(grads.consume::<Flex>(&ops.node)).expect("an f32 gradient");
        let Saved { x, norm } = ops.state;
        let (dx, d_gain, d_bias) = backward(values(&x), values(&dy), &norm);
        let [b, c, _, _] = norm.dims;
        if let Some(node) = node_x {
            grads.register::<Flex>(node.id, flex_tensor(dx, norm.dims));
        }
        if let Some(node) = node_gain {
            grads.register::<Flex>(node.id, flex_tensor(d_gain, [b, c]));
        }
        if let Some(node) = node_bias {
            grads.register::<Flex>(node.id, flex_tensor(d_bias, [b, c]));
        }
    }
}

/// Training-mode NoiseBN (+ ReLU) of `x` on flex under autodiff: `(y, mean [C], var [C])`,
/// the statistics for the stored running averages. With a `mask` (the partial batch norm) the
/// sums are divided by `sum(mask) + eps` instead of the count of batch and pixels. `None` when
/// the tensors are not flex f32 tensors under autodiff.
///
/// # Shapes
/// `x [B, C, H, W]`, `gain, bias [B, C]` (`g` and `beta`), `mask [B, C or 1, H, W]`
/// `-> [B, C, H, W]`
pub(crate) fn noise_bn(
    x: &Tensor<4>,
    gain: &Tensor<2>,
    bias: &Tensor<2>,
    mask: Option<&Tensor<4>>,
    relu: bool,
) -> Option<(Tensor<4>, Vec<f32>, Vec<f32>)> {
    let dims = x.dims();
    let [b, c, h, w] = dims;
    let mask_fits = mask.is_none_or(|m| {
        let [mb, mc, mh, mw] = m.dims();
        [mb, mh, mw] == [b, h, w] && (mc == 1 || mc == c)
    });
    if !super::enabled() || gain.dims() != [b, c] || bias.dims() != [b, c] || !mask_fits {
        return None;
    }
    let x = x.clone().try_into_primitive::<Tracked>().ok()?;
    let gain = gain.clone().try_into_primitive::<Tracked>().ok()?;
    let bias = bias.clone().try_into_primitive::<Tracked>().ok()?;
    let xv = contiguous(x.clone().into_primitive())?;
    let gv = contiguous(gain.clone().into_primitive())?;
    let bv = contiguous(bias.clone().into_primitive())?;
    let count = match mask {
        None => vec![(b * h * w) as f64; c],
        Some(m) => {
            let sums: Vec<f32> = (m.clone().sum_dims(&[0, 2, 3]) + EPS)
                .into_data()
                .try_to_vec::<f32>()
                .ok()?;
            (0..c).map(|ch| f64::from(sums[ch % sums.len()])).collect()
        }
    };
    let (y, norm, var) = forward(values(&xv), dims, values(&gv), values(&bv), &count, relu);
    let mean = norm.mean.clone();
    let y = flex_tensor(y, dims);
    let y = match NoiseBnBackward
        .prepare::<NoCheckpointing>([x.node(), gain.node(), bias.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(Saved { x: xv, norm }, y),
        OpsKind::UnTracked(prep) => prep.finish(y),
    };
    Some((Tensor::from_primitive::<Tracked>(y), mean, var))
}

#[cfg(test)]
mod tests {
    use burn::tensor::Distribution;

    use super::*;
    use crate::cpu::tests::max_abs_diff;

    fn vec4(t: Tensor<4>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    fn vec2(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    /// The official formula with Burn's operators (what `NoiseBn` ran before).
    fn reference(
        x: Tensor<4>,
        gain: Tensor<2>,
        bias: Tensor<2>,
        mask: Option<Tensor<4>>,
        relu: bool,
    ) -> Tensor<4> {
        let [b, c, _, _] = x.dims();
        let (mean, mean_sq) = match mask {
            None => (
                x.clone().mean_dims(&[0, 2, 3]),
                x.clone().powi_scalar(2).mean_dims(&[0, 2, 3]),
            ),
            Some(m) => {
                let count = m.sum_dims(&[0, 2, 3]) + EPS;
                (
                    x.clone().sum_dims(&[0, 2, 3]) / count.clone(),
                    x.clone().powi_scalar(2).sum_dims(&[0, 2, 3]) / count,
                )
            }
        };
        let var = mean_sq - mean.clone().powi_scalar(2);
        let scale = (var + EPS).sqrt().recip() * gain.reshape([b, c, 1, 1]);
        let shift = mean * scale.clone() - bias.reshape([b, c, 1, 1]);
        let y = x * scale - shift;
        if relu {
            burn::tensor::activation::relu(y)
        } else {
            y
        }
    }

    #[test]
    fn the_fused_noise_bn_has_the_formulas_values_and_gradients() {
        let device = Device::flex().autodiff();
        let dims = [3, 4, 6, 5];
        for (relu, masked) in [(true, false), (false, false), (true, true)] {
            let x0 = Tensor::<4>::random(dims, Distribution::Normal(0.3, 1.5), &device);
            let g0 = Tensor::<2>::random([3, 4], Distribution::Uniform(0.5, 1.5), &device);
            let b0 = Tensor::<2>::random([3, 4], Distribution::Normal(0.0, 0.5), &device);
            let r = Tensor::<4>::random(dims, Distribution::Normal(0.0, 1.0), &device);
            let mask = masked.then(|| {
                Tensor::<4>::random([3, 1, 6, 5], Distribution::Uniform(0.0, 1.0), &device)
                    .greater_elem(0.3)
                    .float()
            });
            let run = |fused: bool| {
                let (x, g, b) = (
                    x0.clone().detach().require_grad(),
                    g0.clone().detach().require_grad(),
                    b0.clone().detach().require_grad(),
                );
                let y = if fused {
                    noise_bn(&x, &g, &b, mask.as_ref(), relu).unwrap().0
                } else {
                    reference(x.clone(), g.clone(), b.clone(), mask.clone(), relu)
                };
                let grads = (y.clone() * r.clone()).sum().backward();
                (
                    vec4(y),
                    vec4(x.grad(&grads).unwrap()),
                    vec2(g.grad(&grads).unwrap()),
                    vec2(b.grad(&grads).unwrap()),
                )
            };
            let (y, dx, dg, db) = run(true);
            let (y_r, dx_r, dg_r, db_r) = run(false);
            let case = format!("relu {relu}, masked {masked}");
            assert!(max_abs_diff(&y, &y_r) < 1e-5, "{case}: forward");
            assert!(max_abs_diff(&dx, &dx_r) < 1e-4, "{case}: dx");
            assert!(max_abs_diff(&dg, &dg_r) < 1e-4, "{case}: d gain");
            assert!(max_abs_diff(&db, &db_r) < 1e-4, "{case}: d bias");
        }
    }
}
