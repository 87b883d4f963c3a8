//! The non-predictive low level (Eq 1-9): tire utilisation rho^2 (Eq 5-6), the tire-capacity
//! penalty WF (Eq 7), the closed-form force change dF (Eq 8).
//!
//! Eq 9 (dQ = Reff dF) is applied in the output stage, which accumulates it on the torque
//! command.

use nalgebra::{Matrix3, Matrix3x4, Matrix4, Vector3, Vector4};

/// [-] tire utilisation rho^2 of Eq 6 with the capacities of Eq 5: Fxmax = mu_x Fz,
/// Fymax = mu_y Fz. A load at or below zero (a lifted wheel) has no capacity: the result is
/// then computed with a 1 N floor, which makes any force read as far beyond the ellipse.
pub fn rho2(fx_n: f64, fy_n: f64, fz_n: f64, mu_x: f64, mu_y: f64) -> f64 {
    let fz = fz_n.max(1.0);
    let x = fx_n / (mu_x * fz);
    let y = fy_n / (mu_y * fz);
    x * x + y * y
}

/// [-] rho^2 at which the penalty stops growing. Beyond twice the capacity an estimated
/// rho^2 says only "saturated" (a wheel load near zero makes it arbitrarily large), and
/// (rho^2)^n of such values would overflow the solvers (1e4^12 = 1e48).
pub const PENALTY_RHO2_MAX: f64 = 4.0;

/// [-] diagonal element of WF, w = gamma (rho^2)^n (Eq 7), with rho^2 capped at
/// [`PENALTY_RHO2_MAX`].
pub fn penalty_weight(gamma: f64, n: u32, rho2: f64) -> f64 {
    // powi on an i32 exponent: n is validated to 0..=32.
    gamma * rho2.clamp(0.0, PENALTY_RHO2_MAX).powi(n as i32)
}

/// The weights of the non-predictive cost Eq 1 that do not change from cycle to cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights {
    /// WE, the C.G. error weight (diagonal).
    pub we: Matrix3<f64>,
    /// Wdf, the effort weight (wdf I).
    pub wdf: Matrix4<f64>,
}

impl Weights {
    /// WE = diag(we), Wdf = wdf I.
    pub fn new(we: [f64; 3], wdf: f64) -> Self {
        Self {
            we: Matrix3::from_diagonal(&Vector3::from(we)),
            wdf: Matrix4::identity() * wdf,
        }
    }
}

/// Closed-form dF of Eq 8: dF = [WF + Wdf + Af' WE Af]^-1 (Af' WE E - WF F).
///
/// `wf` is the diagonal of WF, `e` the C.G. error E of Eq 2, `f` the longitudinal tire
/// forces. `None` when the matrix is not positive definite (impossible with Wdf > 0 and
/// finite inputs; the caller counts it and falls back).
pub fn nonpredictive_df(
    af: &Matrix3x4<f64>,
    w: &Weights,
    wf: &Vector4<f64>,
    e: &Vector3<f64>,
    f: &Vector4<f64>,
) -> Option<Vector4<f64>> {
    let h = Matrix4::from_diagonal(wf) + w.wdf + af.transpose() * w.we * af;
    let b = af.transpose() * (w.we * e) - wf.component_mul(f);
    let chol = h.cholesky()?;
    Some(chol.solve(&b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::model::Geometry;
    use crate::vehicle::VehicleParams;

    #[test]
    fn rho2_by_hand() {
        // Fz 5000 N, mu 0.8: Fxmax = Fymax = 4000 N. (2000/4000)^2 + (3000/4000)^2 = 0.8125.
        assert!((rho2(2000.0, 3000.0, 5000.0, 0.8, 0.8) - 0.8125).abs() < 1e-12);
        // Ellipse: mu_x 1.0, mu_y 0.5 at Fz 1000: (500/1000)^2 + (250/500)^2 = 0.5.
        assert!((rho2(500.0, -250.0, 1000.0, 1.0, 0.5) - 0.5).abs() < 1e-12);
        assert!(rho2(10.0, 0.0, -5.0, 1.0, 1.0) >= 100.0);
    }

    #[test]
    fn penalty_by_hand() {
        // gamma 0.006, n 6: rho^2 = 0.5 -> 0.006 / 64 = 9.375e-5; rho^2 = 1 -> 0.006.
        assert!((penalty_weight(0.006, 6, 0.5) - 9.375e-5).abs() < 1e-15);
        assert!((penalty_weight(0.006, 6, 1.0) - 0.006).abs() < 1e-15);
        assert!((penalty_weight(0.006, 6, 1.2) - 0.006 * 1.2f64.powi(6)).abs() < 1e-15);
        assert_eq!(penalty_weight(0.006, 6, 1e4), 0.006 * 4096.0);
    }

    #[test]
    fn eq8_straight_ahead_by_hand() {
        // delta = 0, WE = diag(0,0,1), Wdf = 80 I, WF = 0, E = (0, 0, 1000 Nm).
        // Af' WE Af = a a' with a = (-0.8, 0.8, -0.8, 0.8), |a|^2 = 2.56.
        // (80 I + a a')^-1 a * 1000 = a * 1000 / (80 + 2.56) = a * 12.112403...
        let g = Geometry::new(&VehicleParams::default());
        let w = Weights::new([0.0, 0.0, 1.0], 80.0);
        let df = nonpredictive_df(
            &g.af(0.0),
            &w,
            &Vector4::zeros(),
            &Vector3::new(0.0, 0.0, 1000.0),
            &Vector4::zeros(),
        )
        .unwrap();
        let k = 1000.0 / 82.56;
        let expect = Vector4::new(-0.8 * k, 0.8 * k, -0.8 * k, 0.8 * k);
        assert!((df - expect).abs().max() < 1e-9, "{df}");
        // The yaw moment it produces: Af dF = 2.56 * 1000 / 82.56 = 31.0 Nm (3.1 % per step).
        let gz = (g.af(0.0) * df)[2];
        assert!((gz - 2560.0 / 82.56).abs() < 1e-9);
    }

    #[test]
    fn eq8_penalty_pulls_towards_zero_force() {
        // With E = 0 and WE = 0, dF = -(WF + Wdf)^-1 WF F, per wheel -w F / (w + 80).
        let af = Matrix3x4::zeros();
        let w = Weights::new([0.0, 0.0, 0.0], 80.0);
        let wf = Vector4::new(80.0, 0.0, 0.0, 0.0);
        let f = Vector4::new(1000.0, 1000.0, 0.0, 0.0);
        let df = nonpredictive_df(&af, &w, &wf, &Vector3::zeros(), &f).unwrap();
        assert!((df[0] + 500.0).abs() < 1e-9 && df[1].abs() < 1e-12, "{df}");
    }
}
