//! Using a model: for now the paper's metrics ([`MetricNet`]: LPIPS v0.1 AlexNet in both
//! conventions, PSNR, SSIM as the official evaluation computes them), on Burn tensors, batched.
//! Animation, dataset evaluation and export come with the `infer` issue.
#![warn(missing_docs)]

mod error;
mod metrics;

pub use error::{Error, Result};
pub use metrics::{MetricNet, Metrics, image_tensor, load_image, psnr, ssim};
