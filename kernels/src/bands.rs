//! How the parallel kernels cut their work: the output split into (image, band of rows) tasks,
//! and the weight gradients' banded sums, dealt to a fixed number of workers and added in
//! worker order so that a run repeats exactly whatever the scheduling.

use rayon::prelude::*;

/// The output `[B, C_out, OH, OW]` split into one task per (image, band of `band_out` values of
/// each plane): `(image, band, the band's slice of every channel plane)`, so that each task
/// writes its output rows of every channel (shared by both Winograd forwards; the output not
/// yet written).
pub fn band_tasks<T>(
    out: &mut [T],
    [c_out, plane]: [usize; 2],
    band_out: usize,
) -> Vec<(usize, usize, Vec<&mut [T]>)> {
    let bands = plane.div_ceil(band_out);
    let mut tasks = Vec::with_capacity(out.len() / (c_out * plane).max(1) * bands);
    for (b, image) in out.chunks_mut(c_out * plane).enumerate() {
        let mut per_band: Vec<Vec<&mut [T]>> = (0..bands).map(|_| Vec::new()).collect();
        for p in image.chunks_mut(plane) {
            for (band, rows) in p.chunks_mut(band_out).enumerate() {
                per_band[band].push(rows);
            }
        }
        for (band, planes) in per_band.into_iter().enumerate() {
            tasks.push((b, band, planes));
        }
    }
    tasks
}

/// The weight-gradient reduction of the banded paths: each image's `rows` (output or tile
/// rows) cut into bands of at most `widest` rows, at least enough for every worker, of equal
/// height; the bands dealt to a fixed number of workers round-robin, each worker adding
/// `band(acc, accumulate, image, r0, r1)` into its own `len` values (`accumulate` is false on
/// its first band: overwrite), and the workers' sums added in worker order, so the result does
/// not depend on scheduling.
pub fn sum_over_bands(
    batch: usize,
    rows: usize,
    widest: usize,
    len: usize,
    band: impl Fn(&mut [f32], bool, usize, usize, usize) + Sync,
) -> Vec<f32> {
    let threads = rayon::current_num_threads().max(1);
    let widest = widest.clamp(1, rows);
    let per_image = rows
        .div_ceil(widest)
        .max(threads.div_ceil(batch.max(1)))
        .min(rows);
    let height = rows.div_ceil(per_image);
    let bands = rows.div_ceil(height);
    let tasks = batch * bands;
    let workers = threads.clamp(1, tasks.max(1));
    let partial: Vec<Vec<f32>> = (0..workers)
        .into_par_iter()
        .map(|worker| {
            let mut acc = vec![0.0f32; len];
            for (i, task) in (worker..tasks).step_by(workers).enumerate() {
                let (b, k) = (task / bands, task % bands);
                let r0 = k * height;
                band(&mut acc, i > 0, b, r0, (r0 + height).min(rows));
            }
            acc
        })
        .collect();
    sum_in_order(partial, len)
}

/// The workers' partial sums added in worker order (so the result does not depend on
/// scheduling); `len` zeros when there are none.
pub fn sum_in_order(partial: Vec<Vec<f32>>, len: usize) -> Vec<f32> {
    let mut partial = partial.into_iter();
    let mut sum = partial.next().unwrap_or_else(|| vec![0.0; len]);
    for p in partial {
        for (s, v) in sum.iter_mut().zip(p) {
            *s += v;
        }
    }
    sum
}
