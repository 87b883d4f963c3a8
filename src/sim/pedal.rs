//! The driver's foot: the total torque request at the wheels (`DRIVER_TORQUE_REQ`).
//!
//! * [`PedalMode::Coast`]: no pedal, the paper's maneuvers and the coasting tests (FMVSS 126,
//!   ISO 3888-2, NHTSA's fishhook and J-turn).
//! * [`PedalMode::HoldSpeed`]: a driver who holds a speed (ISO 4138, ISO 7401 and ISO 9816
//!   are driven at constant speed): a PI law on the speed error with the road load as feed
//!   forward, optionally lifting off at a given time (ISO 9816, power-off in a turn) to a
//!   given torque within a given time.
//! * [`PedalMode::Torque`]: a torque against time (split-mu acceleration: full pedal).
//!
//! Pure: the speed comes in with the plant's truth, the time as an argument.

use super::plant::Truth;

/// How the driver uses the pedal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PedalMode {
    /// No torque.
    Coast,
    /// Hold `speed_mps`; from `lift_at_s` on (if any) ramp the request to `lift_to_nm` over
    /// `lift_ramp_s` and hold it.
    HoldSpeed {
        /// [m/s] speed held.
        speed_mps: f64,
        /// [s] when the driver lifts off.
        lift_at_s: Option<f64>,
        /// [Nm] torque after the lift (0: power off; negative: an EV's regeneration).
        lift_to_nm: f64,
        /// [s] time the torque takes to reach `lift_to_nm`.
        lift_ramp_s: f64,
    },
    /// `torque_nm` from `from_s` on (after a ramp of `ramp_s`), nothing before.
    Torque {
        /// [s] when the pedal goes down.
        from_s: f64,
        /// [s] time to reach the full torque.
        ramp_s: f64,
        /// [Nm] total torque at the wheels.
        torque_nm: f64,
    },
}

/// The driver's speed-holding law: [m/s2] per m/s of error, and per m of accumulated error.
const SPEED_KP: f64 = 1.5;
const SPEED_KI: f64 = 0.5;
/// [Nm] the largest total torque the speed holder asks for, either way.
const SPEED_MAX_NM: f64 = 4000.0;

/// The pedal driver with its state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pedal {
    mode: PedalMode,
    /// [kg] vehicle mass.
    mass_kg: f64,
    /// [m] wheel radius.
    wheel_radius_m: f64,
    /// [N] road load at the held speed (feed forward).
    road_load_n: f64,
    /// [m/s * s] accumulated speed error.
    integral: f64,
    /// [Nm] the request at the moment of the lift.
    at_lift_nm: Option<f64>,
    /// [Nm] the last request.
    last_nm: f64,
}

impl Pedal {
    /// A pedal driver for a car of `mass_kg` with wheels of `wheel_radius_m`; `road_load_n` is
    /// the resistance at the held speed (feed forward of `HoldSpeed`).
    pub fn new(mode: PedalMode, mass_kg: f64, wheel_radius_m: f64, road_load_n: f64) -> Self {
        Self {
            mode,
            mass_kg,
            wheel_radius_m,
            road_load_n,
            integral: 0.0,
            at_lift_nm: None,
            last_nm: 0.0,
        }
    }

    /// No pedal.
    pub fn coast() -> Self {
        Self::new(PedalMode::Coast, 0.0, 0.0, 0.0)
    }

    /// The mode.
    pub fn mode(&self) -> PedalMode {
        self.mode
    }

    /// [Nm] the total torque request at `t_s`, updated over `dt_s` from the plant's speed.
    pub fn update(&mut self, t_s: f64, truth: &Truth, dt_s: f64) -> f64 {
        let nm = match self.mode {
            PedalMode::Coast => 0.0,
            PedalMode::Torque {
                from_s,
                ramp_s,
                torque_nm,
            } => {
                if t_s < from_s {
                    0.0
                } else {
                    torque_nm * ((t_s - from_s) / ramp_s.max(1e-9)).min(1.0)
                }
            }
            PedalMode::HoldSpeed {
                speed_mps,
                lift_at_s,
                lift_to_nm,
                lift_ramp_s,
            } => match lift_at_s {
                Some(at) if t_s >= at => {
                    let from = *self.at_lift_nm.get_or_insert(self.last_nm);
                    let f = ((t_s - at) / lift_ramp_s.max(1e-9)).min(1.0);
                    from + (lift_to_nm - from) * f
                }
                _ => {
                    let e = speed_mps - truth.u_mps;
                    let a = SPEED_KP * e + SPEED_KI * self.integral;
                    let held = (self.mass_kg * a + self.road_load_n) * self.wheel_radius_m;
                    let out = held.clamp(-SPEED_MAX_NM, SPEED_MAX_NM);
                    // Anti-windup: integrate only while the request is not clamped.
                    if out == held {
                        self.integral += e * dt_s;
                    }
                    out
                }
            },
        };
        self.last_nm = nm;
        nm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_speed_then_lifts_off_over_the_ramp() {
        let mode = PedalMode::HoldSpeed {
            speed_mps: 20.0,
            lift_at_s: Some(2.0),
            lift_to_nm: -500.0,
            lift_ramp_s: 0.2,
        };
        let mut p = Pedal::new(mode, 2000.0, 0.35, 600.0);
        let slow = Truth {
            u_mps: 19.0,
            ..Truth::default()
        };
        // 1 m/s slow: (2000 * 1.5 * 1 + 600) * 0.35 = 1260 Nm.
        let t = p.update(0.0, &slow, 0.01);
        assert!((t - 1260.0).abs() < 1e-9, "{t}");
        // The integral adds 2000 * 0.5 * 0.01 * 0.35 = 3.5 Nm per step at 1 m/s.
        let t = p.update(0.01, &slow, 0.01);
        assert!((t - 1263.5).abs() < 1e-9, "{t}");
        let at_lift = p.update(2.0, &slow, 0.01);
        assert!((at_lift - 1263.5).abs() < 1e-9, "{at_lift}");
        let mid = p.update(2.1, &slow, 0.01);
        assert!((mid - 0.5 * (1263.5 - 500.0)).abs() < 1e-9, "{mid}");
        assert_eq!(p.update(3.0, &slow, 0.01), -500.0);
    }

    #[test]
    fn torque_profile_ramps_from_its_start() {
        let mode = PedalMode::Torque {
            from_s: 1.0,
            ramp_s: 0.5,
            torque_nm: 4000.0,
        };
        let mut p = Pedal::new(mode, 2000.0, 0.35, 0.0);
        let t = Truth::default();
        assert_eq!(p.update(0.5, &t, 0.01), 0.0);
        assert_eq!(p.update(1.25, &t, 0.01), 2000.0);
        assert_eq!(p.update(2.0, &t, 0.01), 4000.0);
        assert_eq!(Pedal::coast().update(1.0, &t, 0.01), 0.0);
    }
}
