//! The SLR networks and their differentiable operators, in Burn (backend chosen by the
//! `Device`; the CPU default is `flex`).
//!
//! Every network has a configuration in Burn's `Config` style ([`SlrConfig::official_v1`],
//! [`MotionTranslatorConfig`], [`DiscriminatorConfig`], [`PerceptualConfig`]) that builds it,
//! freshly initialised as PyTorch does (`init_seeded`, through [`Checkpoint::fresh`]) or from
//! a checkpoint (`load`, under the keys of one table per architecture: [`weights`]); a
//! network's `X::load(ckpt)` reads the configuration from the checkpoint first. Official
//! SLR-SFS checkpoints are read ([`Checkpoint`]) and written back under their keys
//! ([`state_dict`]); a missing key is an error, keys no network reads are reported. The
//! official blocks ([`layers`]) run in eval mode on a plain device and in training mode on an
//! autodiff one. Networks: the five SLR sub-networks, the single-layer baseline
//! ([`SingleLayer`]), the SPADE U-Net motion translator, the multiscale discriminator, VGG19
//! and LPIPS AlexNet. Operators: softmax splatting ([`splat_sum`]) and the composite. The SLR
//! forward comes in test mode ([`Slr::encode`] once per video, [`Slr::render`] per frame,
//! checked against the official forward pass) and training mode ([`Slr::forward_train`]);
//! [`Generator`] loads whichever generator a checkpoint holds. On flex (plain or under
//! autodiff) the convolutions, pooling, upsampling, NoiseBN and the splat run as native CPU
//! kernels ([`cpu`]): same operators, faster.
#![warn(missing_docs)]

mod checkpoint;
pub mod cpu;
pub mod depth;
mod device;
mod discriminator;
mod encoder;
mod error;
pub mod flow;
mod generator;
pub mod layers;
mod lpips;
mod motion;
mod nets;
pub mod noise;
mod single_layer;
mod slr;
mod splat;
mod tensor_io;
mod training;
mod vgg;
pub mod weights;

pub use checkpoint::{Checkpoint, RawTensor, param_id, state_dict};
pub use device::{device_named, device_names, devices_named, is_cuda_group};
pub use discriminator::{
    DISCRIMINATOR_PREFIX, Discriminator, DiscriminatorConfig, PatchDiscriminator,
    feature_matching_loss, hinge_discriminator_loss, hinge_generator_loss,
};
pub use encoder::{FluidEncoder, FluidEncoding};
pub use error::{Error, Result};
pub use generator::{Generator, GeneratorKind, check_options, unexpected_keys};
pub use lpips::LpipsAlex;
pub use motion::{MotionTranslator, MotionTranslatorConfig};
pub use nets::{AlphaEncoder, BackgroundNet, PConvDecoder};
pub use single_layer::{SingleLayer, SingleLayerConfig, SingleLayerState};
pub use slr::{Slr, SlrConfig, SlrFrame, SlrState};
pub use splat::{composite, splat_sum};
pub use tensor_io::{tensor_from_vec, tensor_to_vec};
pub use training::{SlrTrainOutput, Triplet};
pub use vgg::{PERCEPTUAL_WEIGHTS, PerceptualConfig, VGG_PREFIX, Vgg19, perceptual_distance};
