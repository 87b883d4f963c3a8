//! The simulated vehicle: plant, tires, motors, sensors, driver models, scenarios, traces.
//!
//! * [`tire`]: Pacejka Magic Formula (2002 form, pure slip) with normalised-slip combination
//!   and a road friction scale.
//! * [`tire_shape`]: the Magic Formula's shape against normalised slip, tabulated once.
//! * [`motor`]: in-wheel motor, first-order torque lag with torque and power limits.
//! * [`plant`]: the nonlinear double-track vehicle, fixed-step RK4.
//! * [`noise`]: a small seeded random source, so that runs are repeatable bit for bit.
//! * [`sensors`]: what the vehicle's sensors would measure (truth plus seeded noise and bias).
//! * [`bus`]: the plant side of the CAN bus: readings into DBC frames, torque frames back.
//! * [`driver`]: open-loop steering profiles and a path-following preview driver.
//! * [`scenario`]: the paper's maneuvers (step steer, double lane change) and user files.
//! * [`trace`]: one row per logged step, the trace CSV of the design contract.
//! * [`closed_loop`]: plant, driver and the gateway in one process, stepped as fast as the CPU
//!   allows.
//! * [`realtime`]: the same vehicle in real time on a bus (`tvgw sim-ecu`), on the real-time
//!   I/O the daemon shares ([`crate::rt`]).
//! * [`faults`]: faults injected between the vehicle and the bus.
//! * [`plot`]: the paper's figures (yaw rate, sideslip, rho2_max, path with cones).
//! * [`study`]: the tuning study.
//!
//! Nothing here reads a clock or does I/O except [`realtime`], and [`trace`] and [`plot`]
//! writing to a caller-supplied writer or path.

pub mod bus;
pub mod closed_loop;
pub mod driver;
pub mod envelope_plot;
pub mod faults;
pub mod fixed;
pub mod mismatch;
pub mod motor;
pub mod noise;
pub mod pedal;
pub mod plant;
pub mod plot;
pub mod realtime;
pub mod road;
pub mod scenario;
pub mod sensors;
pub mod standard;
pub mod study;
pub mod summary;
pub mod tire;
pub mod tire_shape;
pub mod trace;

pub use plant::Plant;
pub use tire::TireParams;

use serde::{Deserialize, Serialize};

use crate::vehicle::{require_non_negative, require_positive, ParamError};

/// Plant-only parameters (the `[plant]` section): tires, resistances, integration, sensors.
/// The controller never sees these; what it must know about the vehicle is in `[vehicle]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantParams {
    /// `[plant.tire]`: Magic Formula coefficients (default: a 265/70R18 SUV tire).
    pub tire: TireParams,
    /// [m] lateral relaxation length of the tire: the slip angle the tire feels lags the
    /// kinematic one by sigma / |Vx| (0.5-0.9 m for an SUV tire; 22-39 ms at 80 km/h).
    pub relaxation_length_m: f64,
    /// [-] rolling resistance coefficient, force / vertical load (0.010-0.015 on asphalt).
    pub rolling_resistance: f64,
    /// [m2] drag area Cd * A (an SUV: Cd about 0.38 on about 2.9 m2).
    pub drag_area_m2: f64,
    /// [kg/m3] air density (ISA sea level, 20 C).
    pub air_density_kgpm3: f64,
    /// [-] share of the lateral load transfer carried by the front axle (roll stiffness
    /// distribution); 0.5-0.6 for an SUV with a stiffer front anti-roll bar.
    pub lateral_transfer_front_share: f64,
    /// [s] fixed integration step of the RK4 integrator (1 ms or finer).
    pub step_s: f64,
    /// [m/s] smallest wheel speed used as the denominator of the slips. Below it the slips
    /// are damped instead of singular; the maneuvers here stay far above it.
    pub min_slip_speed_mps: f64,
    /// Sensor noise, bias and the seed of the noise source.
    pub sensors: SensorNoise,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            tire: TireParams::default(),
            relaxation_length_m: 0.6,
            rolling_resistance: 0.012,
            drag_area_m2: 1.1,
            air_density_kgpm3: 1.204,
            lateral_transfer_front_share: 0.55,
            step_s: 0.001,
            min_slip_speed_mps: 5.0,
            sensors: SensorNoise::default(),
        }
    }
}

/// Noise (standard deviation, white Gaussian per sample) and constant bias of each sensor.
/// Defaults are those of automotive-grade sensors; all zero gives ideal sensors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorNoise {
    /// Seed of the noise source: the same seed gives the same run, bit for bit.
    pub seed: u64,
    /// [rad/s] wheel-speed noise, each wheel.
    pub wheel_speed_noise_radps: f64,
    /// [rad] steering-wheel angle noise.
    pub steer_noise_rad: f64,
    /// [rad/s] yaw-rate noise.
    pub yaw_rate_noise_radps: f64,
    /// [rad/s] yaw-rate bias, CCW +.
    pub yaw_rate_bias_radps: f64,
    /// [m/s2] lateral acceleration noise.
    pub lat_accel_noise_mps2: f64,
    /// [m/s2] lateral acceleration bias, left +.
    pub lat_accel_bias_mps2: f64,
    /// [m/s2] longitudinal acceleration noise.
    pub long_accel_noise_mps2: f64,
    /// [m/s2] longitudinal acceleration bias, forward +.
    pub long_accel_bias_mps2: f64,
    /// [Nm] noise of each motor's reported torque.
    pub motor_torque_noise_nm: f64,
}

impl Default for SensorNoise {
    fn default() -> Self {
        Self {
            seed: 1,
            wheel_speed_noise_radps: 0.02,
            steer_noise_rad: 0.1_f64.to_radians(),
            yaw_rate_noise_radps: 0.2_f64.to_radians(),
            yaw_rate_bias_radps: 0.0,
            lat_accel_noise_mps2: 0.05,
            lat_accel_bias_mps2: 0.0,
            long_accel_noise_mps2: 0.05,
            long_accel_bias_mps2: 0.0,
            motor_torque_noise_nm: 2.0,
        }
    }
}

impl SensorNoise {
    /// Ideal sensors: no noise, no bias (quantisation by the codec remains).
    pub fn ideal() -> Self {
        Self {
            seed: 1,
            wheel_speed_noise_radps: 0.0,
            steer_noise_rad: 0.0,
            yaw_rate_noise_radps: 0.0,
            yaw_rate_bias_radps: 0.0,
            lat_accel_noise_mps2: 0.0,
            lat_accel_bias_mps2: 0.0,
            long_accel_noise_mps2: 0.0,
            long_accel_bias_mps2: 0.0,
            motor_torque_noise_nm: 0.0,
        }
    }
}

/// A simulation input that could not be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SimError {
    /// A file (steering profile, path) with a bad line; line 0: the file as a whole.
    #[error("{file}:{line}: {reason}")]
    Input {
        /// The file's name as given.
        file: String,
        /// 1-based line number (0 when no single line is at fault).
        line: usize,
        /// What was wrong.
        reason: String,
    },
    /// A scenario option that does not fit the scenario.
    #[error("scenario {scenario}: {reason}")]
    Scenario {
        /// The scenario's name.
        scenario: String,
        /// What was wrong.
        reason: String,
    },
}

fn require_finite(field: &str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ParamError {
            field: field.to_string(),
            value,
            reason: "must be a finite number",
        })
    }
}

impl PlantParams {
    /// Validate every field; the error names the first bad one as `plant.<field>`.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.tire.validate()?;
        require_positive("plant.relaxation_length_m", self.relaxation_length_m)?;
        require_non_negative("plant.rolling_resistance", self.rolling_resistance)?;
        require_non_negative("plant.drag_area_m2", self.drag_area_m2)?;
        require_non_negative("plant.air_density_kgpm3", self.air_density_kgpm3)?;
        require_positive("plant.min_slip_speed_mps", self.min_slip_speed_mps)?;
        let share = self.lateral_transfer_front_share;
        if !(share.is_finite() && (0.0..=1.0).contains(&share)) {
            return Err(ParamError {
                field: "plant.lateral_transfer_front_share".into(),
                value: share,
                reason: "must lie in [0, 1]",
            });
        }
        if !(self.step_s.is_finite() && self.step_s > 0.0 && self.step_s <= 0.001) {
            return Err(ParamError {
                field: "plant.step_s".into(),
                value: self.step_s,
                reason: "must lie in (0, 0.001] s (1 kHz or finer)",
            });
        }
        let s = &self.sensors;
        for (field, value) in [
            (
                "plant.sensors.wheel_speed_noise_radps",
                s.wheel_speed_noise_radps,
            ),
            ("plant.sensors.steer_noise_rad", s.steer_noise_rad),
            ("plant.sensors.yaw_rate_noise_radps", s.yaw_rate_noise_radps),
            ("plant.sensors.lat_accel_noise_mps2", s.lat_accel_noise_mps2),
            (
                "plant.sensors.long_accel_noise_mps2",
                s.long_accel_noise_mps2,
            ),
            (
                "plant.sensors.motor_torque_noise_nm",
                s.motor_torque_noise_nm,
            ),
        ] {
            require_non_negative(field, value)?;
        }
        for (field, value) in [
            ("plant.sensors.yaw_rate_bias_radps", s.yaw_rate_bias_radps),
            ("plant.sensors.lat_accel_bias_mps2", s.lat_accel_bias_mps2),
            ("plant.sensors.long_accel_bias_mps2", s.long_accel_bias_mps2),
        ] {
            require_finite(field, value)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate() {
        PlantParams::default().validate().unwrap();
    }

    #[test]
    fn bad_fields_are_named() {
        let p = PlantParams {
            step_s: 0.01,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "plant.step_s");
        let mut p = PlantParams::default();
        p.sensors.yaw_rate_noise_radps = -1.0;
        assert_eq!(
            p.validate().unwrap_err().field,
            "plant.sensors.yaw_rate_noise_radps"
        );
        let mut p = PlantParams::default();
        p.tire.pdy1 = 0.0;
        assert_eq!(p.validate().unwrap_err().field, "plant.tire.pdy1");
    }
}
