//! The paper's metrics, matching the official evaluation code (`evaluation/animation/
//! metrics.py`, `models/losses/ssim.py`) and the reference `lpips` package.

use std::path::Path;

use burn::prelude::*;
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use model::{Checkpoint, LpipsAlex, tensor_from_vec, tensor_to_vec};
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// The four numbers reported per image pair.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// LPIPS v0.1 AlexNet with inputs in [-1, 1] (the standard convention).
    pub lpips: f64,
    /// The same network fed [0, 1] images without mapping: what the SLR-SFS evaluation does and
    /// what the paper's tables report.
    pub lpips_slr: f64,
    /// `10 log10(1 / MSE)` over [0, 1] RGB, dB.
    pub psnr: f64,
    /// SSIM: 11x11 Gaussian window (sigma 1.5) per channel, zero padding, C1 = 0.01^2,
    /// C2 = 0.03^2, mean over channels and pixels.
    pub ssim: f64,
}

/// Reads an image as RGB (PNG or JPEG; a truncated JPEG is an error, not a grey-filled image).
pub fn load_image(path: &Path) -> Result<image::RgbImage> {
    Ok(formats::image_io::open_rgb(path)?)
}

/// An RGB image as a `[1, 3, H, W]` tensor in [0, 1] (8-bit values / 255).
pub fn image_tensor(img: &image::RgbImage, device: &Device) -> Tensor<4> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut data = vec![0.0f32; 3 * w * h];
    for (i, p) in img.pixels().enumerate() {
        for c in 0..3 {
            data[c * w * h + i] = p.0[c] as f32 / 255.0;
        }
    }
    tensor_from_vec(data, [1, 3, h, w], device)
}

/// PSNR of each pair, dB. Inputs in [0, 1]. Identical images give 100 dB (the MSE is floored
/// at 1e-10) instead of infinity, so that results stay valid JSON numbers and means stay finite.
///
/// # Shapes
/// `[batch, C, H, W] x 2 -> [batch]`
pub fn psnr(a: Tensor<4>, b: Tensor<4>) -> Tensor<1> {
    let [n, c, h, w] = a.dims();
    let mse = (a - b)
        .powi_scalar(2)
        .reshape([n, c * h * w])
        .mean_dim(1)
        .reshape([n]);
    mse.clamp_min(1e-10).recip().log() * (10.0 / std::f32::consts::LN_10)
}

/// SSIM of each pair (see [`Metrics::ssim`]). Inputs in [0, 1].
///
/// # Shapes
/// `[batch, C, H, W] x 2 -> [batch]`
pub fn ssim(a: Tensor<4>, b: Tensor<4>) -> Tensor<1> {
    let [n, c, h, w] = a.dims();
    let device = a.device();
    let g: Vec<f64> = (0..11)
        .map(|x| (-((x as f64 - 5.0).powi(2)) / (2.0 * 1.5 * 1.5)).exp())
        .collect();
    let s: f64 = g.iter().sum();
    let window: Vec<f32> = (0..121)
        .map(|i| (g[i / 11] * g[i % 11] / (s * s)) as f32)
        .collect();
    let kernel = tensor_from_vec(window.repeat(c), [c, 1, 11, 11], &device);
    let blur = |x: Tensor<4>| {
        conv2d(
            x,
            kernel.clone(),
            None,
            ConvOptions::new([1, 1], [5, 5], [1, 1], c),
        )
    };
    let (mu1, mu2) = (blur(a.clone()), blur(b.clone()));
    let (mu1_sq, mu2_sq, mu12) = (
        mu1.clone().powi_scalar(2),
        mu2.clone().powi_scalar(2),
        mu1 * mu2,
    );
    let s1 = blur(a.clone().powi_scalar(2)) - mu1_sq.clone();
    let s2 = blur(b.clone().powi_scalar(2)) - mu2_sq.clone();
    let s12 = blur(a * b) - mu12.clone();
    let (c1, c2) = (0.01f32 * 0.01, 0.03f32 * 0.03);
    let map = ((mu12 * 2.0 + c1) * (s12 * 2.0 + c2)) / ((mu1_sq + mu2_sq + c1) * (s1 + s2 + c2));
    map.reshape([n, c * h * w]).mean_dim(1).reshape([n])
}

/// The smallest image side LPIPS (AlexNet) is defined on, pixels: conv1 (11x11, stride 4,
/// padding 2) and the two 3x3 stride-2 max pools must each leave at least one output, which
/// needs `(side - 7) / 4 + 1 >= 7`. The reference `lpips` package fails below it too.
pub const LPIPS_MIN_SIDE: usize = 31;

/// Refuses images smaller than [`LPIPS_MIN_SIDE`] on either side (or empty ones); `what` names
/// the input in the error.
pub fn check_metric_size(width: usize, height: usize, what: &str) -> Result<()> {
    if width < LPIPS_MIN_SIDE || height < LPIPS_MIN_SIDE {
        return Err(Error::Options(format!(
            "{what}: {width}x{height} is smaller than the {LPIPS_MIN_SIDE}x{LPIPS_MIN_SIDE} \
             pixels the metrics need (LPIPS's AlexNet)"
        )));
    }
    Ok(())
}

/// The LPIPS network, loaded once, and the metrics of image batches.
pub struct MetricNet {
    lpips: LpipsAlex,
}

impl MetricNet {
    /// Loads LPIPS v0.1 AlexNet from `weights` (the `.safetensors` of the shared folder, or a
    /// file with the same keys).
    pub fn load(weights: &Path, device: &Device) -> Result<Self> {
        let ckpt = Checkpoint::open(weights)?;
        Ok(Self {
            lpips: LpipsAlex::load(&ckpt, device)?,
        })
    }

    /// LPIPS with random weights (PyTorch's default initialisation from `seed`): the real
    /// network's cost, values without meaning (`slr bench` where no weights are at hand).
    pub fn random(seed: u64, device: &Device) -> Result<Self> {
        Ok(Self {
            lpips: LpipsAlex::load(&Checkpoint::fresh(seed, None), device)?,
        })
    }

    /// Loads LPIPS from the files a PyTorch user has: torchvision's ImageNet AlexNet
    /// (`alexnet-owt-7be5be79.pth`, keys `features.{0,3,6,8,10}.*`) and the LPIPS v0.1 heads
    /// (`lpips/weights/v0.1/alex.pth`, keys `lin{0..4}.model.1.weight`). The input scaling
    /// constants are LPIPS's fixed `ScalingLayer` values.
    pub fn load_official(alexnet: &Path, heads: &Path, device: &Device) -> Result<Self> {
        let backbone = Checkpoint::open(alexnet)?;
        let lin = Checkpoint::open(heads)?;
        let mut tensors = std::collections::BTreeMap::new();
        for (k, t) in backbone.tensors() {
            if k.starts_with("features.") {
                tensors.insert(k.clone(), t.clone());
            }
        }
        for i in 0..5 {
            let key = format!("lin{i}.model.1.weight");
            let t = lin
                .tensors()
                .get(&key)
                .or_else(|| lin.tensors().get(&format!("lin{i}.weight")))
                .ok_or_else(|| model::Error::MissingKey {
                    path: heads.to_path_buf(),
                    key: key.clone(),
                })?;
            tensors.insert(format!("lin{i}.weight"), t.clone());
        }
        let shift = model::RawTensor {
            shape: vec![3],
            data: vec![-0.030, -0.088, -0.188],
        };
        let scale = model::RawTensor {
            shape: vec![3],
            data: vec![0.458, 0.448, 0.450],
        };
        tensors.insert("scaling.shift".into(), shift);
        tensors.insert("scaling.scale".into(), scale);
        let merged = Checkpoint::from_tensors(alexnet, tensors, None);
        Ok(Self {
            lpips: LpipsAlex::load(&merged, device)?,
        })
    }

    /// LPIPS (standard convention) of each pair of `[batch, 3, H, W]` images in [0, 1], at
    /// least [`LPIPS_MIN_SIDE`] pixels on each side.
    pub fn lpips(&self, pred: Tensor<4>, gt: Tensor<4>) -> Result<Vec<f32>> {
        let [_, _, h, w] = pred.dims();
        check_metric_size(w, h, "the image")?;
        Ok(tensor_to_vec(self.lpips.forward_unit(pred, gt)))
    }

    /// All four metrics for each pair of `pred` and `gt` (`[batch, 3, H, W]` in [0, 1], at
    /// least [`LPIPS_MIN_SIDE`] pixels on each side).
    pub fn evaluate(&self, pred: Tensor<4>, gt: Tensor<4>) -> Result<Vec<Metrics>> {
        if pred.dims() != gt.dims() {
            return Err(Error::Options(format!(
                "the predictions are {:?} but the targets {:?}",
                pred.dims(),
                gt.dims()
            )));
        }
        let lpips = self.lpips(pred.clone(), gt.clone())?;
        let lpips_slr = tensor_to_vec(self.lpips.forward(pred.clone(), gt.clone()));
        let p = tensor_to_vec(psnr(pred.clone(), gt.clone()));
        let s = tensor_to_vec(ssim(pred, gt));
        Ok((0..p.len())
            .map(|i| Metrics {
                lpips: lpips[i] as f64,
                lpips_slr: lpips_slr[i] as f64,
                psnr: p[i] as f64,
                ssim: s[i] as f64,
            })
            .collect())
    }

    /// The metrics of two image files of the same size.
    pub fn evaluate_files(&self, pred: &Path, gt: &Path, device: &Device) -> Result<Metrics> {
        let (a, b) = (load_image(pred)?, load_image(gt)?);
        if a.dimensions() != b.dimensions() {
            return Err(Error::SizeMismatch {
                a: pred.display().to_string(),
                aw: a.width(),
                ah: a.height(),
                b: gt.display().to_string(),
                bw: b.width(),
                bh: b.height(),
            });
        }
        check_metric_size(
            a.width() as usize,
            a.height() as usize,
            &pred.display().to_string(),
        )?;
        Ok(self.evaluate(image_tensor(&a, device), image_tensor(&b, device))?[0])
    }
}
