//! Resizing a stack of planes to any size by separable per-axis taps: each output row is the
//! taps' mix of input rows (whole rows, vectorised), then each output value the taps' mix of
//! that row's values. The taps come from the dense `[n_out, n_in]` matrix of one axis (the
//! rule's single definition, e.g. `model::layers::interpolate::weights`), so any rule runs
//! here: bilinear with either `align_corners`, bicubic, nearest.

use std::mem::MaybeUninit;

use rayon::prelude::*;

/// The nonzero weights of each row of a one-axis resampling matrix, padded to the same count.
#[derive(Clone, Debug, PartialEq)]
pub struct Taps {
    /// Taps per output index.
    taps: usize,
    /// `[n_out, taps]` input indices.
    index: Vec<usize>,
    /// `[n_out, taps]` weights (0 where a row has fewer taps).
    weight: Vec<f32>,
    /// Input length.
    n_in: usize,
}

impl Taps {
    /// The taps of a dense row-major `[n_out, n_in]` matrix (its nonzero entries, in order).
    ///
    /// # Panics
    /// If `n_in` is 0 or does not divide `dense.len()`.
    pub fn from_dense(dense: &[f32], n_in: usize) -> Self {
        assert!(
            n_in > 0 && dense.len().is_multiple_of(n_in),
            "a [n_out, {n_in}] matrix"
        );
        let rows = || dense.chunks_exact(n_in);
        let taps = rows()
            .map(|r| r.iter().filter(|&&v| v != 0.0).count())
            .max()
            .unwrap_or(0)
            .max(1);
        let n_out = dense.len() / n_in;
        let (mut index, mut weight) = (vec![0; n_out * taps], vec![0.0; n_out * taps]);
        for (o, row) in rows().enumerate() {
            let nonzero = row.iter().enumerate().filter(|&(_, &v)| v != 0.0);
            for (k, (i, &v)) in nonzero.enumerate() {
                index[o * taps + k] = i;
                weight[o * taps + k] = v;
            }
        }
        Self {
            taps,
            index,
            weight,
            n_in,
        }
    }

    /// Output length.
    pub fn n_out(&self) -> usize {
        self.index.len() / self.taps
    }

    /// Input length.
    pub fn n_in(&self) -> usize {
        self.n_in
    }

    fn of(&self, o: usize) -> impl Iterator<Item = (usize, f32)> + '_ {
        let r = o * self.taps..(o + 1) * self.taps;
        self.index[r.clone()]
            .iter()
            .copied()
            .zip(self.weight[r].iter().copied())
    }
}

/// `x [planes, h, w]` row-major `-> [planes, rows.n_out(), cols.n_out()]`: every output row
/// `y` is `sum_k rows_k x[i_k]` over whole rows, then every value `sum_k cols_k row[j_k]`.
///
/// # Panics
/// If `x.len() != planes h w` with `h = rows.n_in()`, `w = cols.n_in()`.
pub fn resize(x: &[f32], planes: usize, rows: &Taps, cols: &Taps) -> Vec<f32> {
    let (h, w) = (rows.n_in(), cols.n_in());
    assert_eq!(
        x.len(),
        planes * h * w,
        "resize: [{planes}, {h}, {w}] values"
    );
    let (height, width) = (rows.n_out(), cols.n_out());
    let write = |out: &mut [MaybeUninit<f32>]| {
        out.par_chunks_mut(width.max(1)).enumerate().for_each_init(
            || vec![0f32; w],
            |mixed, (r, dst)| {
                let (p, y) = (r / height, r % height);
                let plane = &x[p * h * w..(p + 1) * h * w];
                resize_row(plane, w, rows, y, cols, mixed, dst);
            },
        )
    };
    // SAFETY: every output row (`planes x height` of them, `width` values each) is written.
    unsafe { crate::scratch::written_by(planes * height * width, write) }
}

widest! {
    /// Output row `y` of one plane into `dst [width]`; `mixed [w]` is scratch.
    fn resize_row(
        plane: &[f32],
        w: usize,
        rows: &Taps,
        y: usize,
        cols: &Taps,
        mixed: &mut [f32],
        dst: &mut [MaybeUninit<f32>],
    ) {
        mixed.fill(0.0);
        for (i, weight) in rows.of(y) {
            for (m, &v) in mixed.iter_mut().zip(&plane[i * w..(i + 1) * w]) {
                *m += weight * v;
            }
        }
        let t = cols.taps;
        if t == 2 {
            // Bilinear: two taps an output, read without bounds checks (every index is below
            // the input length, `Taps::from_dense`): 10-12% of the head's resize.
            assert!(mixed.len() >= cols.n_in);
            for ((d, index), weight) in dst
                .iter_mut()
                .zip(cols.index.chunks_exact(2))
                .zip(cols.weight.chunks_exact(2))
            {
                // SAFETY: the taps' indices are below `n_in <= mixed.len()`.
                let (a, b) =
                    unsafe { (*mixed.get_unchecked(index[0]), *mixed.get_unchecked(index[1])) };
                *d = MaybeUninit::new(weight[0] * a + weight[1] * b);
            }
            return;
        }
        for ((d, index), weight) in dst
            .iter_mut()
            .zip(cols.index.chunks_exact(t))
            .zip(cols.weight.chunks_exact(t))
        {
            let v = index.iter().zip(weight).fold(0.0, |s, (&j, &wt)| s + wt * mixed[j]);
            *d = MaybeUninit::new(v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::values;

    /// A dense `[n_out, n_in]` linear-interpolation matrix (`align_corners = False`).
    fn linear(n_in: usize, n_out: usize) -> Vec<f32> {
        let mut m = vec![0f32; n_in * n_out];
        for o in 0..n_out {
            let src = ((o as f64 + 0.5) * n_in as f64 / n_out as f64 - 0.5).max(0.0);
            let i0 = (src.floor() as usize).min(n_in - 1);
            let i1 = (i0 + 1).min(n_in - 1);
            let t = (src - i0 as f64) as f32;
            m[o * n_in + i0] += 1.0 - t;
            m[o * n_in + i1] += t;
        }
        m
    }

    #[test]
    fn the_taps_apply_the_dense_matrices() {
        let (planes, h, w, height, width) = (3, 7, 5, 11, 4);
        let (mr, mc) = (linear(h, height), linear(w, width));
        let x = values(planes * h * w, 1);
        let ours = resize(
            &x,
            planes,
            &Taps::from_dense(&mr, h),
            &Taps::from_dense(&mc, w),
        );
        for p in 0..planes {
            for y in 0..height {
                for o in 0..width {
                    let want: f64 = (0..h)
                        .flat_map(|i| (0..w).map(move |j| (i, j)))
                        .map(|(i, j)| {
                            mr[y * h + i] as f64
                                * mc[o * w + j] as f64
                                * x[(p * h + i) * w + j] as f64
                        })
                        .sum();
                    let got = ours[(p * height + y) * width + o] as f64;
                    assert!((got - want).abs() < 1e-6, "{p} {y} {o}: {got} vs {want}");
                }
            }
        }
    }

    #[test]
    fn an_identity_leaves_the_values_exactly() {
        let eye: Vec<f32> = (0..36).map(|i| f32::from(u8::from(i % 7 == 0))).collect();
        let x = values(2 * 6 * 6, 2);
        let taps = Taps::from_dense(&eye, 6);
        assert_eq!(resize(&x, 2, &taps, &taps), x);
    }
}
