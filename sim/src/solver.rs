//! A sparse symmetric positive-definite solver: faer's sparse Cholesky, factorised once and
//! reused for every right-hand side (the pressure matrix of a simulation never changes).

use faer::Side;
use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};

use crate::{Error, Result};

/// A factorised SPD matrix `A = L L^T`.
pub struct SpdSolver {
    n: usize,
    llt: faer::sparse::linalg::solvers::Llt<usize, f64>,
}

impl std::fmt::Debug for SpdSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpdSolver").field("n", &self.n).finish()
    }
}

impl SpdSolver {
    /// Factorises the `n x n` matrix given by its **lower-triangle** entries `(row, col, value)`
    /// with `row >= col`; duplicates are summed.
    pub fn new(n: usize, lower: &[(usize, usize, f64)]) -> Result<Self> {
        let triplets: Vec<Triplet<usize, usize, f64>> = lower
            .iter()
            .map(|&(r, c, v)| Triplet::new(r, c, v))
            .collect();
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &triplets)
            .map_err(|e| Error::Solver(format!("building the {n}x{n} matrix: {e:?}")))?;
        let llt = a.sp_cholesky(Side::Lower).map_err(|e| {
            Error::Solver(format!(
                "the {n}x{n} pressure matrix is not positive definite: {e:?}"
            ))
        })?;
        Ok(Self { n, llt })
    }

    /// Number of unknowns.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are no unknowns.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Solves `A x = b` in place (`b` becomes `x`).
    pub fn solve_in_place(&self, b: &mut [f64]) {
        assert_eq!(b.len(), self.n, "right-hand side length");
        if self.n == 0 {
            return;
        }
        self.llt.solve_in_place(faer::ColMut::from_slice_mut(b));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_tridiagonal_system() {
        // 1D Dirichlet Laplacian: 2 on the diagonal, -1 off it.
        let n = 50;
        let mut lower = Vec::new();
        for i in 0..n {
            lower.push((i, i, 2.0));
            if i > 0 {
                lower.push((i, i - 1, -1.0));
            }
        }
        let s = SpdSolver::new(n, &lower).unwrap();
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin()).collect();
        let mut b: Vec<f64> = (0..n)
            .map(|i| {
                2.0 * x[i]
                    - if i > 0 { x[i - 1] } else { 0.0 }
                    - if i + 1 < n { x[i + 1] } else { 0.0 }
            })
            .collect();
        s.solve_in_place(&mut b);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-10);
        }
    }

    #[test]
    fn singular_matrix_is_an_error() {
        // Pure Neumann 1D Laplacian (rows sum to zero) is singular.
        let lower = vec![(0, 0, 1.0), (1, 1, 1.0), (1, 0, -1.0)];
        assert!(SpdSolver::new(2, &lower).is_err());
    }
}
