//! Vehicle parameters shared by the controller and the plant.
//!
//! The defaults are the paper's SUV (Table 2) plus what the paper leaves out and a real
//! vehicle needs; each field says where its default comes from. Every value enters the
//! controller and the plant from here, once.

use serde::{Deserialize, Serialize};

/// [m/s2] standard gravity.
pub const G: f64 = 9.80665;

/// Wheel order used everywhere in tvgw: front left, front right, rear left, rear right.
pub const WHEELS: [&str; 4] = ["fl", "fr", "rl", "rr"];

/// Physical parameters of the vehicle (SI units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleParams {
    /// [kg] total mass. Paper Table 2.
    pub mass_kg: f64,
    /// [m] wheelbase L. Paper Table 2.
    pub wheelbase_m: f64,
    /// [m] track width w (front and rear). Paper Table 2.
    pub track_m: f64,
    /// [m] CG height above ground. Paper Table 2.
    pub cg_height_m: f64,
    /// [kg m2] yaw inertia Iz. Paper Table 2.
    pub yaw_inertia_kgm2: f64,
    /// [m] effective wheel radius Reff. Paper Table 2.
    pub wheel_radius_m: f64,
    /// [m] CG to front axle Lf (Lr = L - Lf). Not in the paper: 1.35 m puts 52.7 % of the
    /// static load on the front axle, typical of an SUV.
    pub cg_to_front_m: f64,
    /// [-] steering-wheel angle / road-wheel angle. Not in the paper: 17, typical of an SUV.
    pub steering_ratio: f64,
    /// [N/rad] cornering stiffness of one front tire. Not in the paper: the linear slope of
    /// the Magic Formula tire of the plant at the static front wheel load.
    pub cornering_stiffness_front_npr: f64,
    /// [N/rad] cornering stiffness of one rear tire (as above, at the rear static load).
    pub cornering_stiffness_rear_npr: f64,
    /// [kg m2] spin inertia of one wheel with its in-wheel motor rotor.
    pub wheel_inertia_kgm2: f64,
    /// [Nm] peak wheel torque of one motor, either sign (an in-wheel motor of about 1000 Nm).
    pub motor_max_torque_nm: f64,
    /// [W] peak power of one motor, drive and regeneration.
    pub motor_max_power_w: f64,
    /// [Nm/s] largest change of one motor's torque request per second.
    pub motor_torque_rate_nmps: f64,
    /// [s] first-order time constant of the motor torque response (10-20 ms is typical).
    pub motor_time_constant_s: f64,
    /// [m] overall body width, for lane and cone checks (ISO 3888-2 gate widths use it).
    pub body_width_m: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            mass_kg: 2270.0,
            wheelbase_m: 2.855,
            track_m: 1.60,
            cg_height_m: 0.647,
            yaw_inertia_kgm2: 4600.0,
            wheel_radius_m: 0.350,
            cg_to_front_m: 1.35,
            steering_ratio: 17.0,
            cornering_stiffness_front_npr: 106_000.0,
            cornering_stiffness_rear_npr: 99_000.0,
            wheel_inertia_kgm2: 1.5,
            motor_max_torque_nm: 1000.0,
            motor_max_power_w: 75_000.0,
            motor_torque_rate_nmps: 20_000.0,
            motor_time_constant_s: 0.015,
            body_width_m: 1.90,
        }
    }
}

/// A parameter outside its valid range.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{field} = {value}: {reason}")]
pub struct ParamError {
    /// The TOML path of the field, e.g. `vehicle.mass_kg`.
    pub field: String,
    /// The value that was rejected.
    pub value: f64,
    /// What was expected.
    pub reason: &'static str,
}

/// Check `value` is finite and strictly positive; `field` names it in the error.
pub fn require_positive(field: &str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            field: field.to_string(),
            value,
            reason: "must be a finite number greater than zero",
        })
    }
}

/// Check `value` is finite and zero or greater; `field` names it in the error.
pub fn require_non_negative(field: &str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            field: field.to_string(),
            value,
            reason: "must be a finite number, zero or greater",
        })
    }
}

impl VehicleParams {
    /// [m] CG to rear axle, Lr = L - Lf.
    pub fn cg_to_rear_m(&self) -> f64 {
        self.wheelbase_m - self.cg_to_front_m
    }

    /// [N] static vertical load of one front tire and of one rear tire.
    pub fn static_wheel_load_n(&self) -> (f64, f64) {
        let w = self.mass_kg * G;
        let front = w * self.cg_to_rear_m() / self.wheelbase_m / 2.0;
        let rear = w * self.cg_to_front_m / self.wheelbase_m / 2.0;
        (front, rear)
    }

    /// [rad/(m/s2)] understeer gradient K of the linear bicycle model built from these
    /// parameters: K = m / L * (Lr / Cf - Lf / Cr), with Cf, Cr the axle stiffnesses.
    /// The steady-state yaw-rate gain is r / delta = u / (L + K u^2).
    pub fn understeer_gradient_rad_per_mps2(&self) -> f64 {
        let cf = 2.0 * self.cornering_stiffness_front_npr;
        let cr = 2.0 * self.cornering_stiffness_rear_npr;
        self.mass_kg / self.wheelbase_m * (self.cg_to_rear_m() / cf - self.cg_to_front_m / cr)
    }

    /// Validate every field; the error names the first bad one as `vehicle.<field>`.
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = [
            ("vehicle.mass_kg", self.mass_kg),
            ("vehicle.wheelbase_m", self.wheelbase_m),
            ("vehicle.track_m", self.track_m),
            ("vehicle.cg_height_m", self.cg_height_m),
            ("vehicle.yaw_inertia_kgm2", self.yaw_inertia_kgm2),
            ("vehicle.wheel_radius_m", self.wheel_radius_m),
            ("vehicle.cg_to_front_m", self.cg_to_front_m),
            ("vehicle.steering_ratio", self.steering_ratio),
            (
                "vehicle.cornering_stiffness_front_npr",
                self.cornering_stiffness_front_npr,
            ),
            (
                "vehicle.cornering_stiffness_rear_npr",
                self.cornering_stiffness_rear_npr,
            ),
            ("vehicle.wheel_inertia_kgm2", self.wheel_inertia_kgm2),
            ("vehicle.motor_max_torque_nm", self.motor_max_torque_nm),
            ("vehicle.motor_max_power_w", self.motor_max_power_w),
            (
                "vehicle.motor_torque_rate_nmps",
                self.motor_torque_rate_nmps,
            ),
            ("vehicle.motor_time_constant_s", self.motor_time_constant_s),
            ("vehicle.body_width_m", self.body_width_m),
        ];
        for (field, value) in positive {
            require_positive(field, value)?;
        }
        if self.cg_to_front_m >= self.wheelbase_m {
            return Err(ParamError {
                field: "vehicle.cg_to_front_m".into(),
                value: self.cg_to_front_m,
                reason: "must be less than vehicle.wheelbase_m (the CG lies between the axles)",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_suv_understeers_mildly() {
        let p = VehicleParams::default();
        p.validate().unwrap();
        let k_rad_per_g = p.understeer_gradient_rad_per_mps2() * G;
        assert!((0.001..0.008).contains(&k_rad_per_g), "{k_rad_per_g}");
        let (f, r) = p.static_wheel_load_n();
        assert!((2.0 * (f + r) - p.mass_kg * G).abs() < 1e-6);
    }

    #[test]
    fn validation_names_the_field() {
        let p = VehicleParams {
            mass_kg: -1.0,
            ..Default::default()
        };
        let e = p.validate().unwrap_err();
        assert_eq!(e.field, "vehicle.mass_kg");
    }
}
