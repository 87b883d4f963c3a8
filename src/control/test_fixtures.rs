//! Fixtures shared by the controller's unit tests: one cornering state and one random
//! source, so that the solvers are checked on the same instances.

use nalgebra::Vector4;

use super::allocation::Weights;
use super::block_solver::BlockTridiagonal;
use super::estimator::Estimate;
use super::model::Geometry;
use super::mpc::solve_df1;
use super::params::ControllerParams;
use super::prediction::{predict, Prediction, Targets};
use crate::vehicle::VehicleParams;

/// A deterministic pseudo-random number in [-1, 1) (no dependency needed for a test).
pub(crate) fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
}

/// The default SUV at 90 km/h in a left turn at mu 0.75, understeering (r 0.25 < r_d 0.3
/// rad/s), with every tire loaded differently.
pub(crate) fn cornering() -> (Geometry, Estimate, Targets) {
    let g = Geometry::new(&VehicleParams::default());
    let est = Estimate {
        u_mps: 25.0,
        v_mps: -0.3,
        yaw_rate_radps: 0.25,
        yaw_accel_radps2: 0.2,
        delta_rad: 0.04,
        fz_n: [4200.0, 6800.0, 3900.0, 6300.0],
        fx_n: [120.0, 80.0, 110.0, 90.0],
        fy_n: [3600.0, 5800.0, 3300.0, 5400.0],
        mu: 0.75,
        ..Default::default()
    };
    let t = Targets {
        fx: 400.0,
        fy: 18_000.0,
        yaw_rate_ref: 0.3,
    };
    (g, est, t)
}

/// The paper's Eq 19 on [`cornering`] with `p` and the previous move `df0`: the solved
/// system, the prediction it came from, and dF_1 (`None` when not SPD).
pub(crate) fn solve_eq19(
    p: &ControllerParams,
    df0: &Vector4<f64>,
) -> (BlockTridiagonal<4>, Prediction, Option<Vector4<f64>>) {
    let (g, est, t) = cornering();
    let w = Weights::new(p.error_weight, p.effort_weight);
    let mut pred = Prediction::default();
    predict(&g, p, &est, &t, &mut pred);
    let mut sys = BlockTridiagonal::default();
    let df = solve_df1(
        &mut sys,
        &g.af(est.delta_rad),
        &w,
        p.smoothness_weight,
        &pred,
        df0,
    );
    (sys, pred, df)
}
