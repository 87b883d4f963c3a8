//! The MPC's prediction model over the horizon (Eq 11-16), as the paper uses it: the
//! uncontrolled inputs (steering, driver request, r_d) and the controller's own torques are
//! held, and the vehicle evolves from the current estimate.
//!
//! Step k = 1..N describes the vehicle at t + (k - 1) Ts (k = 1 is now, so N = 1 with
//! Ws = 0 is exactly the non-predictive controller). Per step:
//!
//! * Gz_k = Eq 16 at (Fx_k, Fy_k), dr/dt_k = Gz_k / Iz, r_(k+1) = r_k + Ts dr/dt_k;
//! * Fy_(k+1) = Fy_k + Ts dFy/dt (Eq 14): dFy_ij/dt = C_ij dalpha_ij/dr dr/dt, with
//!   dalpha_front/dr = -(Lf/u) / (1 + ((v + Lf r)/u)^2) and
//!   dalpha_rear/dr = +(Lr/u) / (1 + ((v - Lr r)/u)^2), the signs of Eq 13's "+-" for
//!   alpha_f = delta - atan((v + Lf r)/u), alpha_r = -atan((v - Lr r)/u) (a rising yaw rate
//!   unloads the front and loads the rear: yaw damping). v is held (Eq 13 considers only the
//!   change in yaw rate);
//! * Fx_k held at the estimate (Eq 15 with the torques held);
//! * Gz*_k = P (r_d - r_k) (Eq 17; the paper predicts Gz*, holds Fx* and Fy*);
//! * E_k = F*_CG,k - F_CG,k (Eq 2), rho^2_k (Eq 6) and WF_k (Eq 7) from (Fx_k, Fy_k, Fz).
//!
//! The tires stay linear here (no saturation of the predicted Fy): it is the predicted rise
//! of rho^2 that the penalty is meant to anticipate.

use nalgebra::{Vector3, Vector4};

use super::allocation::{penalty_weight, rho2};
use super::estimator::Estimate;
use super::model::Geometry;
use super::params::{ControllerParams, MAX_HORIZON};

/// The predicted quantities of each step k (index k - 1).
#[derive(Clone, Debug)]
pub struct Prediction {
    /// Number of steps N in use.
    pub n: usize,
    /// [N, N, Nm] predicted C.G. error E_k (Eq 2).
    pub e: [Vector3<f64>; MAX_HORIZON],
    /// [N] predicted longitudinal tire forces F_k.
    pub f: [Vector4<f64>; MAX_HORIZON],
    /// [-] diagonal of WF_k (Eq 7).
    pub wf: [Vector4<f64>; MAX_HORIZON],
    /// [-] predicted rho^2 per wheel (Eq 6).
    pub rho2: [Vector4<f64>; MAX_HORIZON],
    /// [N] predicted lateral tire forces Fy_k.
    pub fy: [Vector4<f64>; MAX_HORIZON],
    /// [rad/s] predicted yaw rate r_k.
    pub r: [f64; MAX_HORIZON],
}

impl Default for Prediction {
    fn default() -> Self {
        Self {
            n: 0,
            e: [Vector3::zeros(); MAX_HORIZON],
            f: [Vector4::zeros(); MAX_HORIZON],
            wf: [Vector4::zeros(); MAX_HORIZON],
            rho2: [Vector4::zeros(); MAX_HORIZON],
            fy: [Vector4::zeros(); MAX_HORIZON],
            r: [0.0; MAX_HORIZON],
        }
    }
}

/// The targets the prediction tracks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Targets {
    /// [N] Fx*, the driver's total force (held).
    pub fx: f64,
    /// [N] Fy*, held at the current C.G. lateral force.
    pub fy: f64,
    /// [rad/s] r_d (Eq 18), held.
    pub yaw_rate_ref: f64,
}

/// [N/(rad/s)] dFy/dr of each tire, Eq 13-14 (see the module doc for the signs).
pub fn lateral_force_sensitivity(g: &Geometry, u: f64, v: f64, r: f64) -> [f64; 4] {
    let ff = -(g.lf_m / u) / (1.0 + ((v + g.lf_m * r) / u).powi(2));
    let fr = (g.lr_m / u) / (1.0 + ((v - g.lr_m * r) / u).powi(2));
    let c = g.cornering_stiffness_npr;
    [c[0] * ff, c[1] * ff, c[2] * fr, c[3] * fr]
}

/// Fill `out` with the N-step prediction from `est` (Eq 11-16). `u` must be away from zero
/// (the controller only runs above its minimum speed).
pub fn predict(
    g: &Geometry,
    p: &ControllerParams,
    est: &Estimate,
    t: &Targets,
    out: &mut Prediction,
) {
    predict_lagged(g, p, est, t, &est.fx_n, 1.0, out);
    penalise(p, est, out);
}

/// As [`predict`], but the longitudinal forces approach `fx_command` [N] (the torque
/// command over Reff) with a first-order motor lag: Fx_k = Fx_cmd + (Fx_est - Fx_cmd)
/// lag^(k-1), `lag` = exp(-Ts / tau) (1 holds the estimate, as the paper does). Fills the
/// trajectory only (E_k, F_k, Fy_k, r_k): `rho2` and `wf` are left as they were, since the
/// coupled MPC weighs its own predicted forces ([`predict`] adds the paper's penalty).
pub fn predict_lagged(
    g: &Geometry,
    p: &ControllerParams,
    est: &Estimate,
    t: &Targets,
    fx_command: &[f64; 4],
    lag: f64,
    out: &mut Prediction,
) {
    let n = p.horizon.min(MAX_HORIZON);
    out.n = n;
    // The steering is held over the horizon: its sine and cosine once.
    let (sd, cd) = est.delta_rad.sin_cos();
    let (u, v) = (est.u_mps, est.v_mps);
    let mut fx = est.fx_n;
    let mut fy = est.fy_n;
    let mut r = est.yaw_rate_radps;
    for k in 0..n {
        let cg = g.cg_forces_sc(sd, cd, &fx, &fy);
        out.fy[k] = Vector4::from(fy);
        let gz_ref = p.yaw_gain * (t.yaw_rate_ref - r);
        out.e[k] = Vector3::new(t.fx - cg.x, t.fy - cg.y, gz_ref - cg.z);
        out.f[k] = Vector4::from(fx);
        out.r[k] = r;
        let rdot = cg.z / g.yaw_inertia_kgm2;
        let sens = lateral_force_sensitivity(g, u, v, r);
        for i in 0..4 {
            fy[i] += p.sample_time_s * sens[i] * rdot;
        }
        r += p.sample_time_s * rdot;
        for i in 0..4 {
            fx[i] = fx_command[i] + (fx[i] - fx_command[i]) * lag;
        }
    }
}

/// rho^2_k (Eq 6) and WF_k (Eq 7) of every step from the predicted forces, with the paper's
/// penalty (`penalty_gain`, `penalty_exponent`).
fn penalise(p: &ControllerParams, est: &Estimate, out: &mut Prediction) {
    let mux = est.mu * p.mu_x_scale;
    let muy = est.mu * p.mu_y_scale;
    for k in 0..out.n {
        for i in 0..4 {
            let rho = rho2(out.f[k][i], out.fy[k][i], est.fz_n[i], mux, muy);
            out.rho2[k][i] = rho;
            out.wf[k][i] = penalty_weight(p.penalty_gain, p.penalty_exponent, rho);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::VehicleParams;

    #[test]
    fn eq14_sensitivity_by_hand() {
        let g = Geometry::new(&VehicleParams::default());
        // u = 20, v = 0, r = 0: front -Cf Lf / u = -106000 * 1.35 / 20 = -7155 N/(rad/s),
        // rear +Cr Lr / u = 99000 * 1.505 / 20 = 7449.75.
        let s = lateral_force_sensitivity(&g, 20.0, 0.0, 0.0);
        assert!((s[0] + 7155.0).abs() < 1e-9 && (s[1] + 7155.0).abs() < 1e-9);
        assert!((s[2] - 7449.75).abs() < 1e-9 && (s[3] - 7449.75).abs() < 1e-9);
        // With (v + Lf r)/u = 0.1: divided by 1.01.
        let s = lateral_force_sensitivity(&g, 20.0, 2.0 - 1.35 * 0.0, 0.0);
        assert!((s[0] + 7155.0 / 1.01).abs() < 1e-9);
    }

    #[test]
    fn prediction_integrates_yaw_and_lateral_forces() {
        let g = Geometry::new(&VehicleParams::default());
        let p = ControllerParams {
            horizon: 3,
            ..Default::default()
        };
        let est = Estimate {
            u_mps: 20.0,
            yaw_rate_radps: 0.1,
            fz_n: g.static_load_n,
            fy_n: [1000.0, 1000.0, 0.0, 0.0],
            mu: 0.9,
            ..Default::default()
        };
        let t = Targets {
            fx: 0.0,
            fy: 2000.0,
            yaw_rate_ref: 0.1,
        };
        let mut out = Prediction::default();
        predict(&g, &p, &est, &t, &mut out);
        // Step 1: Gz = 2 * 1000 * 1.35 = 2700 Nm, E_gz = 0 - 2700, r_1 = 0.1.
        assert!((out.e[0][2] + 2700.0).abs() < 1e-9);
        assert_eq!(out.r[0], 0.1);
        // Step 2: r_2 = 0.1 + 0.005 * 2700 / 4600.
        let rdot = 2700.0 / 4600.0;
        assert!((out.r[1] - (0.1 + 0.005 * rdot)).abs() < 1e-12);
        // E_gz,2 = P (r_d - r_2) - Gz_2, where the front forces fell and the rear rose.
        let s = lateral_force_sensitivity(&g, 20.0, 0.0, 0.1);
        let fyf = 1000.0 + 0.005 * s[0] * rdot;
        let fyr = 0.005 * s[2] * rdot;
        let gz2 = 2.0 * fyf * 1.35 - 2.0 * fyr * 1.505;
        let e2 = 15_000.0 * (0.1 - out.r[1]) - gz2;
        assert!((out.e[1][2] - e2).abs() < 1e-9, "{} vs {e2}", out.e[1][2]);
        // WF from rho^2 of the static load at mu 0.9.
        let rho = (1000.0 / (0.9 * g.static_load_n[0])).powi(2);
        assert!((out.wf[0][0] - 0.006 * rho.powi(6)).abs() < 1e-18);
    }
}
