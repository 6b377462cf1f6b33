//! The matrix product every convolution algorithm ends in (the `gemm` crate, the one flex
//! uses), and the shared output pointer of the parallel tasks that call it.

/// Floats of im2col buffer per tile (about 2 MiB: stays in a core's L2 with the gemm panels).
pub const TILE_FLOATS: usize = 1 << 17;

/// A raw pointer that rayon tasks may share; every task writes a disjoint set of elements.
#[derive(Clone, Copy)]
pub struct SharedMut(pub *mut f32);
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}

impl SharedMut {
    /// The pointer (a method, so closures capture the `Sync` wrapper, not the raw field).
    pub fn get(&self) -> *mut f32 {
        self.0
    }
}

/// A strided matrix operand of [`matmul`]: `(first element, row stride, column stride)`.
pub type Strided = (*const f32, usize, usize);

/// `dst = lhs rhs`, or `dst += lhs rhs` when `accumulate`: `dst [m, n]` (row stride `dst_rs`,
/// column stride 1), `lhs [m, k]`, `rhs [k, n]`; `parallel` lets gemm use the rayon pool.
///
/// # Safety
/// Every operand holds all the elements its strides address, and `dst` overlaps neither input.
#[allow(clippy::too_many_arguments)]
pub unsafe fn matmul(
    [m, n, k]: [usize; 3],
    dst: *mut f32,
    dst_rs: usize,
    accumulate: bool,
    (lhs, lhs_rs, lhs_cs): Strided,
    (rhs, rhs_rs, rhs_cs): Strided,
    parallel: bool,
) {
    let parallelism = if parallel {
        gemm::Parallelism::Rayon(0)
    } else {
        gemm::Parallelism::None
    };
    // SAFETY: forwarded from the caller.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst,
            1,
            dst_rs as isize,
            accumulate,
            lhs,
            lhs_cs as isize,
            lhs_rs as isize,
            rhs,
            rhs_cs as isize,
            rhs_rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}
