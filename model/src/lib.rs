//! The SLR networks and their differentiable operators, in Burn (backend chosen by the
//! `Device`; the CPU default is `flex`).
//!
//! So far: reading official SLR-SFS checkpoints ([`Checkpoint`]), the official building blocks
//! with spectral norm and NoiseBN folded for inference ([`layers`]), the five SLR sub-networks,
//! softmax splatting ([`splat_sum`]) and the test-mode SLR forward ([`Slr::encode`] once per
//! video, [`Slr::render`] per frame), checked against the official forward pass, and the
//! single-layer baseline ([`SingleLayer`]); [`Generator`] loads whichever a checkpoint holds.
#![warn(missing_docs)]

mod checkpoint;
mod encoder;
mod error;
mod generator;
pub mod layers;
mod lpips;
mod motion;
pub mod noise;
mod nets;
mod single_layer;
mod slr;
mod splat;
mod tensor_io;

pub use checkpoint::{Checkpoint, RawTensor, param_id, state_dict};
pub use encoder::{FluidEncoder, FluidEncoding};
pub use error::{Error, Result};
pub use generator::{Generator, GeneratorKind, check_options};
pub use lpips::LpipsAlex;
pub use motion::MotionTranslator;
pub use nets::{AlphaEncoder, BackgroundNet, PConvDecoder};
pub use single_layer::{SingleLayer, SingleLayerState};
pub use slr::{Slr, SlrFrame, SlrState};
pub use splat::{composite, splat_sum};
pub use tensor_io::{tensor_from_vec, tensor_to_vec};
