//! Winograd's minimal filtering for the 3x3 stride-1 convolutions that make up most of the
//! networks (Lavin & Gray, CVPR 2016): F(2x2, 3x3) ([`f2`]) and F(4x4, 3x3) ([`f4`]); and for
//! the 5x5 stride-1 ones, F(2x2, 5x5) ([`f2k5`], forward only). They share this driver: the kernel transforms' regrouping, the per-point gemms of the forward and
//! of the weight gradient, and the band loop that runs the gemms and then the output transform.
//! Which form takes a convolution is [`crate::dispatch`]'s choice.

pub mod f2;
pub mod f2k5;
pub mod f4;

use std::mem::MaybeUninit;

use rayon::prelude::*;

use crate::gemm::matmul;
use crate::scratch::{self, Scratch};

/// `[C_out, n, C_in]` as `[n, C_out, C_in]` (both Winograd forms' kernel transforms), whole
/// rows of `C_in` copied.
pub fn regroup(per_out: &[f32], n: usize, c_out: usize, c_in: usize) -> Vec<f32> {
    let mut u = vec![0.0f32; n * c_out * c_in];
    u.par_chunks_mut(c_out * c_in)
        .enumerate()
        .for_each(|(xi, dst)| {
            for (co, row) in dst.chunks_exact_mut(c_in).enumerate() {
                row.copy_from_slice(&per_out[(co * n + xi) * c_in..(co * n + xi + 1) * c_in]);
            }
        });
    u
}

/// `dM_xi (+)= P_xi V_xi^T` for every transform point `xi < points`: `p` is
/// `[points, c_out, tiles]`, `v` `[points, c_in, tiles]` and `acc` `[points, c_out, c_in]`, all
/// row-major; `accumulate` adds to `acc` instead of overwriting it. Panics when a slice is
/// shorter than that.
pub fn weight_gemms(
    points: usize,
    [c_out, c_in, tiles]: [usize; 3],
    p: &[f32],
    v: &[f32],
    acc: &mut [f32],
    accumulate: bool,
) {
    let (p, v) = (&p[..points * c_out * tiles], &v[..points * c_in * tiles]);
    let acc = &mut acc[..points * c_out * c_in];
    for xi in 0..points {
        // SAFETY: the slices above hold the `points` row-major matrices the offsets and
        // strides address (`v` read transposed: row stride 1, column stride `tiles`), and
        // `acc`, borrowed mutably, overlaps neither input.
        unsafe {
            matmul(
                [c_out, c_in, tiles],
                acc.as_mut_ptr().add(xi * c_out * c_in),
                c_in,
                accumulate,
                (p.as_ptr().add(xi * c_out * tiles), tiles, 1),
                (v.as_ptr().add(xi * c_in * tiles), 1, tiles),
                false,
            );
        }
    }
}

/// `M_xi = U_xi V_xi` for transform point `xi`: `u` is `[points, c_out, c_in]`, `v`
/// `[points, c_in, tiles]` and `m_xi` `[c_out, tiles]`, all row-major. Panics when a slice is
/// shorter than that.
pub fn point_gemm(
    xi: usize,
    [c_out, c_in, tiles]: [usize; 3],
    u: &[f32],
    v: &[f32],
    m_xi: &mut [f32],
) {
    let u = &u[xi * c_out * c_in..][..c_out * c_in];
    let v = &v[xi * c_in * tiles..][..c_in * tiles];
    let m_xi = &mut m_xi[..c_out * tiles];
    // SAFETY: the three slices hold exactly the row-major matrices the strides address, and
    // `m_xi`, borrowed mutably, overlaps neither input.
    unsafe {
        matmul(
            [c_out, tiles, c_in],
            m_xi.as_mut_ptr(),
            tiles,
            false,
            (u.as_ptr(), c_in, 1),
            (v.as_ptr(), tiles, 1),
            false,
        );
    }
}

/// The second half of a band in both Winograd forwards: `gemm(xi, m_xi)` for each transform
/// point's slice `m_xi` (`per_xi` values of `m`), then `output(co, plane, m, work)` for each
/// channel's plane of the band (`work` scratch of `work_len` values); all side by side on the
/// pool when `parallel` (a small image's one band), in order otherwise.
#[allow(clippy::too_many_arguments)]
pub fn gemms_then_output(
    m: &mut [f32],
    per_xi: usize,
    parallel: bool,
    gemm: impl Fn(usize, &mut [f32]) + Sync,
    planes: &mut [&mut [MaybeUninit<f32>]],
    work: &mut Scratch,
    work_len: usize,
    output: impl Fn(usize, &mut [MaybeUninit<f32>], &[f32], &mut [f32]) + Sync,
) {
    if parallel {
        m.par_chunks_mut(per_xi)
            .enumerate()
            .for_each(|(xi, m_xi)| gemm(xi, m_xi));
        let m: &[f32] = m;
        planes
            .par_iter_mut()
            .enumerate()
            .for_each_init(scratch::scratch, |work, (co, plane)| {
                output(co, plane, m, work.get(work_len))
            });
    } else {
        for (xi, m_xi) in m.chunks_mut(per_xi).enumerate() {
            gemm(xi, m_xi);
        }
        let work = work.get(work_len);
        for (co, plane) in planes.iter_mut().enumerate() {
            output(co, plane, m, work);
        }
    }
}
