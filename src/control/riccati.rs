//! O(N) solver for unconstrained linear-quadratic problems with time-varying stage costs:
//! a backward Riccati recursion with fixed-size blocks, no heap.
//!
//! Problem: minimise the sum over k = 1..N of
//! 1/2 [x_k; u_k]' [Q_k S_k'; S_k R_k] [x_k; u_k] plus q_k' x_k plus r_k' u_k, subject to
//! x_(k+1) = A_k x_k + B_k u_k, x_1 given. Backward, with V_(N+1) = 0:
//!
//! ```text
//!   Qxx = Q + A'PA,  Quu = R + B'PB,  Qux = S + B'PA,  qx = q + A'p,  qu = r + B'p
//!   K = -Quu^-1 Qux,  k = -Quu^-1 qu,  P <- Qxx + Qux' K,  p <- qx + Qux' k
//! ```
//!
//! then forward u_k = K_k x_k + k_k. Quu must be positive definite at every stage (it is when
//! every R_k is, since P stays positive semidefinite for a convex cost).

use nalgebra::{SMatrix, SVector};

use super::block_solver::{cholesky, solve_lower, solve_lower_t};
use super::params::MAX_HORIZON;

/// One stage's cost and dynamics.
#[derive(Clone, Copy, Debug)]
pub struct Stage<const NX: usize, const NU: usize> {
    /// State weight Q_k.
    pub q: SMatrix<f64, NX, NX>,
    /// Input-state cross weight S_k.
    pub s: SMatrix<f64, NU, NX>,
    /// Input weight R_k.
    pub r: SMatrix<f64, NU, NU>,
    /// Linear state term q_k.
    pub qv: SVector<f64, NX>,
    /// Linear input term r_k.
    pub rv: SVector<f64, NU>,
    /// Dynamics A_k.
    pub a: SMatrix<f64, NX, NX>,
    /// Dynamics B_k.
    pub b: SMatrix<f64, NX, NU>,
}

impl<const NX: usize, const NU: usize> Default for Stage<NX, NU> {
    fn default() -> Self {
        Self {
            q: SMatrix::zeros(),
            s: SMatrix::zeros(),
            r: SMatrix::zeros(),
            qv: SVector::zeros(),
            rv: SVector::zeros(),
            a: SMatrix::zeros(),
            b: SMatrix::zeros(),
        }
    }
}

/// An LQ problem of up to [`MAX_HORIZON`] stages and its solution.
#[derive(Clone, Debug)]
pub struct Lq<const NX: usize, const NU: usize> {
    /// Number of stages in use.
    pub n: usize,
    /// The stages 1..N (index k - 1).
    pub stages: [Stage<NX, NU>; MAX_HORIZON],
    /// The initial state x_1.
    pub x1: SVector<f64, NX>,
    /// The optimal inputs after a successful `solve`.
    pub u: [SVector<f64, NU>; MAX_HORIZON],
    /// The states along the optimal trajectory (x_1..x_N).
    pub x: [SVector<f64, NX>; MAX_HORIZON],
    gain: [SMatrix<f64, NU, NX>; MAX_HORIZON],
    ff: [SVector<f64, NU>; MAX_HORIZON],
}

impl<const NX: usize, const NU: usize> Default for Lq<NX, NU> {
    fn default() -> Self {
        Self {
            n: 0,
            stages: [Stage::default(); MAX_HORIZON],
            x1: SVector::zeros(),
            u: [SVector::zeros(); MAX_HORIZON],
            x: [SVector::zeros(); MAX_HORIZON],
            gain: [SMatrix::zeros(); MAX_HORIZON],
            ff: [SVector::zeros(); MAX_HORIZON],
        }
    }
}

/// The products of the value function with the dynamics that one backward step needs:
/// A'PA, B'PB, B'PA, A'p, B'p. A caller whose A and B have structure can compute them
/// faster than the dense products of [`Lq::solve`].
#[derive(Clone, Copy, Debug)]
pub struct Products<const NX: usize, const NU: usize> {
    /// A' P A.
    pub apa: SMatrix<f64, NX, NX>,
    /// B' P B.
    pub bpb: SMatrix<f64, NU, NU>,
    /// B' P A.
    pub bpa: SMatrix<f64, NU, NX>,
    /// A' p.
    pub ap: SVector<f64, NX>,
    /// B' p.
    pub bp: SVector<f64, NU>,
}

/// The dense products (any A, B).
pub fn dense_products<const NX: usize, const NU: usize>(
    st: &Stage<NX, NU>,
    p: &SMatrix<f64, NX, NX>,
    pv: &SVector<f64, NX>,
) -> Products<NX, NU> {
    let pa = p * st.a;
    let pb = p * st.b;
    Products {
        apa: st.a.transpose() * pa,
        bpb: st.b.transpose() * pb,
        bpa: st.b.transpose() * pa,
        ap: st.a.transpose() * pv,
        bp: st.b.transpose() * pv,
    }
}

impl<const NX: usize, const NU: usize> Lq<NX, NU> {
    /// Backward recursion and forward pass; `false` when some Quu is not positive definite.
    pub fn solve(&mut self) -> bool {
        let stages = self.stages;
        self.solve_with(dense_products, |k, x, u| stages[k].a * x + stages[k].b * u)
    }

    /// As [`Lq::solve`], with the caller's `products` and `step` (x_(k+1) of stage k from
    /// x_k, u_k), for structured A and B: the stages' `a` and `b` are then not read.
    pub fn solve_with<F, S>(&mut self, products: F, step: S) -> bool
    where
        F: Fn(&Stage<NX, NU>, &SMatrix<f64, NX, NX>, &SVector<f64, NX>) -> Products<NX, NU>,
        S: Fn(usize, &SVector<f64, NX>, &SVector<f64, NU>) -> SVector<f64, NX>,
    {
        let n = self.n;
        if n == 0 || n > MAX_HORIZON {
            return false;
        }
        let mut p = SMatrix::<f64, NX, NX>::zeros();
        let mut pv = SVector::<f64, NX>::zeros();
        for k in (0..n).rev() {
            let st = &self.stages[k];
            let pr = products(st, &p, &pv);
            let qxx = st.q + pr.apa;
            let quu = st.r + pr.bpb;
            let qux = st.s + pr.bpa;
            let qx = st.qv + pr.ap;
            let qu = st.rv + pr.bp;
            let Some(l) = cholesky(&quu) else {
                return false;
            };
            let mut gain = SMatrix::<f64, NU, NX>::zeros();
            for j in 0..NX {
                let col: SVector<f64, NU> = qux.column(j).into();
                let y = solve_lower(&l, &col);
                gain.set_column(j, &(-solve_lower_t(&l, &y)));
            }
            let ff = -solve_lower_t(&l, &solve_lower(&l, &qu));
            p = qxx + qux.transpose() * gain;
            // Keep P exactly symmetric against rounding.
            p = (p + p.transpose()) * 0.5;
            pv = qx + qux.transpose() * ff;
            self.gain[k] = gain;
            self.ff[k] = ff;
        }
        let mut x = self.x1;
        for k in 0..n {
            let u = self.gain[k] * x + self.ff[k];
            self.x[k] = x;
            self.u[k] = u;
            x = step(k, &x, &u);
        }
        self.u[..n].iter().all(|v| v.iter().all(|e| e.is_finite()))
    }

    /// The condensed problem in the stacked inputs U = (u_1..u_N): J = 1/2 U'HU + g'U + c.
    /// Returns (H, g) built by propagating the dynamics column by column (allocates: for
    /// tests and benchmarks, as the independent dense reference).
    pub fn to_dense(&self) -> (nalgebra::DMatrix<f64>, nalgebra::DVector<f64>) {
        use nalgebra::{DMatrix, DVector};
        let n = self.n;
        let dim = n * NU;
        let mut h = DMatrix::zeros(dim, dim);
        let mut g = DVector::zeros(dim);
        // x_k = m_k + Mx_k U; u_k = E_k U.
        let mut mx = DMatrix::<f64>::zeros(NX, dim);
        let mut m0 = DVector::<f64>::from_column_slice(self.x1.as_slice());
        for k in 0..n {
            let st = &self.stages[k];
            let mut eu = DMatrix::<f64>::zeros(NU, dim);
            for i in 0..NU {
                eu[(i, k * NU + i)] = 1.0;
            }
            let q = DMatrix::from_column_slice(NX, NX, st.q.as_slice());
            let s = DMatrix::from_column_slice(NU, NX, st.s.as_slice());
            let r = DMatrix::from_column_slice(NU, NU, st.r.as_slice());
            let qv = DVector::from_column_slice(st.qv.as_slice());
            let rv = DVector::from_column_slice(st.rv.as_slice());
            let a = DMatrix::from_column_slice(NX, NX, st.a.as_slice());
            let b = DMatrix::from_column_slice(NX, NU, st.b.as_slice());
            // 1/2 x'Qx + u'Sx + 1/2 u'Ru + q'x + r'u with x = m0 + Mx U, u = Eu U.
            h += mx.transpose() * &q * &mx
                + eu.transpose() * &s * &mx
                + mx.transpose() * s.transpose() * &eu
                + eu.transpose() * &r * &eu;
            g += mx.transpose() * (&q * &m0 + &qv) + eu.transpose() * (&s * &m0 + &rv);
            m0 = &a * &m0;
            mx = &a * &mx + &b * &eu;
        }
        (h, g)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::test_fixtures::lcg;

    #[test]
    fn matches_the_dense_condensed_solve() {
        let mut seed = 3u64;
        for trial in 0..50 {
            let mut lq = Lq::<5, 2> {
                n: 1 + trial % 12,
                ..Default::default()
            };
            lq.x1 = SVector::from_fn(|_, _| lcg(&mut seed));
            for k in 0..lq.n {
                let st = &mut lq.stages[k];
                // A convex stage cost: [x; u]' H [x; u] with H = G G' + eps I.
                let g = SMatrix::<f64, 7, 7>::from_fn(|_, _| lcg(&mut seed));
                let hh = g * g.transpose() + SMatrix::<f64, 7, 7>::identity() * 0.1;
                st.q = hh.fixed_view::<5, 5>(0, 0).into();
                st.s = hh.fixed_view::<2, 5>(5, 0).into();
                st.r = hh.fixed_view::<2, 2>(5, 5).into();
                st.qv = SVector::from_fn(|_, _| lcg(&mut seed));
                st.rv = SVector::from_fn(|_, _| lcg(&mut seed));
                st.a = SMatrix::from_fn(|_, _| 0.5 * lcg(&mut seed));
                st.b = SMatrix::from_fn(|_, _| lcg(&mut seed));
            }
            assert!(lq.solve());
            let (h, g) = lq.to_dense();
            let u = h.cholesky().unwrap().solve(&(-g));
            let mut err = 0.0f64;
            for k in 0..lq.n {
                for i in 0..2 {
                    err = err.max((lq.u[k][i] - u[2 * k + i]).abs());
                }
            }
            assert!(err / u.amax() < 1e-9, "trial {trial}: {}", err / u.amax());
        }
    }
}
