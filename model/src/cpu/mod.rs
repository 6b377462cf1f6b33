//! Native CPU kernels on the flex device, where the networks spend their time: the
//! convolution, pooling, upsampling, the softmax splat and fused eval passes for inference, and
//! the same as operations of Burn's autodiff graph with native backward passes for training
//! (with NoiseBN in batch statistics). Each public function here takes and returns Burn tensors
//! and runs the native kernel only on flex f32 tensors; anywhere else (wgpu, other dtypes) it is
//! Burn's own operator, so results and gradients are the same on every backend.
//! `SLR_CPU_KERNELS=burn` in the environment turns the native kernels off (to compare, or to
//! rule them out).

mod autodiff;
mod batch_norm;
mod derived;
mod kernel_cache;
mod tracked;

use std::borrow::Cow;

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::prelude::*;
use burn::tensor::module::{avg_pool2d as burn_avg_pool2d, max_pool2d as burn_max_pool2d};
use burn::tensor::ops::{AvgPoolOptions, ConvOptions, MaxPoolOptions};
use burn::tensor::{DType, TensorData};

use tracked::values;

pub(crate) use batch_norm::noise_bn;
pub use derived::{Source, derived, source};
pub use kernels::scratch::POISONED;
pub use kernels::simd;
pub use kernels::{ConvShape, PoolKind, PoolShape};
use kernels::{
    activation, attention, correlation, instance_norm, lpips, motion, pool, resample, residual,
    resize, splat,
};
pub use kernels::{conv2d_bias_grad, conv2d_input_grad, conv2d_weight_grad};

/// Drops the transformed kernels kept for weights that are gone (they are otherwise dropped at
/// the next convolution): before a memory figure, or after a network is done with.
pub fn drop_unused_kernels() {
    kernel_cache::purge();
    derived::purge();
}

/// Whether the native kernels are on (`SLR_CPU_KERNELS` is not `burn`).
fn enabled() -> bool {
    static ENABLED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ENABLED.get_or_init(|| std::env::var("SLR_CPU_KERNELS").as_deref() != Ok("burn"))
}

/// Whether `t` lives on the plain flex device as f32 (the inference kernels' domain) and the
/// native kernels are on.
pub fn native<const D: usize>(t: &Tensor<D>) -> bool {
    enabled()
        && t.dtype() == DType::F32
        && !t.device().is_autodiff()
        && t.device() == Device::flex()
}

/// The values of a plain flex f32 tensor (checked by [`native`]), shared, not copied, when
/// they are contiguous.
fn flex_values<const D: usize>(t: Tensor<D>) -> FlexTensor {
    t.try_into_primitive::<Flex>()
        .ok()
        .and_then(tracked::contiguous)
        .expect("checked to be a flex f32 tensor by `native`")
}

/// `burn::tensor::module::conv2d` with the same arguments, natively on the flex CPU device
/// (with autodiff too: then the native backward computes the gradients).
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weight [C_out, C_in / groups, kh, kw]`, `bias [C_out]`
/// `-> [B, C_out, OH, OW]`
pub fn conv2d(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    options: ConvOptions<2>,
) -> Tensor<4> {
    conv2d_then(x, weight, bias, options, false)
}

/// `relu(conv2d(x, weight, bias, options))`, the ReLU applied in place to the native
/// convolution's output (no second tensor).
///
/// # Shapes
/// As [`conv2d`].
pub fn conv2d_relu(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    options: ConvOptions<2>,
) -> Tensor<4> {
    conv2d_then(x, weight, bias, options, true)
}

/// [`conv2d`], followed by a ReLU when `relu`.
fn conv2d_then(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    options: ConvOptions<2>,
    relu: bool,
) -> Tensor<4> {
    let activate = |t| relu_if(t, relu);
    let [c_out, c_w, kh, kw] = weight.dims();
    let shape = enabled()
        .then(|| native_shape(x.dims(), c_out, [c_w, kh, kw], &options))
        .flatten();
    if let Some(shape) = &shape
        && native(&x)
        && native(&weight)
        && bias.as_ref().is_none_or(native)
    {
        return native_conv2d(x, &[flex_values(weight)], bias, shape, relu);
    }
    if let Some(shape) = &shape
        && x.device().is_autodiff()
        && let Some(out) = tracked::conv2d(&x, &weight, bias.as_ref(), shape)
    {
        kernel_cache::purge();
        return activate(out);
    }
    activate(burn::tensor::module::conv2d(x, weight, bias, options))
}

/// The geometry of a convolution the native kernels compute (one group, the weight's `c_w`
/// input channels those of `x`, symmetric padding, an output), `None` for any other.
fn native_shape(
    [b, c_in, h, w]: [usize; 4],
    c_out: usize,
    [c_w, kh, kw]: [usize; 3],
    options: &ConvOptions<2>,
) -> Option<ConvShape> {
    let symmetric = options.padding.iter().all(|(begin, end)| begin == end);
    let shape = ConvShape {
        input: [b, c_in, h, w],
        c_out,
        kernel: [kh, kw],
        stride: options.stride,
        padding: options.padding.map(|(begin, _)| begin),
        dilation: options.dilation,
    };
    (options.groups == 1 && c_w == c_in && symmetric && shape.output().is_some()).then_some(shape)
}

/// `conv2d(x, cat(weights, 0), bias, options)`: one convolution by the weights stacked along
/// the output channels (the outputs of each weight in turn), their concatenation never made on
/// the CPU, where the transformed kernel of the stack is kept while all of them live (as
/// [`conv2d`] keeps one weight's).
///
/// # Shapes
/// `x [B, C_in, H, W]`, `weights[i] [C_i, C_in, kh, kw]`, `bias [sum C_i]`
/// `-> [B, sum C_i, OH, OW]`
pub fn conv2d_stacked(
    x: Tensor<4>,
    weights: &[Tensor<4>],
    bias: Option<Tensor<1>>,
    options: ConvOptions<2>,
) -> Tensor<4> {
    let [_, c_w, kh, kw] = weights.first().map_or([0; 4], |w| w.dims());
    let alike = weights.iter().all(|w| w.dims()[1..] == [c_w, kh, kw]);
    let c_out = weights.iter().map(|w| w.dims()[0]).sum();
    if enabled()
        && !weights.is_empty()
        && alike
        && let Some(shape) = native_shape(x.dims(), c_out, [c_w, kh, kw], &options)
        && native(&x)
        && weights.iter().all(native)
        && bias.as_ref().is_none_or(native)
    {
        let weights: Vec<_> = weights.iter().map(|w| flex_values(w.clone())).collect();
        return native_conv2d(x, &weights, bias, &shape, false);
    }
    conv2d(x, Tensor::cat(weights.to_vec(), 0), bias, options)
}

/// The values of `weights` one after another (one weight: its own, not copied): the weight
/// of their stack along the output channels.
fn stacked_values<'a>(weights: &[&'a FlexTensor]) -> Cow<'a, [f32]> {
    match weights {
        [one] => Cow::Borrowed(values(one)),
        _ => Cow::Owned(weights.iter().flat_map(|w| values(w)).copied().collect()),
    }
}

/// The native inference convolution of [`conv2d_then`] and [`conv2d_stacked`]: `weights`
/// stacked along the output channels (one weight: its own), the transformed kernel from the
/// cache (inference convolves the same weights again and again, so the algorithm is chosen as
/// for a kept kernel).
fn native_conv2d(
    x: Tensor<4>,
    weights: &[FlexTensor],
    bias: Option<Tensor<1>>,
    shape: &ConvShape,
    relu: bool,
) -> Tensor<4> {
    let device = x.device();
    let bias = bias.map(flex_values);
    let algorithm = kernels::dispatch::kept_algorithm(shape);
    let refs: Vec<&FlexTensor> = weights.iter().collect();
    let kernel = kernel_cache::transformed(&refs, shape, algorithm);
    // The stacked values only where the algorithm reads them (im2col, or no kernel).
    let stacked = match kernel {
        Some(_) => Cow::Borrowed(&[][..]),
        None => stacked_values(&refs),
    };
    let weight: &[f32] = &stacked;
    let mut out = kernels::dispatch::conv2d_with(
        algorithm,
        values(&flex_values(x)),
        weight,
        kernel.as_ref().map(|k| &k[..]),
        bias.as_ref().map(values),
        shape,
    );
    if relu {
        use rayon::prelude::*;
        out.par_chunks_mut(1 << 14)
            .for_each(|chunk| chunk.iter_mut().for_each(|v| *v = v.max(0.0)));
    }
    let dims = shape.output().expect("checked by the caller");
    Tensor::from_data(TensorData::new(out, dims), &device)
}

/// `burn::tensor::module::max_pool2d` with a square window (no dilation, floor mode),
/// natively on the plain flex device.
///
/// # Shapes
/// `[B, C, H, W] -> [B, C, (H + 2 padding - kernel) / stride + 1, ..]`
pub fn max_pool2d(x: Tensor<4>, kernel: usize, stride: usize, padding: usize) -> Tensor<4> {
    pool2d(x, PoolKind::Max, kernel, stride, padding)
}

/// `burn::tensor::module::avg_pool2d` with a square window, `count_include_pad = true` (the
/// PyTorch default), natively on the plain flex device.
///
/// # Shapes
/// As [`max_pool2d`].
pub fn avg_pool2d(x: Tensor<4>, kernel: usize, stride: usize, padding: usize) -> Tensor<4> {
    pool2d(x, PoolKind::Avg, kernel, stride, padding)
}

fn pool2d(x: Tensor<4>, kind: PoolKind, kernel: usize, stride: usize, padding: usize) -> Tensor<4> {
    let shape = PoolShape {
        input: x.dims(),
        kernel,
        stride,
        padding,
    };
    if native(&x)
        && let Some(dims) = shape.output()
    {
        let device = x.device();
        let out = pool::pool2d(values(&flex_values(x)), &shape, kind);
        return Tensor::from_data(TensorData::new(out, dims), &device);
    }
    if kind == PoolKind::Avg
        && let Some(out) = autodiff::linear(&x, autodiff::Linear::AvgPool(shape))
    {
        return out;
    }
    if enabled() && x.device().is_autodiff() && !x.is_tracked() {
        // A constant (a mask): pooled without the graph.
        return Tensor::from_inner(pool2d(x.inner(), kind, kernel, stride, padding));
    }
    let [k, s, p] = [kernel, stride, padding];
    match kind {
        PoolKind::Max => burn_max_pool2d(
            x,
            MaxPoolOptions::new([k; 2])
                .with_stride([s; 2])
                .with_padding([p; 2]),
        ),
        PoolKind::Avg => burn_avg_pool2d(
            x,
            AvgPoolOptions::new([k; 2])
                .with_stride([s; 2])
                .with_padding([p; 2])
                .with_count_include_pad(true),
        ),
    }
}

/// [`crate::layers::bilinear_up2`] natively (bit-identical), on the plain flex device or
/// under autodiff (with the native backward); `None` elsewhere.
///
/// # Shapes
/// `[B, C, H, W] -> [B, C, 2H, 2W]`
pub(crate) fn bilinear_up2(x: &Tensor<4>) -> Option<Tensor<4>> {
    let [b, c, h, w] = x.dims();
    if !native(x) {
        return autodiff::linear(x, autodiff::Linear::BilinearUp2([b, c, h, w]));
    }
    let out = resample::bilinear_up2(values(&flex_values(x.clone())), [b, c, h, w]);
    Some(Tensor::from_data(
        TensorData::new(out, [b, c, 2 * h, 2 * w]),
        &x.device(),
    ))
}

/// The motion translator's decoder step `relu(cat[up(p) for p in parts])` (the official
/// upsampling: bilinear x2 on every channel but channel 3 of each part, nearest on it) in one
/// pass, bit-identical to those operators, on the plain flex device; `None` elsewhere.
///
/// # Shapes
/// `parts [B, C_i, H, W] -> [B, sum C_i, 2H, 2W]`
pub(crate) fn up_cat_relu(parts: &[Tensor<4>]) -> Option<Tensor<4>> {
    let [b, _, h, w] = parts.first()?.dims();
    if parts
        .iter()
        .any(|p| !native(p) || p.dims()[0] != b || p.dims()[2..] != [h, w])
    {
        return None;
    }
    let flex: Vec<FlexTensor> = parts.iter().map(|p| flex_values(p.clone())).collect();
    let slices: Vec<(&[f32], usize)> = flex
        .iter()
        .zip(parts)
        .map(|(f, p)| (values(f), p.dims()[1]))
        .collect();
    let channels = slices.iter().map(|s| s.1).sum();
    let out = motion::up_cat_relu(&slices, [b, h, w]);
    Some(Tensor::from_data(
        TensorData::new(out, [b, channels, 2 * h, 2 * w]),
        &parts[0].device(),
    ))
}

/// SPADE's `instance_norm(h) * (1 + gamma) + beta` in one pass per plane, from the fused
/// gamma/beta convolution's output, on the plain flex device; `None` elsewhere.
///
/// # Shapes
/// `h [B, C, H, W]`, `gamma_beta [B, 2C, H, W]` (gamma first) `-> [B, C, H, W]`
pub(crate) fn modulate(h: &Tensor<4>, gamma_beta: &Tensor<4>) -> Option<Tensor<4>> {
    let [b, c, hh, ww] = h.dims();
    if !native(h) || !native(gamma_beta) || gamma_beta.dims() != [b, 2 * c, hh, ww] {
        return None;
    }
    let out = motion::modulate(
        values(&flex_values(h.clone())),
        values(&flex_values(gamma_beta.clone())),
        [b, c, hh, ww],
    );
    Some(Tensor::from_data(
        TensorData::new(out, [b, c, hh, ww]),
        &h.device(),
    ))
}

/// The partial convolution's rescaling, `(raw * ratio + bias) * update`, in one pass (in place
/// when `raw` owns its values) on the plain flex device.
///
/// # Shapes
/// `raw [B, C, H, W]`, `ratio, update [B, 1, H, W]`, `bias [C]` `-> [B, C, H, W]`
pub fn partial_rescale(
    raw: Tensor<4>,
    ratio: Tensor<4>,
    bias: Tensor<1>,
    update: Tensor<4>,
) -> Tensor<4> {
    let [b, c, h, w] = raw.dims();
    let fits = ratio.dims() == [b, 1, h, w] && update.dims() == [b, 1, h, w] && bias.dims() == [c];
    if !(fits && native(&raw) && native(&ratio) && native(&bias) && native(&update)) {
        if fits && let Some(out) = autodiff::partial_rescale(&raw, &ratio, &bias, &update) {
            return out;
        }
        return (raw * ratio + bias.reshape([1, c, 1, 1])) * update;
    }
    let (ratio, bias, update) = (flex_values(ratio), flex_values(bias), flex_values(update));
    let (ratio, bias, update) = (values(&ratio), values(&bias), values(&update));
    let hw = h * w;
    update_in_place(raw, |v| {
        use rayon::prelude::*;
        v.par_chunks_mut(hw).enumerate().for_each(|(i, plane)| {
            let (image, channel) = (i / c, i % c);
            let r = &ratio[image * hw..(image + 1) * hw];
            let u = &update[image * hw..(image + 1) * hw];
            let add = bias[channel];
            for ((v, &r), &u) in plane.iter_mut().zip(r).zip(u) {
                *v = (*v * r + add) * u;
            }
        });
    })
}

/// Scaled dot-product attention `softmax(q k^T scale) v` over the last two dimensions,
/// natively on the plain flex device (blocked over query rows, the scores never whole);
/// elsewhere Burn's operators.
///
/// # Shapes
/// `q, k, v [B, heads, N, d] -> [B, heads, N, d]`
pub fn attention(q: Tensor<4>, k: Tensor<4>, v: Tensor<4>, scale: f64) -> Tensor<4> {
    let dims = q.dims();
    if native(&q) && native(&k) && native(&v) && k.dims() == dims && v.dims() == dims {
        let [b, h, n, d] = dims;
        let device = q.device();
        let (q, k, v) = (flex_values(q), flex_values(k), flex_values(v));
        let out = attention::attention(
            values(&q),
            values(&k),
            values(&v),
            [b * h, n, d],
            scale as f32,
        );
        return Tensor::from_data(TensorData::new(out, dims), &device);
    }
    let scores = q.matmul(k.swap_dims(2, 3)) * scale;
    burn::tensor::activation::softmax(scores, 3).matmul(v)
}

/// Multi-head attention of a ViT's fused projection `qkv [B, N, 3 C]` (queries, keys, values
/// side by side, each `heads x d` with `C = heads d`): `softmax(q k^T scale) v` per head, the
/// heads side by side again. Natively on the plain flex device, reading the heads in place
/// and writing the tokens' layout ([`kernels::attention::attention_tokens`]); elsewhere Burn's
/// operators.
///
/// # Shapes
/// `[B, N, 3 C] -> [B, N, C]`
pub fn attention_tokens(qkv: Tensor<3>, heads: usize, scale: f64) -> Tensor<3> {
    let [b, n, c3] = qkv.dims();
    let c = c3 / 3;
    let d = c / heads.max(1);
    assert!(
        heads > 0 && 3 * heads * d == c3,
        "[B, N, 3 x {heads} x d], not {:?}",
        [b, n, c3]
    );
    if native(&qkv) {
        let device = qkv.device();
        let qkv = flex_values(qkv);
        let out = attention::attention_tokens(values(&qkv), [b, n, heads, d], scale as f32);
        return Tensor::from_data(TensorData::new(out, [b, n, c]), &device);
    }
    let part = |i: usize| {
        qkv.clone()
            .narrow(2, i * c, c)
            .reshape([b, n, heads, d])
            .swap_dims(1, 2)
    };
    attention(part(0), part(1), part(2), scale)
        .swap_dims(1, 2)
        .reshape([b, n, c])
}

/// Resizes dims 2 and 3 of `x` by two dense one-axis matrices, `rows [height, H]` and
/// `cols [width, W]` (row-major), natively by their nonzero taps; `None` off the plain flex
/// device, where the caller's matrix products run.
///
/// # Shapes
/// `[B, C, H, W] -> [B, C, height, width]`
pub fn resize_by(x: &Tensor<4>, rows: &[f32], cols: &[f32]) -> Option<Tensor<4>> {
    let [b, c, h, w] = x.dims();
    if !native(x) || h == 0 || w == 0 {
        return None;
    }
    let (rows, cols) = (
        resize::Taps::from_dense(rows, h),
        resize::Taps::from_dense(cols, w),
    );
    let dims = [b, c, rows.n_out(), cols.n_out()];
    let flex = flex_values(x.clone());
    let out = resize::resize(values(&flex), b * c, &rows, &cols);
    Some(Tensor::from_data(TensorData::new(out, dims), &x.device()))
}

/// PyTorch's exact GELU, `x (1 + erf(x / √2)) / 2`: natively on the plain flex device (one
/// vectorised pass, in place when `x` owns its values; `erf` to 5e-7), elsewhere
/// Burn's operator.
pub fn gelu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if !native(&x) {
        return burn::tensor::activation::gelu(x);
    }
    update_in_place(x, activation::gelu_in_place)
}

/// Instance normalisation without affine parameters (per sample and channel, over the
/// plane, biased variance, eps 1e-5), then a ReLU when `relu`: natively on the plain flex
/// device (two passes per plane, in place when `x` owns its values), elsewhere Burn's
/// operators.
///
/// # Shapes
/// `[B, C, H, W] -> [B, C, H, W]`
pub fn instance_norm(x: Tensor<4>, relu: bool) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    if native(&x) {
        return update_in_place(x, |v| {
            instance_norm::instance_norm_in_place(v, h * w, 1e-5, relu)
        });
    }
    let flat = x.reshape([b, c, h * w]);
    let mean = flat.clone().mean_dim(2);
    let centred = flat - mean;
    let var = centred.clone().powi_scalar(2).mean_dim(2);
    let y = (centred / (var + 1e-5).sqrt()).reshape([b, c, h, w]);
    relu_if(y, relu)
}

/// RAFT's correlation lookup ([`kernels::correlation::lookup`]) on the plain flex device:
/// `levels` `[[n, h_l w_l]; L]` with their sizes, `coords [B, 2, h, w]` (x, y); `None`
/// elsewhere.
///
/// # Shapes
/// `-> [B, L (2r + 1)^2, h, w]`
pub(crate) fn corr_lookup(
    levels: &[(Tensor<2>, [usize; 2])],
    coords: &Tensor<4>,
    radius: usize,
) -> Option<Tensor<4>> {
    let [b, _, h, w] = coords.dims();
    if !native(coords) || !levels.iter().all(|(t, _)| native(t)) {
        return None;
    }
    let flex: Vec<_> = levels.iter().map(|(t, _)| flex_values(t.clone())).collect();
    let slices: Vec<correlation::Level> = flex
        .iter()
        .zip(levels)
        .map(|(f, (_, size))| (values(f), *size))
        .collect();
    let c = flex_values(coords.clone());
    let (all, hw) = (values(&c), h * w);
    // `[B, 2, h, w]`: per sample its x plane, then its y plane.
    let (x, y): (Vec<f32>, Vec<f32>) = (0..b * hw)
        .map(|p| {
            let (i, q) = (p / hw, p % hw);
            (all[2 * i * hw + q], all[(2 * i + 1) * hw + q])
        })
        .unzip();
    let k = levels.len() * (2 * radius + 1).pow(2);
    let out = correlation::lookup(&slices, &x, &y, radius, [b, h, w]);
    Some(Tensor::from_data(
        TensorData::new(out, [b, k, h, w]),
        &coords.device(),
    ))
}

/// The logistic sigmoid: natively on the plain flex device (one vectorised pass, in place when
/// `x` owns its values; to 3e-7), elsewhere Burn's operator.
pub fn sigmoid<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if !native(&x) {
        return burn::tensor::activation::sigmoid(x);
    }
    update_in_place(x, activation::sigmoid_in_place)
}

/// `tanh`: natively on the plain flex device (as [`sigmoid`]; to 3e-7), elsewhere Burn's.
pub fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if !native(&x) {
        return burn::tensor::activation::tanh(x);
    }
    update_in_place(x, activation::tanh_in_place)
}

/// `x w + bias` (`x [N, in]`, `w [in, out]`, `bias [out]` -> `[N, out]`): natively on the plain
/// flex device, one parallel gemm into the output filled with the bias (no copy of the operands
/// and no second pass for the bias); elsewhere Burn's operators.
pub fn linear(x: Tensor<2>, w: Tensor<2>, bias: Option<Tensor<1>>) -> Tensor<2> {
    let ([n, k], [k_w, m]) = (x.dims(), w.dims());
    if k != k_w || !native(&x) || !native(&w) || !bias.as_ref().is_none_or(native) {
        let y = x.matmul(w);
        return match bias {
            Some(b) => y + b.reshape([1, m]),
            None => y,
        };
    }
    let device = x.device();
    let (x, w) = (flex_values(x), flex_values(w));
    let bias = bias.map(flex_values);
    let out = kernels::linear::linear(values(&x), values(&w), bias.as_ref().map(values), [n, k, m]);
    Tensor::from_data(TensorData::new(out, [n, m]), &device)
}

/// `nn.LayerNorm` over the last dimension of `x [B, N, C]` with `weight, bias [C]` (biased
/// variance): natively on the plain flex device in one parallel pass, elsewhere Burn's
/// operators.
pub fn layer_norm(x: Tensor<3>, weight: Tensor<1>, bias: Tensor<1>, eps: f64) -> Tensor<3> {
    let dims = x.dims();
    let c = dims[2];
    if !native(&x) || !native(&weight) || !native(&bias) || weight.dims()[0] != c || c == 0 {
        let mean = x.clone().mean_dim(2);
        let centred = x - mean;
        let var = centred.clone().powi_scalar(2).mean_dim(2);
        let y = centred / (var + eps).sqrt();
        return y * weight.reshape([1, 1, c]) + bias.reshape([1, 1, c]);
    }
    let device = x.device();
    let (x, weight, bias) = (flex_values(x), flex_values(weight), flex_values(bias));
    let out =
        kernels::layer_norm::layer_norm(values(&x), values(&weight), values(&bias), eps as f32);
    Tensor::from_data(TensorData::new(out, dims), &device)
}

/// `x + y` of two tensors of one shape (a residual sum): natively on the plain flex device in
/// one parallel pass (in place when `y` owns its values; flex's own sum runs on one thread),
/// elsewhere Burn's operator.
pub fn add<const D: usize>(x: Tensor<D>, y: Tensor<D>) -> Tensor<D> {
    if !native(&x) || !native(&y) || x.dims() != y.dims() {
        return x + y;
    }
    let x = flex_values(x);
    update_in_place(y, |v| residual::add_in_place(v, values(&x)))
}

/// `x + y scale`, `scale [C]` along the last dimension (a ViT's layer-scaled residual): natively
/// on the plain flex device in one parallel pass, the same bits as the two operations (in place
/// when `y` owns its values), elsewhere Burn's operators.
///
/// # Shapes
/// `x, y [B, N, C]`, `scale [C]` `-> [B, N, C]`
pub fn add_scaled(x: Tensor<3>, y: Tensor<3>, scale: Tensor<1>) -> Tensor<3> {
    let c = x.dims()[2];
    if !native(&x) || !native(&y) || !native(&scale) || x.dims() != y.dims() || scale.dims() != [c]
    {
        return x + y * scale.reshape([1, 1, c]);
    }
    let (x, scale) = (flex_values(x), flex_values(scale));
    update_in_place(y, |v| {
        residual::add_scaled_in_place(v, values(&x), values(&scale))
    })
}

/// `sigmoid(x + y)` of two tensors of one shape: natively on the plain flex device in one pass
/// (in place when `x` owns its values), elsewhere Burn's operators.
pub fn sigmoid_of_sum<const D: usize>(x: Tensor<D>, y: Tensor<D>) -> Tensor<D> {
    if !native(&x) || !native(&y) || x.dims() != y.dims() {
        return burn::tensor::activation::sigmoid(x + y);
    }
    let y = flex_values(y);
    update_in_place(x, |v| activation::sigmoid_of_sum_in_place(v, values(&y)))
}

/// `tanh(x + y)`, as [`sigmoid_of_sum`].
pub fn tanh_of_sum<const D: usize>(x: Tensor<D>, y: Tensor<D>) -> Tensor<D> {
    if !native(&x) || !native(&y) || x.dims() != y.dims() {
        return burn::tensor::activation::tanh(x + y);
    }
    let y = flex_values(y);
    update_in_place(x, |v| activation::tanh_of_sum_in_place(v, values(&y)))
}

/// `x * scale + shift` with one scale and one shift per channel, then a ReLU when `relu`
/// (the eval-mode batch norm and activation of the networks' blocks), natively on the plain
/// flex device: one pass, in place when `x` owns its values.
///
/// # Shapes
/// `x [B, C, H, W]`, `scale, shift [C]` `-> [B, C, H, W]`
pub fn channel_affine(x: Tensor<4>, scale: Tensor<1>, shift: Tensor<1>, relu: bool) -> Tensor<4> {
    let [_, c, h, w] = x.dims();
    if !(native(&x) && native(&scale) && native(&shift))
        || scale.dims() != [c]
        || shift.dims() != [c]
    {
        let y = x * scale.reshape([1, c, 1, 1]) + shift.reshape([1, c, 1, 1]);
        return relu_if(y, relu);
    }
    let (scale, shift) = (flex_values(scale), flex_values(shift));
    let (scale, shift) = (values(&scale), values(&shift));
    update_in_place(x, |v| {
        use rayon::prelude::*;
        v.par_chunks_mut(h * w).enumerate().for_each(|(i, plane)| {
            let (m, a) = (scale[i % c], shift[i % c]);
            if relu {
                plane.iter_mut().for_each(|v| *v = (*v * m + a).max(0.0));
            } else {
                plane.iter_mut().for_each(|v| *v = *v * m + a);
            }
        });
    })
}

/// Burn's ReLU of `t` when `relu`, else `t` (the fallback paths of the fused operators).
fn relu_if(t: Tensor<4>, relu: bool) -> Tensor<4> {
    if relu {
        burn::tensor::activation::relu(t)
    } else {
        t
    }
}

/// `f` applied to the row-major values of a plain flex f32 tensor (checked by [`native`]):
/// in place when the tensor is the only owner of exactly its values, on a copy otherwise.
fn update_in_place<const D: usize>(t: Tensor<D>, f: impl FnOnce(&mut [f32])) -> Tensor<D> {
    let (dims, device) = (t.dims(), t.device());
    let mut flex = flex_values(t);
    let n: usize = dims.iter().product();
    if flex.layout().contiguous_offsets() == Some((0, n))
        && let Some(v) = flex.try_storage_mut::<f32>()
        && v.len() == n
    {
        f(v);
        return Tensor::from_primitive::<Flex>(flex);
    }
    let mut v = values(&flex).to_vec();
    f(&mut v);
    Tensor::from_data(TensorData::new(v, dims), &device)
}

/// The LPIPS distance of one layer for each pair: `features [2B, C, H, W]` holds the first
/// images of the B pairs, then the second ones; `lin [1, C, 1, 1]` is the layer's head. The
/// caller checks [`native`] for both.
///
/// # Shapes
/// `-> [B]`: the spatial mean of `sum_c lin_c (a_c / |a| - b_c / |b|)^2`.
pub(crate) fn lpips_layer(features: Tensor<4>, lin: Tensor<4>) -> Tensor<1> {
    let dims = features.dims();
    let device = features.device();
    let out = lpips::layer_distance(
        values(&flex_values(features)),
        values(&flex_values(lin)),
        dims,
    );
    let pairs = out.len();
    Tensor::from_data(TensorData::new(out, [pairs]), &device)
}

/// [`crate::splat_sum`] natively, on the plain flex device or under autodiff (with the native
/// backward); `None` elsewhere.
///
/// # Shapes
/// `values [B, C, H, W]`, `flow [B, 2, H, W]` (pixels) `-> [B, C, H, W]`
pub(crate) fn splat_sum(values: &Tensor<4>, flow: &Tensor<4>) -> Option<Tensor<4>> {
    let dims = values.dims();
    if !(native(values) && native(flow)) {
        return autodiff::splat_sum(values, flow);
    }
    let [b, _, h, w] = dims;
    if flow.dims() != [b, 2, h, w] {
        return None;
    }
    let out = splat::splat_sum(
        tracked::values(&flex_values(values.clone())),
        tracked::values(&flex_values(flow.clone())),
        dims,
    );
    Some(Tensor::from_data(
        TensorData::new(out, dims),
        &values.device(),
    ))
}

#[cfg(test)]
pub(crate) mod tests;
