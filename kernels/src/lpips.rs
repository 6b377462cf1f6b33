//! The LPIPS head of one layer on the CPU in one pass over the features: per pixel the channel
//! norms of both images, then the head-weighted squared difference of the unit vectors
//! (Burn's tensor form takes nine elementwise passes and as many temporaries).

use rayon::prelude::*;

/// Pixels per task: the norms of a chunk stay in L1 while the channels stream past.
const CHUNK: usize = 512;

/// `eps` of `lpips.normalize_tensor`.
const EPS: f32 = 1e-10;

/// Per pair, the spatial mean of `sum_c lin_c (a_c / (|a| + eps) - b_c / (|b| + eps))^2`.
///
/// # Shapes
/// `features [2B, C, H, W]` (the B first images, then the B second ones), `lin [C]` `-> [B]`
pub fn layer_distance(features: &[f32], lin: &[f32], [b2, c, h, w]: [usize; 4]) -> Vec<f32> {
    let (batch, hw) = (b2 / 2, h * w);
    (0..batch)
        .map(|pair| {
            let a = &features[pair * c * hw..(pair + 1) * c * hw];
            let b = &features[(pair + batch) * c * hw..(pair + batch + 1) * c * hw];
            let total: f64 = (0..hw.div_ceil(CHUNK))
                .into_par_iter()
                .map(|chunk| {
                    let (p0, p1) = (chunk * CHUNK, ((chunk + 1) * CHUNK).min(hw));
                    let n = p1 - p0;
                    let (mut na, mut nb) = (vec![0.0f32; n], vec![0.0f32; n]);
                    for ch in 0..c {
                        let (ra, rb) = (
                            &a[ch * hw + p0..ch * hw + p1],
                            &b[ch * hw + p0..ch * hw + p1],
                        );
                        for i in 0..n {
                            na[i] += ra[i] * ra[i];
                            nb[i] += rb[i] * rb[i];
                        }
                    }
                    na.iter_mut().for_each(|v| *v = 1.0 / (v.sqrt() + EPS));
                    nb.iter_mut().for_each(|v| *v = 1.0 / (v.sqrt() + EPS));
                    let mut d = vec![0.0f32; n];
                    for (ch, &l) in lin.iter().enumerate() {
                        let (ra, rb) = (
                            &a[ch * hw + p0..ch * hw + p1],
                            &b[ch * hw + p0..ch * hw + p1],
                        );
                        for i in 0..n {
                            let e = ra[i] * na[i] - rb[i] * nb[i];
                            d[i] += l * e * e;
                        }
                    }
                    d.iter().map(|&v| v as f64).sum::<f64>()
                })
                .sum();
            (total / hw as f64) as f32
        })
        .collect()
}
