//! Residual sums over whole buffers, in place and in parallel: `x + y` and a ViT's layer-scaled
//! `x + y s` (one scale per channel). Each value is rounded as the two tensor operations would
//! round it (the product, then the sum), so the results are the same bits; on the plain flex
//! device Burn's element-wise operations run on one thread.

use rayon::prelude::*;

/// Floats per parallel task.
const CHUNK: usize = 1 << 14;

/// `y <- x + y` for `x` and `y` of one length (panics otherwise).
pub fn add_in_place(y: &mut [f32], x: &[f32]) {
    assert_eq!(y.len(), x.len(), "one addend per value");
    y.par_chunks_mut(CHUNK)
        .zip(x.par_chunks(CHUNK))
        .for_each(|(y, x)| add(y, x));
}

/// `y <- x + y scale` for rows of `scale.len()` channels: `y` and `x` are `[rows, C]` row-major,
/// `scale [C]`. Panics when the lengths disagree.
pub fn add_scaled_in_place(y: &mut [f32], x: &[f32], scale: &[f32]) {
    let c = scale.len().max(1);
    assert!(
        y.len() == x.len() && y.len().is_multiple_of(c),
        "[rows, {c}] values and addends"
    );
    let rows = (CHUNK / c).max(1) * c;
    y.par_chunks_mut(rows)
        .zip(x.par_chunks(rows))
        .for_each(|(y, x)| {
            for (y, x) in y.chunks_exact_mut(c).zip(x.chunks_exact(c)) {
                add_scaled(y, x, scale);
            }
        });
}

widest! {
    fn add(y: &mut [f32], x: &[f32]) {
        for (y, &x) in y.iter_mut().zip(x) {
            *y += x;
        }
    }
}

widest! {
    fn add_scaled(y: &mut [f32], x: &[f32], scale: &[f32]) {
        for ((y, &x), &s) in y.iter_mut().zip(x).zip(scale) {
            // Two roundings, as `x + y * s` in two tensor operations (no fused multiply-add).
            let product = *y * s;
            *y = x + product;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::values;

    #[test]
    fn the_sums_round_as_two_operations() {
        let (rows, c) = (700, 48);
        let x = values(rows * c, 1);
        let y = values(rows * c, 2);
        let s = values(c, 3);
        let mut got = y.clone();
        add_scaled_in_place(&mut got, &x, &s);
        for (i, g) in got.iter().enumerate() {
            let product = y[i] * s[i % c];
            assert_eq!(g.to_bits(), (x[i] + product).to_bits(), "{i}");
        }
        let mut got = y.clone();
        add_in_place(&mut got, &x);
        for (i, g) in got.iter().enumerate() {
            assert_eq!(g.to_bits(), (x[i] + y[i]).to_bits(), "{i}");
        }
    }
}
