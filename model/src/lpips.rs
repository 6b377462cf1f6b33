//! LPIPS v0.1 with the AlexNet backbone (Zhang et al., CVPR 2018), as the reference `lpips`
//! package computes it.

use burn::module::Param;
use burn::prelude::*;

use crate::layers::Conv2d;
use crate::weights::lpips as keys;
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
                    &keys::feature(index[i]),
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
                let w = ckpt.get(&keys::lin(i), &[1, c, 1, 1])?;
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
            shift: vec3(keys::SHIFT)?,
            scale: vec3(keys::SCALE)?,
        })
    }

    /// The five ReLU outputs of AlexNet for scaled inputs.
    pub fn taps(&self, x: Tensor<4>) -> Vec<Tensor<4>> {
        self.taps_of(x, 1.0, 0.0)
    }

    /// [`Self::taps`] of `mul x + add`, the input map folded into the scaling layer:
    /// `((mul x + add) - shift) / scale` as one per-channel `x * m + a` pass.
    fn taps_of(&self, x: Tensor<4>, mul: f32, add: f32) -> Vec<Tensor<4>> {
        let c = self.shift.dims()[1];
        let inv = self.scale.val().recip().reshape([c]);
        let offset = (-self.shift.val().reshape([c]) + add) * inv.clone();
        let mut x = crate::cpu::channel_affine(x, inv * mul, offset, false);
        let mut taps = Vec::with_capacity(5);
        for (i, conv) in self.features.iter().enumerate() {
            if i == 1 || i == 2 {
                x = crate::cpu::max_pool2d(x, 3, 2, 0);
            }
            x = conv.forward_relu(x);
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
        self.distance(a, b, 1.0, 0.0)
    }

    /// [`Self::forward`] of images in [0, 1] mapped to [-1, 1] (`2 x - 1`, folded into the
    /// input scaling: no extra pass).
    ///
    /// # Shapes
    /// `a, b [batch, 3, H, W] -> [batch]`
    pub fn forward_unit(&self, a: Tensor<4>, b: Tensor<4>) -> Tensor<1> {
        self.distance(a, b, 2.0, -1.0)
    }

    fn distance(&self, a: Tensor<4>, b: Tensor<4>, mul: f32, add: f32) -> Tensor<1> {
        let batch = a.dims()[0];
        let mut total = Tensor::<1>::zeros([batch], &a.device());
        // Both images through the backbone as one batch: one convolution call per layer.
        for (f, lin) in self
            .taps_of(Tensor::cat(vec![a, b], 0), mul, add)
            .into_iter()
            .zip(&self.lin)
        {
            total = total + layer_distance(f, lin.val());
        }
        total
    }
}

/// One layer's term for each pair: the spatial mean of the head-weighted squared difference of
/// the channel-normalised features (`lpips.normalize_tensor`, eps 1e-10).
///
/// # Shapes
/// `features [2B, C, H, W]` (first images, then second ones), `lin [1, C, 1, 1]` `-> [B]`
fn layer_distance(features: Tensor<4>, lin: Tensor<4>) -> Tensor<1> {
    if crate::cpu::native(&features) && crate::cpu::native(&lin) {
        return crate::cpu::lpips_layer(features, lin);
    }
    let [b2, _, h, w] = features.dims();
    let batch = b2 / 2;
    let unit = |t: Tensor<4>| {
        let norm = t.clone().powi_scalar(2).sum_dim(1).sqrt();
        t / (norm + 1e-10)
    };
    let (fa, fb) = (
        features.clone().narrow(0, 0, batch),
        features.narrow(0, batch, batch),
    );
    let d = (unit(fa) - unit(fb)).powi_scalar(2) * lin;
    d.sum_dim(1)
        .reshape([batch, h * w])
        .mean_dim(1)
        .reshape([batch])
}

#[cfg(test)]
mod tests {
    use burn::prelude::*;
    use burn::tensor::Distribution;

    #[test]
    fn the_native_layer_distance_equals_the_tensor_formula() {
        let plain = Device::flex();
        let tracked = Device::flex().autodiff();
        // Two pairs; more pixels than one task's chunk; a zero feature vector (norm 0).
        let mut f = Tensor::<4>::random([4, 7, 23, 31], Distribution::Normal(0.0, 1.0), &plain)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for c in 0..7 {
            f[c * 23 * 31 + 5] = 0.0;
        }
        let f = Tensor::<4>::from_data(TensorData::new(f, [4, 7, 23, 31]), &plain);
        let lin = Tensor::<4>::random([1, 7, 1, 1], Distribution::Uniform(0.0, 1.0), &plain);
        let native = super::layer_distance(f.clone(), lin.clone());
        let generic = super::layer_distance(
            Tensor::from_data(f.into_data(), &tracked),
            Tensor::from_data(lin.into_data(), &tracked),
        );
        let native = native.into_data().try_to_vec::<f32>().unwrap();
        let generic = generic.into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(native.len(), 2);
        for (a, b) in native.iter().zip(&generic) {
            assert!(
                (a - b).abs() <= 1e-5 * b.abs().max(1.0),
                "{native:?} vs {generic:?}"
            );
        }
    }
}
