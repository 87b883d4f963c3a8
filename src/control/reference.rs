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

/// [-] the friction Eq 18's bound mu g / u is evaluated with: the friction in use `mu`
/// (the bus value raised to what the car has shown), or the friction the car has shown,
/// `mu_shown`, plus `lead` where that is more (beyond the paper).
///
/// The paper takes mu as known. A bus value below the road's (0.3 on a dry road) holds the
/// reference at 0.3 g / u at a turn-in, where the car has shown little yet, and after it at
/// what the car shows, which follows a_y / u and so lags the yaw rate: the controller takes
/// yaw out and answers slower than the passive car. While the car's sideslip keeps to the
/// linear car's, its tires have friction to spare and the bus value is only a prior: the
/// reference may lead what the car has shown by `lead` ([`friction_lead`]), and the stability
/// envelope, not Eq 18, holds it once the car slides. A bus value at or above the friction
/// shown plus the lead is used as it is.
pub fn bound_friction(mu: f64, mu_shown: f64, lead: f64) -> f64 {
    mu.max(mu_shown + lead)
}

/// [-] how far Eq 18's friction may lead the friction the car has shown
/// ([`bound_friction`]): the whole `margin` while the sideslip is within half the envelope's
/// sideslip margin `dbeta` [rad] of the linear car's (`excess_rad` [rad], beta - beta_lin,
/// either way), nothing past the margin (the car is at its tires' limit and the friction it
/// shows is the road's), linear between, so that the reference does not jump as the car
/// crosses the margin.
pub fn friction_lead(margin: f64, excess_rad: f64, dbeta: f64) -> f64 {
    if dbeta <= 0.0 {
        return 0.0;
    }
    margin * (2.0 * (1.0 - excess_rad.abs() / dbeta)).clamp(0.0, 1.0)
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
    fn a_low_bus_friction_does_not_hold_the_reference_below_the_steering() {
        // The ISO 7401 step at 80 km/h (4 m/s2: 27.9 deg at the steering wheel), the bus
        // reading 0.3 on a dry road, in the turn-in: the car has shown 0.3 g and its sideslip
        // is the linear car's. The old bound (the friction in use, 0.3) held r_d at
        // 0.3 g / u = 7.6 deg/s against the steering's 12.3.
        let p = VehicleParams::default();
        let k = p.understeer_gradient_rad_per_mps2();
        let (u, delta) = (80.0 / 3.6, 27.9f64.to_radians() / p.steering_ratio);
        let l = p.wheelbase_m;
        let r_star = steady_state_yaw_rate(delta, u, l, k);
        let (mu_in_use, mu_shown) = (0.3, 0.3);
        let old = desired_yaw_rate(delta, u, l, k, mu_in_use);
        assert!(old < 0.75 * r_star, "{old} {r_star}");
        let lead = friction_lead(0.2, 0.1f64.to_radians(), 1f64.to_radians());
        assert_eq!(lead, 0.2);
        let mu = bound_friction(mu_in_use, mu_shown, lead);
        let r_d = desired_yaw_rate(delta, u, l, k, mu);
        assert!((r_d - r_star).abs() < 1e-12, "{r_d} {r_star}");
        // Past the sideslip margin the lead is gone: the friction in use, as before.
        assert_eq!(
            friction_lead(0.2, -1.2f64.to_radians(), 1f64.to_radians()),
            0.0
        );
        assert_eq!(bound_friction(mu_in_use, mu_shown, 0.0), mu_in_use);
        // Between half the margin and the margin it goes linearly: no jump in r_d.
        let half = friction_lead(0.2, 0.75f64.to_radians(), 1f64.to_radians());
        assert!((half - 0.1).abs() < 1e-12, "{half}");
        // A bus value above the friction shown plus the lead is used as it is.
        assert_eq!(bound_friction(0.9, 0.3, 0.2), 0.9);
    }

    #[test]
    fn eq17_sign_corrects_the_error() {
        // Yawing too little to the left (r < r_d): a positive (CCW) moment is demanded.
        assert!((yaw_moment_demand(15_000.0, 0.3, 0.2) - 1500.0).abs() < 1e-9);
        assert!(yaw_moment_demand(15_000.0, 0.3, 0.4) < 0.0);
    }
}
