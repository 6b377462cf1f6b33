//! The SLR networks and their differentiable operators (Burn): fluid encoder with Z,
//! partial-convolution decoder, background network, alpha encoder and refiner, the motion
//! translator, discriminators, softmax splatting and checkpoint import. Nothing here yet: see the
//! `model` issue.
