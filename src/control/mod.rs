//! The controller: pure, deterministic, allocation-free per cycle.
//!
//! Estimator, high level (desired yaw rate Eq 18, yaw moment demand Eq 17) and low level
//! (non-predictive Eq 1-9, MPC Eq 10-19), then the output stage (limits, torque sum).
//! Equation numbers are those of Jalaliyazdi et al., IMECE2014-38316.

use serde::{Deserialize, Serialize};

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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// No yaw control: the driver's torque split evenly over the four wheels.
    Off,
    /// The non-predictive closed-form allocation of Eq 8.
    Nonpredictive,
    /// The paper's closed-form MPC, Eq 19.
    #[default]
    Mpc,
}

/// Controller parameters (paper Table 4 and the estimator's), filled in by the controller.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerParams {}

impl ControllerParams {
    /// Validate every field; the error names the first bad one as `controller.<field>`.
    pub fn validate(&self) -> Result<(), crate::vehicle::ParamError> {
        Ok(())
    }
}
