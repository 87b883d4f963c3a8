//! The controller inside the gateway: stepped while the supervisor finds its inputs usable,
//! its torque correction over the driver's even split held (and faded out by the supervisor's
//! weight) while they are not, reset when the correction has faded to nothing (its stability
//! envelope kept: `Controller::reset_after_dropout`) or the controller returned a non-finite
//! value (everything reset).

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
        } else if v.correction_weight == 0.0 && !self.reset {
            // Faded out: start afresh when the inputs return, the envelope's sideslip kept.
            self.controller.reset_after_dropout();
            self.reset = true;
            self.correction = [0.0; 4];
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
