//! The paper's closed-form MPC (Eq 10, Eq 19): the stationarity conditions of the horizon
//! cost form a block-tridiagonal SPD system in dF_1..dF_N, solved in O(N).
//!
//! For k = 1..N, with H = Af' WE Af + Wdf:
//!
//! ```text
//!   -Ws dF_(k-1) + (H + WF_k + Ws + Ws [k < N]) dF_k - Ws dF_(k+1) = Af' WE E_k - WF_k F_k
//! ```
//!
//! Boundary choices (the paper's Eq 19 prints 2 Ws in every block and leaves dF_0, dF_(N+1)
//! open):
//! * dF_0 is the force change applied in the previous cycle (the last dF_1), a known
//!   constant moved to the right-hand side (+ Ws dF_0 in block 1). dF_0 = 0 would make the
//!   smoothness term pull every cycle's first move towards zero (0.62x the non-predictive step
//!   with Table 4's weights); the previous move makes Ws penalise changes of the move instead.
//! * The last block has Ws, not 2 Ws: that is the exact gradient of Eq 10, whose sum has no
//!   dF_(N+1) term (the choice changes dF_1 negligibly).
//!
//! dF_1 is applied (Eq 9, in the output stage), the rest is discarded.

use nalgebra::{Matrix4, Vector4};

use super::allocation::Weights;
use super::block_solver::BlockTridiagonal;
use super::prediction::Prediction;
use nalgebra::Matrix3x4;

/// Assemble Eq 19 into `sys` from the prediction. `ws` is the scalar of Ws = ws I,
/// `df0` the previous cycle's dF_1.
pub fn assemble(
    sys: &mut BlockTridiagonal<4>,
    af: &Matrix3x4<f64>,
    w: &Weights,
    ws: f64,
    pred: &Prediction,
    df0: &Vector4<f64>,
) {
    let n = pred.n;
    sys.n = n;
    let h = af.transpose() * w.we * af + w.wdf;
    let at_we = af.transpose() * w.we;
    let ws_m = Matrix4::identity() * ws;
    for k in 0..n {
        let smooth = if k + 1 < n { 2.0 * ws } else { ws };
        sys.diag[k] = h + Matrix4::from_diagonal(&pred.wf[k]) + Matrix4::identity() * smooth;
        sys.sub[k] = -ws_m;
        sys.rhs[k] = at_we * pred.e[k] - pred.wf[k].component_mul(&pred.f[k]);
    }
    sys.rhs[0] += df0 * ws;
}

/// Solve Eq 19; dF_1 or `None` when the system is not SPD (the caller counts and falls back).
pub fn solve_df1(
    sys: &mut BlockTridiagonal<4>,
    af: &Matrix3x4<f64>,
    w: &Weights,
    ws: f64,
    pred: &Prediction,
    df0: &Vector4<f64>,
) -> Option<Vector4<f64>> {
    assemble(sys, af, w, ws, pred, df0);
    if sys.solve() {
        Some(sys.x[0])
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::allocation::nonpredictive_df;
    use crate::control::model::Geometry;
    use crate::control::params::ControllerParams;
    use crate::control::test_fixtures::{cornering, solve_eq19};
    use crate::vehicle::VehicleParams;

    #[test]
    fn horizon_one_without_smoothing_is_eq8() {
        let (g, est, _) = cornering();
        let p = ControllerParams {
            horizon: 1,
            smoothness_weight: 0.0,
            penalty_gain: 100.0,
            ..Default::default()
        };
        let w = Weights::new(p.error_weight, p.effort_weight);
        let af = g.af(est.delta_rad);
        let (_, pred, df) = solve_eq19(&p, &Vector4::zeros());
        let df = df.unwrap();
        let np = nonpredictive_df(&af, &w, &pred.wf[0], &pred.e[0], &pred.f[0]).unwrap();
        assert!(
            (df - np).abs().max() < 1e-9 * np.abs().max(),
            "{df} vs {np}"
        );
    }

    #[test]
    fn real_instance_matches_a_dense_solve() {
        for gamma in [0.006, 100.0] {
            let p = ControllerParams {
                penalty_gain: gamma,
                ..Default::default()
            };
            let df0 = Vector4::new(5.0, -3.0, 4.0, -2.0);
            let (sys, pred, df) = solve_eq19(&p, &df0);
            assert!(df.is_some());
            let (a, b) = sys.to_dense();
            let x = a.cholesky().unwrap().solve(&b);
            let mut err = 0.0f64;
            for k in 0..pred.n {
                for i in 0..4 {
                    err = err.max((sys.x[k][i] - x[4 * k + i]).abs());
                }
            }
            assert!(err / x.amax() < 1e-9, "gamma {gamma}: {}", err / x.amax());
        }
    }

    #[test]
    fn previous_move_as_df0_keeps_the_step_size() {
        // In a steady error the non-predictive step repeats; with dF_0 = that step the MPC's
        // dF_1 (all E_k equal, WF = 0) is the same step.
        let g = Geometry::new(&VehicleParams::default());
        let p = ControllerParams::default();
        let w = Weights::new(p.error_weight, p.effort_weight);
        let af = g.af(0.0);
        let mut pred = Prediction {
            n: p.horizon,
            ..Default::default()
        };
        for k in 0..pred.n {
            pred.e[k] = nalgebra::Vector3::new(0.0, 0.0, 1000.0);
        }
        let np =
            nonpredictive_df(&af, &w, &Vector4::zeros(), &pred.e[0], &Vector4::zeros()).unwrap();
        let mut sys = BlockTridiagonal::default();
        let df = solve_df1(&mut sys, &af, &w, p.smoothness_weight, &pred, &np).unwrap();
        assert!(
            (df - np).abs().max() < 1e-9 * np.abs().max(),
            "{df} vs {np}"
        );
        let df_zero = solve_df1(
            &mut sys,
            &af,
            &w,
            p.smoothness_weight,
            &pred,
            &Vector4::zeros(),
        )
        .unwrap();
        assert!(df_zero.norm() < 0.9 * np.norm());
    }
}
