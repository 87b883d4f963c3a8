//! Every freshness, counter, plausibility and output limit of the `[safety]` table at its
//! boundary, one tick inside and one tick outside: written once over the limits table (as
//! opendbc's `safety/tests/common.py` is) and run over several tables. A tick is 1 us for
//! time, 1 for a count, one representable step of the f64 (`next_up` / `next_down`) for a
//! value, so every boundary is exact and a comparison turned around (`>` for `>=`) fails.
//!
//! Conventions (docs/safety.md): a message is fresh while its last good frame is younger than
//! its stale limit and stale from the limit on; a value is in range up to and including its
//! limit; a cross-check fails strictly beyond its tolerance; a message is trusted from its
//! `recovery_frames`-th good frame, invalid from a counter score of `counter_score_max`; a
//! cross-check counts from its `plausibility_debounce_cycles`-th failing cycle; DEGRADED
//! returns to ACTIVE on the `recovery_cycles`-th good cycle.
//!
//! Why this is long: one case per limit of the `[safety]` table, each a tick inside and a
//! tick outside; the file reads as the table does, limit after limit.

use tvgw::can::map::sensor_group;
use tvgw::can::Bus;
use tvgw::control::Inputs;
use tvgw::safety::guard::{violation, GuardCounters};
use tvgw::safety::plausibility::{self, group, Findings};
use tvgw::safety::rx::{FrameCheck, RxCheck, RxExpect};
use tvgw::safety::state::{Conditions, StateMachine};
use tvgw::safety::{
    Guard, Reception, SafetyParams, State, Supervisor, SupervisorInput, TxWhitelist,
};

/// The tables the suite runs over: the defaults, and one with every limit moved (counts
/// changed, values off their round numbers).
fn tables() -> Vec<(&'static str, SafetyParams)> {
    let d = SafetyParams::default();
    let moved = SafetyParams {
        stale_after_periods: 3.3,
        default_period_s: 0.0137,
        counter_score_max: 3,
        recovery_frames: 7,
        recovery_cycles: 13,
        correction_fade_s: 0.37,
        plausibility_debounce_cycles: 4,
        wheel_speed_max_radps: 171.3,
        steer_wheel_max_rad: 11.7,
        steer_wheel_rate_max_radps: 23.1,
        yaw_rate_max_radps: 1.9,
        accel_max_mps2: 14.2,
        driver_torque_max_nm: 3111.0,
        motor_torque_report_max_nm: 1234.5,
        mu_max: 1.23,
        wheel_spread_abs_mps: 1.7,
        wheel_spread_rel: 0.11,
        motor_wheel_speed_tol_radps: 3.3,
        wheel_accel_max_radps2: 1730.0,
        yaw_check_min_speed_mps: 7.1,
        yaw_consistency_tol_radps: 0.27,
        max_torque_nm: 850.0,
        max_torque_rate_nmps: 17_300.0,
        sum_tolerance_nm: 77.0,
        slip_spread_abs_mps: 0.43,
        slip_spread_rel: 0.061,
        slip_hold_s: 0.73,
        lr_diff_min_nm: 310.0,
        lr_diff_per_mps: 150.0,
        lr_diff_max_nm: 2500.0,
    };
    moved.validate().expect("a valid table");
    vec![("defaults", d), ("moved", moved)]
}

/// A value one tick away.
trait Tick: Copy + std::fmt::Debug {
    fn down(self) -> Self;
    fn up(self) -> Self;
}

impl Tick for u64 {
    fn down(self) -> Self {
        self - 1
    }
    fn up(self) -> Self {
        self + 1
    }
}

impl Tick for u32 {
    fn down(self) -> Self {
        self - 1
    }
    fn up(self) -> Self {
        self + 1
    }
}

/// The next representable f64 above `x` (finite `x`; `f64::next_up` is newer than the
/// crate's minimum Rust).
fn next_up(x: f64) -> f64 {
    if x == 0.0 {
        f64::from_bits(1)
    } else if x > 0.0 {
        f64::from_bits(x.to_bits() + 1)
    } else {
        f64::from_bits(x.to_bits() - 1)
    }
}

impl Tick for f64 {
    fn down(self) -> Self {
        -next_up(-self)
    }
    fn up(self) -> Self {
        next_up(self)
    }
}

/// The rule `holds` at one tick below `at`, at `at` and one tick above, as `want` says.
fn boundary<T: Tick>(what: &str, at: T, want: [bool; 3], holds: impl Fn(T) -> bool) {
    let got = [holds(at.down()), holds(at), holds(at.up())];
    assert_eq!(got, want, "{what}: at {at:?} (-1 tick, at, +1 tick)");
}

// --- reception ------------------------------------------------------------------------

/// A message of period `period_us` after `n` good frames, the last at `t_last`.
fn received(period_us: u64, n: u32, p: &SafetyParams) -> (RxCheck, u64) {
    let mut rx = RxCheck::new(RxExpect {
        len: 8,
        period_us,
        counter_modulus: Some(16),
        counter_step: 1,
    });
    let mut t = 1_000_000;
    for k in 0..n {
        let counter = Some((k % 16) as u8);
        rx.on_frame(t, FrameCheck::Ok { counter }, p)
            .expect("good frame");
        t += period_us;
    }
    (rx, t - period_us)
}

/// Stale at exactly `stale_after_periods` cycle times after the last good frame, fresh one
/// microsecond before, stale one after; for every cycle time of the network (5, 10, 20,
/// 100 ms) and the default one for a message without.
#[test]
fn freshness_limit_of_every_cycle_time() {
    for (name, p) in tables() {
        let default_us = (p.default_period_s * 1e6).round() as u64;
        for period_us in [5_000, 10_000, 20_000, 100_000, default_us] {
            let (rx, last) = received(period_us, p.recovery_frames, &p);
            let limit = (period_us as f64 * p.stale_after_periods).round() as u64;
            assert_eq!(rx.stale_after_us(&p), limit, "{name}");
            let what = format!("{name}: {period_us} us message fresh at age");
            boundary(&what, limit, [true, false, false], |age| {
                let mut rx = rx;
                rx.tick(last + age, &p);
                rx.is_valid(&p)
            });
        }
    }
}

/// Trusted from the `recovery_frames`-th good frame on.
#[test]
fn recovery_frames_limit() {
    for (name, p) in tables() {
        let what = format!("{name}: trusted after n good frames");
        boundary(&what, p.recovery_frames, [false, true, true], |n| {
            received(10_000, n, &p).0.is_valid(&p)
        });
    }
}

/// Valid while the counter score is below `counter_score_max`: n counter jumps after a run
/// of good frames (each one frame lost) give a score of n.
#[test]
fn counter_score_limit() {
    for (name, p) in tables() {
        let what = format!("{name}: valid after n jumps");
        boundary(&what, p.counter_score_max, [true, false, false], |n| {
            let (mut rx, mut t) = received(10_000, p.recovery_frames, &p);
            let mut c = (p.recovery_frames - 1) % 16;
            for _ in 0..n {
                c = (c + 2) % 16;
                t += 20_000;
                let counter = Some(c as u8);
                rx.on_frame(t, FrameCheck::Ok { counter }, &p)
                    .expect("a jump");
            }
            assert_eq!(rx.counter_score(), n.min(p.counter_score_max));
            rx.tick(t, &p);
            rx.is_valid(&p)
        });
    }
}

// --- supervisor and state machine ------------------------------------------------------

const DT: f64 = 0.005;

fn supervisor(p: &SafetyParams) -> Supervisor {
    let mut own = TxWhitelist::default();
    own.allow(Bus::MAIN, 0x100, false, 8);
    Supervisor::new(p, own)
}

fn step(s: &mut Supervisor, reception: Reception, findings: Findings) -> (State, u32) {
    let v = s.step(&SupervisorInput {
        dt_s: DT,
        reception,
        findings,
        ..Default::default()
    });
    (v.state, v.faults)
}

/// A cross-check counts from its `plausibility_debounce_cycles`-th failing cycle in a row.
#[test]
fn plausibility_debounce_limit() {
    let implausible = Findings {
        range: 0,
        implausible: group::YAW_RATE | group::ACCEL,
        ..Default::default()
    };
    for (name, p) in tables() {
        let what = format!("{name}: ACTIVE after n implausible cycles");
        boundary(
            &what,
            p.plausibility_debounce_cycles,
            [true, false, false],
            |n| {
                let mut s = supervisor(&p);
                step(&mut s, Reception::default(), Findings::default());
                let mut last = (State::Active, 0);
                for _ in 0..n {
                    last = step(&mut s, Reception::default(), implausible);
                }
                let degraded = (State::Degraded, tvgw::can::status::FAULT_RANGE);
                assert!(last == (State::Active, 0) || last == degraded, "{last:?}");
                last.0 == State::Active
            },
        );
    }
}

/// DEGRADED returns to ACTIVE on the `recovery_cycles`-th good cycle in a row.
#[test]
fn recovery_cycles_limit() {
    let stale = Reception {
        invalid_groups: sensor_group::IMU,
        faults: tvgw::can::status::FAULT_INPUT_STALE,
    };
    for (name, p) in tables() {
        let what = format!("{name}: ACTIVE after n good cycles");
        boundary(&what, p.recovery_cycles, [false, true, true], |n| {
            let mut s = supervisor(&p);
            step(&mut s, Reception::default(), Findings::default());
            assert_eq!(step(&mut s, stale, Findings::default()).0, State::Degraded);
            (0..n)
                .map(|_| step(&mut s, Reception::default(), Findings::default()).0)
                .last()
                == Some(State::Active)
        });
    }
}

/// The correction fades in by dt / `correction_fade_s` per cycle: full on the
/// fade / dt-th cycle, not before; a cycle longer than 20 ms fades by 20 ms only.
#[test]
fn correction_fade_limits() {
    for (name, p) in tables() {
        let weight_after = |n: u32, dt: f64| {
            let mut m = StateMachine::new(p.recovery_cycles, p.correction_fade_s);
            for _ in 0..n {
                m.step(&Conditions {
                    dt_s: dt,
                    ..Default::default()
                });
            }
            m.correction_weight()
        };
        // dt chosen so that fade / dt is a whole number of cycles.
        let cycles = 40u32;
        let dt = p.correction_fade_s / f64::from(cycles);
        let what = format!("{name}: full correction after n cycles");
        boundary(&what, cycles, [false, true, true], |n| {
            (weight_after(n, dt) - 1.0).abs() < 1e-9
        });
        // A cycle longer than 20 ms fades by 20 ms' worth only (a stalled clock must not
        // jump the weight).
        assert_eq!(weight_after(1, 0.04), 0.02 / p.correction_fade_s, "{name}");
    }
}

// --- ranges -------------------------------------------------------------------------------

type Field = (
    &'static str,
    fn(&mut Inputs, f64),
    fn(&SafetyParams) -> f64,
    u32,
);

/// Every ranged input: its setter, its limit, its finding.
const RANGES: [Field; 10] = [
    (
        "wheel speed",
        |i, v| i.wheel_speed_radps[2] = v,
        |l| l.wheel_speed_max_radps,
        group::WHEEL_SPEED,
    ),
    (
        "motor speed",
        |i, v| i.motor_speed_radps[1] = v,
        |l| l.wheel_speed_max_radps,
        group::MOTOR_SPEED,
    ),
    (
        "steering angle",
        |i, v| i.steer_wheel_rad = v,
        |l| l.steer_wheel_max_rad,
        group::STEER,
    ),
    (
        "steering rate",
        |i, v| i.steer_wheel_rate_radps = v,
        |l| l.steer_wheel_rate_max_radps,
        group::STEER,
    ),
    (
        "yaw rate",
        |i, v| i.yaw_rate_radps = v,
        |l| l.yaw_rate_max_radps,
        group::YAW_RATE,
    ),
    (
        "a_x",
        |i, v| i.ax_mps2 = v,
        |l| l.accel_max_mps2,
        group::ACCEL,
    ),
    (
        "a_y",
        |i, v| i.ay_mps2 = v,
        |l| l.accel_max_mps2,
        group::ACCEL,
    ),
    (
        "driver torque",
        |i, v| i.driver_torque_nm = v,
        |l| l.driver_torque_max_nm,
        group::DRIVER,
    ),
    (
        "motor torque report",
        |i, v| i.motor_torque_nm[3] = v,
        |l| l.motor_torque_report_max_nm,
        group::MOTOR_TORQUE,
    ),
    (
        "friction",
        |i, v| i.mu = Some(v),
        |l| l.mu_max,
        group::FRICTION,
    ),
];

/// Plausible inputs, standing still (no cross-check can fail), friction valid.
fn at_rest() -> Inputs {
    Inputs {
        dt_s: DT,
        mu: Some(0.5),
        ..Default::default()
    }
}

/// In range up to and including the limit, on both signs (friction: (0, mu_max]).
#[test]
fn range_limits() {
    for (name, p) in tables() {
        for (field, set, limit, bit) in RANGES {
            let in_range = |v: f64| {
                let mut i = at_rest();
                set(&mut i, v);
                plausibility::check_ranges(&i, &p) & bit == 0
            };
            boundary(
                &format!("{name}: {field} +limit"),
                limit(&p),
                [true, true, false],
                in_range,
            );
            if field == "friction" {
                boundary(
                    &format!("{name}: friction 0"),
                    0.0,
                    [false, false, true],
                    in_range,
                );
            } else {
                boundary(
                    &format!("{name}: {field} -limit"),
                    -limit(&p),
                    [false, true, true],
                    in_range,
                );
            }
            for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                assert!(!in_range(v), "{name}: {field} {v}");
            }
        }
    }
}

// --- cross-checks ---------------------------------------------------------------------

/// The largest x in [lo, hi] (positive) with `ok(x)`, `ok` true at lo and false at hi and
/// flipping once: the exact boundary in f64, by bisection on the bit patterns.
fn flip(lo: f64, hi: f64, ok: impl Fn(f64) -> bool) -> f64 {
    assert!(ok(lo) && !ok(hi) && lo >= 0.0);
    let (mut a, mut b) = (lo.to_bits(), hi.to_bits());
    while b - a > 1 {
        let m = a + (b - a) / 2;
        if ok(f64::from_bits(m)) {
            a = m;
        } else {
            b = m;
        }
    }
    f64::from_bits(a)
}

/// Wheel speeds for rim speeds `mean + d/2` on the left and `mean - d/2` on the right.
fn wheels(mean: f64, d: f64) -> Inputs {
    let w = [
        mean + d / 2.0,
        mean - d / 2.0,
        mean + d / 2.0,
        mean - d / 2.0,
    ];
    Inputs {
        wheel_speed_radps: w,
        motor_speed_radps: w,
        ..at_rest()
    }
}

fn consistent(i: &Inputs, p: &SafetyParams, bit: u32) -> bool {
    plausibility::check(i, p, 1.0).implausible & bit == 0
}

/// The rim-speed spread may reach `wheel_spread_abs_mps + wheel_spread_rel * |mean|` and no
/// more: the boundary found on the specification's own arithmetic (spread = max - min of the
/// rim speeds, mean = their sum / 4), the implementation checked at it and a tick beyond.
/// The motor speeds are out of range, so that none confirms its wheel (with every motor
/// confirming, a spread is slip: `plausibility`).
#[test]
fn wheel_spread_limit() {
    for (name, p) in tables() {
        for mean in [0.0, 3.0, 17.25, 40.0] {
            let spec = |d: f64| {
                let i = wheels(mean, d);
                let rim = i.wheel_speed_radps;
                let spread = rim.iter().copied().fold(f64::MIN, f64::max)
                    - rim.iter().copied().fold(f64::MAX, f64::min);
                let m = rim.iter().sum::<f64>() / 4.0;
                spread <= p.wheel_spread_abs_mps + p.wheel_spread_rel * m.abs()
            };
            let at = flip(0.0, 100.0, spec);
            let what = format!("{name}: spread at mean {mean} within the limit");
            boundary(&what, at, [true, true, false], |d| {
                let i = Inputs {
                    motor_speed_radps: [f64::NAN; 4],
                    ..wheels(mean, d)
                };
                consistent(&i, &p, group::WHEEL_SPEED)
            });
        }
    }
}

/// A motor may turn `motor_wheel_speed_tol_radps` faster or slower than its wheel, no more.
#[test]
fn motor_wheel_speed_limit() {
    for (name, p) in tables() {
        for w in [0.0, 12.5, 90.0] {
            let with = |d: f64| {
                let mut i = wheels(w, 0.0);
                i.motor_speed_radps[2] = w + d;
                i
            };
            // The motor speed within the band [w - tol, w + tol] its wheel spanned.
            let tol = p.motor_wheel_speed_tol_radps;
            let spec = |d: f64| {
                let m = with(d).motor_speed_radps[2];
                m >= w - tol && m <= w + tol
            };
            let at = flip(0.0, 100.0, spec);
            let what = format!("{name}: motor {w} rad/s + d within the tolerance");
            boundary(&what, at, [true, true, false], |d| {
                consistent(&with(d), &p, group::MOTOR_SPEED)
            });
        }
    }
}

/// The yaw rate may differ from a_y / u by `yaw_consistency_tol_radps`, no more; checked
/// from `yaw_check_min_speed_mps` on.
#[test]
fn yaw_consistency_limits() {
    for (name, p) in tables() {
        for u in [p.yaw_check_min_speed_mps, 20.0, 41.5] {
            let with = |d: f64| {
                let mut i = wheels(u, 0.0);
                i.ay_mps2 = 0.3 * u;
                i.yaw_rate_radps = i.ay_mps2 / u + d;
                i
            };
            let spec = |d: f64| {
                let i = with(d);
                (i.yaw_rate_radps - i.ay_mps2 / u).abs() <= p.yaw_consistency_tol_radps
            };
            let at = flip(0.0, 1.0, spec);
            let what = format!("{name}: yaw rate at {u} m/s within the tolerance");
            boundary(&what, at, [true, true, false], |d| {
                consistent(&with(d), &p, group::YAW_RATE)
            });
        }
        // A yaw rate 1 rad/s off: not checked below the minimum speed, checked at it.
        let what = format!("{name}: yaw rate unchecked at speed");
        boundary(
            &what,
            p.yaw_check_min_speed_mps,
            [true, false, false],
            |u| {
                let mut i = wheels(u, 0.0);
                i.yaw_rate_radps = 1.0;
                consistent(&i, &p, group::YAW_RATE)
            },
        );
    }
}

// --- output guard ---------------------------------------------------------------------

/// A guard whose last sent torque is `t` (ramped there at the rate limit).
fn guard_at(p: &SafetyParams, t: [f64; 4], speed: f64) -> Guard {
    let mut g = Guard::new(p);
    for _ in 0..1000 {
        let sum = t.iter().sum();
        if g.apply(t, sum, speed, 0.02).torque_nm == t {
            return g;
        }
    }
    panic!("{t:?} not reached");
}

fn sent(g: &Guard, t: [f64; 4], target: f64, speed: f64, dt: f64) -> [f64; 4] {
    g.clone().apply(t, target, speed, dt).torque_nm
}

/// Each output limit: the torque per motor, |sum - driver request|, |left - right| at a
/// speed, |dT| per cycle (with its 1e-6 Nm rounding allowance): a proposal at the limit is
/// sent as it is, one a tick beyond is not.
#[test]
fn output_guard_limits() {
    for (name, p) in tables() {
        let max = p.max_torque_nm;
        let g = guard_at(&p, [max; 4], 0.0);
        boundary(&format!("{name}: torque"), max, [true, true, false], |t| {
            let req = [t, max, max, max];
            sent(&g, req, t + 3.0 * max, 0.0, 0.02) == req
        });
        // |sum - target| as the guard computes it, for a target 400 Nm + d.
        let g = guard_at(&p, [100.0; 4], 0.0);
        let spec = |d: f64| (400.0 - p.sum_target_nm(400.0 + d)).abs() <= p.sum_tolerance_nm;
        let at = flip(0.0, 1000.0, spec);
        boundary(
            &format!("{name}: sum off by"),
            at,
            [true, true, false],
            |d| sent(&g, [100.0; 4], 400.0 + d, 0.0, 0.005) == [100.0; 4],
        );
        for speed in [0.0, 5.0, 40.0] {
            let limit = p.lr_diff_limit_nm(speed);
            let spec = (p.lr_diff_min_nm + p.lr_diff_per_mps * speed).min(p.lr_diff_max_nm);
            assert_eq!(limit, spec, "{name}: left/right limit at {speed} m/s");
            let split = |d: f64| [d / 4.0, -d / 4.0, d / 4.0, -d / 4.0];
            let g = guard_at(&p, split(limit), speed);
            let what = format!("{name}: left-right at {speed} m/s");
            boundary(&what, limit, [true, true, false], |d| {
                sent(&g, split(d), 0.0, speed, 0.02) == split(d)
            });
        }
        for dt in [0.001f64, 0.005, 0.02, 0.05] {
            let g = guard_at(&p, [0.0; 4], 0.0);
            let step = p.max_torque_rate_nmps * dt.min(0.02) + 1e-6;
            let what = format!("{name}: a step in {dt} s");
            boundary(&what, step, [true, true, false], |d| {
                sent(&g, [d; 4], 4.0 * d, 0.0, dt) == [d; 4]
            });
        }
    }
}

/// The guard's traction test: the wheels slip once their rim speeds spread by more than
/// `slip_spread_abs_mps + slip_spread_rel * |mean|`, on the specification's own arithmetic,
/// a tick either side; never with a speed that is not finite.
#[test]
fn wheels_slip_limit() {
    for (name, p) in tables() {
        for mean in [-12.0, 0.0, 3.0, 17.25, 40.0] {
            let rim = |d: f64| {
                [
                    mean + 0.75 * d,
                    mean - 0.25 * d,
                    mean - 0.25 * d,
                    mean - 0.25 * d,
                ]
            };
            let spec = |d: f64| {
                let r = rim(d);
                let spread = r.iter().copied().fold(f64::MIN, f64::max)
                    - r.iter().copied().fold(f64::MAX, f64::min);
                let m = r.iter().sum::<f64>() / 4.0;
                spread <= p.slip_spread_abs_mps + p.slip_spread_rel * m.abs()
            };
            let at = flip(0.0, 100.0, spec);
            boundary(
                &format!("{name}: slip spread at mean {mean}"),
                at,
                [true, true, false],
                |d| !p.wheels_slip(&rim(d)),
            );
        }
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(!p.wheels_slip(&[0.0, 0.0, 50.0, bad]), "{name}: {bad}");
        }
    }
}

/// While the wheels slip, and for `slip_hold_s` after, the guard lets a sum anywhere between
/// zero and the driver request through (drive and braking), shifts one beyond the request or
/// of the other sign onto the nearer end, a tick past the tolerance; without slip it shifts
/// any sum more than the tolerance off onto the request, as before.
#[test]
fn output_guard_sum_while_the_wheels_slip() {
    for (name, p) in tables() {
        let tol = p.sum_tolerance_nm;
        for target in [1200.0, -1200.0] {
            let g = guard_at(&p, [target / 4.0; 4], 0.0);
            let apply = |g: &Guard, sum: f64, slipping: bool| {
                let mut g = g.clone();
                let r = g.apply_slipping([sum / 4.0; 4], target, 0.0, 0.02, slipping);
                (
                    r.torque_nm.iter().sum::<f64>(),
                    r.violations & violation::SUM != 0,
                )
            };
            // Anywhere between zero and the request: through as it is.
            for share in [0.0, 0.3, 1.0] {
                let (s, v) = apply(&g, share * target, true);
                assert!(
                    !v && (s - share * target).abs() < 1e-9,
                    "{name}: {target} x{share}"
                );
            }
            // Past either end by the tolerance: through; a tick more: onto that end.
            for end in [0.0, target] {
                let out = if end == 0.0 {
                    -target.signum()
                } else {
                    target.signum()
                };
                let (s, v) = apply(&g, end + out * tol * (1.0 - 1e-9), true);
                assert!(!v, "{name}: {target}: inside the tolerance of {end}: {s}");
                let (s, v) = apply(&g, end + out * tol * (1.0 + 1e-3), true);
                assert!(
                    v && (s - end).abs() < 1e-6,
                    "{name}: {target}: past {end}: {s}"
                );
            }
            // Without slip, a sum short of the request by more than the tolerance is put
            // back on it.
            let (s, v) = apply(&g, 0.3 * target, false);
            assert!(
                v && (s - target).abs() < 1e-6,
                "{name}: {target}: no slip: {s}"
            );
            // The hold: after the last slipping cycle, `slip_hold_s` more of it.
            let mut h = g.clone();
            h.apply_slipping([0.0; 4], target, 0.0, 0.02, true);
            let short = [0.3 * target / 4.0; 4];
            let dt = p.slip_hold_s / 8.0;
            for k in 1..=8 {
                let r = h
                    .clone()
                    .apply_slipping(short, target, 0.0, dt * k as f64, false);
                assert_eq!(
                    r.violations & violation::SUM,
                    0,
                    "{name}: {target}: {k}/8 of the hold"
                );
            }
            let r = h.apply_slipping(short, target, 0.0, p.slip_hold_s * 1.001, false);
            assert_ne!(
                r.violations & violation::SUM,
                0,
                "{name}: {target}: past the hold"
            );
        }
    }
}

/// Each intervention is counted once per cycle in its own counter (the guard's counters per
/// kind, reported with the gateway's): a proposal that breaks one limit bumps that counter
/// alone, by one.
#[test]
fn output_guard_counts_each_intervention_in_its_own_counter() {
    for (name, p) in tables() {
        let (max, tol) = (p.max_torque_nm, p.sum_tolerance_nm);
        let split = |d: f64| [d / 4.0, -d / 4.0, d / 4.0, -d / 4.0];
        let lr = p.lr_diff_limit_nm(0.0);
        let step = 2.0 * p.max_torque_rate_nmps * 0.005;
        let rest = guard_at(&p, [0.0; 4], 0.0);
        let at_lr = guard_at(&p, split(lr), 0.0);
        let at_max = guard_at(&p, [max, max, -max, -max], 0.0);
        let past_max = [max + 1.0, max + 1.0, -max - 1.0, -max - 1.0];
        let (nan, past_lr) = ([f64::NAN, 0.0, 0.0, 0.0], split(lr + 4.0));
        // (what, the guard, the proposal, its sum target, the counter it bumps)
        type Bump = fn(&mut GuardCounters);
        let cases: [(&str, &Guard, [f64; 4], f64, Bump); 5] = [
            ("non-finite", &rest, nan, 0.0, |c| c.nonfinite += 1),
            ("sum", &rest, [tol; 4], 0.0, |c| c.sum += 1),
            ("left/right", &at_lr, past_lr, 0.0, |c| c.lr_diff += 1),
            ("torque", &at_max, past_max, 0.0, |c| c.torque += 1),
            ("rate", &rest, [step; 4], 4.0 * step, |c| c.rate += 1),
        ];
        for (what, g, proposal, target, bump) in cases {
            let mut g = g.clone();
            let mut want = *g.counters();
            bump(&mut want);
            g.apply(proposal, target, 0.0, 0.005);
            assert_eq!(*g.counters(), want, "{name}: {what}");
        }
    }
}

// --- freshness through the whole gateway -----------------------------------------------

/// The same boundary end to end: the network's senders on a bus, the gateway ACTIVE, then one
/// needed message goes quiet; a cycle one microsecond before its stale limit is still ACTIVE
/// with no FAULTS bit, a cycle at the limit and one a microsecond after it are DEGRADED with
/// `INPUT_STALE`. Every cycle time of the network's needed messages (5, 10, 20 ms).
#[test]
fn freshness_limit_through_the_gateway() {
    use tvgw::can::map::SignalMap;
    use tvgw::can::{status, Network};
    use tvgw::config::Config;
    use tvgw::control::Mode;
    use tvgw::gateway::{Gateway, TxFrames};
    use tvgw::sim::bus::SensorBus;
    use tvgw::sim::sensors::Readings;

    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let cfg = Config::embedded();
    let w = 20.0 / 0.35;
    let readings = Readings {
        wheel_speed_radps: [w; 4],
        motor_speed_radps: [w; 4],
        driver_torque_nm: 200.0,
        mu: 0.9,
        mu_valid: true,
        ..Default::default()
    };
    for name in [
        "WHEEL_SPEEDS",
        "STEERING",
        "IMU",
        "DRIVER_DEMAND",
        "MOTOR_STATUS_RR",
    ] {
        let quiet = net.message_by_name(name).unwrap();
        let period = net.messages[quiet].cycle_time_us().unwrap();
        let limit = (period as f64 * cfg.safety.stale_after_periods).round() as u64;
        let mut gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::Mpc).unwrap();
        let mut bus = SensorBus::new(&net, &map, 3).unwrap();
        let (mut frames, mut out) = (Vec::new(), TxFrames::default());
        let (mut last, mut probes) = (0, Vec::new());
        let stop_at = 300_000;
        for t in (1000..stop_at + 2 * limit + 10_000).step_by(1000) {
            frames.clear();
            bus.poll(t as f64 * 1e-6, &readings, &mut frames);
            for (b, f) in &frames {
                let m = net.message_on(*b, f.raw_id(), f.is_extended()).unwrap();
                if m == quiet && t >= stop_at {
                    continue;
                }
                last = if m == quiet { t } else { last };
                gw.on_frame(t, *b, f);
            }
            // Probes between this millisecond's frames and the next one's.
            for age in [limit - 1, limit, limit + 1] {
                let at = last + age;
                if t >= stop_at && at >= t && at < t + 1000 {
                    let mut g = gw.clone();
                    let r = g.cycle(at, 800, &mut out);
                    probes.push((age, r.state, r.faults & !status::FAULT_GUARD));
                }
            }
            if t % 5000 == 0 {
                let r = gw.cycle(t + 500, 800, &mut out);
                assert!(
                    t < 100_000 || t > stop_at || r.state == State::Active,
                    "{name} {t}"
                );
            }
        }
        let stale = status::FAULT_INPUT_STALE;
        let want = vec![
            (limit - 1, State::Active, 0),
            (limit, State::Degraded, stale),
            (limit + 1, State::Degraded, stale),
        ];
        assert_eq!(probes, want, "{name}: {period} us, stale at {limit} us");
    }
}
