//! In-wheel motor: a first-order lag from the torque command to the torque at the wheel,
//! with the motor's torque and power limits. The paper ignores motor dynamics (its Eq 9);
//! a real in-wheel motor answers in 10-20 ms, so the plant keeps that lag.

use crate::vehicle::VehicleParams;

/// Limits and dynamics of one in-wheel motor (all four are alike).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motor {
    /// [Nm] peak wheel torque, either sign.
    pub max_torque_nm: f64,
    /// [W] peak power, drive and regeneration.
    pub max_power_w: f64,
    /// [s] first-order time constant of the torque response.
    pub time_constant_s: f64,
}

impl Motor {
    /// The motor of the vehicle configuration.
    pub fn from_vehicle(v: &VehicleParams) -> Self {
        Self {
            max_torque_nm: v.motor_max_torque_nm,
            max_power_w: v.motor_max_power_w,
            time_constant_s: v.motor_time_constant_s,
        }
    }

    /// [Nm] the largest torque magnitude available at wheel speed `omega_radps`:
    /// min(T_max, P_max / |omega|).
    #[inline]
    pub fn available_torque_nm(&self, omega_radps: f64) -> f64 {
        let w = omega_radps.abs();
        if w * self.max_torque_nm > self.max_power_w {
            self.max_power_w / w
        } else {
            self.max_torque_nm
        }
    }

    /// [Nm] the command clamped to what the motor can deliver at `omega_radps`. A non-finite
    /// command (which a healthy ECU never sends) is treated as zero torque.
    #[inline]
    pub fn limit(&self, command_nm: f64, omega_radps: f64) -> f64 {
        if !command_nm.is_finite() {
            return 0.0;
        }
        let t = self.available_torque_nm(omega_radps);
        command_nm.clamp(-t, t)
    }

    /// [Nm/s] rate of change of the delivered torque `actual_nm` towards the (limited)
    /// command: the first-order lag.
    #[inline]
    pub fn torque_rate(&self, actual_nm: f64, command_nm: f64, omega_radps: f64) -> f64 {
        (self.limit(command_nm, omega_radps) - actual_nm) / self.time_constant_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torque_then_power_limit() {
        let m = Motor::from_vehicle(&VehicleParams::default());
        // 75 kW / 1000 Nm: the corner is at 75 rad/s (about 94 km/h on a 0.35 m wheel).
        assert_eq!(m.limit(5000.0, 10.0), 1000.0);
        assert_eq!(m.limit(-5000.0, 10.0), -1000.0);
        assert!((m.limit(5000.0, 150.0) - 500.0).abs() < 1e-9);
        assert!((m.limit(-5000.0, -150.0) + 500.0).abs() < 1e-9);
        assert_eq!(m.limit(f64::NAN, 10.0), 0.0);
        assert_eq!(m.limit(300.0, 10.0), 300.0);
    }

    #[test]
    fn first_order_lag() {
        let m = Motor::from_vehicle(&VehicleParams::default());
        // Euler at 0.1 ms over one time constant reaches 1 - 1/e of a step.
        let (mut t, dt) = (0.0, 1e-4);
        let n = (m.time_constant_s / dt).round() as usize;
        for _ in 0..n {
            t += dt * m.torque_rate(t, 100.0, 20.0);
        }
        assert!((t - 63.2).abs() < 0.5, "{t}");
    }
}
