//! The controller inside the gateway: stepped while the supervisor finds its inputs usable,
//! its torque correction over the driver's even split held (and faded out by the supervisor's
//! weight) while they are not, reset when the correction has faded to nothing (its stability
//! envelope kept: `Controller::reset_after_dropout`, and carried on from the IMU meanwhile:
//! `Controller::track_dropout`) or the controller returned a non-finite value (everything
//! reset).

use crate::can::map::sensor_group;
use crate::control::{Controller, Inputs, Outputs};
use crate::safety::{State, Verdict};

/// The torque requests proposed to the guard.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Proposal {
    /// [Nm] per wheel, FL, FR, RL, RR.
    pub torque_nm: [f64; 4],
    /// [Nm] what the four should add up to: the driver's request, or zero in FAULT.
    pub sum_target_nm: f64,
    /// The controller returned a non-finite value this cycle (and was reset).
    pub controller_failed: bool,
}

/// The controller and its correction. See the module documentation.
#[derive(Clone, Debug)]
pub(super) struct Correction {
    controller: Controller,
    /// [Nm] the controller's last correction over the even split, per wheel.
    correction: [f64; 4],
    /// The controller's last outputs (held while it is not stepped).
    held: Outputs,
    /// The controller was reset since it last ran with its correction applied.
    reset: bool,
    /// [Nm] the even split (or zero) the last cycle aimed at.
    base_last: [f64; 4],
}

impl Correction {
    pub fn new(controller: Controller) -> Correction {
        Correction {
            controller,
            correction: [0.0; 4],
            held: Outputs::default(),
            reset: true,
            base_last: [0.0; 4],
        }
    }

    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// [Nm] the even split (or zero, in FAULT) the last proposal was built on.
    pub fn base_last(&self) -> [f64; 4] {
        self.base_last
    }

    /// One cycle: the controller stepped if `v` allows, the proposal of even split plus the
    /// weighted correction (zero torque in FAULT).
    pub fn step(&mut self, v: &Verdict, inputs: &Inputs) -> Proposal {
        let driver = if v.trusts(sensor_group::DRIVER) {
            inputs.driver_torque_nm
        } else {
            0.0
        };
        let even = [driver / 4.0; 4];
        let mut controller_failed = false;
        if v.inputs_usable && v.state != State::Fault {
            let o = self.controller.step(inputs);
            let finite = o.torque_nm.iter().all(|x| x.is_finite())
                && o.yaw_rate_ref_radps.is_finite()
                && o.yaw_moment_req_nm.is_finite()
                && o.rho2_max_est.is_finite();
            if finite {
                for ((c, t), e) in self.correction.iter_mut().zip(o.torque_nm).zip(even) {
                    *c = t - e;
                }
                self.held = o;
                self.reset = false;
            } else {
                controller_failed = true;
                self.controller.reset();
                self.correction = [0.0; 4];
            }
        } else {
            // Not stepped: the envelope follows the car on the IMU while it is trusted, and
            // loses it when it is not.
            let imu = sensor_group::IMU;
            if v.trusts(imu) && v.implausible_groups & imu == 0 {
                self.controller.track_dropout(inputs);
            } else {
                self.controller.forget_envelope();
            }
            if v.correction_weight == 0.0 && !self.reset {
                // Faded out: start afresh when the inputs return, the envelope's sideslip
                // kept.
                self.controller.reset_after_dropout();
                self.reset = true;
                self.correction = [0.0; 4];
            }
        }
        let (base, sum_target_nm) = match v.state {
            State::Fault => ([0.0; 4], 0.0),
            _ => (even, driver),
        };
        let mut torque_nm = base;
        if v.state != State::Fault {
            for (p, c) in torque_nm.iter_mut().zip(self.correction) {
                *p += v.correction_weight * c;
            }
        }
        self.base_last = base;
        Proposal {
            torque_nm,
            sum_target_nm,
            controller_failed,
        }
    }

    /// What is sent: the guarded torque requests, the reference yaw rate, the yaw moment
    /// demand scaled by the correction weight, and the controller's rho^2 estimate.
    pub fn outputs(&self, guarded_nm: [f64; 4], weight: f64) -> Outputs {
        Outputs {
            torque_nm: guarded_nm,
            yaw_rate_ref_radps: self.held.yaw_rate_ref_radps,
            yaw_moment_req_nm: self.held.yaw_moment_req_nm * weight,
            rho2_max_est: self.held.rho2_max_est,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{ControllerParams, Mode};
    use crate::vehicle::VehicleParams;

    const ALL: u32 = (1 << 6) - 1;
    const DEG: f64 = std::f64::consts::PI / 180.0;

    /// A left turn at 20 m/s, road wheels at 0.05 rad, the IMU showing yaw rate `r`.
    fn turning(r: f64) -> Inputs {
        let v = VehicleParams::default();
        Inputs {
            dt_s: 0.005,
            wheel_speed_radps: [20.0 / v.wheel_radius_m; 4],
            steer_wheel_rad: 0.05 * v.steering_ratio,
            yaw_rate_radps: r,
            ay_mps2: 4.0,
            mu: Some(1.0),
            ..Inputs::default()
        }
    }

    fn verdict(usable: bool, weight: f64, trusted: u32) -> Verdict {
        Verdict {
            state: if usable {
                State::Active
            } else {
                State::Degraded
            },
            correction_weight: weight,
            inputs_usable: usable,
            trusted_groups: trusted,
            ..Verdict::default()
        }
    }

    /// The default controller after 2 s of a steady left turn, then 0.4 s of DEGRADED (the
    /// wheel speeds out of range, the correction fading over 0.2 s) with `trusted` groups,
    /// while the IMU shows an outward slide (a_y / u - r = 0.2 - 0.3 rad/s); the envelope's
    /// sideslip before and after.
    fn dropout(trusted: u32) -> (f64, Correction) {
        let v = VehicleParams::default();
        let c = Controller::new(&v, &ControllerParams::default(), Mode::MpcCoupled);
        let mut corr = Correction::new(c);
        for _ in 0..400 {
            corr.step(&verdict(true, 1.0, ALL), &turning(0.2));
        }
        let before = corr.controller().envelope().report().beta_rad;
        for k in 0..80 {
            let w = (1.0 - k as f64 / 40.0).max(0.0);
            corr.step(&verdict(false, w, trusted), &turning(0.3));
        }
        (before, corr)
    }

    #[test]
    fn the_envelope_follows_the_car_through_a_dropout_on_the_imu() {
        let (before, corr) = dropout(ALL & !sensor_group::WHEEL_SPEEDS);
        let env = corr.controller().envelope();
        // 0.4 s at -0.1 rad/s: about 2.3 deg further out (the speed dead-reckoned).
        let moved = (env.report().beta_rad - before) / DEG;
        assert!((-2.5..-2.0).contains(&moved), "{moved} deg");
        // The controller, reset after the fade, comes back knowing the car is past its margin.
        let p = corr.controller().params();
        assert!(env.past_margin(p.envelope_beta_margin_rad));
    }

    #[test]
    fn without_the_imu_the_envelope_starts_again() {
        let (_, corr) = dropout(ALL & !sensor_group::IMU);
        assert_eq!(corr.controller().envelope().report().beta_rad, 0.0);
    }
}
