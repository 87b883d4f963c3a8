//! Beyond the paper: a stability envelope on the yaw-rate reference, in the body sideslip
//! and its rate (the beta / beta-rate phase plane), closed form (docs/stability.md derives it
//! and plots where it acts).
//!
//! Eq 18 bounds the reference r_d by mu g / u with the friction the controller is told. Told
//! a friction the road does not have, or simply tracking the linear car's yaw rate past the
//! tires' limit, the controller asks for more yaw than the lateral force supports; the rear
//! axle runs past its peak and the car slides further than the passive car would. The
//! envelope bounds r_d by what the car is doing, with three closed-form pieces:
//!
//! * **The sideslip rate is kinematic**: beta' = a_y / u - r - beta u' / u (from
//!   v' = a_y - u r), measured by the IMU and the wheel speeds whatever the road, taken as the
//!   sensors give it (not corrected by the estimator's bias, which also takes up its tire
//!   model's error).
//! * **The linear car's sideslip** at the lateral acceleration the car has now,
//!   beta_lin = (L_r / u^2 - m L_f / (L C_r)) a_y: the steady state of the bicycle model Eq 18
//!   is built on (the rear axle's slip angle with its cornering stiffness). No friction enters
//!   it; an understeering car at its front tires' limit runs a little past it (the passive
//!   SUV: -3.5 deg at 0.9 g and 100 km/h where beta_lin is -1.7 deg), and more is rotation the
//!   controller added.
//! * **The band** |beta' + c1 (beta - beta_lin)| <= c2 of the phase plane, c1 = c2 / dbeta,
//!   is invariant and attracting for |beta - beta_lin| <= dbeta: inside it, beta' has the
//!   sign that brings beta back once it is more than dbeta past beta_lin, at the rate c1, and
//!   at the linear car's sideslip it lets beta change at up to c2 (a turn-in, a lane change).
//!   With the yaw loop tracking r_d (r = r_d) the band is a bound on the reference,
//!   a_y / u + c1 (beta - beta_lin) - c2 <= r_d <= a_y / u + c1 (beta - beta_lin) + c2;
//!   past it, the clamped reference is below (above) the yaw rate and Eq 17 turns the error
//!   into a moment that takes yaw out of the slide.
//!
//! beta is the larger in magnitude of the estimator's (a tire model with the friction it is
//! told) and the integral of the measured beta', which washes out only while |beta'|
//! (low-passed over 0.25 s) is within what sensor biases could show: a bias cannot build up
//! a sideslip, and a slide the estimator misses because the friction reads high is
//! integrated whole.
//!
//! Last, the reference is kept within reach of the yaw rate: |P (r_d - r)| no more than the
//! yaw moment the four tires can give by their longitudinal forces (mu m g w / 2, with the
//! friction the car has shown plus a margin), so that a large error does not ask the motors
//! for torque no tire transmits (the wheels would spin and the wheel-speed cross-check drop
//! the control).
//!
//! Allocation-free, O(1), deterministic.

use super::params::ControllerParams;

/// [s] time constant of the low-pass on the sideslip rate that decides the washout.
const RATE_FILTER_S: f64 = 0.25;

/// The envelope's state: the kinematic sideslip.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Envelope {
    /// [rad] integral of a_y / u - r (with the bias-band washout).
    beta_kin_rad: f64,
    /// [rad/s] the sideslip rate, low-passed (what the washout decision reads: a bias is
    /// steady, the sensors' noise is not).
    rate_lp_radps: f64,
    /// What the last cycle did.
    last: EnvelopeReport,
}

/// What the envelope did in one cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnvelopeReport {
    /// [rad] the sideslip it used.
    pub beta_rad: f64,
    /// [rad] the linear car's steady sideslip at this lateral acceleration.
    pub beta_lin_rad: f64,
    /// [rad/s] the measured sideslip rate a_y / u - r.
    pub beta_rate_radps: f64,
    /// [rad/s] the band on r_d.
    pub lower_radps: f64,
    /// See `lower_radps`.
    pub upper_radps: f64,
    /// The reference was clamped.
    pub active: bool,
}

/// One cycle's measurements and the car's constants the envelope reads.
#[derive(Clone, Copy, Debug)]
pub struct Motion {
    /// [m/s] forward speed.
    pub u_mps: f64,
    /// [rad/s] measured yaw rate.
    pub r_radps: f64,
    /// [m/s2] measured lateral acceleration.
    pub ay_mps2: f64,
    /// [m/s2] the forward speed's rate du/dt = a_x + v r.
    pub du_dt_mps2: f64,
    /// [rad] the estimator's sideslip.
    pub beta_est_rad: f64,
    /// [rad] the linear car's steady sideslip at `ay_mps2` ([`linear_sideslip`]).
    pub beta_lin_rad: f64,
    /// [rad/s] how far from the yaw rate the reference may lie (infinite: no bound).
    pub reach_radps: f64,
}

/// [rad] the steady-state sideslip of the linear bicycle model at lateral acceleration
/// `ay` [m/s2] and speed `u` [m/s]: (L_r / u^2 - m L_f / (L C_r)) a_y, for mass `mass_kg`,
/// C.G. to axles `lf_m`, `lr_m` and rear axle cornering stiffness `rear_npr` [N/rad].
pub fn linear_sideslip(mass_kg: f64, lf_m: f64, lr_m: f64, rear_npr: f64, ay: f64, u: f64) -> f64 {
    let l = lf_m + lr_m;
    (lr_m / (u * u) - mass_kg * lf_m / (l * rear_npr)) * ay
}

impl Envelope {
    /// Forget the kinematic sideslip.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// What the last cycle did.
    pub fn report(&self) -> &EnvelopeReport {
        &self.last
    }

    /// [rad/s] the reference `r_d` clamped to the band for the motion `m`, over a cycle of
    /// `dt` [s]. Below `min_control_speed_mps` (or with the envelope off) `r_d` passes and
    /// the kinematic sideslip decays.
    pub fn limit(&mut self, p: &ControllerParams, r_d: f64, m: &Motion, dt: f64) -> f64 {
        let washout = (dt / p.envelope_washout_s).min(1.0);
        if !p.envelope || m.u_mps.abs() < p.min_control_speed_mps {
            self.beta_kin_rad *= 1.0 - washout;
            self.last = EnvelopeReport::default();
            return r_d;
        }
        // beta' = v' / u - v u' / u^2 with v' = a_y - u r (small angles).
        let rate = m.ay_mps2 / m.u_mps - m.r_radps - self.beta_kin_rad * m.du_dt_mps2 / m.u_mps;
        self.rate_lp_radps += (dt / RATE_FILTER_S).min(1.0) * (rate - self.rate_lp_radps);
        let leak = if self.rate_lp_radps.abs() <= p.envelope_bias_rate_radps {
            washout
        } else {
            0.0
        };
        self.beta_kin_rad = self.beta_kin_rad * (1.0 - leak) + dt * rate;
        let beta = if self.beta_kin_rad.abs() > m.beta_est_rad.abs() {
            self.beta_kin_rad
        } else {
            m.beta_est_rad
        };
        let half = p.envelope_beta_rate_radps;
        let c1 = half / p.envelope_beta_margin_rad;
        let centre = m.ay_mps2 / m.u_mps + c1 * (beta - m.beta_lin_rad);
        let (mut lower, mut upper) = (centre - half, centre + half);
        // Within reach of r; where the sideslip band lies beyond it, its near edge.
        let (lo_r, hi_r) = (m.r_radps - m.reach_radps, m.r_radps + m.reach_radps);
        if upper < lo_r {
            (lower, upper) = (lo_r, lo_r);
        } else if lower > hi_r {
            (lower, upper) = (hi_r, hi_r);
        } else {
            (lower, upper) = (lower.max(lo_r), upper.min(hi_r));
        }
        let out = r_d.clamp(lower, upper);
        self.last = EnvelopeReport {
            beta_rad: beta,
            beta_lin_rad: m.beta_lin_rad,
            beta_rate_radps: rate,
            lower_radps: lower,
            upper_radps: upper,
            active: out != r_d,
        };
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> ControllerParams {
        ControllerParams {
            envelope: true,
            envelope_beta_rate_radps: 2f64.to_radians(),
            envelope_beta_margin_rad: 1f64.to_radians(),
            envelope_washout_s: 1.0,
            envelope_bias_rate_radps: 0.5f64.to_radians(),
            ..ControllerParams::default()
        }
    }

    fn motion(r: f64, ay: f64, beta: f64, beta_lin: f64) -> Motion {
        Motion {
            u_mps: 20.0,
            r_radps: r,
            ay_mps2: ay,
            du_dt_mps2: 0.0,
            beta_est_rad: beta,
            beta_lin_rad: beta_lin,
            reach_radps: f64::INFINITY,
        }
    }

    const DEG: f64 = std::f64::consts::PI / 180.0;

    #[test]
    fn linear_sideslip_by_hand() {
        // m 2000, lf 1.2, lr 1.6, rear axle 100 kN/rad; a_y 4 m/s2 at 20 m/s:
        // 1.6 * 4 / 400 - 2000 * 1.2 * 4 / (2.8 * 100000) = 0.016 - 0.034286.
        let b = linear_sideslip(2000.0, 1.2, 1.6, 100_000.0, 4.0, 20.0);
        assert!((b - (0.016 - 9600.0 / 280_000.0)).abs() < 1e-12, "{b}");
        assert_eq!(linear_sideslip(2000.0, 1.2, 1.6, 100_000.0, -4.0, 20.0), -b);
    }

    #[test]
    fn inside_the_band_the_reference_passes() {
        let p = params();
        let mut e = Envelope::default();
        // Steady left turn at the linear car's sideslip: the band is a_y / u +- 2 deg/s.
        let m = motion(0.2, 4.0, -2.0 * DEG, -2.0 * DEG);
        assert_eq!(e.limit(&p, 0.21, &m, 0.005), 0.21);
        let rep = *e.report();
        assert!(!rep.active);
        assert!((rep.upper_radps - (0.2 + 2.0 * DEG)).abs() < 1e-12);
        assert!((rep.lower_radps - (0.2 - 2.0 * DEG)).abs() < 1e-12);
    }

    #[test]
    fn past_the_linear_cars_sideslip_the_reference_is_below_the_yaw_rate() {
        let p = params();
        let mut e = Envelope::default();
        // Oversteer in a left turn: beta -6 deg where the linear car runs at -2.
        let m = motion(0.3, 4.0, -6.0 * DEG, -2.0 * DEG);
        let r = e.limit(&p, 0.3, &m, 0.005);
        // upper = 0.2 + 2 (-4 deg) + 2 deg: a clockwise demand.
        assert!((r - (0.2 - 6.0 * DEG)).abs() < 1e-9, "{r}");
        assert!(r < m.r_radps && e.report().active);
        // Mirror image: a right turn.
        let m = motion(-0.3, -4.0, 6.0 * DEG, 2.0 * DEG);
        let r = e.limit(&p, -0.3, &m, 0.005);
        assert!((r + (0.2 - 6.0 * DEG)).abs() < 1e-6, "{r}");
        // Understeer (less sideslip than the linear car): room to rotate the car.
        let mut u = Envelope::default();
        let m = motion(0.15, 4.0, 0.0, -2.0 * DEG);
        assert_eq!(u.limit(&p, 0.25, &m, 0.005), 0.25);
    }

    #[test]
    fn a_slide_the_estimator_misses_is_integrated_from_the_sensors() {
        let p = params();
        let mut e = Envelope::default();
        // The estimator says beta 0 while the yaw rate runs 0.1 rad/s ahead of a_y / u for
        // 0.5 s: the kinematic sideslip reaches -0.1 * 0.5, no washout (a slide).
        let m = motion(0.3, 4.0, 0.0, 0.0);
        for _ in 0..100 {
            e.limit(&p, 0.3, &m, 0.005);
        }
        assert!((e.report().beta_rad + 0.05).abs() < 1e-9);
        assert!(e.report().active);
        // A sideslip rate of a bias's size (0.3 deg/s) washes out: at most rate * T.
        let mut b = Envelope::default();
        let biased = motion(0.2 + 0.3 * DEG, 4.0, 0.0, 0.0);
        for _ in 0..2000 {
            b.limit(&p, 0.2, &biased, 0.005);
        }
        assert!((b.report().beta_rad + 0.3 * DEG).abs() < 1e-4);
        // Off, or below the control speed: the reference passes.
        let off = ControllerParams {
            envelope: false,
            ..p.clone()
        };
        assert_eq!(e.limit(&off, 0.3, &m, 0.005), 0.3);
        let slow = Motion { u_mps: 1.0, ..m };
        assert_eq!(e.limit(&p, 0.3, &slow, 0.005), 0.3);
        e.reset();
        assert_eq!(e.report(), &EnvelopeReport::default());
    }

    #[test]
    fn the_reference_stays_within_reach_of_the_yaw_rate() {
        let p = params();
        let mut e = Envelope::default();
        // Understeer with room in the sideslip band, but only 0.05 rad/s of reach.
        let m = Motion {
            reach_radps: 0.05,
            ..motion(0.15, 4.0, 0.0, -2.0 * DEG)
        };
        assert!((e.limit(&p, 0.4, &m, 0.005) - 0.2).abs() < 1e-12);
        // A slide whose band lies beyond the reach: its near edge, r - reach.
        let m = Motion {
            reach_radps: 0.05,
            ..motion(0.4, 4.0, -15.0 * DEG, -2.0 * DEG)
        };
        assert!((e.limit(&p, 0.4, &m, 0.005) - 0.35).abs() < 1e-12);
    }
}
