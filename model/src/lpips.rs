//! LPIPS v0.1 with the AlexNet backbone (Zhang et al., CVPR 2018), as the reference `lpips`
//! package computes it.

use burn::module::Param;
use burn::prelude::*;
use burn::tensor::activation::relu;
use burn::tensor::s;

use crate::layers::Conv2d;
use crate::{Checkpoint, Result, tensor_from_vec};

/// AlexNet `features.{0,3,6,8,10}` and the five linear heads `lin{0..4}`, with the input
/// scaling layer (`scaling.shift`, `scaling.scale`).
#[derive(Module, Debug)]
pub struct LpipsAlex {
    /// conv1 (11x11, stride 4, pad 2) .. conv5.
    pub features: Vec<Conv2d>,
    /// Head weights `[1, C, 1, 1]`.
    pub lin: Vec<Param<Tensor<4>>>,
    /// `[1, 3, 1, 1]`.
    pub shift: Param<Tensor<4>>,
    /// `[1, 3, 1, 1]`.
    pub scale: Param<Tensor<4>>,
}

const CHANNELS: [usize; 6] = [3, 64, 192, 384, 256, 256];

impl LpipsAlex {
    /// Loads the LPIPS AlexNet weights (e.g. `weights/lpips_alex_v0.1.safetensors`).
    pub fn load(ckpt: &Checkpoint, device: &Device) -> Result<Self> {
        let geometry = [(11, 2, 4), (5, 2, 1), (3, 1, 1), (3, 1, 1), (3, 1, 1)];
        let index = [0, 3, 6, 8, 10];
        let features = (0..5)
            .map(|i| {
                let (k, pad, stride) = geometry[i];
                Ok(Conv2d::load_plain(
                    ckpt,
                    &format!("features.{}", index[i]),
                    [CHANNELS[i], CHANNELS[i + 1], k],
                    pad,
                    device,
                )?
                .with_stride(stride))
            })
            .collect::<Result<_>>()?;
        let lin = (0..5)
            .map(|i| {
                let c = CHANNELS[i + 1];
                let w = ckpt.get(&format!("lin{i}.weight"), &[1, c, 1, 1])?;
                Ok(Param::from_tensor(tensor_from_vec(
                    w.data.clone(),
                    [1, c, 1, 1],
                    device,
                )))
            })
            .collect::<Result<_>>()?;
        let vec3 = |key: &str| -> Result<Param<Tensor<4>>> {
            let t = ckpt.get(key, &[3])?;
            Ok(Param::from_tensor(tensor_from_vec(
                t.data.clone(),
                [1, 3, 1, 1],
                device,
            )))
        };
        Ok(Self {
            features,
            lin,
            shift: vec3("scaling.shift")?,
            scale: vec3("scaling.scale")?,
        })
    }

    /// The five ReLU outputs of AlexNet for scaled inputs.
    pub fn taps(&self, x: Tensor<4>) -> Vec<Tensor<4>> {
        let pool = max_pool_3x3_s2;
        let mut x = (x - self.shift.val()) / self.scale.val();
        let mut taps = Vec::with_capacity(5);
        for (i, conv) in self.features.iter().enumerate() {
            if i == 1 || i == 2 {
                x = pool(x);
            }
            x = relu(conv.forward(x));
            taps.push(x.clone());
        }
        taps
    }

    /// LPIPS distance of each pair, inputs as given to the network (the standard convention
    /// is images in [-1, 1]).
    ///
    /// # Shapes
    /// `a, b [batch, 3, H, W] -> [batch]`
    pub fn forward(&self, a: Tensor<4>, b: Tensor<4>) -> Tensor<1> {
        let batch = a.dims()[0];
        let unit = |t: Tensor<4>| {
            let norm = t.clone().powi_scalar(2).sum_dim(1).sqrt();
            t / (norm + 1e-10)
        };
        let mut total = Tensor::<1>::zeros([batch], &a.device());
        // Both images through the backbone as one batch: one convolution call per layer.
        for (f, lin) in self
            .taps(Tensor::cat(vec![a, b], 0))
            .into_iter()
            .zip(&self.lin)
        {
            let (fa, fb) = (f.clone().narrow(0, 0, batch), f.narrow(0, batch, batch));
            let d = (unit(fa) - unit(fb)).powi_scalar(2) * lin.val();
            let [_, _, h, w] = d.dims();
            total = total
                + d.sum_dim(1)
                    .reshape([batch, h * w])
                    .mean_dim(1)
                    .reshape([batch]);
        }
        total
    }
}

/// `MaxPool2d(3, stride 2, no padding)` as the maximum of nine strided views (the same values
/// as `max_pool2d`, a third of its time on flex).
fn max_pool_3x3_s2(x: Tensor<4>) -> Tensor<4> {
    let [_, _, h, w] = x.dims();
    let (oh, ow) = ((h - 3) / 2 + 1, (w - 3) / 2 + 1);
    let mut out: Option<Tensor<4>> = None;
    for dy in 0..3 {
        for dx in 0..3 {
            let v = x
                .clone()
                .slice(s![.., .., dy..dy + 2 * oh - 1;2, dx..dx + 2 * ow - 1;2]);
            out = Some(match out {
                Some(m) => m.max_pair(v),
                None => v,
            });
        }
    }
    out.expect("nine views")
}

#[cfg(test)]
mod tests {
    use burn::prelude::*;
    use burn::tensor::module::max_pool2d;
    use burn::tensor::ops::MaxPoolOptions;

    #[test]
    fn strided_max_pool_equals_burns() {
        let device = Device::flex();
        for (h, w) in [(95, 127), (47, 63), (8, 9)] {
            let x = Tensor::<4>::random(
                [2, 3, h, w],
                burn::tensor::Distribution::Normal(0.0, 1.0),
                &device,
            );
            let a = super::max_pool_3x3_s2(x.clone());
            let b = max_pool2d(x, MaxPoolOptions::new([3, 3]).with_stride([2, 2]));
            assert_eq!(a.dims(), b.dims());
            let d: f32 = (a - b).abs().max().into_scalar();
            assert_eq!(d, 0.0);
        }
    }
}
