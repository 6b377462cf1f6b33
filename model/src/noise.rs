//! The noise of NoiseBN in training: a per-thread, seedable source, so that a training step is
//! a function of its seed (reseed it at every iteration and a resumed run draws the same noise).

use std::cell::RefCell;

use burn::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

thread_local! {
    static SOURCE: RefCell<(ChaCha8Rng, bool)> = RefCell::new((ChaCha8Rng::seed_from_u64(0), true));
}

/// Restarts this thread's noise at `seed`; `random = false` makes every draw zero (the official
/// `bn_noise_misc`).
pub fn reseed(seed: u64, random: bool) {
    SOURCE.with(|s| *s.borrow_mut() = (ChaCha8Rng::seed_from_u64(seed), random));
}

/// A `[rows, cols]` tensor of N(0, 1) draws (zeros when disabled).
pub fn sample(shape: [usize; 2], device: &Device) -> Tensor<2> {
    let n = shape[0] * shape[1];
    let data = SOURCE.with(|s| {
        let (rng, random) = &mut *s.borrow_mut();
        if !*random {
            return vec![0.0; n];
        }
        (0..n).map(|_| gaussian(rng) as f32).collect()
    });
    crate::tensor_from_vec(data, shape, device)
}

/// A standard normal draw (Box-Muller).
pub(crate) fn gaussian(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
