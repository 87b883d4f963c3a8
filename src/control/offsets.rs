//! Beyond the paper: the IMU's yaw-rate and lateral-acceleration offsets, learnt where the
//! true values are known, as a production ESC learns its gyro's and accelerometer's offsets
//! (docs/stability.md, "Sensor offsets").
//!
//! The paper takes the yaw rate as measured. A gyro offset b_r moves everything that reads
//! it: Eq 17's error P (r_d - r) makes the controller hold the true yaw rate at r_d - b_r, so
//! it adds yaw in every turn of one sense (+1 deg/s of offset spun the ISO 4138 circle to the
//! right), and the kinematic sideslip rate a_y / u - r drifts by b_ay / u - b_r. In a steady
//! turn only that sum is observable; the two are separated only where the true yaw rate and
//! lateral acceleration are both known to be zero:
//!
//! * **Straight running**, when four independent sensors agree over a window: the steering
//!   (Eq 18's yaw rate for the road-wheel angle, without the friction bound, near zero), the
//!   wheel speeds (left and right equal: (v_R - v_L) / track near zero, with the left and
//!   right motor torques equal, so that no torque difference hides a yaw in wheel slip), the
//!   gyro and the lateral accelerometer (each within a healthy sensor's offset and steady).
//!   Then r = b_r and a_y = b_ay.
//! * **Standstill** (every wheel stopped, the gyro steady): r = b_r. The lateral
//!   accelerometer is not learnt there: a parked car on a crossfall reads gravity.
//!
//! A long gentle curve fails the steering and wheel checks (a 2 km radius at 90 km/h: Eq 18
//! gives 0.7 deg/s, the wheels 0.7 deg/s); what passes them has a true yaw rate within
//! their tolerance (0.25 deg/s), which bounds the error of the learnt offset. A banked road
//! reads gravity on the accelerometer while the car runs straight: above a healthy sensor's
//! offset it is refused; below it, it is steady and indistinguishable from an offset, and it
//! is one for the kinematic sideslip rate (gravity's lateral component is not lateral
//! acceleration of the car), so it is learnt, bounded; the yaw rate is not affected by a bank.
//! Both offsets stay within 1.5x a healthy IMU's (1.5 deg/s, 0.45 m/s2).
//!
//! Until the gyro's offset is learnt the controller cannot tell it from a yaw disturbance
//! when going straight: acting on it turns the car (at b_r) and the straight-running check
//! fails for good. So while the driver asks to go straight, Eq 17's error within the part of
//! the offset bound not yet learnt is not acted on ([`SensorOffsets::deadband_radps`]): the
//! car runs straight, the sensors agree, the offset is learnt, and the band closes as it is
//! (it stays whole for the first 0.35 s of learning and is below 0.03 deg/s after 0.85 s).
//!
//! Allocation-free, O(1), deterministic.

use super::model::Geometry;
use super::reference::steady_state_yaw_rate;
use super::Inputs;

/// [rad/s] the largest yaw-rate offset learnt (1.5x a healthy gyro's 1 deg/s).
pub const MAX_YAW_RATE_OFFSET_RADPS: f64 = 0.026;
/// [m/s2] the largest lateral-acceleration offset learnt (1.5x a healthy sensor's 0.3).
pub const MAX_LAT_ACCEL_OFFSET_MPS2: f64 = 0.45;
/// [rad/s], [m/s2] learnt offsets smaller than these are not taken off, so that a healthy
/// sensor's readings are left as they are: about four times what the sensors' noise leaves
/// in the learnt values (0.025 deg/s, 0.01 m/s2; 0.015-0.016 m/s2 on the healthy
/// accelerometers in the straight before the ISO 7401 frequency sweep). Learnt from the
/// window's slow averages: from the raw samples the noise left 0.050-0.058 m/s2 there, over
/// the threshold, and it was taken off a healthy sensor (docs/stability.md, "Sensor
/// offsets").
const MIN_YAW_RATE_OFFSET_RADPS: f64 = 0.0017;
/// See [`MIN_YAW_RATE_OFFSET_RADPS`].
const MIN_LAT_ACCEL_OFFSET_MPS2: f64 = 0.04;
/// [rad/s] straight: Eq 18's yaw rate for the steering and the wheels' yaw rate within this
/// (0.25 deg/s), averaged.
const STRAIGHT_R_RADPS: f64 = 0.0044;
/// [Nm] and the left and right motors' torques within this of each other (per axle, mean):
/// 20 Nm on a wheel makes about 0.4 deg/s of yaw rate in wheel slip at 90 km/h.
const STRAIGHT_TORQUE_NM: f64 = 20.0;
/// [m/s] straight running needs this speed (slip angles, a meaningful steering reference).
const STRAIGHT_MIN_SPEED_MPS: f64 = 5.0;
/// [m/s] standstill: every wheel's rim speed below this.
const STANDSTILL_MPS: f64 = 0.05;
/// [s] time constants of the fast and slow averages of the window: a signal is steady when
/// the two agree.
const FAST_S: f64 = 0.05;
/// See [`FAST_S`].
const SLOW_S: f64 = 0.25;
/// [rad/s], [m/s2] how far the gyro's and the accelerometer's fast and slow averages may
/// differ (0.2 deg/s, 0.1 m/s2: the noise of the fast average is about a third of that).
const STEADY_R_RADPS: f64 = 0.0035;
/// See [`STEADY_R_RADPS`].
const STEADY_AY_MPS2: f64 = 0.1;
/// [s] how long the conditions must have held before the offsets are learnt.
const HOLD_S: f64 = 0.1;
/// [s] time constant of the learning (both offsets, straight running and standstill).
const LEARN_S: f64 = 0.15;
/// [-] the deadband stays the whole offset bound until all but this share of the offset is
/// learnt, then closes with it: the error the offset still makes stays well inside it, so
/// the controller does not act (and move the wheels) before the learning is done.
const DEADBAND_CLOSING_SHARE: f64 = 0.1;
/// [rad/s] Eq 18's yaw rate above which the driver is not going straight and the deadband
/// is closed: it shrinks linearly from the full width at zero to nothing here (2 deg/s).
const DEADBAND_CLOSED_RADPS: f64 = 0.035;

/// Which condition held in the last cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Learning {
    /// Neither: the offsets are held.
    #[default]
    Held,
    /// Straight running: both offsets learnt.
    Straight,
    /// Standstill: the yaw-rate offset learnt.
    Standstill,
}

/// Fast and slow averages of one signal.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Window {
    fast: f64,
    slow: f64,
}

impl Window {
    fn update(&mut self, x: f64, kf: f64, ks: f64) {
        self.fast += kf * (x - self.fast);
        self.slow += ks * (x - self.slow);
    }

    fn steady(&self, tol: f64) -> bool {
        (self.fast - self.slow).abs() < tol
    }
}

/// The learnt offsets and the window that decides where they are learnt.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorOffsets {
    /// [rad/s] the gyro's offset (subtracted from the yaw rate).
    yaw_rate_radps: f64,
    /// [m/s2] the lateral accelerometer's offset.
    lat_accel_mps2: f64,
    /// [-] the share of the offset bound not yet learnt, yaw rate (1 at the start, falling
    /// as the learning's low-pass converges).
    unknown_yaw: f64,
    /// [-] the same, lateral acceleration.
    unknown_lat: f64,
    /// Gyro, accelerometer, Eq 18's yaw rate, the wheels' yaw rate, the torque difference.
    r: Window,
    ay: Window,
    r_steer: Window,
    r_wheels: Window,
    torque: Window,
    /// [s] how long the straight-running (or standstill) conditions have held.
    held_s: f64,
    primed: bool,
    last: Learning,
    /// [rad/s], [m/s2] how much the offsets taken off ([`SensorOffsets::correct`]) changed
    /// in the last cycle.
    change: (f64, f64),
}

impl Default for SensorOffsets {
    fn default() -> Self {
        Self {
            yaw_rate_radps: 0.0,
            lat_accel_mps2: 0.0,
            unknown_yaw: 1.0,
            unknown_lat: 1.0,
            r: Window::default(),
            ay: Window::default(),
            r_steer: Window::default(),
            r_wheels: Window::default(),
            torque: Window::default(),
            held_s: 0.0,
            primed: false,
            last: Learning::Held,
            change: (0.0, 0.0),
        }
    }
}

impl SensorOffsets {
    /// [rad/s] the learnt yaw-rate offset.
    pub fn yaw_rate_radps(&self) -> f64 {
        self.yaw_rate_radps
    }

    /// [m/s2] the learnt lateral-acceleration offset.
    pub fn lat_accel_mps2(&self) -> f64 {
        self.lat_accel_mps2
    }

    /// What the last cycle learnt.
    pub fn learning(&self) -> Learning {
        self.last
    }

    /// [rad/s] how much sideslip-rate offset (a_y / u - r) the sensors may still have at
    /// the speed `u_mps` [m/s]: the unlearnt shares of both offsets' bounds.
    pub fn unknown_rate_radps(&self, u_mps: f64) -> f64 {
        self.unknown_yaw * MAX_YAW_RATE_OFFSET_RADPS
            + self.unknown_lat * MAX_LAT_ACCEL_OFFSET_MPS2 / u_mps.abs().max(STRAIGHT_MIN_SPEED_MPS)
    }

    /// [m/s2] how much lateral-acceleration offset the accelerometer may still have: the
    /// unlearnt share of its bound.
    pub fn unknown_lat_accel_mps2(&self) -> f64 {
        self.unknown_lat * MAX_LAT_ACCEL_OFFSET_MPS2
    }

    /// The offsets taken off ([`SensorOffsets::correct`]): yaw rate [rad/s] and lateral
    /// acceleration [m/s2], each only once it is larger than what the sensor's noise leaves
    /// in it.
    fn applied(&self) -> (f64, f64) {
        let beyond = |x: f64, min: f64| if x.abs() >= min { x } else { 0.0 };
        (
            beyond(self.yaw_rate_radps, MIN_YAW_RATE_OFFSET_RADPS),
            beyond(self.lat_accel_mps2, MIN_LAT_ACCEL_OFFSET_MPS2),
        )
    }

    /// [rad/s] how much the sideslip-rate offset taken off (a_y / u - r, at the speed
    /// `u_mps` [m/s]) changed in the last cycle: what the cycle's learning took off the
    /// kinematic sideslip rate that earlier cycles read.
    pub fn rate_offset_change_radps(&self, u_mps: f64) -> f64 {
        self.change.1 / u_mps.abs().max(STRAIGHT_MIN_SPEED_MPS) - self.change.0
    }

    /// `inputs` with the learnt offsets taken off the yaw rate and the lateral acceleration
    /// (each only once it is larger than what the sensor's noise leaves in it: 0.1 deg/s,
    /// 0.04 m/s2).
    pub fn correct(&self, inputs: &Inputs) -> Inputs {
        let (r, ay) = self.applied();
        Inputs {
            yaw_rate_radps: inputs.yaw_rate_radps - r,
            ay_mps2: inputs.ay_mps2 - ay,
            ..*inputs
        }
    }

    /// [rad/s] the part of Eq 17's error not acted on while the gyro's offset is not yet
    /// learnt, for Eq 18's yaw rate `r_d` [rad/s] of the driver's steering: the whole
    /// offset bound while the driver goes straight, until the last tenth of the offset is
    /// being learnt, then closing with it; and closing linearly to zero at 2 deg/s of `r_d`.
    pub fn deadband_radps(&self, r_d: f64) -> f64 {
        let straight = (1.0 - r_d.abs() / DEADBAND_CLOSED_RADPS).max(0.0);
        let unknown = (self.unknown_yaw / DEADBAND_CLOSING_SHARE).min(1.0);
        MAX_YAW_RATE_OFFSET_RADPS * unknown * straight
    }

    /// The gyro's offset is still mostly unknown: the deadband is the whole bound.
    pub fn learning_pending(&self) -> bool {
        self.unknown_yaw > DEADBAND_CLOSING_SHARE
    }

    /// One cycle of raw (uncorrected, finite) `inputs` over `dt` [s] for the vehicle `g`:
    /// the window, and the offsets learnt where the conditions of the module doc hold.
    pub fn update(&mut self, g: &Geometry, inputs: &Inputs, dt: f64) {
        let before = self.applied();
        self.learn(g, inputs, dt);
        let after = self.applied();
        self.change = (after.0 - before.0, after.1 - before.1);
    }

    /// [`SensorOffsets::update`] less the change it records.
    fn learn(&mut self, g: &Geometry, inputs: &Inputs, dt: f64) {
        let w = &inputs.wheel_speed_radps;
        let rim = g.wheel_radius_m;
        let u = 0.25 * rim * (w[0] + w[1] + w[2] + w[3]);
        let track = 2.0 * g.half_track_m;
        // (v_R - v_L) / track over both axles (the front wheels steer by under 0.1 deg here).
        let r_wheels = 0.5 * rim * ((w[1] + w[3]) - (w[0] + w[2])) / track;
        let delta = inputs.steer_wheel_rad / g.steering_ratio;
        // Eq 18's r* without its friction bound: the yaw rate the steering asks for.
        let r_steer = steady_state_yaw_rate(delta, u, g.wheelbase_m, g.understeer_rad_per_mps2);
        let t = &inputs.motor_torque_nm;
        let torque = 0.5 * ((t[0] + t[2]) - (t[1] + t[3]));
        let (r, ay) = (inputs.yaw_rate_radps, inputs.ay_mps2);
        if !self.primed {
            for (win, x) in [
                (&mut self.r, r),
                (&mut self.ay, ay),
                (&mut self.r_steer, r_steer),
                (&mut self.r_wheels, r_wheels),
                (&mut self.torque, torque),
            ] {
                *win = Window { fast: x, slow: x };
            }
            self.primed = true;
        }
        let (kf, ks) = ((dt / FAST_S).min(1.0), (dt / SLOW_S).min(1.0));
        self.r.update(r, kf, ks);
        self.ay.update(ay, kf, ks);
        self.r_steer.update(r_steer, kf, ks);
        self.r_wheels.update(r_wheels, kf, ks);
        self.torque.update(torque, kf, ks);

        // Levels on the slow averages (the window), steadiness from both.
        let gyro_plausible =
            self.r.slow.abs() < MAX_YAW_RATE_OFFSET_RADPS && self.r.steady(STEADY_R_RADPS);
        let standstill = w.iter().all(|x| (x * rim).abs() < STANDSTILL_MPS);
        let straight = u > STRAIGHT_MIN_SPEED_MPS
            && self.r_steer.slow.abs() < STRAIGHT_R_RADPS
            && self.r_wheels.slow.abs() < STRAIGHT_R_RADPS
            && self.torque.slow.abs() < STRAIGHT_TORQUE_NM
            && self.ay.slow.abs() < MAX_LAT_ACCEL_OFFSET_MPS2
            && self.ay.steady(STEADY_AY_MPS2);
        let now = match (gyro_plausible, straight, standstill) {
            (true, true, _) => Learning::Straight,
            (true, false, true) => Learning::Standstill,
            _ => Learning::Held,
        };
        self.held_s = if now != Learning::Held && now == self.last {
            self.held_s + dt
        } else {
            0.0
        };
        self.last = now;
        if now == Learning::Held || self.held_s < HOLD_S {
            return;
        }
        let k = (dt / LEARN_S).min(1.0);
        // From the window's slow averages (0.25 s), not the raw samples, whose noise the
        // learning's 0.15 s time constant alone leaves too much of.
        let (r, ay) = (self.r.slow, self.ay.slow);
        self.yaw_rate_radps += k * (r - self.yaw_rate_radps);
        self.yaw_rate_radps = self
            .yaw_rate_radps
            .clamp(-MAX_YAW_RATE_OFFSET_RADPS, MAX_YAW_RATE_OFFSET_RADPS);
        self.unknown_yaw *= 1.0 - k;
        if now == Learning::Straight {
            self.lat_accel_mps2 += k * (ay - self.lat_accel_mps2);
            self.lat_accel_mps2 = self
                .lat_accel_mps2
                .clamp(-MAX_LAT_ACCEL_OFFSET_MPS2, MAX_LAT_ACCEL_OFFSET_MPS2);
            self.unknown_lat *= 1.0 - k;
        }
    }
}

#[cfg(test)]
mod tests;
