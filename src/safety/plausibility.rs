//! Range and plausibility checks on one cycle's decoded inputs.
//!
//! Range: every value finite and within a physical bound (the `[safety]` limits). Cross-checks
//! between independent sensors, each attributed to the signal group it distrusts:
//!
//! * wheel speeds against each other: the spread of the rim speeds (max - min) may not exceed
//!   `wheel_spread_abs_mps + wheel_spread_rel * mean` (ordinary slip in traction and braking,
//!   and the track-width difference in a turn, stay well inside), unless every wheel's own
//!   motor confirms its speed (below) and no wheel's speed stepped within the motor's period
//!   by more than a wheel can turn in a cycle (`wheel_accel_max_radps2`): two independent
//!   sensors agreeing on each wheel make a spread a wheel that really spins or locks (a
//!   split-friction launch spins the low side's wheels past any spread limit within 40 ms),
//!   which the controller's slip limiter is there to take back, not a sensor fault. A sensor
//!   that jumps (reads 1.5x at once) is not physical: the spread finds it at once, where the
//!   motor's older speed would take the motor's period to;
//! * wheel speeds against motor speeds (in-wheel motors turn with their wheel): the two are
//!   independent measurements of the same vehicle speed. The motor status comes at a slower
//!   cycle than the wheel speeds (20 ms against 5 ms on tvgw's network), so the motor speed
//!   is compared with every wheel speed of the motor message's last period
//!   ([`WheelHistory`]): a wheel that spins up or locks within that time is not a sensor
//!   fault;
//! * yaw rate against a_y / u: in a steady turn r = a_y / u; the difference is the sideslip
//!   rate d(beta)/dt, small unless the vehicle spins. Checked above a minimum speed only.
//! * friction: a valid estimate lies in (0, mu_max].
//!
//! The checks are pure functions of the inputs and the `[safety]` limits ([`SafetyParams`]);
//! debouncing over cycles lives in the [`super::supervisor`], so one noisy sample does not
//! drop control.

use super::SafetyParams;
use crate::control::Inputs;

/// Groups of logical inputs, as bits: which input a finding distrusts.
pub mod group {
    /// Wheel speeds.
    pub const WHEEL_SPEED: u32 = 1 << 0;
    /// Steering-wheel angle and rate.
    pub const STEER: u32 = 1 << 1;
    /// Yaw rate.
    pub const YAW_RATE: u32 = 1 << 2;
    /// Longitudinal and lateral acceleration.
    pub const ACCEL: u32 = 1 << 3;
    /// Driver torque request.
    pub const DRIVER: u32 = 1 << 4;
    /// Motor torque reports.
    pub const MOTOR_TORQUE: u32 = 1 << 5;
    /// Motor speeds.
    pub const MOTOR_SPEED: u32 = 1 << 6;
    /// Friction estimate.
    pub const FRICTION: u32 = 1 << 7;
}

use crate::can::map::Input;

/// What the checks found, as [`group`] bits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Findings {
    /// Groups with a value out of range or non-finite.
    pub range: u32,
    /// Groups distrusted by a failed cross-check (both sides of the check are named).
    pub implausible: u32,
    /// The values out of range or non-finite, as [`Input::bit`]s: the messages that carried
    /// them are the ones a range finding is counted against.
    pub out_of_range: u32,
}

impl Findings {
    /// No finding at all.
    pub fn is_clear(&self) -> bool {
        self.range == 0 && self.implausible == 0
    }
}

fn within(v: f64, max: f64) -> bool {
    v.is_finite() && v.abs() <= max
}

/// Range checks: non-finite or out-of-bound values, per group.
pub fn check_ranges(i: &Inputs, lim: &SafetyParams) -> u32 {
    groups_of_inputs(inputs_out_of_range(i, lim))
}

/// Range checks per value: the inputs ([`Input::bit`]s) whose value is non-finite or out of
/// its bound. The friction estimate only when there is one.
pub fn inputs_out_of_range(i: &Inputs, lim: &SafetyParams) -> u32 {
    use Input::*;
    let (w, [fl, fr, rl, rr]) = (lim.wheel_speed_max_radps, i.wheel_speed_radps);
    let (t, [tfl, tfr, trl, trr]) = (lim.motor_torque_report_max_nm, i.motor_torque_nm);
    let [mfl, mfr, mrl, mrr] = i.motor_speed_radps;
    let bounded = [
        (WheelSpeedFl, fl, w),
        (WheelSpeedFr, fr, w),
        (WheelSpeedRl, rl, w),
        (WheelSpeedRr, rr, w),
        (SteerWheelAngle, i.steer_wheel_rad, lim.steer_wheel_max_rad),
        (
            SteerWheelRate,
            i.steer_wheel_rate_radps,
            lim.steer_wheel_rate_max_radps,
        ),
        (YawRate, i.yaw_rate_radps, lim.yaw_rate_max_radps),
        (LongAccel, i.ax_mps2, lim.accel_max_mps2),
        (LatAccel, i.ay_mps2, lim.accel_max_mps2),
        (DriverTorque, i.driver_torque_nm, lim.driver_torque_max_nm),
        (MotorTorqueFl, tfl, t),
        (MotorTorqueFr, tfr, t),
        (MotorTorqueRl, trl, t),
        (MotorTorqueRr, trr, t),
        (MotorSpeedFl, mfl, w),
        (MotorSpeedFr, mfr, w),
        (MotorSpeedRl, mrl, w),
        (MotorSpeedRr, mrr, w),
    ];
    let mut bad = bounded
        .iter()
        .filter(|(_, v, max)| !within(*v, *max))
        .fold(0, |b, (input, ..)| b | input.bit());
    if let Some(mu) = i.mu {
        if !(mu.is_finite() && mu > 0.0 && mu <= lim.mu_max) {
            bad |= FrictionCoeff.bit();
        }
    }
    bad
}

/// The [`group`] whose range an input's value is checked in (0 for the flags, which have no
/// range).
fn group_of(input: Input) -> u32 {
    use Input::*;
    match input {
        WheelSpeedFl | WheelSpeedFr | WheelSpeedRl | WheelSpeedRr => group::WHEEL_SPEED,
        SteerWheelAngle | SteerWheelRate => group::STEER,
        YawRate => group::YAW_RATE,
        LatAccel | LongAccel => group::ACCEL,
        DriverTorque => group::DRIVER,
        MotorTorqueFl | MotorTorqueFr | MotorTorqueRl | MotorTorqueRr => group::MOTOR_TORQUE,
        MotorSpeedFl | MotorSpeedFr | MotorSpeedRl | MotorSpeedRr => group::MOTOR_SPEED,
        FrictionCoeff => group::FRICTION,
        BrakePressed | MotorFaultFl | MotorFaultFr | MotorFaultRl | MotorFaultRr
        | FrictionValid => 0,
    }
}

/// The [`group`]s of a set of inputs ([`Input::bit`]s).
pub fn groups_of_inputs(inputs: u32) -> u32 {
    Input::ALL
        .iter()
        .filter(|i| inputs & i.bit() != 0)
        .fold(0, |g, &i| g | group_of(i))
}

/// [m/s] the spread (max - min) of four rim speeds and their mean: what the wheel
/// cross-check here and the output guard's traction test ([`SafetyParams::wheels_slip`]) read.
pub fn rim_spread(rim_mps: &[f64; 4]) -> (f64, f64) {
    let max = rim_mps.iter().copied().fold(f64::MIN, f64::max);
    let min = rim_mps.iter().copied().fold(f64::MAX, f64::min);
    (max - min, rim_mps.iter().sum::<f64>() / 4.0)
}

/// [m/s] the largest rim-speed spread the wheel cross-check allows at mean rim speed `v`.
pub fn wheel_spread_limit_mps(v_mps: f64, lim: &SafetyParams) -> f64 {
    lim.wheel_spread_abs_mps + lim.wheel_spread_rel * v_mps.abs()
}

/// The wheel speeds of the last few cycles: the band each wheel's speed spanned over the
/// motor message's period, which its (older) motor speed must lie in. Fixed size,
/// allocation-free.
#[derive(Clone, Copy, Debug)]
pub struct WheelHistory {
    samples: [[f64; 4]; WheelHistory::MAX],
    /// [s] the time from the sample before each sample to it.
    dts: [f64; WheelHistory::MAX],
    next: usize,
    filled: usize,
    window: usize,
}

impl WheelHistory {
    /// The most cycles kept.
    pub const MAX: usize = 8;

    /// A history over `window` cycles (1..=[`WheelHistory::MAX`]).
    pub fn new(window: usize) -> Self {
        Self {
            samples: [[0.0; 4]; Self::MAX],
            dts: [0.0; Self::MAX],
            next: 0,
            filled: 0,
            window: window.clamp(1, Self::MAX),
        }
    }

    /// This cycle's wheel speeds [rad/s], `dt_s` [s] after the last cycle's.
    pub fn push(&mut self, w: &[f64; 4], dt_s: f64) {
        self.samples[self.next] = *w;
        self.dts[self.next] = dt_s;
        self.next = (self.next + 1) % Self::MAX;
        self.filled = (self.filled + 1).min(Self::MAX);
    }

    /// Whether no wheel's speed changed faster than `max_accel` [rad/s2] from one cycle to
    /// the next over the window, the latest `w` included, `dt_s` [s] after the last sample
    /// (a speed that is not finite: no). Each step is judged over its own time: a late cycle
    /// allows its own step more, not the steps before it (with the latest cycle's time for
    /// every step, a wheel-speed sensor's jump was taken for a physical one after a 27 ms
    /// gap, and the motors' confirmation waived the spread it made).
    pub fn steps_within(&self, w: &[f64; 4], dt_s: f64, max_accel: f64) -> bool {
        let (mut later, mut dt) = (*w, dt_s);
        for k in 0..self.window.min(self.filled) {
            let at = (self.next + Self::MAX - 1 - k) % Self::MAX;
            let s = &self.samples[at];
            let max_step = max_accel * dt;
            for i in 0..4 {
                let step = (later[i] - s[i]).abs();
                if step.is_nan() || step > max_step {
                    return false;
                }
            }
            (later, dt) = (*s, self.dts[at]);
        }
        w.iter().all(|x| x.is_finite())
    }

    /// [rad/s] per wheel, the lowest and highest speed of the window (the latest only when
    /// nothing was pushed yet: then each band is `w`).
    pub fn band(&self, w: &[f64; 4]) -> [[f64; 2]; 4] {
        let mut b = w.map(|x| [x, x]);
        for k in 0..self.window.min(self.filled) {
            let s = &self.samples[(self.next + Self::MAX - 1 - k) % Self::MAX];
            for i in 0..4 {
                b[i][0] = b[i][0].min(s[i]);
                b[i][1] = b[i][1].max(s[i]);
            }
        }
        b
    }
}

/// Cross-checks between sensors, on inputs that passed the range checks of the groups they
/// use (a group already out of range is not cross-checked again); `wheel_radius_m` [m] turns
/// wheel speeds into rim speeds.
pub fn check_consistency(
    i: &Inputs,
    lim: &SafetyParams,
    wheel_radius_m: f64,
    range_bad: u32,
) -> u32 {
    let band = i.wheel_speed_radps.map(|w| [w, w]);
    check_consistency_aged(i, lim, wheel_radius_m, range_bad, &band, true)
}

/// [`check_consistency`] with each motor speed checked against the band its wheel's speed
/// spanned over the motor message's period (`wheel_band` [rad/s], from [`WheelHistory`]).
/// `motors_can_confirm`: every motor speed comes from a valid message and no wheel's speed
/// stepped faster than a wheel turns ([`WheelHistory::steps_within`]); otherwise the motors
/// confirm no wheel's speed, and the spread is judged on its own.
pub fn check_consistency_aged(
    i: &Inputs,
    lim: &SafetyParams,
    wheel_radius_m: f64,
    range_bad: u32,
    wheel_band: &[[f64; 2]; 4],
    motors_can_confirm: bool,
) -> u32 {
    let mut bad = 0;
    let r = wheel_radius_m;
    if range_bad & group::WHEEL_SPEED == 0 {
        let (spread, mean) = rim_spread(&i.wheel_speed_radps.map(|w| w * r));
        // Each wheel's speed confirmed by its own motor: a spread is slip, not a sensor.
        let mut confirmed = false;
        if range_bad & group::MOTOR_SPEED == 0 {
            let tol = lim.motor_wheel_speed_tol_radps;
            let off = i
                .motor_speed_radps
                .iter()
                .zip(wheel_band.iter())
                .any(|(m, b)| !(*m >= b[0] - tol && *m <= b[1] + tol));
            if off {
                bad |= group::WHEEL_SPEED | group::MOTOR_SPEED;
            }
            confirmed = !off && motors_can_confirm;
        }
        if !confirmed && spread > wheel_spread_limit_mps(mean, lim) {
            bad |= group::WHEEL_SPEED;
        }
        if range_bad & (group::YAW_RATE | group::ACCEL) == 0 && mean >= lim.yaw_check_min_speed_mps
        {
            let r_from_ay = i.ay_mps2 / mean;
            if (i.yaw_rate_radps - r_from_ay).abs() > lim.yaw_consistency_tol_radps {
                bad |= group::YAW_RATE | group::ACCEL;
            }
        }
    }
    bad
}

/// Both families of checks.
pub fn check(i: &Inputs, lim: &SafetyParams, wheel_radius_m: f64) -> Findings {
    let band = i.wheel_speed_radps.map(|w| [w, w]);
    check_aged(i, lim, wheel_radius_m, &band, 0, true)
}

/// [`check`] with the motor speeds checked against the wheel speeds' recent band, and range
/// findings only on the values of valid messages: `invalid` ([`Input::bit`]s) are the inputs
/// of messages that are not valid (stale, refused, not yet trusted, or a sensor that
/// disowns its value). Their stored values are old, and what made the message invalid is
/// reported already; a value out of range on another message of the same sensor group (one
/// motor's status while another's frame was refused) is still found. The cross-checks skip
/// every group with a value out of range, valid or not, as before.
pub fn check_aged(
    i: &Inputs,
    lim: &SafetyParams,
    wheel_radius_m: f64,
    wheel_band: &[[f64; 2]; 4],
    invalid: u32,
    wheels_physical: bool,
) -> Findings {
    let out = inputs_out_of_range(i, lim);
    let range_bad = groups_of_inputs(out);
    let motors_can_confirm = wheels_physical && groups_of_inputs(invalid) & group::MOTOR_SPEED == 0;
    Findings {
        range: groups_of_inputs(out & !invalid),
        implausible: check_consistency_aged(
            i,
            lim,
            wheel_radius_m,
            range_bad,
            wheel_band,
            motors_can_confirm,
        ),
        out_of_range: out & !invalid,
    }
}

#[cfg(test)]
mod tests {
    //! Why this is long: each rule's tests sweep its limits from just inside to just outside,
    //! value by value, beside the rules they test.
    use super::*;

    /// [m] the wheel radius of the tests.
    const R: f64 = 0.35;

    fn lim() -> SafetyParams {
        SafetyParams::default()
    }

    #[test]
    fn a_motor_speed_as_old_as_its_message_is_checked_against_the_wheels_recent_speeds() {
        let lim = lim();
        // A wheel spinning up by 4 rad/s per 5 ms cycle: the 20 ms old motor speed is 16
        // rad/s behind the latest wheel speed, but inside the band of the last 5 cycles.
        let mut h = WheelHistory::new(5);
        let mut i = nominal();
        let w0 = i.wheel_speed_radps[0];
        for k in 0..5 {
            i.wheel_speed_radps[0] = w0 + 4.0 * k as f64;
            h.push(&i.wheel_speed_radps, 0.005);
        }
        i.motor_speed_radps[0] = w0;
        let band = h.band(&i.wheel_speed_radps);
        assert_eq!(band[0], [w0, w0 + 16.0]);
        let bad = |f: &Findings| f.implausible & group::MOTOR_SPEED != 0;
        assert!(!bad(&check_aged(&i, &lim, R, &band, 0, true)));
        // Without the history (the latest wheel speed only), the check trips ...
        assert!(bad(&check(&i, &lim, R)));
        // ... and a motor speed outside every recent wheel speed trips it with the history.
        i.motor_speed_radps[0] = w0 - lim.motor_wheel_speed_tol_radps - 0.1;
        assert!(bad(&check_aged(&i, &lim, R, &band, 0, true)));
        i.motor_speed_radps[0] = 0.0;
        assert!(bad(&check_aged(&i, &lim, R, &band, 0, true)));
    }

    /// Straight driving at 20 m/s, everything consistent.
    fn nominal() -> Inputs {
        let w = 20.0 / 0.35;
        Inputs {
            dt_s: 0.005,
            wheel_speed_radps: [w; 4],
            motor_speed_radps: [w; 4],
            mu: Some(0.9),
            ..Default::default()
        }
    }

    /// One scalar field of the inputs, its range limit, and its group.
    type Field = (
        &'static str,
        fn(&mut Inputs, f64),
        fn(&SafetyParams) -> f64,
        u32,
    );

    const FIELDS: [Field; 9] = [
        (
            "wheel_speed_fl",
            |i, v| i.wheel_speed_radps[0] = v,
            |l| l.wheel_speed_max_radps,
            group::WHEEL_SPEED,
        ),
        (
            "steer_wheel",
            |i, v| i.steer_wheel_rad = v,
            |l| l.steer_wheel_max_rad,
            group::STEER,
        ),
        (
            "steer_rate",
            |i, v| i.steer_wheel_rate_radps = v,
            |l| l.steer_wheel_rate_max_radps,
            group::STEER,
        ),
        (
            "yaw_rate",
            |i, v| i.yaw_rate_radps = v,
            |l| l.yaw_rate_max_radps,
            group::YAW_RATE,
        ),
        (
            "ax",
            |i, v| i.ax_mps2 = v,
            |l| l.accel_max_mps2,
            group::ACCEL,
        ),
        (
            "ay",
            |i, v| i.ay_mps2 = v,
            |l| l.accel_max_mps2,
            group::ACCEL,
        ),
        (
            "driver",
            |i, v| i.driver_torque_nm = v,
            |l| l.driver_torque_max_nm,
            group::DRIVER,
        ),
        (
            "motor_torque_rr",
            |i, v| i.motor_torque_nm[3] = v,
            |l| l.motor_torque_report_max_nm,
            group::MOTOR_TORQUE,
        ),
        (
            "motor_speed_fr",
            |i, v| i.motor_speed_radps[1] = v,
            |l| l.wheel_speed_max_radps,
            group::MOTOR_SPEED,
        ),
    ];

    /// A motor speed out of range is a range finding only: the motor-against-wheel
    /// cross-check is not made on it, so the wheels keep their trust.
    #[test]
    fn a_motor_speed_out_of_range_is_not_a_wheel_fault() {
        let l = lim();
        let mut i = nominal();
        i.motor_speed_radps[1] = 2.0 * l.wheel_speed_max_radps;
        let f = check(&i, &l, R);
        assert_eq!((f.range, f.implausible), (group::MOTOR_SPEED, 0));
        // In range but far from its wheel, it is a cross-check finding on both.
        i.motor_speed_radps[1] = 0.5 * l.wheel_speed_max_radps;
        let f = check(&i, &l, R);
        assert_eq!(
            (f.range, f.implausible),
            (0, group::WHEEL_SPEED | group::MOTOR_SPEED)
        );
    }

    /// Sets input `x` to `v`; `false` for an input without a range (a flag).
    fn set(i: &mut Inputs, x: Input, v: f64) -> bool {
        use Input::*;
        match x {
            WheelSpeedFl | WheelSpeedFr | WheelSpeedRl | WheelSpeedRr => {
                i.wheel_speed_radps[x.index() - WheelSpeedFl.index()] = v
            }
            SteerWheelAngle => i.steer_wheel_rad = v,
            SteerWheelRate => i.steer_wheel_rate_radps = v,
            YawRate => i.yaw_rate_radps = v,
            LatAccel => i.ay_mps2 = v,
            LongAccel => i.ax_mps2 = v,
            DriverTorque => i.driver_torque_nm = v,
            MotorTorqueFl | MotorTorqueFr | MotorTorqueRl | MotorTorqueRr => {
                i.motor_torque_nm[x.index() - MotorTorqueFl.index()] = v
            }
            MotorSpeedFl | MotorSpeedFr | MotorSpeedRl | MotorSpeedRr => {
                i.motor_speed_radps[x.index() - MotorSpeedFl.index()] = v
            }
            FrictionCoeff => i.mu = Some(v),
            _ => return false,
        }
        true
    }

    /// Each value with a range is found out of range as its own input, in its own group, and
    /// no other; two values of one group out of range are one finding on that group.
    #[test]
    fn each_value_out_of_range_is_found_as_its_own_input() {
        let l = lim();
        let mut checked = 0;
        for &x in Input::ALL {
            let mut i = nominal();
            if !set(&mut i, x, f64::NAN) {
                continue;
            }
            checked += 1;
            assert_eq!(inputs_out_of_range(&i, &l), x.bit(), "{x:?}");
            assert_eq!(check_ranges(&i, &l).count_ones(), 1, "{x:?}");
            assert_eq!(check_ranges(&i, &l), groups_of_inputs(x.bit()), "{x:?}");
        }
        assert_eq!(checked, 19, "every value with a range");
        let mut i = nominal();
        i.wheel_speed_radps[1] = f64::INFINITY;
        i.wheel_speed_radps[3] = -f64::INFINITY;
        i.motor_torque_nm[0] = 1e9;
        let out = Input::WheelSpeedFr.bit() | Input::WheelSpeedRr.bit();
        let out = out | Input::MotorTorqueFl.bit();
        assert_eq!(inputs_out_of_range(&i, &l), out);
        let groups = group::WHEEL_SPEED | group::MOTOR_TORQUE;
        assert_eq!(
            (check_ranges(&i, &l), groups_of_inputs(out)),
            (groups, groups)
        );
        assert_eq!(
            groups_of_inputs(Input::BrakePressed.bit()),
            0,
            "a flag has no range"
        );
    }

    /// Range findings are made on the values of valid messages only: one motor's message
    /// invalid hides its own values, not another motor's, though all four are one sensor
    /// group. The cross-checks still skip a group with any value out of range.
    #[test]
    fn range_findings_skip_only_the_values_of_invalid_messages() {
        use Input::*;
        let l = lim();
        let mut i = nominal();
        let band = i.wheel_speed_radps.map(|w| [w, w]);
        i.motor_torque_nm[0] = 2.0 * l.motor_torque_report_max_nm;
        i.motor_speed_radps[0] = 2.0 * l.wheel_speed_max_radps;
        let fl = MotorTorqueFl.bit() | MotorSpeedFl.bit() | MotorFaultFl.bit();
        let motor = group::MOTOR_TORQUE | group::MOTOR_SPEED;
        let valid = Findings {
            range: motor,
            implausible: 0,
            out_of_range: MotorTorqueFl.bit() | MotorSpeedFl.bit(),
        };
        assert_eq!(check_aged(&i, &l, R, &band, 0, true), valid);
        assert_eq!(check(&i, &l, R), valid);
        assert_eq!(check_aged(&i, &l, R, &band, fl, true), Findings::default());
        i.motor_torque_nm[1] = f64::NAN;
        let fr = Findings {
            range: group::MOTOR_TORQUE,
            implausible: 0,
            out_of_range: MotorTorqueFr.bit(),
        };
        assert_eq!(check_aged(&i, &l, R, &band, fl, true), fr);
        // FL's old speed, out of range, is not cross-checked against its wheel either.
        assert_eq!(
            check_aged(&i, &l, R, &band, fl | MotorTorqueFr.bit(), true).implausible,
            0
        );
    }

    /// A yaw rate or a lateral acceleration out of range is a range finding on its own group
    /// only: the yaw cross-check is not made on it, so the other of the two keeps its trust
    /// (the supervisor reacts to the one bad sensor, not to both).
    #[test]
    fn a_yaw_rate_or_acceleration_out_of_range_is_not_cross_checked() {
        let l = lim();
        let yaw: fn(&mut Inputs, f64) = |i, v| i.yaw_rate_radps = v;
        let ay: fn(&mut Inputs, f64) = |i, v| i.ay_mps2 = v;
        for (name, set, max, grp) in [
            ("yaw rate", yaw, l.yaw_rate_max_radps, group::YAW_RATE),
            ("a_y", ay, l.accel_max_mps2, group::ACCEL),
        ] {
            for sign in [1.0, -1.0] {
                let mut i = nominal();
                set(&mut i, sign * 1.5 * max);
                let f = check(&i, &l, R);
                assert_eq!((f.range, f.implausible), (grp, 0), "{name} out of range");
                // In range but inconsistent with the other, it is a finding on both.
                set(&mut i, sign * 0.9 * max);
                let f = check(&i, &l, R);
                let both = group::YAW_RATE | group::ACCEL;
                assert_eq!((f.range, f.implausible), (0, both), "{name} in range");
            }
        }
    }

    #[test]
    fn nominal_is_clear() {
        assert!(check(&nominal(), &lim(), R).is_clear());
    }

    /// Any finding, of either family, makes the inputs not clear.
    #[test]
    fn one_finding_of_either_family_is_not_clear() {
        for bit in [group::WHEEL_SPEED, group::FRICTION] {
            let range = Findings {
                range: bit,
                implausible: 0,
                ..Default::default()
            };
            let cross = Findings {
                range: 0,
                implausible: bit,
                ..Default::default()
            };
            assert!(!range.is_clear() && !cross.is_clear(), "{bit:#x}");
        }
        let mut i = nominal();
        i.yaw_rate_radps = f64::NAN;
        assert!(!check(&i, &lim(), R).is_clear());
    }

    /// Each group is a bit of its own: a finding on one group is never read as a finding on
    /// another, nor lost as no finding at all.
    #[test]
    fn each_group_is_one_bit_of_its_own() {
        let all = [
            group::WHEEL_SPEED,
            group::STEER,
            group::YAW_RATE,
            group::ACCEL,
            group::DRIVER,
            group::MOTOR_TORQUE,
            group::MOTOR_SPEED,
            group::FRICTION,
        ];
        for (k, g) in all.iter().enumerate() {
            assert_eq!(g.count_ones(), 1, "group {k}");
        }
        assert_eq!(all.iter().fold(0, |m, g| m | g).count_ones(), 8);
    }

    #[test]
    fn range_boundary_sweep_over_every_limit() {
        let l = lim();
        for (name, set, max, grp) in FIELDS {
            let m = max(&l);
            for sign in [1.0, -1.0] {
                let mut inside = nominal();
                set(&mut inside, sign * m * (1.0 - 1e-9));
                assert_eq!(check_ranges(&inside, &l) & grp, 0, "{name} just inside");
                let mut outside = nominal();
                set(&mut outside, sign * m * (1.0 + 1e-9));
                assert_eq!(check_ranges(&outside, &l), grp, "{name} just outside");
            }
            for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut i = nominal();
                set(&mut i, v);
                assert_eq!(check_ranges(&i, &l), grp, "{name} = {v}");
            }
        }
    }

    #[test]
    fn friction_range() {
        let l = lim();
        for (mu, ok) in [
            (None, true),
            (Some(1e-9), true),
            (Some(l.mu_max), true),
            (Some(0.0), false),
            (Some(-0.1), false),
            (Some(l.mu_max + 1e-9), false),
            (Some(f64::NAN), false),
        ] {
            let i = Inputs { mu, ..nominal() };
            assert_eq!(check_ranges(&i, &l) == 0, ok, "{mu:?}");
        }
    }

    #[test]
    fn wheel_spread_boundary_sweep() {
        let l = lim();
        for v in [0.0, 5.0, 20.0, 40.0] {
            let base = v / R;
            // Lift FL until the spread is just inside / just outside the limit; the mean moves
            // with it, so solve spread = abs + rel * (v + spread/4).
            let spread = (l.wheel_spread_abs_mps + l.wheel_spread_rel * v)
                / (1.0 - l.wheel_spread_rel / 4.0);
            for (k, ok) in [(1.0 - 1e-6, true), (1.0 + 1e-6, false)] {
                let mut i = nominal();
                i.wheel_speed_radps = [base; 4];
                i.wheel_speed_radps[0] = base + k * spread / R;
                // No motor speed to confirm the wheels (out of range): the spread alone.
                i.motor_speed_radps = [f64::NAN; 4];
                let bad = check_consistency(&i, &l, R, group::MOTOR_SPEED);
                assert_eq!(bad & group::WHEEL_SPEED == 0, ok, "v {v} k {k}");
            }
        }
    }

    #[test]
    fn wheel_steps_within_the_window() {
        // Cycles of 1 s, so that the acceleration bound reads as a step.
        let mut h = WheelHistory::new(3);
        let w = [50.0; 4];
        assert!(h.steps_within(&w, 1.0, 0.0));
        assert!(!h.steps_within(&[50.0, 50.0, f64::NAN, 50.0], 1.0, 1e9));
        for k in 0..3 {
            h.push(&[50.0 + k as f64, 50.0, 50.0, 50.0], 1.0);
        }
        // FL rose 1 rad/s a cycle: within 1, not within a hair less.
        assert!(h.steps_within(&[53.0, 50.0, 50.0, 50.0], 1.0, 1.0));
        assert!(!h.steps_within(&[53.0, 50.0, 50.0, 50.0], 1.0, 1.0 - 1e-9));
        // The latest step counts as well, on any wheel.
        assert!(!h.steps_within(&[52.0, 50.0, 50.0, 51.5], 1.0, 1.0));
        // A step of 8 rad/s (52 to 60) is found while it is in the window, and forgotten
        // once it is older.
        let at = [60.0, 50.0, 50.0, 50.0];
        for _ in 0..2 {
            h.push(&at, 1.0);
            assert!(!h.steps_within(&at, 1.0, 7.9));
        }
        h.push(&at, 1.0);
        assert!(h.steps_within(&at, 1.0, 0.0));
    }

    #[test]
    fn each_wheel_step_is_judged_over_its_own_cycle() {
        // 5 ms cycles at 2000 rad/s2: 10 rad/s a cycle. FL's sensor jumps by 30 rad/s.
        let mut h = WheelHistory::new(4);
        for w in [50.0, 50.0, 80.0] {
            h.push(&[w, 50.0, 50.0, 50.0], 0.005);
        }
        let now = [80.0, 50.0, 50.0, 50.0];
        assert!(!h.steps_within(&now, 0.005, 2000.0));
        // A cycle 27 ms late allows its own step 54 rad/s, not the 5 ms jump before it.
        assert!(!h.steps_within(&now, 0.027, 2000.0));
        // Over the late cycle itself a 50 rad/s step is physical, a 55 rad/s one is not.
        let mut late = WheelHistory::new(4);
        for _ in 0..3 {
            late.push(&[50.0; 4], 0.005);
        }
        assert!(late.steps_within(&[100.0, 50.0, 50.0, 50.0], 0.027, 2000.0));
        assert!(!late.steps_within(&[105.0, 50.0, 50.0, 50.0], 0.027, 2000.0));
        // The jump before the late cycle counted over its own 5 ms: once it is the step into
        // an older sample, the 27 ms cycle does not stretch it.
        late.push(&[80.0, 50.0, 50.0, 50.0], 0.005);
        late.push(&[80.0, 50.0, 50.0, 50.0], 0.027);
        assert!(!late.steps_within(&[80.0, 50.0, 50.0, 50.0], 0.005, 2000.0));
    }

    /// A split-friction launch: the low side's wheels spin at three times the car's speed.
    /// Each motor turning with its wheel confirms it, so the spread is slip, not a sensor
    /// fault; a motor speed that cannot confirm (stale, out of range, or off its wheel)
    /// leaves the spread to be judged on its own.
    #[test]
    fn a_spread_every_motor_confirms_is_slip_not_a_fault() {
        let l = lim();
        let mut i = nominal();
        let w = 6.0 / R;
        i.wheel_speed_radps = [3.0 * w, w, 3.0 * w, w];
        i.motor_speed_radps = i.wheel_speed_radps;
        let band = i.wheel_speed_radps.map(|x| [x, x]);
        assert_eq!(check_consistency(&i, &l, R, 0), 0);
        assert!(check_aged(&i, &l, R, &band, 0, true).is_clear());
        // One motor's message stale: it confirms nothing, the spread is a finding.
        let stale = Input::MotorSpeedRl.bit();
        let f = check_aged(&i, &l, R, &band, stale, true);
        assert_eq!(f.implausible, group::WHEEL_SPEED);
        // A message of another group stale: the motors still confirm.
        let f = check_aged(&i, &l, R, &band, Input::YawRate.bit(), true);
        assert_eq!(f.implausible, 0);
        // Motor speeds out of range: the same.
        let bad = check_consistency(&i, &l, R, group::MOTOR_SPEED);
        assert_eq!(bad, group::WHEEL_SPEED);
        // A motor off its wheel: the cross-check names both groups, the spread with them.
        let mut j = i;
        j.motor_speed_radps[0] = w;
        assert_eq!(
            check_consistency(&j, &l, R, 0),
            group::WHEEL_SPEED | group::MOTOR_SPEED
        );
        // A wheel whose speed jumped (a sensor reading 1.5x at once) is not confirmed by a
        // motor speed still inside its band: the spread is a finding at once.
        let f = check_aged(&i, &l, R, &band, 0, false);
        assert_eq!(f.implausible, group::WHEEL_SPEED);
        // Without a spread, nothing.
        let mut k = nominal();
        k.motor_speed_radps = [f64::NAN; 4];
        assert_eq!(check_consistency(&k, &l, R, group::MOTOR_SPEED), 0);
    }

    #[test]
    fn motor_speed_cross_check_sweep() {
        let l = lim();
        for (d, ok) in [
            (l.motor_wheel_speed_tol_radps * (1.0 - 1e-9), true),
            (l.motor_wheel_speed_tol_radps * (1.0 + 1e-9), false),
        ] {
            for sign in [1.0, -1.0] {
                let mut i = nominal();
                i.motor_speed_radps[2] += sign * d;
                let bad = check_consistency(&i, &l, R, 0);
                assert_eq!(bad & group::MOTOR_SPEED == 0, ok, "d {d}");
            }
        }
    }

    #[test]
    fn yaw_rate_cross_check_sweep() {
        let l = lim();
        let u = 20.0;
        for ay in [-6.0, 0.0, 4.0] {
            for (k, ok) in [(1.0 - 1e-6, true), (1.0 + 1e-6, false)] {
                for sign in [1.0, -1.0] {
                    let mut i = nominal();
                    i.ay_mps2 = ay;
                    i.yaw_rate_radps = ay / u + sign * k * l.yaw_consistency_tol_radps;
                    let bad = check_consistency(&i, &l, R, 0);
                    assert_eq!(bad & group::YAW_RATE == 0, ok, "ay {ay} k {k} sign {sign}");
                }
            }
        }
        // Below the minimum speed the check is not made.
        let mut slow = nominal();
        let w = (l.yaw_check_min_speed_mps * 0.99) / R;
        slow.wheel_speed_radps = [w; 4];
        slow.motor_speed_radps = [w; 4];
        slow.yaw_rate_radps = 1.0;
        assert_eq!(check_consistency(&slow, &l, R, 0), 0);
    }

    /// A yaw rate exactly `yaw_consistency_tol_radps` away from a_y / u is within the
    /// tolerance, one ulp more is a finding on both the yaw rate and the accelerations (the
    /// sweep above steps a relative 1e-6, and `yaw_consistency_limits` in `safety_boundaries`
    /// never lands on the tolerance to the bit): around a_y = 0 with the default tolerance, and
    /// around a_y / u = 4 / 16 with one exact in binary (0.375: 0.625 and -0.125 are at it).
    #[test]
    fn a_yaw_rate_exactly_at_the_tolerance_is_within_it() {
        let both = group::YAW_RATE | group::ACCEL;
        let l = lim();
        let tol = l.yaw_consistency_tol_radps;
        let exact = SafetyParams {
            yaw_consistency_tol_radps: 0.375,
            ..l.clone()
        };
        let cases = [
            (&l, 0.0, tol, tol.next_up()),
            (&l, 0.0, -tol, (-tol).next_down()),
            (&exact, 4.0, 0.625, f64::next_up(0.625)),
            // One ulp of the difference past the tolerance (next_down(-0.125) - 0.25 rounds
            // back to -0.375).
            (&exact, 4.0, -0.125, 0.25 - f64::next_up(0.375)),
        ];
        for (l, ay, at, past) in cases {
            let mut i = nominal();
            // Rims of 16 m/s exactly (32 rad/s on 0.5 m), so a_y / u is exact.
            i.wheel_speed_radps = [32.0; 4];
            i.motor_speed_radps = i.wheel_speed_radps;
            i.ay_mps2 = ay;
            i.yaw_rate_radps = at;
            assert_eq!(check_consistency(&i, l, 0.5, 0), 0, "ay {ay}, r {at}");
            i.yaw_rate_radps = past;
            assert_eq!(check_consistency(&i, l, 0.5, 0), both, "ay {ay}, r {past}");
        }
    }

    #[test]
    fn steady_turn_is_plausible() {
        // 20 m/s on a 50 m radius: r = 0.4 rad/s, ay = 8 m/s2; inner and outer wheels differ
        // by r * track = 0.64 m/s.
        let l = lim();
        let mut i = nominal();
        i.yaw_rate_radps = 0.4;
        i.ay_mps2 = 8.0;
        let (inner, outer) = (19.68 / 0.35, 20.32 / 0.35);
        i.wheel_speed_radps = [inner, outer, inner, outer];
        i.motor_speed_radps = i.wheel_speed_radps;
        assert!(check(&i, &l, R).is_clear());
    }
}
