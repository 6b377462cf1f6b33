//! What the kernels' timing examples share (`mod common;` in each; not an example itself):
//! the repeat count from the command line, the median of timed runs, and how far a result lies
//! from a reference. Each example uses some of it.
#![allow(dead_code)]

use std::time::Instant;

/// The first command-line argument as a count of repeats, or `default`.
pub fn repeats(default: usize) -> usize {
    std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// The median of `v` (the upper of the two middle values of an even count).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median milliseconds of `repeats` runs of `run`, after one run not timed.
pub fn median_ms(repeats: usize, mut run: impl FnMut()) -> f64 {
    run();
    median(
        (0..repeats)
            .map(|_| {
                let t = Instant::now();
                run();
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

/// `max |got - want| / max |want|`: a result's largest difference from its reference,
/// relative to the reference's largest value.
pub fn relative_diff(got: &[f32], want: &[f32]) -> f32 {
    let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let diff = got
        .iter()
        .zip(want)
        .fold(0.0f32, |m, (p, q)| m.max((p - q).abs()));
    diff / scale
}
