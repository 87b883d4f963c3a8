//! The high level: desired yaw rate (Eq 18) and yaw moment demand (Eq 17), in rad/s.
//!
//! Eq 18 takes the road-wheel angle delta_f (steering-wheel angle / steering ratio) and the
//! understeer gradient k_us in rad (per g); here `K = k_us / g` in rad/(m/s2), so
//! r* = delta_f u / (L + K u^2). Eq 17 is printed as P (r - r_d), which destabilises the
//! loop; the sign that corrects the error is Gz* = P (r_d - r).

use crate::vehicle::G;

/// [m/s] below this |u| the friction bound mu g / |u| is evaluated at this speed instead:
/// r* itself goes to zero with u, so only the bound needs the guard.
const BOUND_MIN_SPEED_MPS: f64 = 0.5;

/// [rad/s] desired yaw rate r_d of Eq 18, CCW +.
///
/// `delta_rad` road-wheel angle, `u_mps` forward speed (reversing allowed: the formula is odd
/// in u), `wheelbase_m` L, `understeer_rad_per_mps2` K = k_us / g, `mu` road friction.
pub fn desired_yaw_rate(
    delta_rad: f64,
    u_mps: f64,
    wheelbase_m: f64,
    understeer_rad_per_mps2: f64,
    mu: f64,
) -> f64 {
    let r_star = steady_state_yaw_rate(delta_rad, u_mps, wheelbase_m, understeer_rad_per_mps2);
    let bound = mu * G / u_mps.abs().max(BOUND_MIN_SPEED_MPS);
    r_star.clamp(-bound, bound)
}

/// [rad/s] Eq 18's r* before its friction bound: the linear car's steady-state yaw rate
/// delta_f u / (L + K u^2) for the road-wheel angle `delta_rad`, arguments as
/// [`desired_yaw_rate`]. A strongly oversteering K (< 0) has a critical speed where the
/// denominator crosses 0; beyond it the bicycle model has no steady state, and r* is
/// infinite (with the sign of delta) instead of a division by ~0.
pub fn steady_state_yaw_rate(
    delta_rad: f64,
    u_mps: f64,
    wheelbase_m: f64,
    understeer_rad_per_mps2: f64,
) -> f64 {
    let denom = wheelbase_m + understeer_rad_per_mps2 * u_mps * u_mps;
    if denom > 0.1 * wheelbase_m {
        delta_rad * u_mps / denom
    } else {
        delta_rad.signum() * f64::INFINITY
    }
}

/// [Nm] yaw moment demand Gz* of Eq 17 with the corrected sign: P (r_d - r), CCW +.
pub fn yaw_moment_demand(gain: f64, yaw_rate_ref_radps: f64, yaw_rate_radps: f64) -> f64 {
    gain * (yaw_rate_ref_radps - yaw_rate_radps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::VehicleParams;

    #[test]
    fn eq18_by_hand_below_the_bound() {
        // 45 deg at the steering wheel, ratio 17: delta = 0.046200 rad. u = 80 km/h.
        let p = VehicleParams::default();
        let k = p.understeer_gradient_rad_per_mps2();
        let delta = 45f64.to_radians() / 17.0;
        let u = 80.0 / 3.6;
        let by_hand = delta * u / (2.855 + k * u * u);
        let r = desired_yaw_rate(delta, u, 2.855, k, 0.9);
        assert!((r - by_hand).abs() < 1e-12);
        // Numbers: K about 2.2e-4 rad/(m/s2) for the default SUV -> r_d about 0.35 rad/s.
        assert!((0.25..0.36).contains(&r), "{r}");
        assert!(r < 0.9 * G / u);
    }

    #[test]
    fn eq18_saturates_at_mu_g_over_u() {
        let u = 25.0;
        let r = desired_yaw_rate(0.2, u, 2.855, 6e-4, 0.5);
        assert!((r - 0.5 * G / u).abs() < 1e-12);
        let r = desired_yaw_rate(-0.2, u, 2.855, 6e-4, 0.5);
        assert!((r + 0.5 * G / u).abs() < 1e-12);
    }

    #[test]
    fn eq18_is_safe_near_zero_speed_and_reversing() {
        assert_eq!(desired_yaw_rate(0.3, 0.0, 2.855, 6e-4, 0.9), 0.0);
        let r = desired_yaw_rate(0.3, 1e-9, 2.855, 6e-4, 0.9);
        assert!(r.is_finite() && r.abs() < 1e-9);
        let fwd = desired_yaw_rate(0.1, 2.0, 2.855, 6e-4, 0.9);
        let rev = desired_yaw_rate(0.1, -2.0, 2.855, 6e-4, 0.9);
        assert!((fwd + rev).abs() < 1e-12 && fwd > 0.0);
        // Oversteering K beyond the critical speed: bounded, finite.
        let r = desired_yaw_rate(0.05, 40.0, 2.855, -2.855 / 1600.0, 0.9);
        assert!((r - 0.9 * G / 40.0).abs() < 1e-12);
    }

    #[test]
    fn eq17_sign_corrects_the_error() {
        // Yawing too little to the left (r < r_d): a positive (CCW) moment is demanded.
        assert!((yaw_moment_demand(15_000.0, 0.3, 0.2) - 1500.0).abs() < 1e-9);
        assert!(yaw_moment_demand(15_000.0, 0.3, 0.4) < 0.0);
    }
}
