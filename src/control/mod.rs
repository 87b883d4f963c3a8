//! The controller: pure, deterministic, allocation-free per cycle.
//!
//! Estimator, high level (desired yaw rate Eq 18, yaw moment demand Eq 17) and low level
//! (non-predictive Eq 1-9, MPC Eq 10-19), then the output stage (limits, torque sum).
//! Equation numbers are those of Jalaliyazdi et al., IMECE2014-38316.
//!
//! One file per concern:
//! * [`params`]: `[controller]` parameters (Table 4, estimator, limits);
//! * [`model`]: double-track geometry, Eq 16 and Af (Eq 3);
//! * [`estimator`]: u, v, Fz, Fx, Fy, mu, rho^2 from the bus signals;
//! * [`reference`]: desired yaw rate (Eq 18) and yaw moment demand (Eq 17);
//! * [`envelope`]: beyond the paper, the sideslip phase-plane bound on the reference;
//! * [`offsets`]: beyond the paper, the IMU's offsets learnt going straight and at rest;
//! * [`allocation`]: rho^2, WF and the non-predictive closed form (Eq 5-8);
//! * [`prediction`]: the MPC's prediction model (Eq 11-16);
//! * [`mpc`]: Eq 10 / Eq 19 assembled and solved;
//! * [`block_solver`]: the O(N) block-tridiagonal Cholesky;
//! * [`coupled`]: the coupled MPC (beyond the paper) as an LQ problem;
//! * [`riccati`]: its O(N) Riccati solver;
//! * [`output`]: torque accumulation (Eq 9), motor limits, the torque sum;
//! * [`controller`]: the [`Controller`] that runs them in order.
//!
//! Where the paper is wrong or silent (documented in each module): Eq 17's sign is
//! P (r_d - r); Eq 16's fourth term is Fy_FR; Eq 18 takes the road-wheel angle and k_us in
//! rad; yaw rates are rad/s throughout; the torque accumulates on the command; Eq 19's
//! dF_0 is the previous cycle's dF_1; the torque sum is held at the driver's request.

// Loops over the four wheels index several parallel arrays at once, as the equations do.
#![allow(clippy::needless_range_loop)]

use serde::{Deserialize, Serialize};

pub mod allocation;
pub mod block_solver;
pub mod controller;
pub mod coupled;
pub mod envelope;
pub mod estimator;
pub mod model;
pub mod mpc;
pub mod offsets;
pub mod output;
pub mod params;
pub mod prediction;
pub mod reference;
pub mod riccati;
#[cfg(test)]
pub(crate) mod test_fixtures;

pub use controller::{Controller, ControllerStatus};
pub use estimator::Estimate;
pub use params::{ControllerParams, Preset, MAX_HORIZON};

/// Physical inputs of one control cycle, as decoded from the bus and validated.
/// SI units, ISO 8855 axes (x forward, y left, z up; left turns positive).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Inputs {
    /// [s] time since the previous cycle (nominally Ts).
    pub dt_s: f64,
    /// [rad/s] wheel angular speeds, FL, FR, RL, RR.
    pub wheel_speed_radps: [f64; 4],
    /// [rad] steering-wheel angle, left +.
    pub steer_wheel_rad: f64,
    /// [rad/s] steering-wheel rate, left +.
    pub steer_wheel_rate_radps: f64,
    /// [rad/s] yaw rate, CCW (left) +.
    pub yaw_rate_radps: f64,
    /// [m/s2] longitudinal acceleration, forward +.
    pub ax_mps2: f64,
    /// [m/s2] lateral acceleration, left +.
    pub ay_mps2: f64,
    /// [Nm] torque each motor reports at its wheel, FL, FR, RL, RR (drive +).
    pub motor_torque_nm: [f64; 4],
    /// [rad/s] motor speeds, FL, FR, RL, RR (in-wheel motors: equal to the wheel speed).
    pub motor_speed_radps: [f64; 4],
    /// Each inverter's fault flag, FL, FR, RL, RR.
    pub motor_fault: [bool; 4],
    /// [Nm] the driver's total torque request at the wheels (drive +).
    pub driver_torque_nm: f64,
    /// The driver is braking.
    pub brake_pressed: bool,
    /// [-] tire-road friction coefficient from the estimator ECU; `None` when it is not valid.
    pub mu: Option<f64>,
}

/// What one control cycle produces.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Outputs {
    /// [Nm] torque request per wheel, FL, FR, RL, RR (drive +).
    pub torque_nm: [f64; 4],
    /// [rad/s] desired yaw rate r_d (Eq 18), CCW +.
    pub yaw_rate_ref_radps: f64,
    /// [Nm] yaw moment demand Gz* (Eq 17, with the sign that corrects the error), CCW +.
    pub yaw_moment_req_nm: f64,
    /// [-] the controller's estimate of the largest tire utilisation rho^2 (Eq 6, Eq 20).
    pub rho2_max_est: f64,
}

/// Which low-level controller runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// No yaw control: the driver's torque split evenly over the four wheels.
    Off,
    /// The non-predictive closed-form allocation of Eq 8.
    Nonpredictive,
    /// The paper's closed-form MPC, Eq 19.
    Mpc,
    /// Beyond the paper: a closed-form MPC whose predictions include the effect of its own
    /// earlier moves (yaw dynamics of Eq 16, lateral force rates of Eq 14, motor lag),
    /// solved in O(N) by a Riccati recursion. The default: the tuning study (docs/tuning.md)
    /// found it the fastest and best-tracking mode at the limit.
    #[default]
    MpcCoupled,
}

impl Mode {
    /// Every mode, from no control to the default.
    pub const ALL: [Mode; 4] = [Mode::Off, Mode::Nonpredictive, Mode::Mpc, Mode::MpcCoupled];

    /// The name used on the command line, in files and in labels (`mpc-coupled`).
    pub fn name(self) -> &'static str {
        match self {
            Mode::Off => "off",
            Mode::Nonpredictive => "nonpredictive",
            Mode::Mpc => "mpc",
            Mode::MpcCoupled => "mpc-coupled",
        }
    }
}
