//! The tensors of [`super::Checkpoint::fresh`]: PyTorch's default initialisation, generated on
//! demand for the keys a network asks for.

use std::collections::BTreeMap;

use super::RawTensor;

/// Tensors generated on demand with PyTorch's default initialisation.
#[derive(Debug)]
pub(super) struct Fresh {
    pub(super) rng: rand_chacha::ChaCha8Rng,
    pub(super) generated: BTreeMap<String, RawTensor>,
}

impl Fresh {
    /// `(u, v)` of the weight `{stem}weight_orig` (or a random unit pair when it was not made).
    fn power_iteration(
        &mut self,
        stem: &str,
        shape: &[usize],
        is_u: bool,
    ) -> (RawTensor, RawTensor) {
        let w = self.generated.get(&format!("{stem}weight_orig")).cloned();
        let (rows, cols) = match &w {
            Some(w) => (w.shape[0], w.shape[1..].iter().product::<usize>()),
            None if is_u => (shape[0], 1),
            None => (1, shape[0]),
        };
        let unit = |n: usize, rng: &mut rand_chacha::ChaCha8Rng| -> Vec<f64> {
            let g: Vec<f64> = (0..n).map(|_| crate::noise::gaussian(rng)).collect();
            let norm = g.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
            g.iter().map(|x| x / norm).collect()
        };
        let mut u = unit(rows, &mut self.rng);
        let mut v = unit(cols, &mut self.rng);
        if let Some(w) = &w {
            let normalise = |x: Vec<f64>| {
                let n = x.iter().map(|a| a * a).sum::<f64>().sqrt().max(1e-12);
                x.into_iter().map(|a| a / n).collect::<Vec<f64>>()
            };
            for _ in 0..15 {
                v = normalise(
                    (0..cols)
                        .map(|c| (0..rows).map(|r| w.data[r * cols + c] as f64 * u[r]).sum())
                        .collect(),
                );
                u = normalise(
                    (0..rows)
                        .map(|r| (0..cols).map(|c| w.data[r * cols + c] as f64 * v[c]).sum())
                        .collect(),
                );
            }
        }
        let f = |x: Vec<f64>| x.into_iter().map(|a| a as f32).collect::<Vec<f32>>();
        (
            RawTensor {
                shape: vec![rows],
                data: f(u),
            },
            RawTensor {
                shape: vec![cols],
                data: f(v),
            },
        )
    }

    pub(super) fn tensor(&mut self, key: &str, shape: &[usize]) -> RawTensor {
        use rand::Rng;
        if let Some(t) = self.generated.get(key) {
            return t.clone();
        }
        let n: usize = shape.iter().product();
        let leaf = key.rsplit('.').next().unwrap_or(key);
        let data: Vec<f32> = match leaf {
            "stored_mean" | "accumulation_counter" | "running_mean" => vec![0.0; n],
            "stored_var" | "running_var" => vec![1.0; n],
            "weight_u" | "weight_v" => {
                // From the sibling weight: 15 power iterations from a random direction (what
                // `torch.nn.utils.parametrizations.spectral_norm` does at construction), so that
                // a fresh network is usable in eval mode too.
                let stem = &key[..key.len() - leaf.len()];
                let (u, v) = self.power_iteration(stem, shape, leaf == "weight_u");
                self.generated.insert(format!("{stem}weight_u"), u.clone());
                self.generated.insert(format!("{stem}weight_v"), v.clone());
                return if leaf == "weight_u" { u } else { v };
            }
            // The discriminator's plain convolutions: `init_weights("xavier", 0.02)`, bias 0
            // (its spectral-normed ones keep the default: the official init touches only the
            // derived `weight`, not `weight_orig`).
            "weight" if key.starts_with("netD.") && shape.len() == 4 => {
                let fan_in: usize = shape[1..].iter().product();
                let fan_out = shape[0] * shape[2..].iter().product::<usize>();
                let std = 0.02 * (2.0 / (fan_in + fan_out) as f64).sqrt();
                (0..n)
                    .map(|_| (crate::noise::gaussian(&mut self.rng) * std) as f32)
                    .collect()
            }
            "bias" if key.starts_with("netD.") => vec![0.0; n],
            _ => {
                // Weights: fan_in = product of all but the first extent; biases: the fan_in of
                // the sibling weight.
                let fan_in = if leaf == "bias" && shape.len() == 1 {
                    let stem = &key[..key.len() - leaf.len()];
                    ["weight_orig", "weight"]
                        .iter()
                        .find_map(|w| self.generated.get(&format!("{stem}{w}")))
                        .map(|w| w.shape[1..].iter().product::<usize>())
                        .unwrap_or(shape[0])
                } else {
                    shape[1..].iter().product::<usize>().max(1)
                };
                let bound = 1.0 / (fan_in as f64).sqrt();
                (0..n)
                    .map(|_| self.rng.random_range(-bound..bound) as f32)
                    .collect()
            }
        };
        let t = RawTensor {
            shape: shape.to_vec(),
            data,
        };
        self.generated.insert(key.to_string(), t.clone());
        t
    }
}
