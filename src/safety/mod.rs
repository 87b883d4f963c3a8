//! Safety: input validation, the supervisor and its state machine, the output guard.
//!
//! Rules are split by family, one file each, all pure (time is passed in, as whole
//! microseconds for reception and as seconds for fades and rates; no clock, no I/O, no
//! allocation per call):
//!
//! * [`rx`]: per received message: length, E2E checksum, counter score, freshness, and the run
//!   of good frames a message needs before it is trusted (again).
//! * [`plausibility`]: range checks per signal group and cross-checks between sensors (wheel
//!   speeds against each other and against motor speeds, yaw rate against a_y / u, friction).
//! * [`supervisor`]: one step per cycle from the reception results and the findings to the
//!   state, the `FAULTS` word and the correction weight: the cross-checks' debounce, the FAULT
//!   latch and its causes, and the check for another node on our identifiers.
//! * [`state`]: the state machine INIT / ACTIVE / DEGRADED / FAULT, the ramped fade of the
//!   torque correction, recovery after a run of good cycles.
//! * [`guard`]: the output guard, independent of the controller's own limits: per-motor torque
//!   and rate, |sum - driver request|, left/right difference as a function of speed, and the TX
//!   whitelist.
//!
//! Every rule reads its limits from [`SafetyParams`] (the `[safety]` section of the
//! configuration), where each limit is written once, so the tests are written once over the
//! limits table and sweep every limit from just inside to just outside.

pub mod guard;
pub mod plausibility;
pub mod rx;
pub mod state;
pub mod supervisor;

use serde::{Deserialize, Serialize};

use crate::vehicle::{require_non_negative, require_positive, ParamError};

pub use guard::{Guard, GuardReport, TxWhitelist};
pub use plausibility::Findings;
pub use rx::{FrameCheck, RxCheck, RxExpect, RxReject};
pub use state::{State, StateMachine};
pub use supervisor::{Reception, Supervisor, SupervisorInput, Verdict};

/// Limits and thresholds of the supervisor (`[safety]`). Defaults suit the paper's SUV with
/// 1000 Nm in-wheel motors and a 5 ms control cycle; each says why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetyParams {
    // --- reception (rx.rs) ---
    /// [-] a message is stale when no good frame arrived for this many of its DBC cycle times
    /// (`GenMsgCycleTime`). 2.5 tolerates one lost frame plus scheduling jitter of half a
    /// period and detects a silent sender 1.5 periods after its frame was due.
    pub stale_after_periods: f64,
    /// [s] cycle time assumed for a message whose DBC gives none.
    pub default_period_s: f64,
    /// [-] wrong-counter score at which a message becomes invalid. The score rises by one on
    /// each unexpected counter and falls by one on each expected one (opendbc uses 5).
    pub counter_score_max: u32,
    /// [-] consecutive good frames (length, CRC, expected counter) a message needs before it
    /// is trusted, at start and after any fault.
    pub recovery_frames: u32,
    // --- supervisor (state.rs) ---
    /// [-] consecutive cycles with every needed input valid before DEGRADED (or a cleared
    /// motor fault) returns to ACTIVE. 20 cycles = 100 ms.
    pub recovery_cycles: u32,
    /// [s] time in which the torque correction fades fully in or out on a state change or a
    /// brake press: its weight moves by at most dt / fade_time_s per cycle, never steps.
    pub correction_fade_s: f64,
    /// [-] consecutive cycles a cross-check must fail before it counts (debounce against a
    /// single noisy sample). 2 cycles = 10 ms.
    pub plausibility_debounce_cycles: u32,
    // --- ranges (plausibility.rs) ---
    /// [rad/s] largest plausible |wheel speed| and |motor speed| (200 rad/s = 252 km/h on a
    /// 0.35 m wheel).
    pub wheel_speed_max_radps: f64,
    /// [rad] largest plausible |steering-wheel angle| (about 800 deg, beyond lock).
    pub steer_wheel_max_rad: f64,
    /// [rad/s] largest plausible |steering-wheel rate| (about 2000 deg/s).
    pub steer_wheel_rate_max_radps: f64,
    /// [rad/s] largest plausible |yaw rate| (about 150 deg/s).
    pub yaw_rate_max_radps: f64,
    /// [m/s2] largest plausible |a_x| and |a_y| (about 2 g).
    pub accel_max_mps2: f64,
    /// [Nm] largest plausible |driver torque request| at the wheels (four 1000 Nm motors).
    pub driver_torque_max_nm: f64,
    /// [Nm] largest plausible |reported motor torque| (50 % above the motor rating).
    pub motor_torque_report_max_nm: f64,
    /// [-] largest plausible friction coefficient; valid estimates lie in (0, mu_max].
    pub mu_max: f64,
    // --- cross-checks (plausibility.rs) ---
    /// [m/s] wheel-speed spread (max - min, at the rim) always allowed.
    pub wheel_spread_abs_mps: f64,
    /// [-] wheel-speed spread allowed in addition, as a fraction of the mean rim speed
    /// (slip in traction and braking).
    pub wheel_spread_rel: f64,
    /// [rad/s] allowed |motor speed - wheel speed| (in-wheel motors turn with their wheel).
    pub motor_wheel_speed_tol_radps: f64,
    /// [rad/s2] the fastest a wheel's speed can change (its motor's torque and the road's
    /// on its inertia: 1000 Nm on 1.5 kg m2 is 670 rad/s2). A faster step is a sensor, so
    /// the motors then confirm no wheel's speed and the spread is judged on its own.
    pub wheel_accel_max_radps2: f64,
    /// [m/s] below this vehicle speed the yaw-rate cross-check is not made (a_y / u blows up).
    pub yaw_check_min_speed_mps: f64,
    /// [rad/s] allowed |yaw rate - a_y / u| (the difference is the sideslip rate; 0.35 rad/s
    /// is well above a stable lane change, so only a sensor fault trips it).
    pub yaw_consistency_tol_radps: f64,
    // --- output guard (guard.rs) ---
    /// [Nm] largest |torque request| per motor.
    pub max_torque_nm: f64,
    /// [Nm/s] largest change of one motor's torque request per second. Above the vehicle's
    /// own 20 kNm/s so the guard only catches what the controller's limits let through.
    pub max_torque_rate_nmps: f64,
    /// [Nm] allowed |sum of requests - driver request| (clamped to what the motors can give).
    pub sum_tolerance_nm: f64,
    /// [m/s] the rim-speed spread (max - min) past which the guard finds the wheels slipping,
    /// plus `slip_spread_rel` of the mean rim speed; while they do, the sum may lie anywhere
    /// between zero and the driver request: the drive a spinning (or the braking a locking)
    /// wheel cannot put on the road is taken back, never added (guard.rs).
    pub slip_spread_abs_mps: f64,
    /// See [`SafetyParams::slip_spread_abs_mps`].
    pub slip_spread_rel: f64,
    /// [s] how long after the wheels last slipped the sum may still lie below the driver
    /// request (the controller ramps its drive back up itself; the guard putting the whole
    /// request back at once spun the low side's wheels again at 5-10 Hz). Longer than the
    /// controller's traction hold takes to probe back up to the torque a wheel broke away at
    /// (`control::output`: about 2 s from 900 Nm; at 1 s the guard put the request back
    /// between two breakaways and spun both low-side wheels to slip 0.4).
    pub slip_hold_s: f64,
    /// [Nm] allowed |left sum - right sum| at standstill.
    pub lr_diff_min_nm: f64,
    /// [Nm/(m/s)] increase of the allowed left/right difference with vehicle speed.
    pub lr_diff_per_mps: f64,
    /// [Nm] allowed |left sum - right sum| at any speed.
    pub lr_diff_max_nm: f64,
}

impl Default for SafetyParams {
    fn default() -> Self {
        Self {
            stale_after_periods: 2.5,
            default_period_s: 0.010,
            counter_score_max: 5,
            recovery_frames: 5,
            recovery_cycles: 20,
            correction_fade_s: 0.2,
            plausibility_debounce_cycles: 2,
            wheel_speed_max_radps: 200.0,
            steer_wheel_max_rad: 14.0,
            steer_wheel_rate_max_radps: 35.0,
            yaw_rate_max_radps: 2.6,
            accel_max_mps2: 20.0,
            driver_torque_max_nm: 4000.0,
            motor_torque_report_max_nm: 1500.0,
            mu_max: 1.5,
            wheel_spread_abs_mps: 2.0,
            wheel_spread_rel: 0.15,
            motor_wheel_speed_tol_radps: 5.0,
            wheel_accel_max_radps2: 2000.0,
            yaw_check_min_speed_mps: 5.0,
            yaw_consistency_tol_radps: 0.35,
            max_torque_nm: 1000.0,
            max_torque_rate_nmps: 25_000.0,
            sum_tolerance_nm: 100.0,
            slip_spread_abs_mps: 0.5,
            slip_spread_rel: 0.05,
            slip_hold_s: 2.5,
            lr_diff_min_nm: 400.0,
            lr_diff_per_mps: 200.0,
            lr_diff_max_nm: 3000.0,
        }
    }
}

impl SafetyParams {
    /// The fields that must be positive, named as in errors.
    fn positive_fields(&self) -> [(&'static str, f64); 26] {
        [
            ("safety.stale_after_periods", self.stale_after_periods),
            ("safety.default_period_s", self.default_period_s),
            (
                "safety.counter_score_max",
                f64::from(self.counter_score_max),
            ),
            ("safety.recovery_frames", f64::from(self.recovery_frames)),
            ("safety.recovery_cycles", f64::from(self.recovery_cycles)),
            ("safety.correction_fade_s", self.correction_fade_s),
            (
                "safety.plausibility_debounce_cycles",
                f64::from(self.plausibility_debounce_cycles),
            ),
            ("safety.wheel_speed_max_radps", self.wheel_speed_max_radps),
            ("safety.steer_wheel_max_rad", self.steer_wheel_max_rad),
            (
                "safety.steer_wheel_rate_max_radps",
                self.steer_wheel_rate_max_radps,
            ),
            ("safety.yaw_rate_max_radps", self.yaw_rate_max_radps),
            ("safety.accel_max_mps2", self.accel_max_mps2),
            ("safety.driver_torque_max_nm", self.driver_torque_max_nm),
            (
                "safety.motor_torque_report_max_nm",
                self.motor_torque_report_max_nm,
            ),
            ("safety.mu_max", self.mu_max),
            ("safety.wheel_spread_abs_mps", self.wheel_spread_abs_mps),
            (
                "safety.motor_wheel_speed_tol_radps",
                self.motor_wheel_speed_tol_radps,
            ),
            ("safety.wheel_accel_max_radps2", self.wheel_accel_max_radps2),
            (
                "safety.yaw_check_min_speed_mps",
                self.yaw_check_min_speed_mps,
            ),
            (
                "safety.yaw_consistency_tol_radps",
                self.yaw_consistency_tol_radps,
            ),
            ("safety.max_torque_nm", self.max_torque_nm),
            ("safety.max_torque_rate_nmps", self.max_torque_rate_nmps),
            ("safety.sum_tolerance_nm", self.sum_tolerance_nm),
            ("safety.slip_spread_abs_mps", self.slip_spread_abs_mps),
            ("safety.lr_diff_min_nm", self.lr_diff_min_nm),
            ("safety.lr_diff_max_nm", self.lr_diff_max_nm),
        ]
    }

    /// The output guard's traction test (guard.rs): the wheels slip, their rim speeds
    /// `rim_mps` [m/s] spread (max - min) by more than `slip_spread_abs_mps +
    /// slip_spread_rel * |mean|`. Any non-finite speed: no.
    pub fn wheels_slip(&self, rim_mps: &[f64; 4]) -> bool {
        if !rim_mps.iter().all(|x| x.is_finite()) {
            return false;
        }
        let (spread, mean) = plausibility::rim_spread(rim_mps);
        spread > self.slip_spread_abs_mps + self.slip_spread_rel * mean.abs()
    }

    /// Validate every field; the error names the first bad one as `safety.<field>`.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (field, value) in self.positive_fields() {
            require_positive(field, value)?;
        }
        let non_negative = [
            ("safety.wheel_spread_rel", self.wheel_spread_rel),
            ("safety.slip_spread_rel", self.slip_spread_rel),
            ("safety.slip_hold_s", self.slip_hold_s),
            ("safety.lr_diff_per_mps", self.lr_diff_per_mps),
        ];
        for (field, value) in non_negative {
            require_non_negative(field, value)?;
        }
        if self.stale_after_periods < 1.0 {
            return Err(ParamError {
                field: "safety.stale_after_periods".into(),
                value: self.stale_after_periods,
                reason: "must be at least 1 (a message cannot be due more often than it is sent)",
            });
        }
        if self.counter_score_max > 255 {
            return Err(ParamError {
                field: "safety.counter_score_max".into(),
                value: f64::from(self.counter_score_max),
                reason: "must be at most 255",
            });
        }
        if self.lr_diff_min_nm > self.lr_diff_max_nm {
            return Err(ParamError {
                field: "safety.lr_diff_min_nm".into(),
                value: self.lr_diff_min_nm,
                reason: "must not exceed safety.lr_diff_max_nm",
            });
        }
        if self.lr_diff_max_nm > 4.0 * self.max_torque_nm {
            return Err(ParamError {
                field: "safety.lr_diff_max_nm".into(),
                value: self.lr_diff_max_nm,
                reason: "must not exceed 4 * safety.max_torque_nm (it could never bind)",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate() {
        SafetyParams::default().validate().unwrap();
    }

    #[test]
    fn every_bad_field_is_named() {
        type Edit = fn(&mut SafetyParams);
        let cases: [(&str, Edit); 7] = [
            ("safety.stale_after_periods", |p| {
                p.stale_after_periods = 0.5
            }),
            ("safety.max_torque_nm", |p| p.max_torque_nm = f64::NAN),
            ("safety.recovery_frames", |p| p.recovery_frames = 0),
            ("safety.wheel_spread_rel", |p| p.wheel_spread_rel = -0.1),
            ("safety.lr_diff_min_nm", |p| p.lr_diff_min_nm = 5000.0),
            ("safety.lr_diff_max_nm", |p| p.lr_diff_max_nm = 4500.0),
            ("safety.counter_score_max", |p| p.counter_score_max = 256),
        ];
        for (field, edit) in cases {
            let mut p = SafetyParams::default();
            edit(&mut p);
            let e = p.validate().unwrap_err();
            assert_eq!(e.field, field, "{e}");
        }
    }

    /// Each limit between fields is accepted at its boundary and refused one tick past it
    /// (one representable step of the f64, one count), naming the field.
    #[test]
    fn every_relation_between_fields_holds_exactly_at_its_boundary() {
        type Edit = fn(&mut SafetyParams, bool);
        let cases: [(&str, Edit); 4] = [
            ("safety.stale_after_periods", |p, past| {
                p.stale_after_periods = if past { 1.0f64.next_down() } else { 1.0 }
            }),
            ("safety.counter_score_max", |p, past| {
                p.counter_score_max = 255 + u32::from(past)
            }),
            ("safety.lr_diff_min_nm", |p, past| {
                p.lr_diff_min_nm = p.lr_diff_max_nm;
                if past {
                    p.lr_diff_min_nm = p.lr_diff_min_nm.next_up();
                }
            }),
            ("safety.lr_diff_max_nm", |p, past| {
                p.lr_diff_max_nm = 4.0 * p.max_torque_nm;
                if past {
                    p.lr_diff_max_nm = p.lr_diff_max_nm.next_up();
                }
            }),
        ];
        for (field, edit) in cases {
            let mut at = SafetyParams::default();
            edit(&mut at, false);
            assert_eq!(at.validate(), Ok(()), "{field} at its boundary");
            let mut past = SafetyParams::default();
            edit(&mut past, true);
            let e = past.validate().unwrap_err();
            assert_eq!(e.field, field, "{field} past its boundary: {e}");
        }
        // Zero is allowed where a field need only be non-negative.
        let p = SafetyParams {
            wheel_spread_rel: 0.0,
            lr_diff_per_mps: 0.0,
            ..SafetyParams::default()
        };
        assert_eq!(p.validate(), Ok(()));
    }
}
