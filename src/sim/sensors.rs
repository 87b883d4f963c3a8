//! What the vehicle's sensors measure: the plant's truth plus seeded Gaussian noise and a
//! constant bias, in SI units. [`super::bus`] puts these values into the DBC's frames.

use super::noise::Noise;
use super::plant::Truth;
use super::SensorNoise;

/// Which sensors to read, as bits (a message due on the bus needs only its own): the bits
/// of `Input::sensor_group`, so a message needs the sensors of the inputs it carries.
pub mod group {
    pub use crate::can::map::sensor_group::*;
    /// Every sensor.
    pub const ALL: u32 = (1 << 6) - 1;
}

/// What the driver does with the controls at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DriverControls {
    /// [rad] steering-wheel angle, left +.
    pub steer_wheel_rad: f64,
    /// [rad/s] steering-wheel rate, left +.
    pub steer_wheel_rate_radps: f64,
    /// [Nm] total torque request at the wheels, drive +.
    pub driver_torque_nm: f64,
    /// The brake pedal is pressed.
    pub brake_pressed: bool,
}

/// One set of sensor readings, SI units, ISO 8855 axes, wheel order FL, FR, RL, RR.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Readings {
    /// [rad/s] wheel speeds.
    pub wheel_speed_radps: [f64; 4],
    /// [rad] steering-wheel angle, left +.
    pub steer_wheel_rad: f64,
    /// [rad/s] steering-wheel rate, left +.
    pub steer_wheel_rate_radps: f64,
    /// [rad/s] yaw rate, CCW +.
    pub yaw_rate_radps: f64,
    /// [m/s2] lateral acceleration, left +.
    pub ay_mps2: f64,
    /// [m/s2] longitudinal acceleration, forward +.
    pub ax_mps2: f64,
    /// [Nm] torque each motor reports, drive +.
    pub motor_torque_nm: [f64; 4],
    /// [rad/s] motor speeds (in-wheel: the wheel speeds).
    pub motor_speed_radps: [f64; 4],
    /// Motor fault flags.
    pub motor_fault: [bool; 4],
    /// [Nm] the driver's torque request.
    pub driver_torque_nm: f64,
    /// The brake pedal is pressed.
    pub brake_pressed: bool,
    /// [-] road friction estimate.
    pub mu: f64,
    /// The friction estimate is valid.
    pub mu_valid: bool,
}

/// The vehicle's sensors: truth plus noise and bias from one seeded source.
#[derive(Clone, Debug)]
pub struct Sensors {
    noise: SensorNoise,
    rng: Noise,
}

impl Sensors {
    /// Sensors with the given noise and bias; the noise source is seeded from `noise.seed`.
    pub fn new(noise: &SensorNoise) -> Self {
        Self {
            noise: noise.clone(),
            rng: Noise::new(noise.seed),
        }
    }

    /// Read every sensor once. `mu` is what the friction estimator reports.
    pub fn read(&mut self, truth: &Truth, driver: &DriverControls, mu: f64) -> Readings {
        self.read_some(truth, driver, Some(mu), group::ALL)
    }

    /// Read the sensors of the groups in `need` ([`group`] bits); the other fields are zero.
    /// `mu` is what the friction estimator reports, `None` when it reports nothing valid.
    pub fn read_some(
        &mut self,
        truth: &Truth,
        driver: &DriverControls,
        mu: Option<f64>,
        need: u32,
    ) -> Readings {
        let n = &self.noise;
        let rng = &mut self.rng;
        let mut out = Readings::default();
        if need & group::STEERING != 0 {
            out.steer_wheel_rad = rng.sample(driver.steer_wheel_rad, n.steer_noise_rad);
            out.steer_wheel_rate_radps = driver.steer_wheel_rate_radps;
        }
        if need & group::IMU != 0 {
            out.yaw_rate_radps = rng.sample(
                truth.r_radps + n.yaw_rate_bias_radps,
                n.yaw_rate_noise_radps,
            );
            out.ay_mps2 = rng.sample(
                truth.ay_mps2 + n.lat_accel_bias_mps2,
                n.lat_accel_noise_mps2,
            );
            out.ax_mps2 = rng.sample(
                truth.ax_mps2 + n.long_accel_bias_mps2,
                n.long_accel_noise_mps2,
            );
        }
        if need & group::DRIVER != 0 {
            out.driver_torque_nm = driver.driver_torque_nm;
            out.brake_pressed = driver.brake_pressed;
        }
        if need & group::FRICTION != 0 {
            out.mu = mu.unwrap_or(0.0);
            out.mu_valid = mu.is_some();
        }
        if need & group::WHEEL_SPEEDS != 0 {
            for i in 0..4 {
                out.wheel_speed_radps[i] =
                    rng.sample(truth.wheel_speed_radps[i], n.wheel_speed_noise_radps);
            }
        }
        if need & group::MOTORS != 0 {
            for i in 0..4 {
                out.motor_speed_radps[i] = truth.wheel_speed_radps[i];
                out.motor_torque_nm[i] =
                    rng.sample(truth.motor_torque_nm[i], n.motor_torque_noise_nm);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ideal_sensors_read_the_truth_and_noise_is_seeded() {
        let truth = Truth {
            r_radps: 0.3,
            ay_mps2: 4.0,
            wheel_speed_radps: [60.0; 4],
            ..Truth::default()
        };
        let d = DriverControls {
            steer_wheel_rad: 0.5,
            ..Default::default()
        };
        let mut ideal = Sensors::new(&SensorNoise::ideal());
        let r = ideal.read(&truth, &d, 0.9);
        assert_eq!(r.yaw_rate_radps, 0.3);
        assert_eq!(r.wheel_speed_radps, [60.0; 4]);
        assert_eq!(r.steer_wheel_rad, 0.5);
        let mut a = Sensors::new(&SensorNoise::default());
        let mut b = Sensors::new(&SensorNoise::default());
        for _ in 0..10 {
            assert_eq!(a.read(&truth, &d, 0.9), b.read(&truth, &d, 0.9));
        }
        assert_ne!(a.read(&truth, &d, 0.9).yaw_rate_radps, 0.3);
    }
}
