//! O(N) solver for symmetric positive definite block-tridiagonal systems (the form of Eq 19):
//! a block Cholesky factorisation with fixed-size blocks, no heap.
//!
//! The system has diagonal blocks `D_k` (B x B, SPD overall), sub-diagonal blocks `C_k` (the
//! block at row k, column k-1; the super-diagonal is its transpose) and right-hand sides
//! `b_k`, k = 0..n-1. Factorisation A = L L' with L block lower bidiagonal:
//!
//! ```text
//!   M_k = C_k L_(k-1)^-T,   L_k L_k' = D_k - M_k M_k'     (L_0 L_0' = D_0)
//!   forward:  y_k = L_k^-1 (b_k - M_k y_(k-1))
//!   backward: x_k = L_k^-T (y_k - M_(k+1)' x_(k+1))
//! ```
//!
//! About n (B^3 / 3 + 2 B^3 + ...) flops, linear in n, against (n B)^3 / 3 for a dense
//! Cholesky of the same matrix.

use nalgebra::{SMatrix, SVector};

use super::params::MAX_HORIZON;

/// A block-tridiagonal SPD system with up to [`MAX_HORIZON`] blocks of size B, and its
/// factorisation workspace. Fill `diag`, `sub` and `rhs` for blocks `0..n`, then `solve`.
#[derive(Clone, Debug)]
pub struct BlockTridiagonal<const B: usize> {
    /// Number of blocks in use.
    pub n: usize,
    /// Diagonal blocks D_k.
    pub diag: [SMatrix<f64, B, B>; MAX_HORIZON],
    /// Sub-diagonal blocks C_k (row k, column k-1); `sub[0]` is unused.
    pub sub: [SMatrix<f64, B, B>; MAX_HORIZON],
    /// Right-hand sides b_k.
    pub rhs: [SVector<f64, B>; MAX_HORIZON],
    /// The solution x_k after a successful `solve`.
    pub x: [SVector<f64, B>; MAX_HORIZON],
    l: [SMatrix<f64, B, B>; MAX_HORIZON],
    m: [SMatrix<f64, B, B>; MAX_HORIZON],
}

impl<const B: usize> Default for BlockTridiagonal<B> {
    fn default() -> Self {
        Self {
            n: 0,
            diag: [SMatrix::zeros(); MAX_HORIZON],
            sub: [SMatrix::zeros(); MAX_HORIZON],
            rhs: [SVector::zeros(); MAX_HORIZON],
            x: [SVector::zeros(); MAX_HORIZON],
            l: [SMatrix::zeros(); MAX_HORIZON],
            m: [SMatrix::zeros(); MAX_HORIZON],
        }
    }
}

/// Cholesky factor of a small SPD matrix (lower triangle), `None` if not positive definite.
pub(crate) fn cholesky<const B: usize>(a: &SMatrix<f64, B, B>) -> Option<SMatrix<f64, B, B>> {
    let mut l = SMatrix::<f64, B, B>::zeros();
    for j in 0..B {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        let inv = 1.0 / d;
        for i in (j + 1)..B {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s * inv;
        }
    }
    Some(l)
}

/// y = L^-1 b (forward substitution).
pub(crate) fn solve_lower<const B: usize>(
    l: &SMatrix<f64, B, B>,
    b: &SVector<f64, B>,
) -> SVector<f64, B> {
    let mut y = *b;
    for i in 0..B {
        let mut s = y[i];
        for k in 0..i {
            s -= l[(i, k)] * y[k];
        }
        y[i] = s / l[(i, i)];
    }
    y
}

/// x = L^-T y (backward substitution with the transpose).
pub(crate) fn solve_lower_t<const B: usize>(
    l: &SMatrix<f64, B, B>,
    y: &SVector<f64, B>,
) -> SVector<f64, B> {
    let mut x = *y;
    for i in (0..B).rev() {
        let mut s = x[i];
        for k in (i + 1)..B {
            s -= l[(k, i)] * x[k];
        }
        x[i] = s / l[(i, i)];
    }
    x
}

impl<const B: usize> BlockTridiagonal<B> {
    /// Factor and solve; the solution is in `x[..n]`. `false` when the system is not SPD
    /// (or `n` is out of range); `x` is then unspecified.
    pub fn solve(&mut self) -> bool {
        let n = self.n;
        if n == 0 || n > MAX_HORIZON {
            return false;
        }
        // Factorisation and forward substitution in one sweep (y kept in x).
        let Some(l0) = cholesky(&self.diag[0]) else {
            return false;
        };
        self.l[0] = l0;
        self.x[0] = solve_lower(&l0, &self.rhs[0]);
        for k in 1..n {
            // M_k = C_k L_(k-1)^-T: row i of M solves L_(k-1) m_i' = c_i'.
            let lp = self.l[k - 1];
            let c = self.sub[k];
            let mut m = SMatrix::<f64, B, B>::zeros();
            for i in 0..B {
                let row = solve_lower(&lp, &c.row(i).transpose());
                m.set_row(i, &row.transpose());
            }
            let s = self.diag[k] - m * m.transpose();
            let Some(lk) = cholesky(&s) else {
                return false;
            };
            self.l[k] = lk;
            self.m[k] = m;
            let r = self.rhs[k] - m * self.x[k - 1];
            self.x[k] = solve_lower(&lk, &r);
        }
        // Backward substitution.
        self.x[n - 1] = solve_lower_t(&self.l[n - 1], &self.x[n - 1]);
        for k in (0..n - 1).rev() {
            let r = self.x[k] - self.m[k + 1].transpose() * self.x[k + 1];
            self.x[k] = solve_lower_t(&self.l[k], &r);
        }
        self.x[..n].iter().all(|v| v.iter().all(|e| e.is_finite()))
    }

    /// The same system as a dense matrix and right-hand side (allocates: for tests and
    /// benchmarks, as the independent reference).
    pub fn to_dense(&self) -> (nalgebra::DMatrix<f64>, nalgebra::DVector<f64>) {
        let dim = self.n * B;
        let mut a = nalgebra::DMatrix::zeros(dim, dim);
        let mut b = nalgebra::DVector::zeros(dim);
        for k in 0..self.n {
            a.view_mut((k * B, k * B), (B, B)).copy_from(&self.diag[k]);
            b.rows_mut(k * B, B).copy_from(&self.rhs[k]);
            if k > 0 {
                a.view_mut((k * B, (k - 1) * B), (B, B))
                    .copy_from(&self.sub[k]);
                a.view_mut(((k - 1) * B, k * B), (B, B))
                    .copy_from(&self.sub[k].transpose());
            }
        }
        (a, b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::test_fixtures::lcg;
    use nalgebra::{Matrix4, Vector4};

    #[test]
    fn matches_dense_on_random_spd_systems() {
        let mut s = 7u64;
        for trial in 0..200 {
            let n = 1 + trial % MAX_HORIZON;
            let mut sys = BlockTridiagonal::<4> {
                n,
                ..Default::default()
            };
            for k in 0..n {
                let g = Matrix4::from_fn(|_, _| lcg(&mut s));
                // Diagonally dominant by construction: SPD.
                sys.diag[k] = g * g.transpose() + Matrix4::identity() * (10.0 + 5.0 * lcg(&mut s));
                sys.sub[k] = Matrix4::from_fn(|_, _| lcg(&mut s));
                sys.rhs[k] = Vector4::from_fn(|_, _| 100.0 * lcg(&mut s));
            }
            assert!(sys.solve());
            let (a, b) = sys.to_dense();
            let x = a.clone().cholesky().unwrap().solve(&b);
            let mut err = 0.0f64;
            for k in 0..n {
                for i in 0..4 {
                    err = err.max((sys.x[k][i] - x[k * 4 + i]).abs());
                }
            }
            let rel = err / x.amax();
            assert!(rel < 1e-9, "trial {trial}: rel err {rel}");
            // And the residual of the block solution itself.
            let xs = nalgebra::DVector::from_fn(n * 4, |i, _| sys.x[i / 4][i % 4]);
            assert!((a * xs - &b).amax() / b.amax() < 1e-12);
        }
    }

    #[test]
    fn rejects_an_indefinite_system() {
        let mut sys = BlockTridiagonal::<4> {
            n: 2,
            ..Default::default()
        };
        sys.diag[0] = Matrix4::identity();
        sys.diag[1] = Matrix4::identity();
        sys.sub[1] = Matrix4::identity() * 2.0;
        assert!(!sys.solve());
    }
}
